"""The quadrotor UAV: Newton-Euler model (eqs 7-9), cascaded controller (eqs 10-12), reference path."""

from ..lazy import exports

_EXPORTS = {
    "UAVGains": "control",
    "STATE_NAMES": "dynamics", "quadrotor_rhs": "dynamics", "rotor_inputs": "dynamics", "rotor_speeds": "dynamics",
    "Flight": "flight", "fly": "flight", "tilt": "flight", "transfer_path": "flight",
    "PARAMETER_SETS": "params", "QuadrotorParams": "params", "quadrotor_params": "params",
}
__all__ = sorted(_EXPORTS)
# Lazy, as airground.brain's: the UAV's brain imports the controller from here, and the flight (which runs that
# brain) must not be loaded half-way through it.
__getattr__ = exports(__name__, _EXPORTS)
