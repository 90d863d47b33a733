"""The quadrotor UAV: Newton-Euler model (eqs 7-9), cascaded controller (eqs 10-12), reference path."""

from .control import UAVGains
from .dynamics import STATE_NAMES, quadrotor_rhs, rotor_inputs, rotor_speeds
from .flight import Flight, fly, tilt, transfer_path
from .params import PARAMETER_SETS, QuadrotorParams, quadrotor_params

__all__ = ["QuadrotorParams", "PARAMETER_SETS", "quadrotor_params", "UAVGains", "quadrotor_rhs",
           "rotor_inputs", "rotor_speeds", "STATE_NAMES", "Flight", "fly", "tilt", "transfer_path"]
