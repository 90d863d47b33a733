"""The brain of one UGV: everything it decides at one control step (docs/design.md, "The brain, the medium,
the plant, the host").

    ugv_step(t, mem, uav, inbox, sensed, c) -> (u1, u2)

t: time, s. mem: its memory (brain.records.UGV_MEMORY record, updated in place). uav: the UAV broadcasts
(brain.records.BROADCAST) that reached it this step, oldest first, usually none or one. inbox: the newest
status message of every UGV (brain.inbox.Inbox). sensed: what its own sensors tell it now (Sensed). c: its
parameters (brain.records.UGV_PARAMS). Returns the commands (u1, u2), within the limits.

It needs no simulator: the in-process engine calls it for every UGV, a learning environment or a node on a
real robot calls it for one. A host may command the desired velocity in COORD in place of the spacing law
(mem.host_vx, host_vy, NaN for none: a learned policy's, airground.env's action="velocity"); avoidance, the
brakes, tracking and the phases stay the brain's. The even law's dock is the brain's own, not a host's: a UGV
on a host's velocity parks on its place alone (not only once it faces the target), and ORIENT turns it. The
engine may index one inbox for all UGVs that received the same messages (receive) and call ugv_decide for
each; ugv_step is exactly hear_uav, receive and ugv_decide. A host builds the memory with
brain.records.new_memories and the parameters with sim.build.ugv_params (from a Scenario).
"""

import math
from collections import namedtuple

from ..coordination.avoidance import avoid, brake, n_silent, obstacle_standoff
from ..coordination.index import fell_silent
from ..coordination.obstacles import clearance, n_obstacles, obstacle_brake
from ..coordination.velocity import approach, coordination_velocity, even_slot
from ..geometry import chord, robot_frame_errors, sat, wrap
from ..jit import kernel
from ..strategies import DOUBLE_TOLERANCES, EVEN, PAPER, RESTORE_SECOND_NEIGHBOUR, SETTLED
from ..ugv.control import POLAR, dock_law, parking_law, reference_inputs, tracking_law
from ..ugv.kinematics import unicycle_step
from .inbox import parked_in_team, receive
from .records import COORD, DONE, FAILED, ORIENT, PARK

# What a UGV senses at one step: its own pose (x, y, psi) and velocity (vx, vy), every other UGV within
# c.sense_radius as the first m rows of near (K >= m, 6), [dx, dy, distance, index, vx, vy]
# (coordination.index.gather), and the static obstacles (coordination.obstacles).
Sensed = namedtuple("Sensed", "x y psi vx vy near m obstacles")


# Within this fraction of the spacing test's distance from its slot's line, sideways (ugv.control.dock_law's
# near), a docking UGV near its slot takes the slot's line for reached: it turns to face the target and
# corrects only the distance along its axis, its place sideways already passing the test.
TURN_IN_PLACE = 0.9

# The even law's reference robot turns in place, rather than drive a loop, while the velocity it steers along
# lies farther than this from its heading, rad (behind it): the robot turns on the spot with it.
TURN_FIRST = 0.5 * math.pi

# How far from the tangent, towards away, a UGV held beside another one while docking drives past it, rad.
SLIDE_ANGLE = 0.1


@kernel(uncounted=True)
def _nearest_row(near, m):
    """The row of the nearest of the m sensed UGVs in near (Sensed), -1 if none."""
    k = -1
    for r in range(m):
        if k < 0 or near[r, 2] < near[k, 2]:
            k = r
    return k


@kernel(uncounted=True)
def _brake_holder(near, m, c):
    """The row of near (Sensed) of the UGV the safety brake holds a UGV for: the nearest sensed one, if it is
    within the brake's reach of one step (safe_distance + v_max dt); -1 if none."""
    k = _nearest_row(near, m)
    return k if k >= 0 and near[k, 2] < c.safe_distance + c.v_max * c.dt else -1


@kernel(uncounted=True)
def _in_the_open(px, py, inbox, sensed, c):
    """Whether nothing but working UGVs lies within sensing: no sensed UGV fell silent and no obstacle is
    nearer than the sensing radius and the obstacles' standoff. Only there does the even law approach faster
    than k_lin (coordination.velocity.approach): beside a failed UGV or an obstacle, avoidance bends the way
    and a faster robot overshot its slot, then stood turning in place (soak seeds 100 and 196)."""
    if n_silent(sensed.near, sensed.m, inbox.t, inbox.valid) > 0:
        return False
    reach = obstacle_standoff(c) + c.sense_radius
    return n_obstacles(sensed.obstacles) == 0 or clearance(px, py, sensed.obstacles) > reach


@kernel
def known_target(mem, t, c):
    """Where the UGV places the target at time t: the virtual leader it last received, carried on with the
    UAV's reference velocity since it was sent when the target may move; for a fixed target, the paper's
    law takes the virtual leader as it is, and the even law the target the broadcast reports (where the
    UAV's flight ends), so that it spaces on the final circle while the UAV still flies (docs/design.md,
    "The even law: docking onto the slot")."""
    if c.moving:
        return mem.vl_x + mem.vl_vx * (t - mem.vl_t), mem.vl_y + mem.vl_vy * (t - mem.vl_t)
    if c.spacing == EVEN:
        return mem.target_x, mem.target_y
    return mem.vl_x, mem.vl_y


@kernel
def hear_uav(t, mem, uav):
    """Sample and hold the newest UAV broadcast that arrived (uav: BROADCAST records, oldest first); the park
    flag latches from the first that carries it."""
    if uav.shape[0] == 0:
        return
    b = uav[uav.shape[0] - 1]
    mem.vl_x = b.x
    mem.vl_y = b.y
    mem.vl_vx = b.vx
    mem.vl_vy = b.vy
    mem.vl_t = b.t
    mem.target_x = b.tx
    mem.target_y = b.ty
    mem.has_vl = True
    if b.park != 0 and not mem.park_flag:
        mem.park_flag = True
        mem.park_flag_t = t


@kernel(uncounted=True)
def ugv_receive(t, mem, inbox, c):
    """The receive rules (brain.inbox.receive) around the target this UGV knows: returns (team, parked)."""
    tx, ty = known_target(mem, t, c)
    return receive(t, tx, ty, mem.has_vl, inbox, c)


@kernel
def ugv_fail(mem):
    """The UGV has failed: it stops where it is and falls silent for ever (phase FAILED)."""
    mem.phase = FAILED


@kernel
def ugv_step(t, mem, uav, inbox, sensed, c):
    """One control step of one UGV: receive, coordinate, avoid, phases, commands (module docstring). A host's
    call is checked where a wrong one would read outside its arrays (the engine, which builds them, calls the
    parts): IndexError for mem.id outside the inbox's rows, ValueError for sensed.m above sensed.near's."""
    if mem.id < 0 or mem.id >= inbox.pos.shape[0]:
        raise IndexError("ugv_step: mem.id is not a row of the inbox (brain.inbox.new_inbox(n) has rows 0 .. n-1)")
    if sensed.m < 0 or sensed.m > sensed.near.shape[0]:
        raise ValueError("ugv_step: sensed.m must be from 0 to the number of rows of sensed.near")
    if mem.phase == FAILED:
        return 0.0, 0.0
    hear_uav(t, mem, uav)
    team, parked = ugv_receive(t, mem, inbox, c)
    return ugv_decide(t, mem, inbox, team, parked, sensed, c)


@kernel(inline="always")
def _track(px, py, psi, vx, vy, mem, inbox, sensed, c):
    """COORD's way to follow the desired velocity (vx, vy): avoidance turns it clear (coordination.avoidance),
    the virtual reference robot steers along it and the robot tracks the reference (eq 5). Returns the
    avoidance velocity, the reference's inputs and the commands: (vx, vy, u1r, u2r, u1, u2)."""
    vx, vy = avoid(px, py, psi, sensed.vx, sensed.vy, vx, vy, sensed.near, sensed.m, inbox.t, inbox.valid,
                   sensed.obstacles, c)
    u1r, u2r = reference_inputs(vx, vy, mem.psir, c.v_max, c.w_max, c.k_psi, c.ref_fraction)
    if c.spacing == EVEN and u1r > 0.0 and abs(wrap(math.atan2(vy, vx) - mem.psir)) > TURN_FIRST:
        u1r = 0.0  # the way lies behind: turn in place first (the paper's law, the reproduction, drives on)
    e1, e2, e3 = robot_frame_errors(px, py, psi, mem.xr, mem.yr, mem.psir)
    u1, u2 = tracking_law(e1, e2, e3, u1r, u2r, c.k1, c.k2)
    return vx, vy, u1r, u2r, u1, u2


@kernel(uncounted=True)
def ugv_decide(t, mem, inbox, team, parked, sensed, c):
    """ugv_step after receiving: team is how many UGVs it counts in the team, parked how many messages of
    the inbox say parked with that team (brain.inbox.receive). Phase transition, commands and the reference
    robot's step; returns (u1, u2)."""
    i = mem.id
    px, py, psi = sensed.x, sensed.y, sensed.psi
    near, m = sensed.near, sensed.m
    tx, ty = known_target(mem, t, c)
    u1 = 0.0
    u2 = 0.0
    vx = 0.0
    vy = 0.0
    u1r = 0.0
    u2r = 0.0
    phase = mem.phase
    host = not (math.isnan(mem.host_vx) or math.isnan(mem.host_vy))  # a host's velocity (module docstring)
    if phase >= ORIENT and team != mem.team:
        # The team it counts changed (a UGV fell silent, or one came within range): space again.
        phase = COORD
        mem.xr, mem.yr, mem.psir = px, py, psi
    mem.team = team
    if phase <= PARK and mem.has_vl:
        # Fallback (our design) fallback_s after the park flag: double the tolerances, or give the
        # second neighbour back its effect near the target so that no gap is left that nobody closes.
        late = mem.park_flag and t - mem.park_flag_t > c.fallback_s
        relax = not (late and c.fallback == RESTORE_SECOND_NEIGHBOUR)
        tol_scale = 2.0 if late and c.fallback == DOUBLE_TOLERANCES else 1.0
        vx, vy, d_vl, spaced = coordination_velocity(i, px, py, tx, ty, inbox.pos, inbox.valid, inbox.grid,
                                                     inbox.slots, relax, tol_scale, team, c)
        on_circle = abs(d_vl - c.d_targ) < tol_scale * c.radius_tol
        if c.spacing == EVEN and not c.moving and _in_the_open(px, py, inbox, sensed, c):
            vx, vy = approach(vx, vy, mem.psir, c)
        if c.spacing == PAPER and c.paper_rule == SETTLED:
            # The paper's law parks where it has settled: on the circle, eqs 1-3 steering it less than
            # settle_tol, for settle_s without a break. Both neighbours within neigh_tol can hold nowhere
            # once some UGVs are parked; the law's own rest nearly always comes, so the fallback does not
            # scale settle_tol, which would cost accuracy (docs/paper-law.md, also for the exception).
            if not (on_circle and math.hypot(vx, vy) < c.settle_tol * c.k_lin):
                mem.unsettled_t = t
            spaced = t - mem.unsettled_t >= c.settle_s
        # Park when every objective of this UGV holds within tolerance (and the target is at rest: the UAV's
        # reference velocity is zero); a parked UGV whose neighbours drift out of tolerance coordinates again
        # (parking is not a trap for the others).
        if c.spacing == EVEN and not c.moving and not host:
            # Even spacing parks only once it faces the target too (the dock law brings both at once), so
            # that ORIENT has nothing left to turn. A host's velocity, which has no dock, parks on its place
            # alone, and ORIENT turns it.
            spaced = spaced and abs(wrap(math.atan2(ty - py, tx - px) - psi)) < 0.5 * tol_scale * c.heading_tol
        ok = mem.park_flag and on_circle and spaced
        if c.moving:
            ok = ok and mem.vl_vx == 0.0 and mem.vl_vy == 0.0
            vx += mem.vl_vx  # keep up with the target
            vy += mem.vl_vy
        if phase == COORD and ok:
            phase = PARK
            mem.xg, mem.yg, mem.psig = px, py, psi
        elif phase == PARK and not ok:
            phase = COORD
            mem.xr, mem.yr, mem.psir = px, py, psi
        dock = False
        sx, sy, m_slots = px, py, 0
        if c.spacing == EVEN and not c.moving and phase == COORD and not host:
            sx, sy, m_slots = even_slot(i, tx, ty, inbox.slots, c)
            # Dock within dock_radius of the slot, and within 0.3 of a polygon side, so that two neighbours
            # docking never meet (the dock law has no avoidance, only the brake below); a lone UGV has no
            # neighbour to meet.
            reach = c.dock_radius if m_slots < 2 else min(c.dock_radius, 0.3 * chord(c.d_targ, m_slots))
            dock = m_slots > 0 and math.hypot(sx - px, sy - py) < reach
        if dock:
            # Within dock_radius of its slot: dock onto it facing the target, so that it arrives there in the
            # pose ORIENT asks for; keep the reference robot on the robot for when tracking resumes.
            close = TURN_IN_PLACE * c.gap_tol * c.d_targ * 2.0 * math.pi / m_slots
            u1, u2, mem.dock_way = dock_law(sx - px, sy - py, psi, math.atan2(ty - sy, tx - sx), c.dock_gain, close,
                                            mem.dock_way, c.v_max, c.w_max, c.dt)
            mem.xr, mem.yr, mem.psir = px, py, psi
        else:
            mem.dock_way = POLAR  # (it docks afresh next time)
        track = not dock and phase == COORD
        if track and host:
            vx, vy = mem.host_vx, mem.host_vy
    else:
        mem.unsettled_t = t
        track = phase == COORD and host  # before the first broadcast only a host moves it
        if track:
            vx, vy = mem.host_vx, mem.host_vy
    if track:  # (one call: _track is inlined, and each call would be compiled again)
        vx, vy, u1r, u2r, u1, u2 = _track(px, py, psi, vx, vy, mem, inbox, sensed, c)
    others_parked = parked - (1 if inbox.valid[i] and parked_in_team(inbox.phase[i], inbox.team[i], team) else 0)
    if phase == PARK and others_parked >= team - 1:
        phase = ORIENT
    if phase == PARK:
        e1, e2, e3 = robot_frame_errors(px, py, psi, mem.xg, mem.yg, mem.psig)
        u1, u2 = parking_law(e1, e2, e3, t, c.k3, c.k4)
    elif phase == ORIENT:
        # Goal: the nearest point of the circle around the known target, facing it. Recomputed from the
        # current position, so the remaining error is radial: longitudinal once the robot faces T.
        d = math.hypot(px - tx, py - ty)
        if d < 1e-9:  # exactly on the target: take the point behind it, so that it already faces T
            ux, uy = -math.cos(psi), -math.sin(psi)
        else:
            ux, uy = (px - tx) / d, (py - ty) / d
        mem.xg = tx + c.d_targ * ux
        mem.yg = ty + c.d_targ * uy
        mem.psig = math.atan2(-uy, -ux)
        e1, e2, e3 = robot_frame_errors(px, py, psi, mem.xg, mem.yg, mem.psig)
        if abs(e3) < c.heading_tol and abs(d - c.d_targ) < c.radius_done_tol:
            phase = DONE
        else:
            u1, u2 = parking_law(e1, e2, e3, t, c.k3, c.k4)
            if abs(e3) > c.turn_tol:
                u1 = 0.0
    if phase != COORD:
        mem.xr, mem.yr, mem.psir = px, py, psi
    mem.phase = phase
    wanted = sat(u1, c.v_max)
    u1 = brake(px, py, psi, wanted, c.dt, near, m, c.safe_distance)
    out1 = u1
    out2 = sat(u2, c.w_max)
    held = wanted != 0.0 and u1 == 0.0
    k = _brake_holder(near, m, c) if held else -1
    if dock and held:
        # Held by the brake while docking: turn in place to drive at the slot (forwards, or backwards as
        # the dock law chose), which leads away from what holds it whenever the way there is free. Where the
        # way to the slot grazes the nearest UGV (a failed one beside the slot), drive past it instead, along
        # the tangent on the slot's side and a little away, so that the brake lets it go round.
        to_slot = math.atan2(sy - py, sx - px)
        aim = to_slot
        if k >= 0:
            away = math.atan2(-near[k, 1], -near[k, 0])
            off = wrap(to_slot - away)
            if abs(off) > 0.5 * math.pi - SLIDE_ANGLE:  # the slot's way approaches it
                aim = away + math.copysign(0.5 * math.pi - SLIDE_ANGLE, off)
        aim += 0.0 if wanted > 0.0 else math.pi
        out2 = sat(c.k_psi * wrap(aim - psi), c.w_max)
    elif phase == COORD and k >= 0 and fell_silent(inbox.t, inbox.valid, int(near[k, 3])):
        # Held by the brake beside a UGV that fell silent, which will never make way (a failed one stands for
        # ever): turn in place towards the avoidance velocity, which runs round it, the reference robot with
        # it, as in front of an obstacle below (a reference driving on would pull the robot on against it).
        mem.xr, mem.yr, mem.psir = px, py, psi
        u2r = reference_inputs(vx, vy, psi, c.v_max, c.w_max, c.k_psi, c.ref_fraction)[1]
        u1r = 0.0
        out2 = u2r
    if n_obstacles(sensed.obstacles) > 0:
        out1 = obstacle_brake(px, py, psi, u1, out2, c.dt, sensed.obstacles, obstacle_standoff(c))
        if phase == COORD and u1 != 0.0 and out1 == 0.0:
            # Held in front of an obstacle: turn in place towards the avoidance velocity, the reference
            # robot with it, so that tracking resumes from the robot's pose (a reference driving on would
            # pull the robot on against the obstacle).
            mem.xr, mem.yr, mem.psir = px, py, psi
            u2r = reference_inputs(vx, vy, psi, c.v_max, c.w_max, c.k_psi, c.ref_fraction)[1]
            u1r = 0.0
            out2 = u2r
    # The virtual reference robot moves with its own inputs over the step (eq 4).
    mem.xr, mem.yr, mem.psir = unicycle_step(mem.xr, mem.yr, mem.psir, u1r, u2r, c.dt)
    return out1, out2
