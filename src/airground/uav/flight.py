"""Closed-loop quadrotor flight alone: reference path -> the UAV brain's controller -> rotor speeds -> RK4 plant."""

from dataclasses import dataclass

import numpy as np

from ..brain.records import UAV_MEMORY
from ..brain.uav import uav_control
from ..jit import kernel
from .dynamics import rk4
from .params import QuadrotorParams, UAVGains, uav_record
from .path import min_jerk_duration


@kernel(allocates=True)
def _fly(mem, x, path, n_steps, dt, p, log_x, log_w, log_ref, log_att):
    saturated = 0
    work = np.empty((5, 12))
    for i in range(n_steps):
        log_x[i] = x
        saturated += uav_control(i * dt, mem, x, path, p) > 0
        rk4(x, mem.w, dt, p, work)
        log_w[i] = mem.w
        log_ref[i] = mem.ref
        log_att[i] = mem.att
    log_x[n_steps] = x
    return saturated


@dataclass
class Flight:
    """A closed-loop flight. Row i of w, ref, att_ref is what was applied over [t[i], t[i+1])."""

    t: np.ndarray  # (T+1,) s
    x: np.ndarray  # (T+1, 12) state
    w: np.ndarray  # (T, 4) rotor speeds, rad/s
    ref: np.ndarray  # (T, 9) position, velocity, acceleration references
    att_ref: np.ndarray  # (T, 3) phi_d, theta_d, psi_d
    saturated_steps: int
    goal: np.ndarray

    @property
    def final_error(self) -> float:
        """Distance of the final position from the goal, m."""
        return float(np.linalg.norm(self.x[-1, :3] - self.goal))


def transfer_path(start, goal, cruise_speed=2.0, max_accel=1.0, t0=0.0, waypoints=None) -> np.ndarray:
    """Packed minimum-jerk path (path.min_jerk) from start to goal that respects cruise_speed and max_accel;
    with waypoints (K, 3) = [t, x, y] the goal's x, y then follow a target moving through them."""
    start = np.asarray(start, dtype=np.float64)
    goal = np.asarray(goal, dtype=np.float64)
    if start.shape != (3,) or goal.shape != (3,):
        raise ValueError("start and goal must have shape (3,)")
    wp = np.zeros((0, 3)) if waypoints is None else np.asarray(waypoints, dtype=np.float64)
    T = min_jerk_duration(float(np.linalg.norm(goal - start)), cruise_speed, max_accel)
    return np.concatenate([start, goal, [t0, T, len(wp)], wp.ravel()])


def fly(start, goal, duration, params: QuadrotorParams = QuadrotorParams(), gains: UAVGains = UAVGains(),
        dt=1e-3, cruise_speed=2.0, max_accel=1.0) -> Flight:
    """Fly from start (hovering) to goal along a minimum-jerk path; RK4 at dt for duration seconds."""
    if not dt > 0 or not duration > 0:
        raise ValueError("dt and duration must be positive")
    n = int(round(duration / dt))
    path = transfer_path(start, goal, cruise_speed, max_accel)
    x = np.zeros(12)
    x[:3] = path[:3]
    mem = np.zeros(1, UAV_MEMORY)[0]
    log_x = np.empty((n + 1, 12))
    log_w = np.empty((n, 4))
    log_ref = np.empty((n, 9))
    log_att = np.empty((n, 3))
    sat = _fly(mem, x, path, n, dt, uav_record(params, gains, dt=dt), log_x, log_w, log_ref, log_att)
    return Flight(np.arange(n + 1) * dt, log_x, log_w, log_ref, log_att, int(sat), path[3:6].copy())


def tilt(x) -> np.ndarray:
    """Angle between body z and world z, rad, for states (..., 12)."""
    x = np.asarray(x)
    return np.arccos(np.clip(np.cos(x[..., 3]) * np.cos(x[..., 4]), -1.0, 1.0))
