"""The simulated network: UAV broadcast and UGV-to-UGV messages, with rates and delays (SPEC 2)."""
