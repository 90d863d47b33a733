"""Collision prediction and avoidance strategies (SPEC 4). They act on locally sensed positions."""

import math

from ..geometry import rotate
from ..jit import kernel
from ..sim.layout import AV_BASE, AV_GAIN, AV_HALF_ANGLE, AV_METHOD, AV_TURNS, SAFE_DISTANCE, UGV_DT, V_MAX
from .index import any_closer_after, in_region, nearest_in_sector

NONE, REGION, REGION_NEAREST = 0, 1, 2  # index in sim.layout.AVOIDANCE_METHODS


@kernel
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


@kernel
def _blocked(i, px, py, vx, vy, radius, half, guard, sensed, grid, near, m):
    """Index of the nearest robot in the prediction region along (vx, vy), or -1: from the gathered
    neighbours, or by a grid query when there were too many to gather."""
    if m >= 0:
        k = _nearest_in_sector(vx, vy, radius, half, guard, near, m)
        return -1 if k < 0 else int(near[k, 3])
    return nearest_in_sector(i, px, py, vx, vy, radius, half, guard, sensed, grid)


@kernel
def avoid(i, px, py, vx, vy, near, m, sensed, grid, c):
    """Collision-free velocity for UGV i from its collision prediction region of radius base + gain |v|.

    "region" (SPEC 4): while the region holds another UGV, rotate v by -90 degrees (the same sense for
    every robot), at most max_turns times; still blocked -> stop.
    "region-nearest": try turns of 45, 90, 135 and 180 degrees, at each size first away from the nearest
    robot in the region, and take the first free one; the smallest turn that clears the region, so a robot
    never chases a neighbour that is making way for it. None free -> stop.

    near (K, 4), m: the sensed neighbours within the sensing radius (index.neighbours_within), or m = -1
    when there were more than K, and then sensed (N, 2) and its grid are queried instead.
    """
    method = c[AV_METHOD]
    if method == NONE:
        return vx, vy
    speed = math.hypot(vx, vy)
    if speed < 1e-9:
        return 0.0, 0.0
    radius = c[AV_BASE] + c[AV_GAIN] * speed
    half = c[AV_HALF_ANGLE]
    # Inside the safety distance the brake stops any approach, so the region holds those robots too: the
    # velocity it lets through is one the robot can drive.
    guard = c[SAFE_DISTANCE] + c[V_MAX] * c[UGV_DT]
    j = _blocked(i, px, py, vx, vy, radius, half, guard, sensed, grid, near, m)
    if j < 0:
        return vx, vy
    if method == REGION:
        for _ in range(int(c[AV_TURNS])):
            vx, vy = rotate(vx, vy, -0.5 * math.pi)
            if _blocked(i, px, py, vx, vy, radius, half, guard, sensed, grid, near, m) < 0:
                return vx, vy
        return 0.0, 0.0
    # Turn away from the blocker first: left if it lies to the right of v.
    side = 1.0 if vx * (sensed[j, 1] - py) - vy * (sensed[j, 0] - px) < 0 else -1.0
    for step in range(1, 5):
        for sign in (side, -side):
            if step == 4 and sign != side:
                continue
            wx, wy = rotate(vx, vy, sign * step * 0.25 * math.pi)
            if _blocked(i, px, py, wx, wy, radius, half, guard, sensed, grid, near, m) < 0:
                return wx, wy
    return 0.0, 0.0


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
