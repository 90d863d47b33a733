"""The medium: UAV broadcast and UGV-to-UGV messages, with rates, delays and faults (docs/design.md,
"Communication" and "Medium")."""
