"""Collision prediction and avoidance strategies (docs/design.md, "Collision avoidance"; docs/avoidance.md). They
act on what a UGV senses locally: the positions and velocities of the robots around it, and the static obstacles."""

import math

import numpy as np

from ..geometry import rotate
from ..jit import kernel
from ..strategies import CBF, NONE, ORCA, REGION, REGION_NEAREST
from .halfplanes import halfplane_row, linear_program2, linear_program3
from .index import TANGENT_COS, fell_silent, in_region, surely_farther
from .obstacles import approaches, max_pieces, near_pieces, steer_around

VELOCITY_NEIGHBOURS = 64  # ORCA and the barrier functions constrain the velocity for this many nearest


@kernel
def obstacle_standoff(c):
    """How close (m) a UGV's centre may come to an obstacle's boundary: its radius plus the safety margin
    (the margin of the safety distance 2 radius + margin between two UGVs)."""
    return c.safe_distance - c.radius


@kernel(inline="always")
def _nearest_in_sector(vx, vy, radius, half_angle, guard, near, m):
    """Index (into near) of the nearest of the m sensed robots in the collision prediction region along
    (vx, vy) (index.in_region), or -1."""
    speed = math.hypot(vx, vy)
    cos_half = math.cos(half_angle)
    best = -1
    for k in range(m):
        dx, dy, d = near[k, 0], near[k, 1], near[k, 2]
        if in_region(dx, dy, d, vx, vy, speed, radius, cos_half, guard):
            if best < 0 or d < near[best, 2] or (d == near[best, 2] and near[k, 3] < near[best, 3]):
                best = k
    return best


@kernel(inline="always")
def _blocker(vx, vy, radius, half, guard, near, m, pieces, p, horizon, standoff):
    """Offset (dx, dy) to the nearest thing in the prediction region along (vx, vy), or (nan, nan) when it
    is free: a sensed robot, or a piece of obstacle boundary (obstacles.near_pieces) it approaches
    (obstacles.approaches)."""
    bx = math.nan
    by = math.nan
    best = math.inf
    k = _nearest_in_sector(vx, vy, radius, half, guard, near, m)
    if k >= 0:
        bx, by, best = near[k, 0], near[k, 1], near[k, 2]
    for k in range(p):
        d = pieces[k, 2]
        if d < best and approaches(pieces, k, vx, vy, horizon, standoff):
            bx, by, best = -pieces[k, 0] * d, -pieces[k, 1] * d, d
    return bx, by


@kernel(inline="always")
def _region(vx, vy, radius, near, m, pieces, p, c):
    """The region strategies: "region" (the paper's) and "region-nearest" (see avoid)."""
    half = c.half_angle
    # Inside the safety distance the brake stops any approach, so the region holds those robots too: the
    # velocity it lets through is one the robot can drive.
    guard = c.safe_distance + c.v_max * c.dt
    horizon = c.region_gain
    standoff = obstacle_standoff(c)
    # The velocities tried, in turn, until one is free: v itself, then for "region" v turned by -90 degrees
    # again and again, at most max_turns times; for "region-nearest" v turned by 45, 90, 135 and 180 degrees,
    # at each size first away from the nearest thing in the region (left if it lies to the right of v).
    # (One call of _blocker for every try: it is inlined, and each call would be compiled again.)
    tries = 1 + (c.max_turns if c.avoidance == REGION else 7)
    wx, wy = vx, vy
    side = 1.0
    for n in range(tries):
        if n > 0:
            if c.avoidance == REGION:
                wx, wy = rotate(wx, wy, -0.5 * math.pi)
            else:
                turn = (n + 1) // 2
                sign = side if n % 2 == 1 else -side
                wx, wy = rotate(vx, vy, sign * turn * 0.25 * math.pi)
        bx, by = _blocker(wx, wy, radius, half, guard, near, m, pieces, p, horizon, standoff)
        if math.isnan(bx):
            return wx, wy
        if n == 0:
            side = 1.0 if vx * by - vy * bx < 0 else -1.0
    return 0.0, 0.0


@kernel(allocates=True)
def _sort_by_distance(near, m):
    """Sort the m gathered neighbours nearest first (ties: lower index), in place: RVO2's order. (Column by
    column, as airground.jit asks.)"""
    cols = near.shape[1]
    row = np.empty(cols)
    for k in range(1, m):
        for q in range(cols):
            row[q] = near[k, q]
        p = k
        while p > 0 and (near[p - 1, 2] > row[2] or (near[p - 1, 2] == row[2] and near[p - 1, 3] > row[3])):
            for q in range(cols):
                near[p, q] = near[p - 1, q]
            p -= 1
        for q in range(cols):
            near[p, q] = row[q]


@kernel
def _nearest_first(near, m):
    """Sort the m sensed neighbours nearest first and return how many ORCA and the barriers take: the
    VELOCITY_NEIGHBOURS nearest."""
    _sort_by_distance(near, m)
    return min(m, VELOCITY_NEIGHBOURS)


@kernel
def orca_line(rpx, rpy, rvx, rvy, ovx, ovy, combined, inv_tau, inv_dt):
    """ORCA half-plane of a UGV with own velocity (ovx, ovy) for one neighbour at relative position
    rp = p_j - p_i and relative velocity rv = v_i - v_j, combined radius combined (van den Berg et al.
    2011, as RVO2): u is the smallest change of the relative velocity that leaves the velocity obstacle
    truncated at time horizon tau (or, already overlapping, at one step dt); the UGV takes half of it.
    Returns the line (point x, point y, direction x, direction y), allowed side on the left."""
    dist_sq = rpx * rpx + rpy * rpy
    r_sq = combined * combined
    if dist_sq > r_sq:
        wx = rvx - inv_tau * rpx  # from the centre of the cut-off disc to the relative velocity
        wy = rvy - inv_tau * rpy
        w_sq = wx * wx + wy * wy
        dot = wx * rpx + wy * rpy
        if dot < 0.0 and dot * dot > r_sq * w_sq:  # nearest the cut-off disc
            wl = math.sqrt(w_sq)
            ex, ey = wx / wl, wy / wl
            dx, dy = ey, -ex
            ux = (combined * inv_tau - wl) * ex
            uy = (combined * inv_tau - wl) * ey
        else:  # nearest a leg of the cone
            leg = math.sqrt(dist_sq - r_sq)
            if rpx * wy - rpy * wx > 0.0:
                dx = (rpx * leg - rpy * combined) / dist_sq
                dy = (rpx * combined + rpy * leg) / dist_sq
            else:
                dx = -(rpx * leg + rpy * combined) / dist_sq
                dy = -(-rpx * combined + rpy * leg) / dist_sq
            along = rvx * dx + rvy * dy
            ux = along * dx - rvx
            uy = along * dy - rvy
    else:  # overlapping: leave the disc within one step
        wx = rvx - inv_dt * rpx
        wy = rvy - inv_dt * rpy
        wl = math.hypot(wx, wy)
        if wl < 1e-12:
            d = math.sqrt(dist_sq)
            ex, ey = (-rpx / d, -rpy / d) if d > 1e-12 else (1.0, 0.0)
        else:
            ex, ey = wx / wl, wy / wl
        dx, dy = ey, -ex
        ux = (combined * inv_dt - wl) * ex
        uy = (combined * inv_dt - wl) * ey
    return ovx + 0.5 * ux, ovy + 0.5 * uy, dx, dy


@kernel(allocates=True)
def _orca(ovx, ovy, vx, vy, near, m, pieces, p, c):
    """ORCA velocity of UGV i (see avoid)."""
    tau = c.time_horizon
    step = c.v_max * c.dt
    guard = c.safe_distance + step
    standoff = obstacle_standoff(c) + step
    lines = np.empty((p + m, 4))
    for k in range(p):
        # Static: do not reach the inflated boundary within tau (never approach it when already there).
        halfplane_row(lines, k, pieces[k, 0], pieces[k, 1], -max(pieces[k, 2] - standoff, 0.0) / tau)
    n = p
    for k in range(m):
        lines[n, 0], lines[n, 1], lines[n, 2], lines[n, 3] = orca_line(
            near[k, 0], near[k, 1], ovx - near[k, 4], ovy - near[k, 5], ovx, ovy, guard, 1.0 / tau,
            1.0 / c.dt)
        n += 1
    fail, rx, ry = linear_program2(lines, n, c.v_max, vx, vy, False)
    if fail < n:
        rx, ry = linear_program3(lines, n, p, fail, c.v_max, rx, ry, np.empty((n, 4)))
    return rx, ry


@kernel
def barrier_rows(ovx, ovy, near, m, pieces, p, guard, standoff, gamma, lines):
    """The barrier constraints of a UGV with sensed velocity (ovx, ovy) as half-planes n . v >= b in lines;
    returns how many.

    Neighbour j (near[:m]): h = |p_i - p_j|^2 - guard^2, dh/dt = 2 (p_i - p_j) . (v_i - v_j) >= -gamma h,
    split reciprocally around the pair's mean sensed velocity c = (v_i + v_j) / 2 (v_j: near[:, 4:6]):
    2 (p_i - p_j) . (v_i - c) >= -gamma h / 2. Both robots sense the same c, so their two constraints add
    up to the pair's. Obstacle piece (pieces[:p], static nearest point q): h = |p - q|^2 - standoff^2,
    2 (p - q) . v >= -gamma h."""
    for k in range(p):
        d = pieces[k, 2]
        halfplane_row(lines, k, pieces[k, 0], pieces[k, 1], -gamma * (d * d - standoff * standoff) / (2.0 * d))
    n = p
    for k in range(m):
        d = near[k, 2]
        if d < 1e-12:
            continue
        nx = -near[k, 0] / d
        ny = -near[k, 1] / d
        cx = 0.5 * (ovx + near[k, 4])
        cy = 0.5 * (ovy + near[k, 5])
        halfplane_row(lines, n, nx, ny, nx * cx + ny * cy - gamma * (d * d - guard * guard) / (4.0 * d))
        n += 1
    return n


@kernel
def barrier_velocity(lines, n, v_max, vx, vy):
    """The QP of the barrier functions, solved exactly: the velocity closest to (vx, vy) in the disc
    |v| <= v_max and the half-planes lines[:n]. When they have no common point (the sensed velocities ask
    for more than v_max allows), every bound b > 0 drops to 0: do not approach, which v = 0 satisfies."""
    fail, rx, ry = linear_program2(lines, n, v_max, vx, vy, False)
    if fail == n:
        return rx, ry
    for k in range(n):
        if lines[k, 1] * lines[k, 2] - lines[k, 0] * lines[k, 3] > 0.0:  # b of row [b nx, b ny, ny, -nx]
            lines[k, 0] = 0.0
            lines[k, 1] = 0.0
    fail, rx, ry = linear_program2(lines, n, v_max, vx, vy, False)
    return (rx, ry) if fail == n else (0.0, 0.0)


@kernel(allocates=True)
def _cbf(ovx, ovy, vx, vy, near, m, pieces, p, c):
    """Control barrier function velocity of UGV i (see avoid)."""
    step = c.v_max * c.dt
    lines = np.empty((p + m, 4))
    n = barrier_rows(ovx, ovy, near, m, pieces, p, c.safe_distance + step, obstacle_standoff(c) + step,
                     c.cbf_gamma, lines)
    return barrier_velocity(lines, n, c.v_max, vx, vy)


@kernel(uncounted=True)
def avoid(px, py, psi, ovx, ovy, vx, vy, near, m, sent, valid, obstacles, c):
    """Collision-free velocity for a UGV at (px, py), heading psi, sensed velocity (ovx, ovy), from its
    desired velocity (vx, vy).

    Every strategy but "none" first turns v along the boundary of an obstacle it would reach within
    speed_gain seconds (obstacles.steer_around), a sensed UGV that fell silent counting as a circular
    obstacle of its radius (a failed UGV stands for ever, and a UGV squeezed between it and an obstacle
    steers round both instead of resting where their constraints meet); then, with the collision prediction
    region of radius base + gain |v|:
    "region" (the paper's): while the region holds another UGV or v approaches an obstacle, rotate v by -90 degrees (the
    same sense for every robot), at most max_turns times; still blocked -> stop.
    "region-nearest": try turns of 45, 90, 135 and 180 degrees, at each size first away from the nearest
    thing in the region, and take the first free one; the smallest turn that clears the region, so a robot
    never chases a neighbour that is making way for it. None free -> stop.
    "orca": optimal reciprocal collision avoidance (van den Berg et al. 2011): the velocity in |v| <= v_max
    closest to v in the ORCA half-planes of the sensed neighbours (time horizon time_horizon_s) and of the
    obstacles (hard), by the 2-D incremental linear program, or the 3-D one when they have no common point.
    "cbf": control barrier functions: the velocity closest to v with dh/dt >= -gamma h for every sensed
    neighbour (split reciprocally) and obstacle (barrier_rows), |v| <= v_max, an exact 2-variable QP.

    near (K, 6), m: every other UGV within the sensing radius, rows [dx, dy, distance, index, vx, vy]
    (index.gather; ORCA and CBF take the VELOCITY_NEIGHBOURS nearest). sent, valid: per UGV, the send
    time of its newest message held and whether it is valid (brain.inbox.Inbox t and valid; which fell
    silent, index.fell_silent). obstacles: (circles, edges, polygons) (coordination.obstacles), seen as
    their pieces within the sensing radius.
    """
    method = c.avoidance
    if method == NONE:
        return vx, vy
    speed = math.hypot(vx, vy)
    if speed < 1e-9:
        return 0.0, 0.0
    radius = c.region_base + c.region_gain * speed
    if (max_pieces(obstacles) == 0 and (method == REGION or method == REGION_NEAREST)
            and n_silent(near, m, sent, valid) == 0):
        return _region(vx, vy, radius, near, m, near, 0, c)  # the hot path of swarms
    return _steered(px, py, psi, ovx, ovy, vx, vy, radius, near, m, sent, valid, obstacles, c)


@kernel(inline="always")
def n_silent(near, m, sent, valid):
    """How many of the m sensed UGVs fell silent."""
    n = 0
    for k in range(m):
        if fell_silent(sent, valid, int(near[k, 3])):
            n += 1
    return n


@kernel
def _silent_pieces(near, m, sent, valid, radius, reach, out, p):
    """Append to out, from row p, a piece (obstacles.near_pieces) for every sensed UGV that fell silent: the
    nearest point of its disc of the given radius, within reach. Returns the rows filled."""
    for k in range(m):
        d = near[k, 2]
        if fell_silent(sent, valid, int(near[k, 3])) and d > radius and d - radius < reach:
            out[p, 0] = -near[k, 0] / d
            out[p, 1] = -near[k, 1] / d
            out[p, 2] = d - radius
            p += 1
    return p


@kernel(allocates=True)
def _steered(px, py, psi, ovx, ovy, vx, vy, radius, near, m, sent, valid, obstacles, c):
    """avoid() past its shortcuts: the obstacle pieces within sensing, the steering around them and the
    silent UGVs, then the strategy (which holds the UGVs as the neighbours they are)."""
    method = c.avoidance
    standoff = obstacle_standoff(c)
    pieces = np.empty((max_pieces(obstacles) + m, 3))
    p = near_pieces(px, py, standoff + c.sense_radius, obstacles, pieces)
    q = _silent_pieces(near, m, sent, valid, c.radius, standoff + c.sense_radius, pieces, p)
    # The way it is going: its sensed velocity, or its heading when it stands (turning in place).
    mx, my = ovx, ovy
    if mx == 0.0 and my == 0.0:
        mx, my = math.cos(psi), math.sin(psi)
    vx, vy = steer_around(vx, vy, mx, my, c.region_gain, standoff, pieces, q)
    if method == ORCA:
        return _orca(ovx, ovy, vx, vy, near, _nearest_first(near, m), pieces, p, c)
    if method == CBF:
        return _cbf(ovx, ovy, vx, vy, near, _nearest_first(near, m), pieces, p, c)
    return _region(vx, vy, radius, near, m, pieces, p, c)


@kernel(uncounted=True)
def brake(px, py, psi, u1, dt, near, m, d_safe):
    """Safety layer under every strategy: u1 = 0 if driving on for one step would end closer than d_safe to
    another sensed UGV while heading towards it (a positive component along the line to it, beyond rounding:
    index.TANGENT_COS). Turning in place never moves the centre, so it is always allowed. near, m: as for
    avoid.

    Heading towards it, not ending closer to where it stands: of two UGVs driving side by side and slowly
    converging, each step taken alone moves sideways more than inwards and ends farther from where the other
    stands, yet both steps together bring them closer (at a control step of 0.1 s that rule let two such UGVs
    touch). When neither heads towards the other the distance of their straight steps never shrinks
    (docs/design.md, "Collision avoidance")."""
    step = u1 * dt
    nx = px + step * math.cos(psi)
    ny = py + step * math.sin(psi)
    for k in range(m):
        qx = px + near[k, 0]
        qy = py + near[k, 1]
        if surely_farther(qx - nx, qy - ny, d_safe):
            continue
        towards = step * (near[k, 0] * math.cos(psi) + near[k, 1] * math.sin(psi))
        if math.hypot(qx - nx, qy - ny) < d_safe and towards > TANGENT_COS * abs(step) * near[k, 2]:
            return 0.0
    return u1
