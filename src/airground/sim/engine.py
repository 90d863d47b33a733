"""The in-process host: a fixed-step multi-rate engine that routes (docs/design.md, "Engine").

    state = init(scenario, seed)       every array of the run, allocated once
    step(state, n_steps)               advance; a host may call it one control step at a time
    result = simulate(scenario, seed)  init, step to the end, the SimResult

Each control step (ugv_dt) the engine moves the UAV's broadcasts and the UGVs' status messages through the
medium (network.links), lets every UGV sense the others, calls each brain (brain.ugv, brain.uav) with what
it received and senses, integrates the plants (the unicycles, and the quadrotor at uav_dt with RK4), logs
and checks (collisions, divergence, the end of the mission). It decides nothing for a robot; a host may
replace one robot's command (set_command). Nothing here plots, prints or reads a clock.
"""

import contextlib
import math
import os
import signal
from collections import namedtuple

import numba
import numpy as np
from numba import get_num_threads, get_thread_id, prange
from numba.extending import overload

from ..brain.inbox import Inbox
from ..brain.records import (
    BROADCAST,
    DONE,
    PHASE_NAMES,
    new_memories,
    new_uav_memory,
)
from ..brain.uav import uav_control, uav_mission
from ..brain.ugv import Sensed, hear_uav, ugv_decide, ugv_fail, ugv_receive
from ..coordination.index import (
    build_grid,
    closest_pair,
    closest_pair_below,
    empty_grid,
    empty_slots,
    gather,
    merge_sort,
)
from ..coordination.obstacles import clearance, n_obstacles
from ..geometry import chord, wrap
from ..jit import kernel
from ..metrics import tracking_chunks
from ..network.links import (
    keep_silent,
    new_link_scratch,
    new_ring,
    newest_broadcasts,
    publish,
    receive_links,
    received_slot,
    senders_grid,
    track_moves,
)
from ..scenario import Scenario, ScenarioError, check_seed, load_scenario
from ..strategies import EVEN, PAPER
from ..uav.dynamics import rk4
from ..uav.path import target_at, waypoints
from ..ugv.kinematics import unicycle_step
from ..values import is_integer, is_number
from .build import STALL_S, flight_plan, held_steps, link_params, pack_obstacles, uav_params, ugv_params, world_params
from .logstore import LogStore
from .result import SimResult, Status

# The engine's own counters and outcome, one record.
ENGINE_STATE = np.dtype([
    ("k", "i8"),              # control steps done
    ("n_bcast", "i8"),        # broadcasts the UAV has sent
    ("min_sep", "f8"),        # smallest centre distance between two UGVs so far, m
    ("collisions", "i8"),
    ("sat_steps", "i8"),      # UAV steps with a saturated rotor
    ("status", "i8"),         # Status
    ("t_end", "f8"),          # time reached, s
    ("t_formation", "f8"),    # when every working UGV was DONE, s (NaN before)
    ("n_ugv_log", "i8"),      # rows used in the log buffers
    ("n_uav_log", "i8"),
    ("bad", "i8"),            # the vehicle that diverged: UGV index, -1 the UAV, -2 none
    ("min_clearance", "f8"),  # smallest clearance of a UGV to an obstacle so far, m
    ("verdict", "i8"),        # why a run STALLED: MOTIONLESS or OFF_FORMATION (0: it did not)
    ("verdict_error", "f8"),  # OFF_FORMATION: the largest neighbour error (fraction), radius (m), heading (rad)
    ("verdict_what", "i8"),   # which of the three: 0, 1, 2
])
MOTIONLESS, OFF_FORMATION = 1, 2
UNDERGROUND = 1.0  # m below the ground (z = 0) at which the UAV has diverged (unstable gains fly it there)
# Plain integers for the compiled loop (it cannot compare an IntEnum).
RUNNING, DONE_, TIMEOUT, COLLISION, DIVERGED, INTERRUPTED, STALLED = (
    int(Status.RUNNING), int(Status.DONE), int(Status.TIMEOUT), int(Status.COLLISION), int(Status.DIVERGED),
    int(Status.INTERRUPTED), int(Status.STALLED))
UAV_LOG_COLUMNS = 1 + 12 + 4 + 3 + 3  # t, state, rotor speeds, position reference, attitude reference

# The plants and the world around them: UGV poses (N, 3) and the commands applied (N, 2), the distance to the
# nearest robot each sensed, failure times, who still talks, what the UGVs sense of each other (N, 4)
# [x, y, vx, vy] and its grid, per-thread scratch for the sensed neighbours (a row per UGV, so that the
# uncounted decision never makes an array: airground.jit), the hosts' command overrides, and the poses at the
# start of the stall window.
World = namedtuple("World", "pose u nearest fail_t talking sensed sgrid near override command snapshot")
# The medium's state: the ring of sent status messages, the per-link scratch (network.links.LinkScratch: one
# receiver's inbox per thread, only when links differ), the broadcast log and what each UGV last received of
# it, the UAV link's outages, the seed of the link draws; the shared inbox's scratch and rows (every UGV);
# and the way the UGVs hear and decide (decide_path).
Medium = namedtuple("Medium", "ring links bcast last got outages seed valid rgrid slots not_heard rows decide_path")
# The UAV: its plant state (12,), its memory (UAV_MEMORY array of one), its reference path and the plant's
# scratch for a step (uav.dynamics.rk4_step).
Uav = namedtuple("Uav", "x mem path work")
Logs = namedtuple("Logs", "ugv phase uav ugv_every uav_every")

# The four ways the UGVs hear and decide: one inbox for all (the links do not differ) or one per receiver
# (network.links), on one thread or on all. A run carries its way in a type, the dtype of an empty array
# (Medium.decide_path), so that _decide is compiled for that way alone: a first run of three UGVs compiles
# neither the parallel loops nor the per-link inboxes, about half of everything.
_DECIDE_PATHS = {(False, False): np.int8, (False, True): np.int16, (True, False): np.int32, (True, True): np.int64}
# The kernels that only some of the ways call (the others compile _decide_range alone), and the per-link
# inboxes' own (network.links), which a run on links that do not differ never calls.
DECIDE_PATH_KERNELS = ("decide_all", "_decide_in_parallel", "_hear_and_decide", "_hear_and_decide_in_parallel",
                       "receive_links", "senders_grid", "track_moves")


def decide_path(per_link: bool, parallel: bool) -> np.ndarray:
    """The Medium.decide_path of a run whose links differ per receiver (per_link) and whose UGVs decide on
    every thread (parallel)."""
    return np.zeros(0, _DECIDE_PATHS[(bool(per_link), bool(parallel))])


@kernel
def _log_ugv(st, t, world, mem, logs):
    row = st.n_ugv_log
    for i in range(mem.shape[0]):
        logs.ugv[row, i, 0] = t
        logs.ugv[row, i, 1] = world.pose[i, 0]
        logs.ugv[row, i, 2] = world.pose[i, 1]
        logs.ugv[row, i, 3] = world.pose[i, 2]
        logs.ugv[row, i, 4] = world.u[i, 0]
        logs.ugv[row, i, 5] = world.u[i, 1]
        logs.phase[row, i] = mem[i].phase
    st.n_ugv_log = row + 1


@kernel
def _log_uav(st, t, x, m, logs):
    row = st.n_uav_log
    logs.uav[row, 0] = t
    for q in range(12):  # (element by element, as airground.jit asks)
        logs.uav[row, 1 + q] = x[q]
    for q in range(4):
        logs.uav[row, 13 + q] = m.w[q]
    for q in range(3):
        logs.uav[row, 17 + q] = m.ref[q]
        logs.uav[row, 20 + q] = m.att[q]
    st.n_uav_log = row + 1


@kernel(inline="always")
def _uav_mission(st, t, uav, cu, bcast):
    """The UAV's mission side at t; a broadcast it sends goes into the log the medium delivers from (bcast,
    passed alone: it runs at every UAV step, and a compiled call counts a reference to each array it is
    passed)."""
    if uav_mission(t, uav.mem[0], uav.x, uav.path, cu, bcast[st.n_bcast:]):
        st.n_bcast += 1


@kernel(inline="always")
def _separation(world, c, st):
    """Track the smallest centre distance between two UGVs, from what each sensed of its nearest
    neighbour, or by a search when nobody sensed anybody (only pairs closer than the smallest so far can
    change it); True if two UGVs are closer than two body radii (a collision)."""
    d = math.inf  # the smallest, or NaN if any is: np.min's answer (np.min compiles numpy's take too)
    for v in world.nearest:
        if math.isnan(v):
            d = v
            break
        d = min(d, v)
    if not d < c.sense_radius and st.min_sep > c.sense_radius:
        d = closest_pair_below(world.pose, st.min_sep, world.sgrid)
    if d < st.min_sep:
        st.min_sep = d
    return d < 2.0 * c.radius


@kernel(inline="always")
def _sense(world):
    """What the UGVs sense of each other this step, taken before any decides: positions and the velocities
    of the commands last applied, [x, y, u1 cos psi, u1 sin psi] (N, 4)."""
    for i in range(world.pose.shape[0]):
        world.sensed[i, 0] = world.pose[i, 0]
        world.sensed[i, 1] = world.pose[i, 1]
        world.sensed[i, 2] = world.u[i, 0] * math.cos(world.pose[i, 2])
        world.sensed[i, 3] = world.u[i, 0] * math.sin(world.pose[i, 2])


@kernel
def obstacle_clearance(pose, obstacles, c, st):
    """Track the smallest clearance of a UGV to an obstacle (centre distance to the boundary minus its radius,
    m); True if a UGV touches one (a collision)."""
    if n_obstacles(obstacles) == 0:
        return False
    best = math.inf
    for i in range(pose.shape[0]):
        best = min(best, clearance(pose[i, 0], pose[i, 1], obstacles) - c.radius)
    if best < st.min_clearance:
        st.min_clearance = best
    return best < 0.0


@kernel(allocates=True)
def _grid_of_positions(world, c):
    keys, order, meta, table = world.sgrid
    if c.grid_cell > 0.0:
        build_grid(world.pose, np.ones(world.pose.shape[0], dtype=np.bool_), c.grid_cell, keys, order,
                   meta, table)


@kernel(inline="always")
def _sense_and_decide(i, t, mem, inbox, team, parked, pose, everyone, sgrid, nearest, u, override, command, near,
                      obstacles, c):
    """UGV i senses the others (the world's sensor: every UGV within its sensing radius, in near, which has
    a row for every UGV) and its brain decides; the command applied is the brain's unless a host replaced
    it."""
    m, near_d = gather(i, pose[i, 0], pose[i, 1], c.sense_radius, everyone, sgrid, near)
    nearest[i] = near_d
    sensed = Sensed(pose[i, 0], pose[i, 1], pose[i, 2], everyone[i, 2], everyone[i, 3], near, m, obstacles)
    u1, u2 = ugv_decide(t, mem[i], inbox, team, parked, sensed, c)
    if override[i]:
        u1 = max(-c.v_max, min(command[i, 0], c.v_max))
        u2 = max(-c.w_max, min(command[i, 1], c.w_max))
    u[i, 0] = u1
    u[i, 1] = u2


@kernel(uncounted=True)
def _decide_range(lo, hi, t, mem, inbox, team, parked, pose, everyone, sgrid, nearest, u, talking, override, command,
                  near, obstacles, c):
    """The working UGVs lo .. hi - 1 sense and decide from the same inbox. (One call for a range of UGVs: a
    counted call costs two atomic reference counts per array it is passed, more than a small team's
    decision, so the engine's per-UGV step is inlined here and called once per range; the brain's decision,
    ugv_decide, is a call of its own, uncounted: inlined, it made this loop slow to compile.)"""
    for i in range(lo, hi):
        if talking[i]:
            _sense_and_decide(i, t, mem, inbox, team, parked, pose, everyone, sgrid, nearest, u, override, command,
                              near, obstacles, c)


RANGE = 32  # UGVs a thread takes at a time when they decide in parallel


@kernel(parallel=True)
def _decide_in_parallel(t, mem, pos, phase, team_of, sent, valid, rgrid, slots, rows, team, parked, pose, u, nearest,
                        fail_t, talking, sensed, sgrid, near, override, command, snapshot, obstacles, cs):
    # numba's parallel loops take flat tuples and arrays only: the inbox and the world are put together again
    # inside, and the parameter record comes as an array of one.
    n = mem.shape[0]
    for r in prange((n + RANGE - 1) // RANGE):
        c = cs[0]
        inbox = Inbox(pos, phase, team_of, sent, valid, rgrid, slots, rows)
        _decide_range(r * RANGE, min(n, (r + 1) * RANGE), t, mem, inbox, team, parked, pose, sensed, sgrid, nearest,
                      u, talking, override, command, near[get_thread_id()], obstacles, c)


@kernel
def decide_all(t, mem, inbox, team, parked, world, obstacles, cs):
    """Every working UGV decides from the same received messages, in parallel: each reads what it received
    and senses, and writes only its own memory and command, so the order does not matter and the result is
    the same on any number of threads."""
    _decide_in_parallel(t, mem, inbox.pos, inbox.phase, inbox.team, inbox.t, inbox.valid, inbox.grid, inbox.slots,
                        inbox.rows, team, parked, world.pose, world.u, world.nearest, world.fail_t, world.talking,
                        world.sensed, world.sgrid, world.near, world.override, world.command, world.snapshot, obstacles,
                        cs)


@kernel(uncounted=True)
def _hear_and_decide(lo, hi, w, k, t, mem, rpos, rphase, rteam, rt, moved, hist, seed, dt, delay_steps, loss, base,
                     jitter, reach, senders, pos, phase, team_of, sent, valid, lgrid, lslots, lrows, pose, sensed,
                     sgrid, nearest, u, talking, override, command, near, obstacles, c):
    """Per-link delivery for the working UGVs lo .. hi - 1 (one call for a range, as _decide_range): each
    one's inbox at step k, made from the ring in the scratch row w (its thread's), then its receive rules,
    what it senses and its decision. With a range limit the inbox lists only the senders that can have been
    in range (network.links.receive_links, through the senders' grid of this step), and its rows go back to
    holding nothing afterwards, so that the next receiver on this thread finds the scratch empty
    (brain.inbox.Inbox)."""
    sparse = reach < math.inf
    order = lslots[1][w]
    rank = lslots[0][w]
    for i in range(lo, hi):
        if not talking[i]:
            continue
        m = receive_links(k, i, rpos, rphase, rteam, rt, moved, hist, seed, dt, delay_steps, loss, base, jitter,
                          reach, senders, sparse, pos[w], phase[w], team_of[w], sent[w], lrows[w])
        rows = lrows[w, :m]
        if sparse:
            # The slots' order: a permutation of the rows listed (element by element, as airground.jit asks).
            for q in range(m):
                order[q] = rows[q]
        inbox = Inbox(pos[w], phase[w], team_of[w], sent[w], valid[w],
                      (lgrid[0][w], lgrid[1][w], lgrid[2][w], lgrid[3][w]), (rank, order, lslots[2][w], lslots[3][w]),
                      rows)
        team, parked = ugv_receive(t, mem[i], inbox, c)
        _sense_and_decide(i, t, mem, inbox, team, parked, pose, sensed, sgrid, nearest, u, override, command,
                          near[w], obstacles, c)
        if sparse:
            for q in range(m):
                j = rows[q]
                sent[w, j] = -1.0
                valid[w, j] = False
                rank[j] = -1


@kernel(parallel=True)
def _hear_and_decide_in_parallel(k, t, mem, rpos, rphase, rteam, rt, moved, hist, seed, dt, delay_steps, loss, base,
                                 jitter, reach, senders, pos, phase, team_of, sent, valid, lgrid, lslots, lrows, pose,
                                 u, nearest, talking, sensed, sgrid, near, override, command, obstacles, cs):
    # Flat tuples and arrays only, as _decide_in_parallel: each thread fills and reads its own scratch row.
    n = mem.shape[0]
    for r in prange((n + RANGE - 1) // RANGE):
        _hear_and_decide(r * RANGE, min(n, (r + 1) * RANGE), get_thread_id(), k, t, mem, rpos, rphase, rteam, rt,
                         moved, hist, seed, dt, delay_steps, loss, base, jitter, reach, senders, pos, phase, team_of,
                         sent, valid, lgrid, lslots, lrows, pose, sensed, sgrid, nearest, u, talking, override,
                         command, near, obstacles, cs[0])


def _decide(k, t, mem, medium, world, obstacles, cs, cl, cw):
    """Deliver the UGV messages of step k and let every working UGV decide (cs: the UGV parameter record, an
    array of one), the way medium.decide_path says. Compiled kernels call it; its body is _decide_path's."""
    raise TypeError("engine._decide runs inside the compiled engine only (run_steps)")


@overload(_decide, jit_options={"error_model": "numpy"})
def _decide_path(k, t, mem, medium, world, obstacles, cs, cl, cw):
    """_decide for the way of medium's type (decide_path): the other three ways are pruned before typing
    (per_link and parallel are constants here), so they are never compiled for this run."""
    code = medium.types[Medium._fields.index("decide_path")].dtype
    per_link, parallel = next(key for key, dt in _DECIDE_PATHS.items() if numba.from_dtype(np.dtype(dt)) == code)

    def decide(k, t, mem, medium, world, obstacles, cs, cl, cw):
        c = cs[0]
        n = mem.shape[0]
        ring = medium.ring
        if per_link:
            # Each receiver's inbox is its own: made from the ring when it decides, on its thread's scratch.
            # The draws are hashes of (seed, link, message), so the order and the threads do not matter.
            lk = medium.links
            if cl.ugv_range < math.inf:  # (moved and hist serve a range limit only)
                track_moves(k, ring.pos, ring.t, lk.moved, lk.hist)
                senders_grid(k, ring.pos, lk.moved, cl.ugv_range, lk.everyone, lk.senders)
            if parallel:
                _hear_and_decide_in_parallel(k, t, mem, ring.pos, ring.phase, ring.team, ring.t, lk.moved, lk.hist,
                                             medium.seed, cl.dt, cl.ugv_delay_steps, cl.loss, cl.ugv_delay,
                                             cl.jitter, cl.ugv_range, lk.senders, lk.pos, lk.phase, lk.team, lk.t,
                                             lk.valid, lk.grid, lk.slots, lk.rows, world.pose, world.u,
                                             world.nearest, world.talking, world.sensed, world.sgrid, world.near,
                                             world.override, world.command, obstacles, cs)
            else:
                _hear_and_decide(0, n, 0, k, t, mem, ring.pos, ring.phase, ring.team, ring.t, lk.moved, lk.hist,
                                 medium.seed, cl.dt, cl.ugv_delay_steps, cl.loss, cl.ugv_delay, cl.jitter, cl.ugv_range,
                                 lk.senders, lk.pos, lk.phase, lk.team, lk.t, lk.valid, lk.grid, lk.slots, lk.rows,
                                 world.pose, world.sensed, world.sgrid, world.nearest, world.u, world.talking,
                                 world.override, world.command, world.near, obstacles, c)
        else:
            # Every UGV received the same messages, sent delay_steps ago: one shared inbox, indexed once.
            slot = received_slot(k, cl.ugv_delay_steps, ring.t.shape[0])
            s = max(slot, 0)
            sent = ring.t[s] if slot >= 0 else medium.not_heard
            inbox = Inbox(ring.pos[s], ring.phase[s], ring.team[s], sent, medium.valid, medium.rgrid, medium.slots,
                          medium.rows)
            first = 0
            while first < n - 1 and not world.talking[first]:
                first += 1
            team, parked = ugv_receive(t, mem[first], inbox, c)
            if parallel:
                decide_all(t, mem, inbox, team, parked, world, obstacles, cs)
            else:
                _decide_range(0, n, t, mem, inbox, team, parked, world.pose, world.sensed, world.sgrid,
                              world.nearest, world.u, world.talking, world.override, world.command, world.near[0],
                              obstacles, c)

    return decide


@kernel(allocates=True)
def formation_holds(t, mem, world, path, cw, st):
    """The world's verdict when every working UGV believes it is DONE: the true formation around where the
    target really is keeps what the spacing law promises (every UGV within verdict_radius of the circle,
    facing the target within verdict_heading; with even spacing every neighbour distance within
    verdict_spacing of the even polygon's chord). Else the largest error goes into st."""
    tx, ty = cw.target_x, cw.target_y
    wp = waypoints(path)
    if wp.shape[0] > 0:
        tx, ty, _, _ = target_at(t, wp)
    n = mem.shape[0]
    angles = np.empty(n)
    live = np.empty(n, dtype=np.int64)
    m = 0
    worst = np.zeros(3)
    for i in range(n):
        if not world.talking[i]:
            continue
        dx, dy = world.pose[i, 0] - tx, world.pose[i, 1] - ty
        angles[i] = math.atan2(dy, dx)
        live[m] = i
        m += 1
        worst[1] = max(worst[1], abs(math.hypot(dx, dy) - cw.d_targ))
        worst[2] = max(worst[2], abs(wrap(math.atan2(-dy, -dx) - world.pose[i, 2])))
    if cw.spacing == EVEN and m >= 2:
        # The distance between neighbours around the circle (as metrics.summary measures it) against the
        # side of the even m-gon.
        order = live[:m]
        merge_sort(order, angles, True)
        even = chord(cw.d_targ, m)
        for k in range(m):
            i, j = order[k], order[(k + 1) % m]
            d = math.hypot(world.pose[i, 0] - world.pose[j, 0], world.pose[i, 1] - world.pose[j, 1])
            worst[0] = max(worst[0], abs(d - even) / even)
    limits = (cw.verdict_spacing, cw.verdict_radius, cw.verdict_heading)
    for what in range(3):
        if worst[what] > limits[what]:
            st.verdict_what = what
            st.verdict_error = worst[what]
            return False
    return True


@kernel
def _stalled(t, mem, world, uav, cw):
    """Whether the team has stalled: the UAV on target, the scheduled events over, every working UGV told
    to park, and none of them moved (stall_move) since the last check, stall_steps ago. Keeps the poses
    for the next check."""
    still = t >= cw.events_until and uav.mem[0].on_target
    for i in range(mem.shape[0]):
        if world.talking[i]:
            moved = max(abs(world.pose[i, 0] - world.snapshot[i, 0]), abs(world.pose[i, 1] - world.snapshot[i, 1]))
            turned = abs(wrap(world.pose[i, 2] - world.snapshot[i, 2])) * cw.radius
            if moved > cw.stall_move or turned > cw.stall_move or not mem[i].park_flag:
                still = False
        for q in range(3):  # (element by element, as airground.jit asks)
            world.snapshot[i, q] = world.pose[i, q]
    return still


@kernel
def finish(st, mem, uav, world, logs, grid, cw):
    """Check and log the final state once the run has stopped, whatever stopped it."""
    d = closest_pair_below(world.pose, max(st.min_sep, 2.0 * cw.radius), grid)
    if d < st.min_sep:
        st.min_sep = d
    if d < 2.0 * cw.radius and st.status != COLLISION:
        st.collisions += 1
        st.status = COLLISION
    _log_ugv(st, st.t_end, world, mem, logs)
    _log_uav(st, st.t_end, uav.x, uav.mem[0], logs)


@kernel(uncounted=True)
def run_steps(k_end, st, mem, cs, uav, cu, medium, cl, world, cw, logs, obstacles):
    """Advance the mission from step st.k to k_end (exclusive), until it stops, or until the log buffers are
    full; in place. cs (an array of one), cu, cl, cw: the UGV, UAV, link and world parameter records
    (sim.build)."""
    n = mem.shape[0]
    dt = cw.dt
    uav_dt = cw.uav_dt
    n_sub = cw.n_sub
    k = st.k
    while (k < k_end and st.status == RUNNING and st.n_ugv_log < logs.ugv.shape[0] - 2
           and st.n_uav_log < logs.uav.shape[0] - 2):
        t = k * dt
        for i in range(n):
            world.talking[i] = t < world.fail_t[i]
        _uav_mission(st, t, uav, cu, medium.bcast)
        # The UAV's broadcasts that have reached each working UGV.
        newest_broadcasts(medium.bcast, st.n_bcast, t, medium.last, medium.got, medium.seed, medium.outages, cl)
        for i in range(n):
            b = medium.got[i]
            if b >= 0 and world.talking[i]:
                medium.last[i] = b
                hear_uav(t, mem[i], medium.bcast[b:b + 1])
        # UGV status messages: each working UGV sends its own; a failed one is silent.
        for j in range(n):
            if world.talking[j]:
                publish(medium.ring, k, t, j, world.pose[j, 0], world.pose[j, 1], mem[j].phase, mem[j].team)
            else:
                keep_silent(medium.ring, k, j)
        _sense(world)
        _decide(k, t, mem, medium, world, obstacles, cs, cl, cw)
        # A failed UGV stands where it is. The mission is done when every working UGV is, and the others
        # have had the time to notice every failure (its last message delivered, then the timeout).
        all_done = t >= cw.events_until
        for i in range(n):
            if not world.talking[i]:
                ugv_fail(mem[i])
                world.u[i, 0] = 0.0
                world.u[i, 1] = 0.0
            elif mem[i].phase != DONE:
                all_done = False
        if _separation(world, cw, st):
            st.collisions += 1
            st.status = COLLISION
            break
        if k % logs.ugv_every == 0:
            _log_ugv(st, t, world, mem, logs)
        # The UAV at its own rate: its brain, then its plant.
        for sub in range(n_sub):
            tu = (k * n_sub + sub) * uav_dt
            if sub > 0:
                _uav_mission(st, tu, uav, cu, medium.bcast)
            st.sat_steps += uav_control(tu, uav.mem[0], uav.x, uav.path, cu) > 0
            if sub == 0 and k % logs.uav_every == 0:
                _log_uav(st, t, uav.x, uav.mem[0], logs)
            rk4(uav.x, uav.mem[0].w, uav_dt, cu, uav.work)
        end_step(all_done, st, mem, uav, world, cw, obstacles)
        k = st.k
    if st.status != RUNNING:
        finish(st, mem, uav, world, logs, world.sgrid, cw)


@kernel(uncounted=True)
def end_step(all_done, st, mem, uav, world, cw, obstacles):
    """The world's end of control step st.k, after the brains and the UAV: the UGVs move with the commands
    applied (eq 4), the clock advances, and the checks say whether the run goes on: a state that is not
    finite, or the UAV more than UNDERGROUND below the ground (DIVERGED), a UGV on an obstacle (COLLISION),
    once every working UGV is DONE and every scheduled event has happened (all_done) the world's verdict
    (DONE, or STALLED off the formation), a team that no longer moves (STALLED), the duration (TIMEOUT).
    run_steps and the deployed world node (deploy/world.py) both end their steps here."""
    n = mem.shape[0]
    dt = cw.dt
    for i in range(n):
        world.pose[i, 0], world.pose[i, 1], world.pose[i, 2] = unicycle_step(
            world.pose[i, 0], world.pose[i, 1], world.pose[i, 2], world.u[i, 0], world.u[i, 1], dt)
    k = st.k + 1
    t = k * dt
    st.k = k
    st.t_end = t
    _grid_of_positions(world, cw)
    bad = -2
    for v in range(12):
        if not math.isfinite(uav.x[v]):
            bad = -1
    if uav.x[2] < -UNDERGROUND:  # through the ground (z = 0, z up): no controller flies there
        bad = -1
    for i in range(n):
        for col in range(3):
            if not math.isfinite(world.pose[i, col]) and bad == -2:
                bad = i
    if bad != -2:
        st.status = DIVERGED
        st.bad = bad
    elif obstacle_clearance(world.pose, obstacles, cw, st):
        st.collisions += 1
        st.status = COLLISION
    elif all_done:
        if formation_holds(t, mem, world, uav.path, cw, st):
            st.status = DONE_
            st.t_formation = t - dt
        else:
            st.status = STALLED
            st.verdict = OFF_FORMATION
    elif k % cw.stall_steps == 0 and _stalled(t, mem, world, uav, cw):
        st.status = STALLED
        st.verdict = MOTIONLESS
    elif k >= cw.n_steps:
        st.status = TIMEOUT


class State:
    """Everything one run holds (init): parameter records, memories, the world, the medium, the UAV, logs."""

    def __init__(self, scenario: Scenario, seed: int, chunk_steps: int, logs_dir=None):
        self.scenario = scenario
        self.seed = seed
        sc = scenario
        n = sc.n_ugv
        self.cs = np.array([ugv_params(sc)])
        self.c, self.cu, self.cl, self.cw = self.cs[0], uav_params(sc), link_params(sc), world_params(sc)
        self.obstacles = pack_obstacles(sc)
        self.mem = new_memories(sc.ugv.poses)
        target = np.array(sc.target.position)
        self.uav_goal = np.array([target[0], target[1], sc.uav.altitude])
        path = flight_plan(sc)
        x = np.zeros(12)
        x[:3] = sc.uav.position
        self.uav = Uav(x, new_uav_memory(), path, np.empty((5, 12)))
        fail_t = np.full(n, np.inf)
        for f in sc.failures:
            fail_t[sc.ugv_names.index(f.ugv)] = f.at
        pose = np.array(sc.ugv.poses, dtype=np.float64).reshape(n, 3)
        self.world = World(pose, np.zeros((n, 2)), np.full(n, np.inf), fail_t, np.ones(n, dtype=np.bool_),
                           np.empty((n, 4)), empty_grid(n), np.empty((get_num_threads(), max(n, 1), 6)),
                           np.zeros(n, dtype=np.bool_), np.zeros((n, 2)), pose.copy())
        n_bcast = int(math.ceil(sc.duration * sc.network.uav_rate_hz)) + 2
        workers = get_num_threads()
        self.medium = Medium(new_ring(held_steps(sc), n),
                             new_link_scratch(workers, n if sc.network.per_link else 0, held_steps(sc),
                                              sc.network.ugv_range is not None),
                             np.zeros(n_bcast, BROADCAST), np.full(n, -1, dtype=np.int64),
                             np.full(n, -1, dtype=np.int64),
                             np.array(sc.network.outages, dtype=np.float64).reshape(-1, 2), np.int64(seed),
                             np.zeros(n, dtype=np.bool_), empty_grid(n), empty_slots(n), np.full(n, -1.0),
                             np.arange(n, dtype=np.int64), decide_path(self.cw["per_link"], self.cw["parallel"]))
        ugv_every = _log_every(sc.log.ugv_rate_hz, sc.sim.ugv_dt)
        uav_every = _log_every(sc.log.uav_rate_hz, sc.sim.ugv_dt)
        # Logs fill a buffer of one chunk; each full one goes to the store (in memory while small, then on
        # disk in logs_dir: sim.logstore), so memory does not grow with the simulated time.
        rows, uav_rows = chunk_steps // ugv_every + 3, chunk_steps // uav_every + 3
        self.logs = Logs(np.zeros((rows, n, 6)), np.zeros((rows, n), dtype=np.int8),
                         np.zeros((uav_rows, UAV_LOG_COLUMNS)), ugv_every, uav_every)
        self.parts = LogStore(n, UAV_LOG_COLUMNS, logs_dir)
        st = np.zeros(1, ENGINE_STATE)
        st["min_sep"] = math.inf
        st["t_formation"] = math.nan
        st["bad"] = -2
        st["min_clearance"] = math.inf
        self.st = st
        s = st[0]
        grid = empty_grid(n)
        s["min_sep"] = closest_pair(pose, self.cw["grid_cell"], grid)
        obstacle_clearance(pose, self.obstacles, self.cw, s)
        _grid_of_positions(self.world, self.cw)

    @property
    def status(self) -> Status:
        return Status(int(self.st[0]["status"]))

    @property
    def t(self) -> float:
        """Simulated time reached, s."""
        return float(self.st[0]["t_end"])

    def keep_logs(self) -> None:
        """Move the rows logged so far out of the buffers, into the store."""
        s = self.st[0]
        nu, na = int(s["n_ugv_log"]), int(s["n_uav_log"])
        self.parts.append(self.logs.ugv[:nu], self.logs.phase[:nu], self.logs.uav[:na])
        s["n_ugv_log"] = 0
        s["n_uav_log"] = 0


def _log_every(rate_hz: float, dt: float) -> int:
    """Log every this many control steps so that the log rate is at least rate_hz."""
    return max(1, int(math.floor(1.0 / (rate_hz * dt) + 1e-9)))


MAX_CHUNK_STEPS = 10**7  # control steps per chunk (init): the log buffers are sized by it
MAX_CHUNK_BYTES = 2**32  # bytes of one chunk's UGV log buffer (6 float64 and a phase byte per UGV and row)


def init(scenario: Scenario, seed: int | None = None, chunk_steps: int = 2000, logs_dir=None) -> State:
    """The state of a run at t = 0: every array allocated once (seed overrides the scenario's; scenario may also
    be a built-in name or a file, load_scenario). The logs of a long run go to anonymous files in logs_dir
    (default: the temporary folder; sim.logstore). Bad arguments raise ScenarioError, before any work."""
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    if seed is not None:
        check_seed(seed)
    if not (is_integer(chunk_steps) and 1 <= chunk_steps <= MAX_CHUNK_STEPS):
        raise ScenarioError(f"chunk_steps = {chunk_steps!r} is not allowed; it must be an integer from 1 to "
                            f"{MAX_CHUNK_STEPS:,}.")
    buffer = (int(chunk_steps) // _log_every(scenario.log.ugv_rate_hz, scenario.sim.ugv_dt) + 3) * scenario.n_ugv * 49
    if buffer > MAX_CHUNK_BYTES:
        raise ScenarioError(f"chunk_steps = {chunk_steps!r} is not allowed for {scenario.n_ugv} UGVs logged at "
                            f"{scenario.log.ugv_rate_hz:g} Hz: one chunk's log buffer would take "
                            f"{buffer / 2**30:.3g} GiB of memory, and at most {MAX_CHUNK_BYTES / 2**30:g} GiB is "
                            "allowed; choose fewer steps (the default is 2000).")
    if logs_dir is not None and not (isinstance(logs_dir, (str, os.PathLike)) and os.path.isdir(logs_dir)
                                     and os.access(logs_dir, os.W_OK | os.X_OK)):
        raise ScenarioError(f"logs_dir = {logs_dir!r} is not allowed; it must be an existing folder this user can "
                            "write (a long run's logs go there), or None for the temporary folder.")
    return State(scenario, scenario.seed if seed is None else int(seed), int(chunk_steps), logs_dir)


def step(state: State, n_steps: int = 1) -> Status:
    """Advance the run by n_steps control steps, or until it stops; returns its status."""
    if not (is_integer(n_steps) and n_steps >= 0):
        raise ScenarioError(f"n_steps = {n_steps!r} is not allowed; it must be an integer >= 0.")
    k_end = min(int(state.st[0]["k"]) + n_steps, int(state.cw["n_steps"]))
    s = state.st[0]
    while s["k"] < k_end and s["status"] == RUNNING:
        run_steps(k_end, s, state.mem, state.cs, state.uav, state.cu, state.medium, state.cl, state.world, state.cw,
                  state.logs, state.obstacles)
        if s["status"] != RUNNING or s["n_ugv_log"] >= state.logs.ugv.shape[0] - 2 or (
                s["n_uav_log"] >= state.logs.uav.shape[0] - 2):
            state.keep_logs()
    return state.status


def _ugv_index(state: State, i) -> int:
    """i as the index of a UGV of the run, or a ScenarioError (set_command, received)."""
    n = state.scenario.n_ugv
    if not (is_integer(i) and 0 <= i < n):
        raise ScenarioError(f"i = {i!r} is not a UGV of this run; it must be an index from 0 to {n - 1}.")
    return int(i)


def set_command(state: State, i: int, u1: float | None, u2: float | None = None) -> None:
    """Apply (u1, u2) to UGV i (index; saturated to its limits) instead of its brain's command from the next
    step on, until set_command(state, i, None); its brain still runs and keeps its memory. An index that is no
    UGV of the run, or a command that is not two numbers (u2 left out, NaN), is a ScenarioError: the engine
    would saturate a NaN to a full command."""
    i = _ugv_index(state, i)
    if u1 is not None and not (is_number(u1) and is_number(u2) and not math.isnan(u1) and not math.isnan(u2)):
        raise ScenarioError(f"({u1!r}, {u2!r}) is not a command; it must be two numbers u1, u2 (not NaN): "
                            f"set_command(state, {i}, None) gives the UGV back to its brain.")
    if u1 is None:
        state.world.override[i] = False
        return
    state.world.override[i] = True
    state.world.command[i] = (u1, u2)


def received(state: State, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """What UGV i received at its last decision (control step k - 1): copies of its inbox's columns pos (N, 2),
    phase, team and send time (N,), -1 for nothing held. An index that is no UGV of the run is a
    ScenarioError."""
    i = _ugv_index(state, i)
    n = state.scenario.n_ugv
    k = int(state.st[0]["k"]) - 1
    ring, cl = state.medium.ring, state.cl
    if state.scenario.network.per_link:
        pos, phase, team, sent = np.zeros((n, 2)), np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros(n)
        receive_links(k, i, ring.pos, ring.phase, ring.team, ring.t, state.medium.links.moved,
                      state.medium.links.hist, state.medium.seed,
                      cl["dt"], cl["ugv_delay_steps"], cl["loss"], cl["ugv_delay"], cl["jitter"], cl["ugv_range"],
                      state.medium.links.senders, False, pos, phase, team, sent, np.zeros(n, np.int64))
        return pos, phase, team, sent
    slot = received_slot(k, int(cl["ugv_delay_steps"]), ring.t.shape[0]) if k >= 0 else -1
    if slot < 0:
        return np.zeros((n, 2)), np.zeros(n, np.int64), np.zeros(n, np.int64), np.full(n, -1.0)
    return ring.pos[slot].copy(), ring.phase[slot].copy(), ring.team[slot].copy(), ring.t[slot].copy()


def interrupt(state: State) -> None:
    """End a running run now, as INTERRUPTED, with its final state checked and logged."""
    s = state.st[0]
    if s["status"] != RUNNING:
        return
    s["status"] = INTERRUPTED
    finish(s, state.mem, state.uav, state.world, state.logs, state.world.sgrid, state.cw)
    state.keep_logs()


def result(state: State) -> SimResult:
    """The SimResult of the run so far: of a stopped run, or of one still going (status RUNNING, its logs up to
    now; a host may read it and go on). Its logs are read-only memory maps of the store's
    files for a long run."""
    sc = state.scenario
    s = state.st[0]
    if int(s["n_ugv_log"]) or int(s["n_uav_log"]):  # a run still going: the rows not yet in the store too
        state.keep_logs()
    ugv_all, phase_all, uav_all = state.parts.arrays()
    b = state.medium.bcast[: int(s["n_bcast"])]
    res = SimResult(
        scenario=sc, seed=state.seed, status=Status(int(s["status"])), t_end=float(s["t_end"]),
        t_formation=None if math.isnan(s["t_formation"]) else float(s["t_formation"]),
        t_on_target=None if math.isnan(state.uav.mem[0]["t_on_target"]) else float(state.uav.mem[0]["t_on_target"]),
        ugv_t=ugv_all[:, 0, 0], ugv_pose=ugv_all[:, :, 1:4], ugv_u=ugv_all[:, :, 4:6],
        ugv_phase=phase_all,
        uav_t=uav_all[:, 0], uav_x=uav_all[:, 1:13], uav_w=uav_all[:, 13:17], uav_ref=uav_all[:, 17:23],
        broadcasts=np.column_stack([b["t"], b["t"] + sc.network.uav_delay_s, b["x"], b["y"],
                                    b["park"].astype(np.float64), b["vx"], b["vy"], b["tx"], b["ty"]]),
        min_separation=float(s["min_sep"]), collisions=int(s["collisions"]),
        saturated_time=float(s["sat_steps"]) * sc.sim.uav_dt,
        diverged_vehicle=None if s["bad"] == -2 else ("UAV" if s["bad"] == -1 else f"R{int(s['bad']) + 1}"),
        uav_goal=state.uav_goal,
        min_obstacle_clearance=float(s["min_clearance"]) if sc.obstacles else None,
        stall=_stall_reason(state) if s["status"] == STALLED else None,
    )
    if sc.target.velocity is not None and res.status == Status.TIMEOUT:
        _judge_escort(res)
    return res


def _stall_reason(state: State) -> str:
    """One sentence: which working UGVs stopped in which phase, and why the run cannot go on."""
    s, sc = state.st[0], state.scenario
    live = [i for i in range(sc.n_ugv) if state.world.talking[i]]
    if s["verdict"] == OFF_FORMATION:
        what = ("a neighbour distance is {:.3g} % off the even polygon's chord",
                "a UGV is {:.3g} m off the circle around the target", "a UGV faces {:.3g} degrees away from the target")
        value = s["verdict_error"] * (100.0 if s["verdict_what"] == 0 else 1.0)
        if s["verdict_what"] == 2:
            value = math.degrees(s["verdict_error"])
        return (f"every working UGV believes it is DONE, but {what[int(s['verdict_what'])].format(value)} (a UGV "
                f"that hears too few of the others, network.ugv_range, spaces among those it hears)")
    stopped = ", ".join(f"{sc.ugv_names[i]} in {PHASE_NAMES[state.mem[i]['phase']]}" for i in live
                        if state.mem[i]["phase"] != DONE)
    why = ("the paper's law has such equilibria short of its parking test; formation.spacing = \"even\" has none"
           if state.c["spacing"] == PAPER else
           "held by the safety brake, an obstacle or a failed UGV, or waiting for a UGV that will not park")
    return f"no working UGV has moved for {STALL_S:g} s, short of DONE: {stopped}; {why}"


@contextlib.contextmanager
def _sigint_as_flag():
    """While running, Ctrl-C (SIGINT) or SIGTERM only raises a flag that the chunk loop reads, so that a run
    stops between two chunks with a consistent state. Outside the main thread the handlers cannot be set."""
    hit = []
    previous = {}
    try:
        for signum in (signal.SIGINT, signal.SIGTERM):
            previous[signum] = signal.signal(signum, lambda signum, frame: hit.append(signum))
    except ValueError:
        pass
    try:
        yield lambda: bool(hit)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def simulate(scenario: Scenario | str, seed: int | None = None, chunk_steps: int = 2000, progress=None,
             logs_dir=None) -> SimResult:
    """Run the whole mission of a scenario and return its SimResult (trajectories, broadcasts, outcome).

    scenario: a Scenario, a built-in name or a file. seed overrides the scenario's seed. The same scenario and
    seed give a bit-identical result. Bad arguments raise ScenarioError before any work (init). Ctrl-C
    (SIGINT) or SIGTERM ends the run early with status INTERRUPTED and everything logged so far; one that
    comes while the run is being set up raises KeyboardInterrupt once that is done. progress, if given,
    is called as progress(t, duration) after every chunk of chunk_steps control steps. Memory does not grow
    with the duration: past sim.logstore.SPILL_BYTES the logs go to anonymous files in logs_dir (default: the
    temporary folder, TMPDIR), and the result's log arrays are read-only memory maps of them.
    """
    if progress is not None and not callable(progress):
        raise ScenarioError(f"progress = {progress!r} is not allowed; it must be None or a function called as "
                            "progress(t, duration).")
    with _sigint_as_flag() as interrupted:
        # init loads or compiles kernels: a KeyboardInterrupt raised in there can land in one of llvmlite's
        # finalizers, which swallow it and leave numba half-way through; the signal waits for init instead.
        state = init(scenario, seed, chunk_steps, logs_dir)
        if interrupted():
            raise KeyboardInterrupt  # before the run started
        while state.status == Status.RUNNING:
            step(state, chunk_steps)
            if progress is not None:
                progress(state.t, state.scenario.duration)
            if interrupted():
                interrupt(state)
    return result(state)


def _judge_escort(result: SimResult) -> None:
    """A target that never stops makes the mission an escort that lasts the whole run: it is done when the
    formation holds at the end (every working UGV within parking.radius_tol of the circle, neighbour
    distances within parking.neigh_tol), and t_formation is when it last started to hold."""
    pk = result.scenario.parking
    held = np.concatenate([(track[:, 4] < pk.radius_tol) & (track[:, 5] < 100.0 * pk.neigh_tol)
                           for track in tracking_chunks(result)])
    if held[-1]:
        start = len(held) - np.argmin(held[::-1]) if not held.all() else 0
        result.status = Status.DONE
        result.t_formation = float(result.ugv_t[start])


# The world's half of a control step under public names, for a host that runs the brains in other processes
# (airground.deploy.world): the same kernels run_steps calls, so that its plants, checks and logs are these.
sense = _sense
separation = _separation
log_ugv = _log_ugv
log_uav = _log_uav
grid_of_positions = _grid_of_positions
stalled = _stalled
