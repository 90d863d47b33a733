"""airground: coordinated motion of UGVs and a quadrotor UAV (Ulun and Unel)."""

__version__ = "0.1.0"
