"""Collision prediction and avoidance strategies (SPEC 4). They act on locally sensed positions."""

import math

from numba import njit

from ..geometry import rotate
from ..sim.layout import AV_BASE, AV_GAIN, AV_HALF_ANGLE, AV_METHOD, AV_TURNS

NONE, REGION = 0, 1  # index in sim.layout.AVOIDANCE_METHODS


@njit(cache=True)
def region_blocked(i, px, py, vx, vy, radius, half_angle, sensed):
    """True if another UGV's centre lies in the sector at (px, py) along (vx, vy) of the given radius and
    half-angle (the collision prediction region)."""
    speed = math.hypot(vx, vy)
    cos_half = math.cos(half_angle)
    for j in range(sensed.shape[0]):
        if j == i:
            continue
        dx = sensed[j, 0] - px
        dy = sensed[j, 1] - py
        d = math.hypot(dx, dy)
        if d < radius and (d < 1e-12 or (dx * vx + dy * vy) >= cos_half * d * speed):
            return True
    return False


@njit(cache=True)
def avoid(i, px, py, vx, vy, sensed, c):
    """Collision-free velocity for UGV i (SPEC 4, "region"): while the prediction region of radius
    base + gain |v| holds another UGV, rotate v by -90 degrees (the same sense for every robot), at most
    max_turns times; still blocked -> stop."""
    if c[AV_METHOD] == NONE:
        return vx, vy
    speed = math.hypot(vx, vy)
    if speed < 1e-9:
        return 0.0, 0.0
    radius = c[AV_BASE] + c[AV_GAIN] * speed
    for _ in range(int(c[AV_TURNS]) + 1):
        if not region_blocked(i, px, py, vx, vy, radius, c[AV_HALF_ANGLE], sensed):
            return vx, vy
        vx, vy = rotate(vx, vy, -0.5 * math.pi)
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
