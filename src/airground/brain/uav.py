"""The brain of the UAV: its mission side and its controller (docs/design.md, "The brain, the medium, the
plant, the host").

    uav_mission(t, mem, x, path, p, out) -> sent        on target?, and the broadcast when it is due
    uav_control(t, mem, x, path, p) -> clipped          reference path (min-jerk) and cascaded controller
    uav_step(t, mem, x, path, p, out) -> (sent, clipped)  both, for a host with one clock

t: time, s. mem: its memory (brain.records.UAV_MEMORY record, updated in place; mem.w holds the rotor
speeds to apply over the step). x (12,): its sensed state. path: its reference path (uav.path.min_jerk),
ending over the target. p: brain.records.UAV_PARAMS. out: a BROADCAST array of length >= 1 that a broadcast
is written into. The plant (uav.dynamics.rk4_step) then moves the quadrotor with mem.w.
"""

import math

from ..jit import kernel
from ..uav.control import control
from ..uav.path import has_waypoints, min_jerk, target_at, waypoints


@kernel(inline="always")
def uav_mission(t, mem, x, path, p, out):
    """The on-target flag (latched once the UAV is within on_target_tol of the target and moves with it
    within on_target_speed) and the broadcast schedule: every period it broadcasts its ground projection
    (the virtual leader), its reference velocity (the target's once it tracks it; zero at rest), the park
    flag and where the target it found is now (the ground point its reference path ends over, for a fixed
    target). Returns True when it wrote a broadcast into out[0]."""
    gx, gy, gvx, gvy = p.target_x, p.target_y, 0.0, 0.0
    if has_waypoints(path):
        gx, gy, gvx, gvy = target_at(t, waypoints(path))
    if not mem.on_target:
        if (math.hypot(x[0] - gx, x[1] - gy) < p.on_target_tol
                and math.sqrt((x[6] - gvx) ** 2 + (x[7] - gvy) ** 2 + x[8] ** 2) < p.on_target_speed):
            mem.on_target = True
            mem.t_on_target = t
    if mem.next_broadcast * p.period <= t + 1e-9:
        b = out[0]
        b.t = t
        b.x = x[0]
        b.y = x[1]
        b.vx = mem.ref[3]
        b.vy = mem.ref[4]
        b.park = 1 if mem.on_target else 0
        b.tx = gx
        b.ty = gy
        mem.next_broadcast += 1
        return True
    return False


@kernel(inline="always")
def uav_control(t, mem, x, path, p):
    """The reference at t and the cascaded controller (eqs 10-12): rotor speeds for the step into mem.w (and
    the references into mem.ref, mem.att). Returns how many rotors saturated."""
    min_jerk(t, path, mem.ref)
    return control(x, mem.integ, mem.ref, p.dt, p, mem.w, mem.att)


@kernel
def uav_step(t, mem, x, path, p, out):
    """uav_mission then uav_control at the same time t: returns (sent, clipped). ValueError for an x that is not
    the UAV's 12 states."""
    if x.shape[0] != 12:
        raise ValueError("uav_step: x must hold the UAV's 12 states (position, velocity, attitude, body rates)")
    sent = uav_mission(t, mem, x, path, p, out)
    return sent, uav_control(t, mem, x, path, p)
