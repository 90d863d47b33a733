"""Unicycle kinematics of a UGV (eq 4) and its exact integration over a step with held inputs."""

import math
from dataclasses import dataclass

import numpy as np

from ..jit import kernel


@dataclass(frozen=True)
class UnicycleLimits:
    """Actuator limits of a UGV: |u1| <= v_max (m/s, reverse allowed), |u2| <= w_max (rad/s)."""

    v_max: float = 1.0
    w_max: float = math.pi / 3


@kernel
def unicycle_step(x, y, psi, u1, u2, dt):
    """Pose after dt with (u1, u2) held: the exact arc of eq 4 (straight line when u2 = 0)."""
    if abs(u2) < 1e-9:
        return x + u1 * dt * math.cos(psi), y + u1 * dt * math.sin(psi), psi + u2 * dt
    psi1 = psi + u2 * dt
    r = u1 / u2
    return x + r * (math.sin(psi1) - math.sin(psi)), y - r * (math.cos(psi1) - math.cos(psi)), psi1


def unicycle_rhs(t, x, u, params: UnicycleLimits = UnicycleLimits()):
    """Eq 4 for N robots: x (N, 3) poses [x, y, psi], u (N, 2) [u1, u2] (saturated to the limits)."""
    x = np.asarray(x, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"x must have shape (N, 3), got {x.shape}")
    if u.shape != (x.shape[0], 2):
        raise ValueError(f"u must have shape ({x.shape[0]}, 2), got {u.shape}")
    u1 = np.clip(u[:, 0], -params.v_max, params.v_max)
    u2 = np.clip(u[:, 1], -params.w_max, params.w_max)
    return np.stack([u1 * np.cos(x[:, 2]), u1 * np.sin(x[:, 2]), u2], axis=1)
