"""The compiled side of the learning environments (airground.env): what each agent observes, its reward,
the actions handed to the engine and the brains, and the batched step of many teams.

A team is the engine's state of one run (sim.engine.State) as a flat namedtuple (Team), so that a numba loop
can step many of them: the engine's own kernel (engine.run_steps) advances each, and the brains decide in
it as in simulate(). What is here only reads the engine's records and writes what a host may give: the
commands (World.override and World.command, what engine.set_command writes) or the brains' host
velocities (brain.ugv, mem.host_vx and host_vy); it decides nothing for a brain.
"""

import math
from collections import namedtuple

import numpy as np
from llvmlite import ir
from numba import prange, types
from numba.core import cgutils
from numba.core.errors import TypingError
from numba.extending import intrinsic
from numba.typed import List
from numba.typed.typedobjectutils import _container_get_data

from ..brain.inbox import heard
from ..brain.records import FAILED, PARK
from ..brain.ugv import known_target
from ..coordination.index import build_slots, empty_slots, gather
from ..coordination.obstacles import n_obstacles, obstacle_nearest
from ..geometry import chord, rotate, wrap
from ..jit import kernel
from ..network.links import receive_links, received_slot
from ..sim.engine import COLLISION, DIVERGED, DONE_, RUNNING, TIMEOUT, Medium, run_steps
from ..uav.path import target_at

UNBOUNDED = 1e300  # m/s, an infinite component of a desired velocity: far above any speed limit, finite

# One run of the engine, flat: its records of one (st, cs, cu, cl, cw as arrays of one) and its namedtuples.
Team = namedtuple("Team", "st mem cs uav cu medium cl world cw logs obstacles")
# What the environment keeps beside a run: the potentials of the progress rewards (N, 2) [circle, slot], the
# even slots around the true target (coordination.index), who holds each slot (N,), scratch for what the UGVs
# sense (N, 4), their sensed neighbours (N, 6), the validity of received messages (N,) and their senders'
# distances (N,), who still works (N,), the target's way-points (K, 3) (none when it is fixed), the
# distance of each UGV to its nearest other one (N,) and to its even slot (N,).
# The medium's fields, in the order _with_seed rebuilds it (a change to engine.Medium must come here too).
_MEDIUM = ("ring", "links", "bcast", "last", "got", "outages", "seed", "valid", "rgrid", "slots", "not_heard",
           "rows", "decide_path")
assert Medium._fields == _MEDIUM, f"engine.Medium is now {Medium._fields}: update env.kernels._with_seed"
Extras = namedtuple("Extras", "phi slots who sensed near valid dist alive waypoints nearest slot_dist")

ENV_PARAMS = np.dtype([
    ("k_msg", "i8"),           # received messages observed, the nearest first
    ("k_sense", "i8"),         # sensed robots observed, the nearest first
    ("n_possible", "i8"),      # UGVs of the team
    ("duration", "f8"),        # s: the scenario's duration (truncation)
    ("velocity", "?"),         # actions are desired velocities (else commands (u1, u2))
    ("control_steps", "i8"),   # engine control steps per environment step
    ("w_circle", "f8"),        # reward per m of progress towards the circle
    ("w_slot", "f8"),          # per m of progress towards the UGV's even slot
    ("w_spacing", "f8"),       # per s at a neighbour spacing error of 100 % (or more)
    ("w_heading", "f8"),       # at the end, per pi rad of heading error from facing the target
    ("w_done", "f8"),          # at the end, when the team is DONE
    ("w_collision", "f8"),     # penalty of a collision (or a divergence)
    ("w_near", "f8"),          # per s deep in the safety margin of another UGV or an obstacle
    ("w_effort", "f8"),        # per s at full |u1| and |u2|
])

# Observation of one agent (float32), in its own frame (x forward, y to the left) unless said otherwise.
OWN = ("x", "y", "cos_psi", "sin_psi", "u1", "u2")  # own pose in the world frame, the command applied last
PHASES = ("COORD", "PARK", "ORIENT", "DONE", "FAILED")  # its brain's phase, one-hot
LEADER = ("has_vl", "vl_dx", "vl_dy", "vl_radius_error", "vl_age", "park_flag", "vl_vx", "vl_vy")
MISC = ("team", "time")  # the team its brain counts / team size, t / duration
MESSAGE = ("dx", "dy", "age", "parked", "mask")  # one received status message (k_msg of them)
SENSED = ("dx", "dy", "vx", "vy", "distance", "mask")  # one sensed robot (k_sense of them)
OBSTACLE = ("dx", "dy", "clearance", "mask")  # nearest point of an obstacle's boundary
_HEAD = len(OWN) + len(PHASES) + len(LEADER) + len(MISC)


def obs_size(k_msg: int, k_sense: int) -> int:
    return _HEAD + k_msg * len(MESSAGE) + k_sense * len(SENSED) + len(OBSTACLE)


def observation_fields(k_msg: int, k_sense: int) -> list[str]:
    """The name of every entry of an agent's observation, in order."""
    names = list(OWN) + [f"phase_{p}" for p in PHASES] + list(LEADER) + list(MISC)
    names += [f"msg{j}_{f}" for j in range(k_msg) for f in MESSAGE]
    names += [f"sensed{j}_{f}" for j in range(k_sense) for f in SENSED]
    return names + [f"obstacle_{f}" for f in OBSTACLE]


def team_of(state) -> Team:
    """The Team of an engine state (its arrays, not copies)."""
    return Team(state.st, state.mem, state.cs, state.uav, np.array([state.cu]), state.medium, np.array([state.cl]),
                state.world, np.array([state.cw]), state.logs, state.obstacles)


def new_extras(state) -> Extras:
    sc = state.scenario
    n = sc.n_ugv
    wp = sc.target.path(sc.duration) if sc.target.moves else np.zeros((0, 3))
    return Extras(np.zeros((n, 2)), empty_slots(n), np.zeros(n, np.int64), np.zeros((n, 4)),
                  np.zeros((max(n, 1), 6)), np.zeros(n, np.bool_), np.zeros(n), np.ones(n, np.bool_),
                  np.asarray(wp, np.float64), np.full(n, np.inf), np.zeros(n))


@kernel
def _frame(dx, dy, c, s):
    """A world-frame vector in the frame of a robot heading (cos, sin) = (c, s)."""
    return c * dx + s * dy, -s * dx + c * dy


@kernel
def target_now(t, waypoints, cu):
    """Where the target truly is at time t (the reward's reference, not what any robot knows); waypoints
    (K, 3) of a moving target (none: fixed at cu's target)."""
    if waypoints.shape[0] > 0:
        x, y, _, _ = target_at(t, waypoints)
        return x, y
    return cu.target_x, cu.target_y


@kernel
def _next_nearest(d, ids, m, last_d, last_j):
    """The row r < m that comes next after (last_d, last_j) in the order of (distance d[r], index ids[r]) (the
    index is r itself when ids is None): the k nearest are k calls, each after the one before; -1 when none is
    left. A row at an infinite distance is never taken."""
    best = math.inf
    bk = -1
    bj = -1.0
    for r in range(m):
        dr = d[r]
        j = float(r) if ids is None else ids[r]
        if (dr > last_d or (dr == last_d and j > last_j)) and (dr < best or (dr == best and j < bj)):
            best = dr
            bk = r
            bj = j
    return bk


@kernel
def _observe_agent(i, t, t_decided, pose, u, mem, c, pos, phase, sent, rows, sensed, sgrid, near, valid, dist,
                   obstacles, p, out):
    """Agent i's observation at time t into out (D,): what its brain knows (mem: its memory record; pos,
    phase, sent: what it received at its last decision, at t_decided, in every one of rows) and senses (the
    engine's sensor over sensed (N, 4), grid sgrid) (module OWN .. OBSTACLE); valid (N,) and dist (N,) are
    scratch. Returns the distance to its nearest sensed robot."""
    x, y, psi = pose[i, 0], pose[i, 1], pose[i, 2]
    cs_ = math.cos(psi)
    sn = math.sin(psi)
    out[:] = 0.0
    out[0] = x
    out[1] = y
    out[2] = cs_
    out[3] = sn
    out[4] = u[i, 0]
    out[5] = u[i, 1]
    out[6 + min(max(mem.phase, 0), 4)] = 1.0
    q = 11
    if mem.has_vl:
        tx, ty = known_target(mem, t, c)
        fx, fy = _frame(tx - x, ty - y, cs_, sn)
        vx, vy = _frame(mem.vl_vx, mem.vl_vy, cs_, sn)
        out[q] = 1.0
        out[q + 1] = fx
        out[q + 2] = fy
        out[q + 3] = math.hypot(fx, fy) - c.d_targ
        out[q + 4] = t - mem.vl_t
        out[q + 6] = vx
        out[q + 7] = vy
    out[q + 5] = 1.0 if mem.park_flag else 0.0
    q += 8
    out[q] = mem.team / p.n_possible
    out[q + 1] = t / p.duration
    q += 2
    # Received status messages: the k_msg nearest valid senders other than itself, by received position.
    heard(sent, t_decided, valid, c.ugv_timeout, rows)
    for j in range(pos.shape[0]):
        dist[j] = math.hypot(pos[j, 0] - x, pos[j, 1] - y) if j != i and valid[j] else math.inf
    taken = 0
    last_d = -1.0
    last_j = -1.0
    while taken < p.k_msg:
        bj = _next_nearest(dist, None, pos.shape[0], last_d, last_j)
        if bj < 0:
            break
        best = dist[bj]
        fx, fy = _frame(pos[bj, 0] - x, pos[bj, 1] - y, cs_, sn)
        r = q + taken * 5
        out[r] = fx
        out[r + 1] = fy
        out[r + 2] = t - sent[bj]
        out[r + 3] = 1.0 if phase[bj] >= PARK else 0.0
        out[r + 4] = 1.0
        last_d = best
        last_j = bj
        taken += 1
    q += p.k_msg * 5
    # Sensed robots, as the engine's sensor gives them to the brain (coordination.index.gather).
    m, nearest = gather(i, x, y, c.sense_radius, sensed, sgrid, near)  # (near has a row per UGV: Extras)
    taken = 0
    last_d = -1.0
    last_j = -1.0
    while taken < p.k_sense:
        bk = _next_nearest(near[:, 2], near[:, 3], m, last_d, last_j)
        if bk < 0:
            break
        best = near[bk, 2]
        bj = near[bk, 3]
        fx, fy = _frame(near[bk, 0], near[bk, 1], cs_, sn)
        vx, vy = _frame(near[bk, 4], near[bk, 5], cs_, sn)
        r = q + taken * 6
        out[r] = fx
        out[r + 1] = fy
        out[r + 2] = vx
        out[r + 3] = vy
        out[r + 4] = best
        out[r + 5] = 1.0
        last_d = best
        last_j = bj
        taken += 1
    q += p.k_sense * 6
    if n_obstacles(obstacles) > 0:
        bd = math.inf
        bx = 0.0
        by = 0.0
        for k in range(n_obstacles(obstacles)):
            qx, qy, d = obstacle_nearest(k, x, y, obstacles)
            if d < bd:
                bd, bx, by = d, qx, qy
        fx, fy = _frame(bx - x, by - y, cs_, sn)
        out[q] = fx
        out[q + 1] = fy
        out[q + 2] = bd - c.radius
        out[q + 3] = 1.0
    for r in range(out.shape[0]):
        if not math.isfinite(out[r]):
            out[r] = 0.0
    return nearest


@kernel
def _potentials(tx, ty, pose, mem, c, alive, rows, slots, who, dist, slot_dist):
    """Distances of every working UGV to the circle around the true target (tx, ty) and to its even slot
    (the one of build_slots around it, by the UGVs' order of bearings; rows: every UGV); who[rank] the UGV of
    each slot.
    Returns (m, d_neigh): how many work, and their desired neighbour distance."""
    n = pose.shape[0]
    m = 0
    for i in range(n):
        alive[i] = mem[i].phase != FAILED
        if alive[i]:
            m += 1
    build_slots(tx, ty, pose[:, :2], alive, rows, slots)
    rank = slots[0]
    phi = slots[3][2]
    for i in range(n):
        dist[i] = abs(math.hypot(pose[i, 0] - tx, pose[i, 1] - ty) - c.d_targ)
        slot_dist[i] = 0.0
        if alive[i] and m > 0:
            a = phi + 2.0 * math.pi * rank[i] / m
            slot_dist[i] = math.hypot(pose[i, 0] - tx - c.d_targ * math.cos(a),
                                      pose[i, 1] - ty - c.d_targ * math.sin(a))
            who[rank[i]] = i
    d_neigh = c.d_neigh if c.d_neigh_set else (chord(c.d_targ, m) if m >= 2 else 1.0)
    return m, d_neigh


@kernel(uncounted=True)
def observe_team(team, ex, p, seed, t_before, first, obs, rew, term, trunc):
    """Observations (N, D), rewards (N,) and per-agent terminated / truncated flags of a team after a step
    begun at t_before (first: just reset, rewards zero). The rewards (airground.env docs):

    progress  w_circle (|d - d_targ| before - after) + w_slot (slot distance before - after), d to the true
              target, the slot the even polygon around it in the UGVs' order of bearings;
    spacing   -w_spacing dt mean min(1, |gap - d_neigh| / d_neigh) over its two angular neighbours;
    near miss -w_near dt x, x in [0, 1] how deep it is in the safety margin (2 radius + margin) of the
              nearest UGV or (radius + margin) of an obstacle;
    effort    -w_effort dt ((u1 / v_max)^2 + (u2 / w_max)^2);
    collision -w_collision for each UGV in a collision (every one if the engine diverged);
    at the end (any stop or the time limit): -w_heading |heading error from facing the target| / pi, and
              +w_done when the team is DONE.
    A UGV that has failed gets 0.
    """
    st = team.st[0]
    c = team.cs[0]
    world = team.world
    pose = world.pose
    u = world.u
    mem = team.mem
    medium = team.medium  # (its seed is the first episode's: the links draw with seed, this episode's)
    per_link = team.cw[0].per_link
    cl = team.cl[0]
    obstacles = team.obstacles
    sensed = ex.sensed
    sgrid = world.sgrid
    near = ex.near
    valid = ex.valid
    nearest = ex.nearest
    phi = ex.phi
    alive = ex.alive
    who = ex.who
    slots = ex.slots
    n = pose.shape[0]
    t = st.t_end
    k = st.k
    t_decided = (k - 1) * c.dt  # the time of the brains' last decision
    for j in range(n):
        sensed[j, 0] = pose[j, 0]
        sensed[j, 1] = pose[j, 1]
        sensed[j, 2] = u[j, 0] * math.cos(pose[j, 2])
        sensed[j, 3] = u[j, 0] * math.sin(pose[j, 2])
    # What the UGVs received at their last decision (control step k - 1): the newest status message of each
    # sender, as columns (pos (N, 2), phase (N,), send time (N,), -1: none). With clean links, the ring's row
    # of that step, shared; per link, each receiver's made again from the ring into the engine's first
    # scratch row (network.links), emptied again afterwards, as the engine expects it.
    ring = medium.ring
    lk = medium.links
    if per_link:
        pos, phase, sent = lk.pos[0], lk.phase[0], lk.t[0]
    else:
        slot = received_slot(k - 1, cl.ugv_delay_steps, ring.t.shape[0]) if k > 0 else -1
        row = max(slot, 0)
        pos, phase, sent = ring.pos[row], ring.phase[row], ring.t[row] if slot >= 0 else medium.not_heard
    for i in range(n):
        if per_link:
            receive_links(k - 1, i, ring.pos, ring.phase, ring.team, ring.t, lk.moved, lk.hist, seed, cl.dt,
                          cl.ugv_delay_steps, cl.loss, cl.ugv_delay, cl.jitter, cl.ugv_range, lk.senders, False,
                          lk.pos[0], lk.phase[0], lk.team[0], lk.t[0], lk.rows[0])
        nearest[i] = _observe_agent(i, t, t_decided, pose, u, mem[i], c, pos, phase, sent, medium.rows, sensed, sgrid,
                                    near, valid, ex.dist, obstacles, p, obs[i])
    if per_link:
        lk.t[0][:] = -1.0
    dist = ex.dist  # (its scratch of the messages' distances is free again)
    slot_dist = ex.slot_dist
    tx, ty = target_now(t, ex.waypoints, team.cu[0])
    m, d_neigh = _potentials(tx, ty, pose, mem, c, alive, medium.rows, slots, who, dist, slot_dist)
    status = st.status
    ended = status != RUNNING
    elapsed = t - t_before
    margin = c.safe_distance - 2.0 * c.radius
    rank = slots[0]
    any_hit = False
    for i in range(n):
        term[i] = (ended and status != TIMEOUT) or not alive[i]
        trunc[i] = status == TIMEOUT
        if first or not alive[i]:
            rew[i] = 0.0
            phi[i, 0] = dist[i]
            phi[i, 1] = slot_dist[i]
            continue
        r = p.w_circle * (phi[i, 0] - dist[i]) + p.w_slot * (phi[i, 1] - slot_dist[i])
        phi[i, 0] = dist[i]
        phi[i, 1] = slot_dist[i]
        if m >= 2:
            s = who[(rank[i] + 1) % m]
            e = min(1.0, abs(math.hypot(pose[s, 0] - pose[i, 0], pose[s, 1] - pose[i, 1]) - d_neigh) / d_neigh)
            s = who[(rank[i] + m - 1) % m]
            e += min(1.0, abs(math.hypot(pose[s, 0] - pose[i, 0], pose[s, 1] - pose[i, 1]) - d_neigh) / d_neigh)
            r -= p.w_spacing * elapsed * 0.5 * e
        d_n = nearest[i]
        clear = math.inf
        for q in range(n_obstacles(obstacles)):
            clear = min(clear, obstacle_nearest(q, pose[i, 0], pose[i, 1], obstacles)[2] - c.radius)
        x_near = 0.0
        if d_n < c.safe_distance:
            x_near = 1.0 if margin <= 0.0 else min(1.0, (c.safe_distance - d_n) / margin)
        if clear < margin:
            x_near = max(x_near, 1.0 if margin <= 0.0 else min(1.0, (margin - clear) / margin))
        r -= p.w_near * elapsed * x_near
        r -= p.w_effort * elapsed * ((u[i, 0] / c.v_max) ** 2 + (u[i, 1] / c.w_max) ** 2)
        if status == COLLISION and (d_n < 2.0 * c.radius or clear < 0.0):
            r -= p.w_collision
            any_hit = True
        if ended:
            facing = math.atan2(ty - pose[i, 1], tx - pose[i, 0])
            r -= p.w_heading * abs(wrap(facing - pose[i, 2])) / math.pi
            if status == DONE_:
                r += p.w_done
        rew[i] = r
    if not first and (status == DIVERGED or (status == COLLISION and not any_hit)):
        for i in range(n):
            if alive[i]:
                rew[i] -= p.w_collision
    for i in range(n):
        if not math.isfinite(rew[i]):
            rew[i] = -p.w_collision


@kernel
def observe(teams, extras, p_arr, seed, t_before, first, obs, rew, term, trunc, out):
    """observe_team for teams[0] (a typed list of one: a cheap call from Python), of the episode of engine seed
    seed; out (2,) gets the engine's status and time."""
    team = teams[0]
    observe_team(team, extras[0], p_arr[0], seed, t_before, first, obs, rew, term, trunc)
    out[0] = team.st[0].status
    out[1] = team.st[0].t_end


@kernel
def host_velocities(pose, mem, v):
    """Command the desired velocities v (N, 2), each in its robot's frame now, to the brains (brain.ugv: the
    host velocity, held in the world frame until the next call, which a brain in COORD follows in place of its
    spacing law); a NaN row leaves that robot's brain its own velocity. A row with an infinite component
    asks for the speed limit along its limit direction (its infinite components' signs, the finite ones 0),
    as a large finite row does; its size times 0 was NaN in the brain's saturation, which let the brain drive."""
    for i in range(pose.shape[0]):
        vx, vy = v[i, 0], v[i, 1]
        if math.isnan(vx) or math.isnan(vy):
            mem[i].host_vx = math.nan
            mem[i].host_vy = math.nan
        else:
            if math.isinf(vx) or math.isinf(vy):
                vx = math.copysign(UNBOUNDED, vx) if math.isinf(vx) else 0.0
                vy = math.copysign(UNBOUNDED, vy) if math.isinf(vy) else 0.0
            mem[i].host_vx, mem[i].host_vy = rotate(vx, vy, pose[i, 2])


@kernel
def velocity(teams, v):
    """host_velocities for teams[0] (a typed list of one)."""
    host_velocities(teams[0].world.pose, teams[0].mem, v)


@kernel
def command(world, u):
    """What engine.set_command does, for every UGV at once in compiled code: apply u (N, 2) instead of the
    brain's command (the engine saturates it), or the brain's own where a row is NaN."""
    for i in range(u.shape[0]):
        if math.isnan(u[i, 0]) or math.isnan(u[i, 1]):
            world.override[i] = False
        else:
            world.override[i] = True
            world.command[i, 0] = u[i, 0]
            world.command[i, 1] = u[i, 1]


@kernel(inline="always")
def _with_seed(m, seed):
    """The medium m with another seed for its link draws (the same arrays; a tuple made in its caller's code,
    so that an uncounted caller takes no reference to them)."""
    return Medium(m.ring, m.links, m.bcast, m.last, m.got, m.outages, seed, m.valid, m.rgrid, m.slots, m.not_heard,
                  m.rows, m.decide_path)


@kernel(uncounted=True)
def _advance(team, k_end, seed):
    """engine.run_steps of the team up to k_end, with the link draws of seed (the medium's seed is a number
    in its tuple: a team restarted with another seed keeps its arrays and gets the new number here)."""
    st = team.st[0]
    # The batch keeps no trajectories: the log buffers are rewound before each call (the engine stops a call
    # when they are full).
    st.n_ugv_log = 0
    st.n_uav_log = 0
    medium = _with_seed(team.medium, seed)
    run_steps(min(k_end, team.cw[0].n_steps), st, team.mem, team.cs, team.uav, team.cu[0], medium, team.cl[0],
              team.world, team.cw[0], team.logs, team.obstacles)


@kernel(uncounted=True)
def step_team(team, seed, actions, p):
    """Apply the actions (N, 2) of one team (its engine seed: seed) for p.control_steps control steps of the
    engine."""
    st = team.st[0]
    if p.velocity:
        host_velocities(team.world.pose, team.mem, actions)
    else:
        command(team.world, actions)
    if st.status == RUNNING:
        _advance(team, st.k + p.control_steps, seed)


@intrinsic
def _item(typingctx, items, b):
    """Item b of the typed list items, read in place without taking a reference (for uncounted kernels alone:
    a counted caller would later release a reference it was never given). numba's own getitem counts a
    reference to every array of a team, some sixty, and releases them after: 2.5 us of CPU per team and step,
    a fifth of the batch's step (docs/speed.md, "Learning environments")."""
    if not isinstance(items, types.ListType) or not isinstance(b, types.Integer):
        raise TypingError("_item takes a typed list and an integer index")

    def codegen(context, builder, sig, args):
        if context.enable_nrt:
            raise TypingError("_item is for uncounted kernels only (kernel(uncounted=True))")
        lst, index = args
        voidptr = cgutils.voidptr_t
        base_ptr = cgutils.get_or_insert_function(builder.module, ir.FunctionType(voidptr, [voidptr]),
                                                  "numba_list_base_ptr")  # numba's C list: its items, in a row
        base = builder.call(base_ptr, [_container_get_data(context, builder, sig.args[0], lst)])
        row = builder.bitcast(base, context.get_data_type(sig.return_type).as_pointer())
        item = cgutils.gep(builder, row, index)
        return context.data_model_manager[sig.return_type].load_from_data_pointer(builder, item)

    return items.item_type(items, b), codegen


# (no_cpython_wrapper: called from compiled code alone, so it needs no Python entry, which would unbox the
# typed lists with reference counting)
@kernel(uncounted=True, no_cpython_wrapper=True)
def _step_one(teams, extras, b, seeds, actions, p_arr, mode, obs, rew, term, trunc, status, t):
    """Team b of step_batch. (Uncounted, and the team read in place (_item): a team is a tuple of some sixty
    arrays, and counting takes two atomic reference counts of each for every call it is passed to.) The
    parameter record is taken here, from p_arr, inside the parallel loop's body: numba passes a record into
    such a body wrongly."""
    team = _item(teams, b)
    if mode[b] != 0:
        t0 = team.st[0].t_end
        if mode[b] == 1:
            step_team(team, seeds[b], actions[b], p_arr[0])
        # (first is a value, not a constant: one compiled observe_team for both, and for observe)
        observe_team(team, _item(extras, b), p_arr[0], seeds[b], t0, mode[b] == 2, obs[b], rew[b], term[b],
                     trunc[b])
    status[b] = team.st[0].status
    t[b] = team.st[0].t_end


@kernel(parallel=True)
def step_batch(teams, extras, seeds, actions, p_arr, mode, obs, rew, term, trunc, status, t):
    """Step every team b with mode[b] = 1 (actions[b] (N, 2)), observe those with mode 2 (just reset), leave
    those with mode 0; on all threads, each team on one; seeds (B,) their engine seeds.
    obs (B, N, D), rew, term, trunc (B, N); status (B,) and t (B,) get each team's engine status and time."""
    nb = len(teams)
    for q in prange(nb):
        b = np.int64(q)
        _step_one(teams, extras, b, seeds, actions, p_arr, mode, obs, rew, term, trunc, status, t)


@kernel(allocates=True)
def _list_of_one(item):
    items = List()
    items.append(item)
    return items


@kernel
def _append(items, item):
    items.append(item)


def typed_list(items):
    """numba.typed.List(items), built by kernels of this package's cache: numba compiles its own typed-list
    functions again in every process (they are not cached; numba issue 5713), about 2.5 s for the first
    environment of a process, every time."""
    out = _list_of_one(items[0])
    for item in items[1:]:
        _append(out, item)
    return out
