"""Collision prediction and avoidance strategies (SPEC 4; docs/avoidance.md). They act on what a UGV senses
locally: the positions and velocities of the robots around it, and the static obstacles."""

import math

import numpy as np

from ..geometry import rotate
from ..jit import kernel
from ..sim.layout import (
    AV_BASE,
    AV_GAIN,
    AV_GAMMA,
    AV_HALF_ANGLE,
    AV_METHOD,
    AV_TIME_HORIZON,
    AV_TURNS,
    RADIUS,
    SAFE_DISTANCE,
    SENSE_RADIUS,
    UGV_DT,
    V_MAX,
)
from .halfplanes import halfplane_row, linear_program2, linear_program3
from .index import any_closer_after, in_region, nearest_in_sector, nearest_within
from .obstacles import approaches, max_pieces, near_pieces, steer_around

NONE, REGION, REGION_NEAREST, ORCA, CBF = 0, 1, 2, 3, 4  # index in sim.layout.AVOIDANCE_METHODS


@kernel
def obstacle_standoff(c):
    """How close (m) a UGV's centre may come to an obstacle's boundary: its radius plus the safety margin
    (the margin of the safety distance 2 radius + margin between two UGVs)."""
    return c[SAFE_DISTANCE] - c[RADIUS]


@kernel(inline="always")
def _nearest_in_sector(vx, vy, radius, half_angle, guard, near, m):
    """Index (into near) of the nearest of the m gathered robots in the collision prediction region along
    (vx, vy) (index.nearest_in_sector), or -1."""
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
def _blocked(i, px, py, vx, vy, radius, half, guard, sensed, grid, near, m):
    """Index of the nearest robot in the prediction region along (vx, vy), or -1: from the gathered
    neighbours, or by a grid query when there were too many to gather."""
    if m >= 0:
        k = _nearest_in_sector(vx, vy, radius, half, guard, near, m)
        return -1 if k < 0 else int(near[k, 3])
    return nearest_in_sector(i, px, py, vx, vy, radius, half, guard, sensed, grid)


@kernel(inline="always")
def _blocker(i, px, py, vx, vy, radius, half, guard, sensed, grid, near, m, pieces, p, horizon, standoff):
    """Offset (dx, dy) to the nearest thing in the prediction region along (vx, vy), or (nan, nan) when it
    is free: a sensed robot, or a piece of obstacle boundary (obstacles.near_pieces) it approaches
    (obstacles.approaches)."""
    bx = math.nan
    by = math.nan
    best = math.inf
    j = _blocked(i, px, py, vx, vy, radius, half, guard, sensed, grid, near, m)
    if j >= 0:
        bx = sensed[j, 0] - px
        by = sensed[j, 1] - py
        best = math.hypot(bx, by)
    for k in range(p):
        d = pieces[k, 2]
        if d < best and approaches(pieces, k, vx, vy, horizon, standoff):
            bx, by, best = -pieces[k, 0] * d, -pieces[k, 1] * d, d
    return bx, by


@kernel(inline="always")
def _region(i, px, py, vx, vy, radius, near, m, sensed, grid, pieces, p, c):
    """The region strategies: "region" (SPEC 4) and "region-nearest" (see avoid)."""
    half = c[AV_HALF_ANGLE]
    # Inside the safety distance the brake stops any approach, so the region holds those robots too: the
    # velocity it lets through is one the robot can drive.
    guard = c[SAFE_DISTANCE] + c[V_MAX] * c[UGV_DT]
    horizon = c[AV_GAIN]
    standoff = obstacle_standoff(c)
    bx, by = _blocker(i, px, py, vx, vy, radius, half, guard, sensed, grid, near, m, pieces, p, horizon, standoff)
    if math.isnan(bx):
        return vx, vy
    if c[AV_METHOD] == REGION:
        for _ in range(int(c[AV_TURNS])):
            vx, vy = rotate(vx, vy, -0.5 * math.pi)
            if math.isnan(_blocker(i, px, py, vx, vy, radius, half, guard, sensed, grid, near, m, pieces, p,
                                   horizon, standoff)[0]):
                return vx, vy
        return 0.0, 0.0
    # Turn away from the blocker first: left if it lies to the right of v.
    side = 1.0 if vx * by - vy * bx < 0 else -1.0
    for turn in range(1, 5):
        for sign in (side, -side):
            if turn == 4 and sign != side:
                continue
            wx, wy = rotate(vx, vy, sign * turn * 0.25 * math.pi)
            if math.isnan(_blocker(i, px, py, wx, wy, radius, half, guard, sensed, grid, near, m, pieces, p,
                                   horizon, standoff)[0]):
                return wx, wy
    return 0.0, 0.0


@kernel
def _sort_by_distance(near, m):
    """Sort the m gathered neighbours nearest first (ties: lower index), in place: RVO2's order."""
    for k in range(1, m):
        row = near[k, :].copy()
        p = k
        while p > 0 and (near[p - 1, 2] > row[2] or (near[p - 1, 2] == row[2] and near[p - 1, 3] > row[3])):
            near[p, :] = near[p - 1, :]
            p -= 1
        near[p, :] = row


@kernel
def _gather(i, px, py, near, m, sensed, grid, c):
    """How many neighbours near holds, nearest first: the gathered ones, or the K nearest when there were
    more than K (index.neighbours_within)."""
    if m < 0:
        return nearest_within(i, px, py, c[SENSE_RADIUS], sensed, grid, near)
    _sort_by_distance(near, m)
    return m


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


@kernel
def _orca(i, vx, vy, near, m, sensed, pieces, p, c):
    """ORCA velocity of UGV i (see avoid)."""
    tau = c[AV_TIME_HORIZON]
    step = c[V_MAX] * c[UGV_DT]
    guard = c[SAFE_DISTANCE] + step
    standoff = obstacle_standoff(c) + step
    ovx, ovy = sensed[i, 2], sensed[i, 3]
    lines = np.empty((p + m, 4))
    for k in range(p):
        # Static: do not reach the inflated boundary within tau (never approach it when already there).
        halfplane_row(lines, k, pieces[k, 0], pieces[k, 1], -max(pieces[k, 2] - standoff, 0.0) / tau)
    n = p
    for k in range(m):
        j = int(near[k, 3])
        lines[n, 0], lines[n, 1], lines[n, 2], lines[n, 3] = orca_line(
            near[k, 0], near[k, 1], ovx - sensed[j, 2], ovy - sensed[j, 3], ovx, ovy, guard, 1.0 / tau,
            1.0 / c[UGV_DT])
        n += 1
    fail, rx, ry = linear_program2(lines, n, c[V_MAX], vx, vy, False)
    if fail < n:
        rx, ry = linear_program3(lines, n, p, fail, c[V_MAX], rx, ry, np.empty((n, 4)))
    return rx, ry


@kernel
def barrier_rows(i, near, m, sensed, pieces, p, guard, standoff, gamma, lines):
    """The barrier constraints of UGV i as half-planes n . v >= b in lines; returns how many.

    Neighbour j (near[:m]): h = |p_i - p_j|^2 - guard^2, dh/dt = 2 (p_i - p_j) . (v_i - v_j) >= -gamma h,
    split reciprocally around the pair's mean sensed velocity c = (v_i + v_j) / 2 (sensed (N, 4)):
    2 (p_i - p_j) . (v_i - c) >= -gamma h / 2. Both robots sense the same c, so their two constraints add
    up to the pair's. Obstacle piece (pieces[:p], static nearest point q): h = |p - q|^2 - standoff^2,
    2 (p - q) . v >= -gamma h."""
    for k in range(p):
        d = pieces[k, 2]
        halfplane_row(lines, k, pieces[k, 0], pieces[k, 1], -gamma * (d * d - standoff * standoff) / (2.0 * d))
    n = p
    for k in range(m):
        j = int(near[k, 3])
        d = near[k, 2]
        if d < 1e-12:
            continue
        nx = -near[k, 0] / d
        ny = -near[k, 1] / d
        cx = 0.5 * (sensed[i, 2] + sensed[j, 2])
        cy = 0.5 * (sensed[i, 3] + sensed[j, 3])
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


@kernel
def _cbf(i, vx, vy, near, m, sensed, pieces, p, c):
    """Control barrier function velocity of UGV i (see avoid)."""
    step = c[V_MAX] * c[UGV_DT]
    lines = np.empty((p + m, 4))
    n = barrier_rows(i, near, m, sensed, pieces, p, c[SAFE_DISTANCE] + step, obstacle_standoff(c) + step,
                     c[AV_GAMMA], lines)
    return barrier_velocity(lines, n, c[V_MAX], vx, vy)


@kernel
def avoid(i, px, py, psi, vx, vy, near, m, sensed, grid, obstacles, c):
    """Collision-free velocity for UGV i at (px, py), heading psi, from its desired velocity (vx, vy).

    Every strategy but "none" first turns v along the boundary of an obstacle it would reach within
    speed_gain seconds (obstacles.steer_around), then, with the collision prediction region of radius
    base + gain |v|:
    "region" (SPEC 4): while the region holds another UGV or v approaches an obstacle, rotate v by -90 degrees (the
    same sense for every robot), at most max_turns times; still blocked -> stop.
    "region-nearest": try turns of 45, 90, 135 and 180 degrees, at each size first away from the nearest
    thing in the region, and take the first free one; the smallest turn that clears the region, so a robot
    never chases a neighbour that is making way for it. None free -> stop.
    "orca": optimal reciprocal collision avoidance (van den Berg et al. 2011): the velocity in |v| <= v_max
    closest to v in the ORCA half-planes of the sensed neighbours (time horizon time_horizon_s) and of the
    obstacles (hard), by the 2-D incremental linear program, or the 3-D one when they have no common point.
    "cbf": control barrier functions: the velocity closest to v with dh/dt >= -gamma h for every sensed
    neighbour (split reciprocally) and obstacle (barrier_rows), |v| <= v_max, an exact 2-variable QP.

    near (K, 4), m: the sensed neighbours within the sensing radius (index.neighbours_within), or m = -1
    when there were more than K, and then sensed (N, 4) [x, y, vx, vy] and its grid are queried instead
    (ORCA and CBF take the K nearest). obstacles: (circles, edges, polygons) (coordination.obstacles), seen
    as their pieces within the sensing radius.
    """
    method = c[AV_METHOD]
    if method == NONE:
        return vx, vy
    speed = math.hypot(vx, vy)
    if speed < 1e-9:
        return 0.0, 0.0
    radius = c[AV_BASE] + c[AV_GAIN] * speed
    if max_pieces(obstacles) == 0 and (method == REGION or method == REGION_NEAREST):
        return _region(i, px, py, vx, vy, radius, near, m, sensed, grid, near, 0, c)  # the hot path of swarms
    return _steered(i, px, py, psi, vx, vy, radius, near, m, sensed, grid, obstacles, c)


@kernel
def _steered(i, px, py, psi, vx, vy, radius, near, m, sensed, grid, obstacles, c):
    """avoid() past its shortcuts: the obstacle pieces within sensing, the steering around them, then the
    strategy."""
    method = c[AV_METHOD]
    standoff = obstacle_standoff(c)
    pieces = np.empty((max_pieces(obstacles), 3))
    p = near_pieces(px, py, standoff + c[SENSE_RADIUS], obstacles, pieces)
    # The way it is going: its sensed velocity, or its heading when it stands (turning in place).
    mx, my = sensed[i, 2], sensed[i, 3]
    if mx == 0.0 and my == 0.0:
        mx, my = math.cos(psi), math.sin(psi)
    vx, vy = steer_around(vx, vy, mx, my, c[AV_GAIN], standoff, pieces, p)
    if method == ORCA:
        return _orca(i, vx, vy, near, _gather(i, px, py, near, m, sensed, grid, c), sensed, pieces, p, c)
    if method == CBF:
        return _cbf(i, vx, vy, near, _gather(i, px, py, near, m, sensed, grid, c), sensed, pieces, p, c)
    return _region(i, px, py, vx, vy, radius, near, m, sensed, grid, pieces, p, c)


@kernel
def brake(i, px, py, psi, u1, dt, near, m, sensed, grid, d_safe):
    """Safety layer under every strategy: u1 = 0 if driving on for one step would bring UGV i closer than
    d_safe to another sensed UGV. Turning in place never moves the centre, so it is always allowed.
    near, m: as for avoid."""
    nx = px + u1 * dt * math.cos(psi)
    ny = py + u1 * dt * math.sin(psi)
    if m < 0:
        return 0.0 if any_closer_after(i, px, py, nx, ny, d_safe, sensed, grid) else u1
    for k in range(m):
        qx = px + near[k, 0]
        qy = py + near[k, 1]
        d_next = math.hypot(qx - nx, qy - ny)
        if d_next < d_safe and d_next < near[k, 2]:
            return 0.0
    return u1
