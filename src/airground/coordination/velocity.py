"""Desired coordination velocity of one UGV (eqs 1-3) with the adaptive coefficients of SPEC 3."""

import math

from numba import njit

from ..geometry import wrap
from ..sim.layout import D_NEIGH, D_RELAX, D_TARG, EPS, GAP_TOL, K_LIN, NEIGH_TOL, SPACING, V_MAX

PAPER, EVEN = 0, 1  # index in sim.layout.SPACING_METHODS


@njit(cache=True)
def nearest_two(i, px, py, positions, valid):
    """Indices and distances (j1, d1, j2, d2) of the two nearest other UGVs among the valid rows of
    positions (N, 2); j = -1 and d = inf where there is none."""
    j1 = -1
    j2 = -1
    d1 = math.inf
    d2 = math.inf
    for j in range(positions.shape[0]):
        if j == i or not valid[j]:
            continue
        d = math.hypot(positions[j, 0] - px, positions[j, 1] - py)
        if d < d1:
            j2, d2 = j1, d1
            j1, d1 = j, d
        elif d < d2:
            j2, d2 = j, d
    return j1, d1, j2, d2


@njit(cache=True)
def _pull(px, py, qx, qy, d, desired, k_lin):
    """k_lin (d - desired) n, with n the unit vector from p to q (eqs 1 and 2)."""
    if d < 1e-12:
        return 0.0, 0.0
    s = k_lin * (d - desired) / d
    return s * (qx - px), s * (qy - py)


@njit(cache=True)
def paper_velocity(i, px, py, vlx, vly, positions, valid, relax, tol_scale, c):
    """v_coord of UGV i at (px, py) from the known virtual leader VL and the received positions of the
    others (N, 2): eq 1 (towards VL), eq 2 (two nearest neighbours, the second relaxed inside d_relax of
    the known target when relax is true), eq 3 (adaptive convex combination), saturated to v_max.

    Returns (vx, vy, d_i2VL, spaced): spaced is the paper's parking test on the neighbours, both nearest
    within tol d_neigh of d_neigh (SPEC 6), with tol = tol_scale parking.neigh_tol."""
    d_targ = c[D_TARG]
    d_neigh = c[D_NEIGH]
    k_lin = c[K_LIN]
    d_vl = math.hypot(vlx - px, vly - py)
    vvx, vvy = _pull(px, py, vlx, vly, d_vl, d_targ, k_lin)
    j1, d1, j2, d2 = nearest_two(i, px, py, positions, valid)
    nvx = 0.0
    nvy = 0.0
    b = 0.0
    if j1 >= 0:
        nvx, nvy = _pull(px, py, positions[j1, 0], positions[j1, 1], d1, d_neigh, k_lin)
        b = abs(d1 - d_neigh) / d_neigh
    if j2 >= 0 and (d_vl >= c[D_RELAX] or not relax):
        ax, ay = _pull(px, py, positions[j2, 0], positions[j2, 1], d2, d_neigh, k_lin)
        nvx += ax
        nvy += ay
    a = abs(d_vl - d_targ) / d_targ
    eps = c[EPS]
    k_vl = (a + eps) / (a + b + 2.0 * eps)
    vx = k_vl * vvx + (1.0 - k_vl) * nvx
    vy = k_vl * vvy + (1.0 - k_vl) * nvy
    speed = math.hypot(vx, vy)
    if speed > c[V_MAX]:
        vx *= c[V_MAX] / speed
        vy *= c[V_MAX] / speed
    tol = tol_scale * c[NEIGH_TOL] * d_neigh
    spaced = j1 >= 0 and abs(d1 - d_neigh) < tol and (j2 < 0 or abs(d2 - d_neigh) < tol)
    return vx, vy, d_vl, spaced


@njit(cache=True)
def angular_gaps(i, px, py, vlx, vly, positions, valid):
    """Angles (rad, in (0, 2 pi]) to the nearest other UGV ahead (counter-clockwise) and behind, seen from
    the known target; 2 pi when there is no other UGV."""
    theta = math.atan2(py - vly, px - vlx)
    ahead = 2.0 * math.pi
    behind = 2.0 * math.pi
    for j in range(positions.shape[0]):
        if j == i or not valid[j]:
            continue
        dth = wrap(math.atan2(positions[j, 1] - vly, positions[j, 0] - vlx) - theta)
        if dth > 0.0:
            ahead = min(ahead, dth)
        elif dth < 0.0:
            behind = min(behind, -dth)
        else:
            ahead = min(ahead, 1e-9)
    return ahead, behind


@njit(cache=True)
def even_velocity(i, px, py, vlx, vly, positions, valid, tol_scale, c):
    """Even spacing (our design): towards the circle of radius d_targ around the known target (eq 1) and
    along it, k_lin d_targ (gap ahead - gap behind)/2, so that the angular gaps to the neighbours ahead
    and behind become equal. On the circle its only rest point is the even n-gon.

    Returns (vx, vy, d_i2VL, spaced): spaced when the two gaps differ by less than tol_scale
    parking.gap_tol of the even gap 2 pi / n (a local test, so that parked robots never trap the rest)."""
    d_targ = c[D_TARG]
    k_lin = c[K_LIN]
    d_vl = math.hypot(vlx - px, vly - py)
    vx, vy = _pull(px, py, vlx, vly, d_vl, d_targ, k_lin)
    ahead, behind = angular_gaps(i, px, py, vlx, vly, positions, valid)
    if d_vl > 1e-9 and ahead < 2.0 * math.pi:
        vt = 0.5 * k_lin * d_targ * (ahead - behind)
        # Counter-clockwise tangent at the robot's bearing from the target.
        vx += -vt * (py - vly) / d_vl
        vy += vt * (px - vlx) / d_vl
    speed = math.hypot(vx, vy)
    if speed > c[V_MAX]:
        vx *= c[V_MAX] / speed
        vy *= c[V_MAX] / speed
    even_gap = 2.0 * math.pi / positions.shape[0]
    spaced = ahead < 2.0 * math.pi and abs(ahead - behind) < tol_scale * c[GAP_TOL] * even_gap
    return vx, vy, d_vl, spaced


@njit(cache=True)
def coordination_velocity(i, px, py, vlx, vly, positions, valid, relax, tol_scale, c):
    """(v_coord x, y, d_i2VL, spaced) of UGV i by the configured spacing strategy (paper or even)."""
    if c[SPACING] == EVEN:
        return even_velocity(i, px, py, vlx, vly, positions, valid, tol_scale, c)
    return paper_velocity(i, px, py, vlx, vly, positions, valid, relax, tol_scale, c)
