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
def dock_law(dx, dy, psi, psig, k, near, v_max, w_max):
    """Dock onto a pose: the point (dx, dy) away in the world frame, arriving with heading psig, forwards or
    backwards, whichever faces the point (the polar-coordinates law of Aicardi et al. 1995, as in Siegwart and
    Nourbakhsh). rho = |(dx, dy)|, alpha the angle of the point off the robot's axis (off its back when it is
    behind), beta = psig - psi - alpha the angle of the line to it off the goal heading:
    u1 = +-k rho cos(alpha), u2 = 3 k alpha - k beta. Linearised, (alpha, beta) obey
    s^2 + 2 k s + k^2 = 0 and rho decays at k: every error at the one rate k, the robot meeting the goal
    heading as it arrives instead of turning in place after. Closer than near (where the angles lose their
    meaning, and where the turn-rate limit may have left the heading behind) it turns in place to psig at
    3 k, correcting only the distance along its axis, which a turn does not change.

    Where the law asks for more than |u1| <= v_max or |u2| <= w_max, both inputs are scaled down by one
    factor: for the unicycle, which has no drift, that only slows time, so the robot follows the very path
    of the unlimited law.
    (Clipping the turn alone bends the path instead: a few millimetres from the slot, where the angles are
    large and u2 asks many times w_max, the robot swung about at w_max for seconds.)"""
    rho = math.hypot(dx, dy)
    if rho < near:
        u1 = k * (dx * math.cos(psi) + dy * math.sin(psi))
        u2 = 3.0 * k * wrap(psig - psi)
    else:
        a = wrap(math.atan2(dy, dx) - psi)
        way = 1.0
        if abs(a) > 0.5 * math.pi:
            a = wrap(a + math.pi)
            way = -1.0
        b = wrap(psig - psi - a)
        u1 = way * k * rho * math.cos(a)
        u2 = 3.0 * k * a - k * b
    scale = min(1.0, v_max / abs(u1) if u1 != 0.0 else 1.0, w_max / abs(u2) if u2 != 0.0 else 1.0)
    return scale * u1, scale * u2
