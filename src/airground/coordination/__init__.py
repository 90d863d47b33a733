"""Coordination of the UGVs: desired velocity (eqs 1-3) and collision avoidance strategies."""
