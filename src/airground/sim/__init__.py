"""The fixed-step multi-rate engine and its result."""
