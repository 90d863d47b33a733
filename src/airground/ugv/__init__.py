"""UGVs: unicycle kinematics (eq 4), virtual reference robot, tracking (eq 5) and parking (eq 6)."""

from .control import parking_law, reference_inputs, tracking_law
from .kinematics import UnicycleLimits, unicycle_rhs, unicycle_step

__all__ = ["UnicycleLimits", "unicycle_rhs", "unicycle_step", "reference_inputs", "tracking_law",
           "parking_law"]
