"""Quadrotor physical parameters (docs/design.md, "Quadrotor"): the Bresciani set and the Bouabdallah OS4 set,
and the gains of the cascaded controller; both go into the UAV's parameter record (uav_record)."""

import math
from dataclasses import dataclass, fields

import numpy as np

from ..brain.records import UAV_PARAMS
from ..values import is_number


def _number(params, name: str) -> float:
    """Field name of a frozen parameter dataclass as a float, once it is a real number (values.is_number: a
    Python or numpy one, not a bool); else ValueError."""
    v = getattr(params, name)
    if not is_number(v):
        raise ValueError(f"{type(params).__name__}.{name} must be a number, got {v!r}")
    object.__setattr__(params, name, float(v))
    return float(v)


@dataclass(frozen=True)
class QuadrotorParams:
    """Physical parameters of a quadrotor; SI units. Default: Bresciani (2008)."""

    m: float = 1.0  # kg
    L: float = 0.24  # m, centre to rotor axis
    Ixx: float = 8.1e-3  # kg m^2
    Iyy: float = 8.1e-3
    Izz: float = 14.2e-3
    Jp: float = 104e-6  # kg m^2, rotor polar inertia
    b: float = 54.2e-6  # N s^2, thrust factor
    d: float = 1.1e-6  # N m s^2, drag factor
    g: float = 9.81  # m/s^2
    w_max: float = 400.0  # rad/s, rotor speed limit

    def __post_init__(self):
        for f in fields(self):
            v = _number(self, f.name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"QuadrotorParams.{f.name} must be a positive finite number, got {v!r}")

    @property
    def hover_thrust(self) -> float:
        """Total thrust that balances the weight, N."""
        return self.m * self.g

    @property
    def hover_rotor_speed(self) -> float:
        """Rotor speed at which four equal rotors hold the weight, rad/s."""
        return math.sqrt(self.hover_thrust / (4.0 * self.b))

    def fields(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class UAVGains:
    """Gains of the cascaded controller (docs/design.md, "Quadrotor")."""

    kp_xy: float = 2.0
    ki_xy: float = 0.1
    kd_xy: float = 3.0
    kp_z: float = 4.0
    ki_z: float = 1.0
    kd_z: float = 4.0
    pos_int_limit: float = 2.0  # m s, clamp of each position error integral
    kp_att: float = 144.0
    ki_att: float = 0.0
    kd_att: float = 24.0
    att_int_limit: float = 0.5  # rad s
    tilt_max: float = math.radians(20.0)  # rad, limit on the commanded tilt
    psi_d: float = 0.0  # rad, constant yaw reference (eq 12 assumes it constant)

    def __post_init__(self):
        for f in fields(self):
            v = _number(self, f.name)
            if not math.isfinite(v):
                raise ValueError(f"UAVGains.{f.name} must be a finite number, got {v!r}")
            if f.name != "psi_d" and v < 0:
                raise ValueError(f"UAVGains.{f.name} must be >= 0, got {v!r}")
        if not 0 < self.tilt_max < math.pi / 2:
            raise ValueError(f"UAVGains.tilt_max must be in (0, pi/2), got {self.tilt_max!r}")

    def fields(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


PARAMETER_SETS = {
    "bresciani": QuadrotorParams(),
    "os4": QuadrotorParams(m=0.65, L=0.23, Ixx=7.5e-3, Iyy=7.5e-3, Izz=1.3e-2, Jp=6e-5,
                           b=3.13e-5, d=7.5e-7),
}


def quadrotor_params(name: str) -> QuadrotorParams:
    """The named parameter set: "bresciani" (default) or "os4" (Bouabdallah)."""
    try:
        return PARAMETER_SETS[name]
    except KeyError:
        raise ValueError(f"unknown quadrotor parameter set {name!r}; allowed: "
                         f"{', '.join(sorted(PARAMETER_SETS))}") from None


def uav_record(quad: QuadrotorParams = QuadrotorParams(), gains: UAVGains = UAVGains(), **mission) -> np.void:
    """The UAV's parameter record (brain.records.UAV_PARAMS) with this quadrotor and these gains; mission
    fields (period, dt, target_x, ...) as given, the others zero."""
    r = np.zeros(1, UAV_PARAMS)[0]
    for k, v in {**quad.fields(), **gains.fields(), **mission}.items():
        r[k] = v
    return r
