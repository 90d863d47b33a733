"""Small pure helpers used everywhere: angle wrapping, sinc, saturation, rotation."""

import math

from .jit import kernel


@kernel
def wrap(a):
    """Map an angle to (-pi, pi]."""
    return math.pi - (math.pi - a) % (2.0 * math.pi)


@kernel
def sinc(e):
    """sin(e)/e with sinc(0) = 1 (unnormalised)."""
    if abs(e) < 1e-8:
        return 1.0 - e * e / 6.0
    return math.sin(e) / e


@kernel
def sat(v, limit):
    """Clip a scalar to [-limit, limit]."""
    if v > limit:
        return limit
    if v < -limit:
        return -limit
    return v


@kernel
def rotate(vx, vy, angle):
    """Rotate the planar vector (vx, vy) by angle (radians, counter-clockwise)."""
    c = math.cos(angle)
    s = math.sin(angle)
    return c * vx - s * vy, s * vx + c * vy


@kernel
def robot_frame_errors(x, y, psi, xr, yr, psir):
    """Pose errors in the robot frame (eq 5; docs/design.md, "Tracking and parking"): e1 longitudinal, e2
    lateral, e3 heading."""
    dx = x - xr
    dy = y - yr
    c = math.cos(psi)
    s = math.sin(psi)
    return c * dx + s * dy, -s * dx + c * dy, wrap(psi - psir)


@kernel
def chord(d_targ, n):
    """Side of the even n-gon inscribed in the circle of radius d_targ: the desired neighbour distance
    2 d_targ sin(pi / n) (docs/design.md, eq 2)."""
    return 2.0 * d_targ * math.sin(math.pi / n)
