"""Quadrotor physical parameters (SPEC 7): the Bresciani set and the Bouabdallah OS4 set."""

import math
from dataclasses import dataclass, fields

import numpy as np

# Index of each parameter in the packed array handed to compiled kernels.
M, L, IXX, IYY, IZZ, JP, B, D, G, W_MAX = range(10)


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
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"QuadrotorParams.{f.name} must be a positive finite number, got {v!r}")

    @property
    def hover_thrust(self) -> float:
        """Total thrust that balances the weight, N."""
        return self.m * self.g

    @property
    def hover_rotor_speed(self) -> float:
        """Rotor speed at which four equal rotors hold the weight, rad/s."""
        return math.sqrt(self.hover_thrust / (4.0 * self.b))

    def as_array(self) -> np.ndarray:
        """Packed float64 array for compiled kernels (index constants M, L, ... in this module)."""
        return np.array([self.m, self.L, self.Ixx, self.Iyy, self.Izz, self.Jp, self.b, self.d,
                         self.g, self.w_max], dtype=np.float64)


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
