"""UGV control laws: the virtual reference robot, Morin-Samson tracking (eq 5) and parking (eq 6)."""

import math

from ..geometry import sat, sinc, wrap
from ..jit import kernel


@kernel
def reference_inputs(vx, vy, psi_r, v_max, w_max, k_psi, frac):
    """Inputs (u1r, u2r) of the virtual reference robot that steers along the coordination velocity.

    u1r = min(|v|, frac v_max); u2r = sat(k_psi wrap(atan2(v) - psi_r), frac w_max); u2r = 0 at rest.
    """
    speed = math.hypot(vx, vy)
    u1r = min(speed, frac * v_max)
    if u1r < 1e-6:
        return 0.0, 0.0
    return u1r, sat(k_psi * wrap(math.atan2(vy, vx) - psi_r), frac * w_max)


@kernel
def tracking_law(e1, e2, e3, u1r, u2r, k1, k2):
    """Eq 5 (Morin and Samson): u1 = -k1 e1 + u1r cos e3, u2 = -u1r sinc(e3) e2 - k2 e3 + u2r.

    With V = (e1^2 + e2^2 + e3^2)/2 this gives V' = -k1 e1^2 - k2 e3^2.
    """
    return -k1 * e1 + u1r * math.cos(e3), -u1r * sinc(e3) * e2 - k2 * e3 + u2r


@kernel
def parking_law(e1, e2, e3, t, k3, k4):
    """Eq 6, parking at a fixed pose: u1 = -k3 e1, u2 = -k4 e3 + e2^2 sin(t)."""
    return -k3 * e1, -k4 * e3 + e2 * e2 * math.sin(t)


@kernel
def approach_law(dx, dy, psi, k1, k2, turn_tol):
    """Drive straight to a nearby point (dx, dy) away in the world frame, forwards or backwards, whichever
    needs the smaller turn: turn in place until the point lies within turn_tol of the robot's axis, then
    u1 = k1 (distance along the axis), still turning to keep it there. Unlike eq 5 with a reference robot
    nearly at rest, a sideways offset does not stall it."""
    e1 = dx * math.cos(psi) + dy * math.sin(psi)
    e2 = -dx * math.sin(psi) + dy * math.cos(psi)
    a = math.atan2(e2, e1)
    if a > 0.5 * math.pi:
        a -= math.pi
    elif a < -0.5 * math.pi:
        a += math.pi
    return (k1 * e1 if abs(a) < turn_tol else 0.0), k2 * a
