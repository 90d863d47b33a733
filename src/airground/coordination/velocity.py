"""Desired coordination velocity of one UGV (eqs 1-3) with adaptive coefficients (docs/design.md,
"Coordination velocity")."""

import math

from ..geometry import chord, wrap
from ..jit import kernel
from ..strategies import EVEN
from .index import nearest_two


@kernel(inline="always")
def _pull(px, py, qx, qy, d, desired, k_lin):
    """k_lin (d - desired) n, with n the unit vector from p to q (eqs 1 and 2)."""
    if d < 1e-12:
        return 0.0, 0.0
    s = k_lin * (d - desired) / d
    return s * (qx - px), s * (qy - py)


@kernel(inline="always")
def paper_velocity(i, px, py, vlx, vly, positions, valid, grid, relax, tol_scale, team, c):
    """v_coord of UGV i at (px, py) from the known virtual leader VL and the received positions of the
    others (N, 2): eq 1 (towards VL), eq 2 (two nearest neighbours, the second relaxed inside d_relax of
    the known target when relax is true), eq 3 (adaptive convex combination), saturated to v_max.

    Returns (vx, vy, d_i2VL, spaced): spaced is the paper's parking test on the neighbours, both nearest within tol
    d_neigh of d_neigh (docs/design.md, "Phases"; used with parking.paper_rule = "neighbours"), with tol = tol_scale
    parking.neigh_tol. When the UGV counts fewer
    UGVs in the team than started (failures, network.links.heard) and the file does not set d_neigh, d_neigh is the
    chord of the even polygon of those it counts."""
    d_targ = c.d_targ
    d_neigh = c.d_neigh
    if team < positions.shape[0] and not c.d_neigh_set and team >= 2:
        d_neigh = chord(d_targ, team)
    k_lin = c.k_lin
    d_vl = math.hypot(vlx - px, vly - py)
    vvx, vvy = _pull(px, py, vlx, vly, d_vl, d_targ, k_lin)
    j1, d1, j2, d2 = nearest_two(i, px, py, positions, valid, grid)
    nvx = 0.0
    nvy = 0.0
    b = 0.0
    if j1 >= 0:
        nvx, nvy = _pull(px, py, positions[j1, 0], positions[j1, 1], d1, d_neigh, k_lin)
        b = abs(d1 - d_neigh) / d_neigh
    if j2 >= 0 and (d_vl >= c.d_relax or not relax):
        ax, ay = _pull(px, py, positions[j2, 0], positions[j2, 1], d2, d_neigh, k_lin)
        nvx += ax
        nvy += ay
    a = abs(d_vl - d_targ) / d_targ
    eps = c.eps
    k_vl = (a + eps) / (a + b + 2.0 * eps)
    vx = k_vl * vvx + (1.0 - k_vl) * nvx
    vy = k_vl * vvy + (1.0 - k_vl) * nvy
    speed = math.hypot(vx, vy)
    if speed > c.v_max:
        vx *= c.v_max / speed
        vy *= c.v_max / speed
    tol = tol_scale * c.neigh_tol * d_neigh
    spaced = j1 >= 0 and abs(d1 - d_neigh) < tol and (j2 < 0 or abs(d2 - d_neigh) < tol)
    return vx, vy, d_vl, spaced


@kernel(inline="always")
def even_slot(i, vlx, vly, slots, c):
    """Robot i's slot on the circle of radius d_targ around the known target (index.build_slots):
    (x, y, m) with m the robots in the slots, or m = 0 when robot i has none (not valid)."""
    rank, _, _, meta = slots
    if rank[i] < 0:
        return 0.0, 0.0, 0
    m = int(meta[3])
    a = meta[2] + 2.0 * math.pi * rank[i] / m
    return vlx + c.d_targ * math.cos(a), vly + c.d_targ * math.sin(a), m


@kernel(inline="always")
def even_velocity(i, px, py, vlx, vly, slots, tol_scale, c):
    """Even spacing (our design): towards the circle of radius d_targ around the known target (eq 1) and
    along it towards the robot's slot (index.build_slots, from the received positions), k_lin d_targ times
    the angle to the slot. Every robot steers to the same even polygon, so the angular errors all decay at
    the rate k_lin whatever the team size, and the robots keep their order around the circle. (Not faster
    whatever its heading: at full speed the reference robot turns on a circle of about v_max / w_max and
    would orbit a slot nearer than that; faster as far as its heading allows, in the open: approach below.
    Close in, the UGV docks onto its slot instead: brain.ugv, ugv.control.dock_law.)

    Returns (vx, vy, d_i2VL, spaced): spaced when the robot is closer to its slot's point on the circle than
    tol_scale parking.gap_tol of the arc between two slots, 2 pi d_targ / m, m the robots in the slots (those
    heard from, and this one)."""
    d_targ = c.d_targ
    k_lin = c.k_lin
    d_vl = math.hypot(vlx - px, vly - py)
    vx, vy = _pull(px, py, vlx, vly, d_vl, d_targ, k_lin)
    rank, _, _, meta = slots
    spaced = False
    if rank[i] >= 0 and d_vl > 1e-9:
        m = meta[3]
        error = wrap(meta[2] + 2.0 * math.pi * rank[i] / m - math.atan2(py - vly, px - vlx))
        vt = k_lin * d_targ * error
        # Counter-clockwise tangent at the robot's bearing from the target.
        vx += -vt * (py - vly) / d_vl
        vy += vt * (px - vlx) / d_vl
        spaced = math.hypot(d_targ * error, d_vl - d_targ) < tol_scale * c.gap_tol * d_targ * 2.0 * math.pi / m
    speed = math.hypot(vx, vy)
    if speed > c.v_max:
        vx *= c.v_max / speed
        vy *= c.v_max / speed
    return vx, vy, d_vl, spaced


@kernel(inline="always")
def approach(vx, vy, heading, c):
    """The even law's velocity (vx, vy) at k_lin (even_velocity), faster as far as the reference robot, heading
    at `heading` (rad) and turning at its limit ref_fraction w_max, still passes through the slot instead of
    orbiting it: scaled from k_lin to a gain g <= c.approach_gain, saturated to v_max. Steering at speed g e
    towards a slot e away that lies theta off its heading, it turns on a circle of radius
    g e / (ref_fraction w_max), and the circle tangent to its heading through the slot has the radius
    e / (2 sin theta): so g = min(approach_gain, ref_fraction w_max / (2 |sin theta|)), the whole approach_gain
    when it heads at the slot, and never below k_lin, which it keeps when the slot lies more than 90 degrees
    off (docs/design.md, "The even law: docking onto the slot")."""
    speed = math.hypot(vx, vy)
    if not c.approach_gain > c.k_lin or speed < 1e-12:
        return vx, vy
    off = wrap(math.atan2(vy, vx) - heading)
    s = 1.0 if abs(off) > 0.5 * math.pi else abs(math.sin(off))
    gain = c.approach_gain
    if 2.0 * s * gain > c.ref_fraction * c.w_max:
        gain = max(c.ref_fraction * c.w_max / (2.0 * s), c.k_lin)
    scale = min(gain / c.k_lin, c.v_max / speed)
    return vx * scale, vy * scale


@kernel(inline="always")
def coordination_velocity(i, px, py, vlx, vly, positions, valid, grid, slots, relax, tol_scale, team, c):
    """(v_coord x, y, d_i2VL, spaced) of UGV i by the configured spacing strategy (paper or even).

    grid indexes the received positions (coordination.index; it changes speed, not answers); slots are the
    even slots of the received positions around the known target (index.build_slots); team: how many UGVs
    this one counts in the team (network.links.heard)."""
    if c.spacing == EVEN:
        return even_velocity(i, px, py, vlx, vly, slots, tol_scale, c)
    return paper_velocity(i, px, py, vlx, vly, positions, valid, grid, relax, tol_scale, team, c)
