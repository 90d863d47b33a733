"""Smooth reference path for the UAV (docs/design.md, "Quadrotor"): a minimum-jerk transfer between two
points, or onto a target moving through way-points."""

import math

from ..jit import kernel

# Peak |acceleration| of a minimum-jerk transfer of length D and duration T is this * D / T^2;
# peak speed is 1.875 D / T.
MIN_JERK_PEAK_ACC = 10.0 / math.sqrt(3.0)
MIN_JERK_PEAK_VEL = 1.875


def min_jerk_duration(distance: float, v_max: float, a_max: float, t_min: float = 1.0) -> float:
    """Shortest duration of a minimum-jerk transfer that keeps speed <= v_max and acceleration <= a_max."""
    return max(t_min, MIN_JERK_PEAK_VEL * distance / v_max, math.sqrt(MIN_JERK_PEAK_ACC * distance / a_max))


@kernel
def target_at(t, waypoints):
    """Position and velocity (x, y, vx, vy) at time t of a target moving in straight lines through
    waypoints (K, 3) = [t, x, y] (times increasing, the first 0) and resting at the last."""
    k = waypoints.shape[0] - 1
    if t >= waypoints[k, 0]:
        return waypoints[k, 1], waypoints[k, 2], 0.0, 0.0
    while k > 0 and waypoints[k - 1, 0] > t:
        k -= 1
    if k == 0:
        return waypoints[0, 1], waypoints[0, 2], 0.0, 0.0
    t0, t1 = waypoints[k - 1, 0], waypoints[k, 0]
    vx = (waypoints[k, 1] - waypoints[k - 1, 1]) / (t1 - t0)
    vy = (waypoints[k, 2] - waypoints[k - 1, 2]) / (t1 - t0)
    return waypoints[k - 1, 1] + vx * (t - t0), waypoints[k - 1, 2] + vy * (t - t0), vx, vy


@kernel(inline="always")
def has_waypoints(path):
    """Whether a packed path (min_jerk) follows a moving target: asked before waypoints(path), a counted call
    that makes a view, which the UAV's steps of a fixed target need not pay."""
    return path[8] > 0.0


@kernel(allocates=True)
def waypoints(path):
    """The target's way-points (K, 3) = [t, x, y] of a packed path (min_jerk); K = 0 for a fixed target."""
    n_wp = int(path[8])
    return path[9:9 + 3 * n_wp].reshape((n_wp, 3))


@kernel
def min_jerk(t, path, ref):
    """Reference at time t into ref (9,) = position, velocity, acceleration (3 each).

    path = [x0, y0, z0, x1, y1, z1, t0, T, K, K way-points t, x, y]: from p0 at t0 to p1 at t0 + T, at rest
    at both ends. With way-points (K > 0) p1's x, y follow the target (target_at): the reference is
    p0 + (p1(t) - p0) s(t), which ends on the moving target, with its velocity and acceleration.
    """
    t0 = path[6]
    T = path[7]
    tau = (t - t0) / T
    if tau < 0.0:
        tau = 0.0
    elif tau > 1.0:
        tau = 1.0
    s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau)
    ds = 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau) / T
    dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * tau * tau) / (T * T)
    if t - t0 >= T or t < t0:
        ds = 0.0
        dds = 0.0
    gx, gy, gvx, gvy = path[3], path[4], 0.0, 0.0
    if has_waypoints(path):
        gx, gy, gvx, gvy = target_at(t, waypoints(path))
    for k, g, gv in ((0, gx, gvx), (1, gy, gvy), (2, path[5], 0.0)):
        delta = g - path[k]
        ref[k] = path[k] + delta * s
        ref[3 + k] = delta * ds + gv * s
        ref[6 + k] = delta * dds + 2.0 * gv * ds
