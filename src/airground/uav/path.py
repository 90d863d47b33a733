"""Smooth reference path for the UAV: a minimum-jerk transfer between two points (SPEC 7)."""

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
def min_jerk(t, path, ref):
    """Reference at time t into ref (9,) = position, velocity, acceleration (3 each).

    path (8,) = [x0, y0, z0, x1, y1, z1, t0, T]: from p0 at t0 to p1 at t0 + T, at rest at both ends.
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
    for k in range(3):
        delta = path[3 + k] - path[k]
        ref[k] = path[k] + delta * s
        ref[3 + k] = delta * ds
        ref[6 + k] = delta * dds
