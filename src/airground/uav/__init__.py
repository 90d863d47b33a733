"""The quadrotor UAV: Newton-Euler model (eqs 7-9), cascaded controller (eqs 10-12), reference path."""

_EXPORTS = {
    "UAVGains": "control",
    "STATE_NAMES": "dynamics", "quadrotor_rhs": "dynamics", "rotor_inputs": "dynamics", "rotor_speeds": "dynamics",
    "Flight": "flight", "fly": "flight", "tilt": "flight", "transfer_path": "flight",
    "PARAMETER_SETS": "params", "QuadrotorParams": "params", "quadrotor_params": "params",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name):
    # Lazy, as airground.brain's: the UAV's brain imports the controller from here, and the flight (which runs
    # that brain) must not be loaded half-way through it.
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
