"""Cascaded quadrotor controller (SPEC 7): position PID with feedforward (eq 11) -> U1, phi_d, theta_d
(eq 12) -> attitude PID (eq 10) -> inverse mixer (eq 9)."""

import math
from dataclasses import dataclass, fields

import numpy as np

from ..jit import kernel
from .dynamics import inverse_mixer
from .params import IXX, IYY, IZZ, G, M

# Index of each gain in the packed array handed to compiled kernels.
(KP_XY, KI_XY, KD_XY, KP_Z, KI_Z, KD_Z, POS_INT_LIMIT,
 KP_ATT, KI_ATT, KD_ATT, ATT_INT_LIMIT, TILT_MAX, PSI_D) = range(13)

# Integrator state of the controller: x, y, z position errors, then phi, theta, psi errors.
N_INTEGRATORS = 6


@dataclass(frozen=True)
class UAVGains:
    """Gains of the cascaded controller (SPEC 7 defaults)."""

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
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f"UAVGains.{f.name} must be a finite number, got {v!r}")
            if f.name != "psi_d" and v < 0:
                raise ValueError(f"UAVGains.{f.name} must be >= 0, got {v!r}")
        if not 0 < self.tilt_max < math.pi / 2:
            raise ValueError(f"UAVGains.tilt_max must be in (0, pi/2), got {self.tilt_max!r}")

    def as_array(self) -> np.ndarray:
        return np.array([getattr(self, f.name) for f in fields(self)], dtype=np.float64)


@kernel
def _clamp(v, lo, hi):
    return lo if v < lo else (hi if v > hi else v)


@kernel
def control(x, integ, ref, dt, p, k, w_out, att_ref):
    """One controller update. x (12,) state; integ (6,) integrators, updated in place; ref (9,) position,
    velocity, acceleration references; writes rotor speeds into w_out (4,) and [phi_d, theta_d, psi_d]
    into att_ref (3,). Returns how many rotors saturated."""
    # Outer loop, eq 11: mu = a_ref + Kp e + Ki int e + Kd e'.
    mu = np.empty(3)
    for a in range(3):
        if a < 2:
            kp, ki, kd = k[KP_XY], k[KI_XY], k[KD_XY]
        else:
            kp, ki, kd = k[KP_Z], k[KI_Z], k[KD_Z]
        e = ref[a] - x[a]
        de = ref[3 + a] - x[6 + a]
        integ[a] = _clamp(integ[a] + e * dt, -k[POS_INT_LIMIT], k[POS_INT_LIMIT])
        mu[a] = ref[6 + a] + kp * e + ki * integ[a] + kd * de
    g = p[G]
    m = p[M]
    # Keep the commanded thrust upward and the commanded tilt within tilt_max, preserving direction.
    vert = max(mu[2] + g, 0.1 * g)
    horiz = math.sqrt(mu[0] * mu[0] + mu[1] * mu[1])
    hmax = vert * math.tan(k[TILT_MAX])
    if horiz > hmax:
        mu[0] *= hmax / horiz
        mu[1] *= hmax / horiz
    # Eq 12 with constant psi_d.
    psi_d = k[PSI_D]
    U1 = m * math.sqrt(mu[0] * mu[0] + mu[1] * mu[1] + vert * vert)
    s = _clamp(m * (mu[0] * math.sin(psi_d) - mu[1] * math.cos(psi_d)) / U1, -1.0, 1.0)
    phi_d = _clamp(math.asin(s), -k[TILT_MAX], k[TILT_MAX])
    theta_d = _clamp(math.atan2(mu[0] * math.cos(psi_d) + mu[1] * math.sin(psi_d), vert),
                     -k[TILT_MAX], k[TILT_MAX])
    att_ref[0] = phi_d
    att_ref[1] = theta_d
    att_ref[2] = psi_d
    # Inner loop, eq 10: U = I (Kp e + Ki int e - Kd rate).
    U = np.empty(3)
    inertia = (p[IXX], p[IYY], p[IZZ])
    for a in range(3):
        e = att_ref[a] - x[3 + a]
        if a == 2:
            e = math.atan2(math.sin(e), math.cos(e))
        integ[3 + a] = _clamp(integ[3 + a] + e * dt, -k[ATT_INT_LIMIT], k[ATT_INT_LIMIT])
        U[a] = inertia[a] * (k[KP_ATT] * e + k[KI_ATT] * integ[3 + a] - k[KD_ATT] * x[9 + a])
    return inverse_mixer(U1, U[0], U[1], U[2], p, w_out)
