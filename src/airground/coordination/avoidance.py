"""Collision prediction and avoidance strategies (SPEC 4). They act on locally sensed positions."""

import math

from numba import njit

from ..geometry import rotate
from ..sim.layout import AV_BASE, AV_GAIN, AV_HALF_ANGLE, AV_METHOD, AV_TURNS

NONE, REGION, REGION_NEAREST = 0, 1, 2  # index in sim.layout.AVOIDANCE_METHODS


@njit(cache=True)
def region_blocker(i, px, py, vx, vy, radius, half_angle, sensed):
    """Index of the nearest other UGV whose centre lies in the sector at (px, py) along (vx, vy) of the
    given radius and half-angle (the collision prediction region), or -1 if the region is free."""
    speed = math.hypot(vx, vy)
    cos_half = math.cos(half_angle)
    best = -1
    best_d = math.inf
    for j in range(sensed.shape[0]):
        if j == i:
            continue
        dx = sensed[j, 0] - px
        dy = sensed[j, 1] - py
        d = math.hypot(dx, dy)
        if d < radius and d < best_d and (d < 1e-12 or (dx * vx + dy * vy) >= cos_half * d * speed):
            best = j
            best_d = d
    return best


@njit(cache=True)
def avoid(i, px, py, vx, vy, sensed, c):
    """Collision-free velocity for UGV i from its collision prediction region of radius base + gain |v|.

    "region" (SPEC 4): while the region holds another UGV, rotate v by -90 degrees (the same sense for
    every robot), at most max_turns times; still blocked -> stop.
    "region-nearest": try turns of 45, 90, 135 and 180 degrees, at each size first away from the nearest
    robot in the region, and take the first free one; the smallest turn that clears the region, so a robot
    never chases a neighbour that is making way for it. None free -> stop.
    """
    method = c[AV_METHOD]
    if method == NONE:
        return vx, vy
    speed = math.hypot(vx, vy)
    if speed < 1e-9:
        return 0.0, 0.0
    radius = c[AV_BASE] + c[AV_GAIN] * speed
    half = c[AV_HALF_ANGLE]
    j = region_blocker(i, px, py, vx, vy, radius, half, sensed)
    if j < 0:
        return vx, vy
    if method == REGION:
        for _ in range(int(c[AV_TURNS])):
            vx, vy = rotate(vx, vy, -0.5 * math.pi)
            if region_blocker(i, px, py, vx, vy, radius, half, sensed) < 0:
                return vx, vy
        return 0.0, 0.0
    # Turn away from the blocker first: left if it lies to the right of v.
    side = 1.0 if vx * (sensed[j, 1] - py) - vy * (sensed[j, 0] - px) < 0 else -1.0
    for step in range(1, 5):
        for sign in (side, -side):
            if step == 4 and sign != side:
                continue
            wx, wy = rotate(vx, vy, sign * step * 0.25 * math.pi)
            if region_blocker(i, px, py, wx, wy, radius, half, sensed) < 0:
                return wx, wy
    return 0.0, 0.0


@njit(cache=True)
def brake(i, px, py, psi, u1, dt, sensed, d_safe):
    """Safety layer under every strategy: u1 = 0 if driving on for one step would bring UGV i closer than
    d_safe to another sensed UGV. Turning in place never moves the centre, so it is always allowed."""
    nx = px + u1 * dt * math.cos(psi)
    ny = py + u1 * dt * math.sin(psi)
    for j in range(sensed.shape[0]):
        if j == i:
            continue
        d_now = math.hypot(sensed[j, 0] - px, sensed[j, 1] - py)
        d_next = math.hypot(sensed[j, 0] - nx, sensed[j, 1] - ny)
        if d_next < d_safe and d_next < d_now:
            return 0.0
    return u1
