"""The fixed-step multi-rate engine: the UAV at uav_dt (RK4), the UGVs at ugv_dt, the network between
them, stopping with a reason. Compiled loop in chunks; nothing here plots, prints or reads a clock."""

import contextlib
import math
import signal

import numpy as np
from numba import get_num_threads, get_thread_id, prange

from ..coordination.index import build_grid, build_slots, closest_pair, closest_pair_below, empty_grid, empty_slots
from ..coordination.obstacles import clearance, n_obstacles
from ..coordination.velocity import EVEN, PAPER
from ..jit import kernel
from ..metrics import tracking
from ..mission import (
    DONE,
    FAILED,
    FLAG,
    FLAG_T,
    HAS_VL,
    NEAREST,
    PHASE,
    PSI,
    PSIR,
    TEAM,
    U1,
    U1R,
    U2,
    U2R,
    VL_T,
    VLVX,
    VLVY,
    VLX,
    VLY,
    XR,
    YR,
    X,
    Y,
    count_parked,
    decide,
    known_target,
    new_agents,
)
from ..network.links import (
    B_FLAG,
    B_T,
    B_VX,
    B_VY,
    B_X,
    B_Y,
    N_BCAST_COLUMNS,
    deliver,
    heard,
    newest_broadcasts,
    publish,
    received_slot,
)
from ..scenario import Scenario
from ..uav.control import N_INTEGRATORS
from ..uav.flight import transfer_path, uav_step
from ..uav.params import quadrotor_params
from ..uav.path import target_at
from ..ugv.kinematics import unicycle_step
from .layout import (
    DURATION,
    GRID_H,
    N_SUB,
    ON_TARGET_SPEED,
    ON_TARGET_TOL,
    PARALLEL,
    PER_LINK,
    RADIUS,
    SENSE_RADIUS,
    SPACING,
    TARGET_X,
    TARGET_Y,
    UAV_DT,
    UAV_PERIOD,
    UGV_DELAY_STEPS,
    UGV_DT,
    UGV_TIMEOUT,
    pack_config,
    pack_obstacles,
    ring_steps,
)
from .result import SimResult, Status

# Slots of the engine's scalar state.
(S_K, S_NEXT_BCAST, S_N_BCAST, S_RX_NEXT, S_ON_TARGET, S_MIN_SEP, S_COLLISIONS, S_SAT_STEPS, S_STATUS,
 S_T_END, S_T_FORMATION, S_N_UGV_LOG, S_N_UAV_LOG, S_BAD, S_T_ON_TARGET) = range(15)
S_MIN_CLEARANCE = 15
N_STATE = 16
# Plain integers for the compiled loop (it cannot compare an IntEnum with a float).
RUNNING, DONE_, TIMEOUT, COLLISION, DIVERGED, INTERRUPTED = (
    int(Status.RUNNING), int(Status.DONE), int(Status.TIMEOUT), int(Status.COLLISION), int(Status.DIVERGED),
    int(Status.INTERRUPTED))
UAV_LOG_COLUMNS = 1 + 12 + 4 + 3 + 3
  # t, state, rotor speeds, position reference, attitude reference


@kernel
def _log_ugv(st, t, a, ugv_log, ugv_phase):
    row = int(st[S_N_UGV_LOG])
    ugv_log[row, :, 0] = t
    ugv_log[row, :, 1] = a[:, X]
    ugv_log[row, :, 2] = a[:, Y]
    ugv_log[row, :, 3] = a[:, PSI]
    ugv_log[row, :, 4] = a[:, U1]
    ugv_log[row, :, 5] = a[:, U2]
    ugv_phase[row] = a[:, PHASE]
    st[S_N_UGV_LOG] = row + 1


@kernel
def _log_uav(st, t, x, w, ref, att, uav_log):
    row = int(st[S_N_UAV_LOG])
    uav_log[row, 0] = t
    uav_log[row, 1:13] = x
    uav_log[row, 13:17] = w
    uav_log[row, 17:20] = ref[:3]
    uav_log[row, 20:23] = att
    st[S_N_UAV_LOG] = row + 1


@kernel
def _maybe_broadcast(st, tu, uav, ref, bcast, c):
    """The UAV broadcasts its ground projection, its reference velocity (ref, the target's once it tracks
    it; zero at rest) and the park flag when its period comes round."""
    if st[S_NEXT_BCAST] * c[UAV_PERIOD] <= tu + 1e-9:
        row = int(st[S_N_BCAST])
        bcast[row, B_T] = tu
        bcast[row, B_X] = uav[0]
        bcast[row, B_Y] = uav[1]
        bcast[row, B_FLAG] = st[S_ON_TARGET]
        bcast[row, B_VX] = ref[3]
        bcast[row, B_VY] = ref[4]
        st[S_N_BCAST] = row + 1
        st[S_NEXT_BCAST] += 1


@kernel
def _receive_broadcasts(st, t, a, bcast, last, got, talking, seed, outages, c):
    """Each UGV that is still working holds the newest broadcast it has received (sample and hold); the park
    flag latches from the first that carries it."""
    newest_broadcasts(bcast, int(st[S_N_BCAST]), t, last, got, seed, outages, c)
    for i in range(a.shape[0]):
        b = got[i]
        if b < 0 or not talking[i]:
            continue
        last[i] = b
        a[i, VLX] = bcast[b, B_X]
        a[i, VLY] = bcast[b, B_Y]
        a[i, VLVX] = bcast[b, B_VX]
        a[i, VLVY] = bcast[b, B_VY]
        a[i, VL_T] = bcast[b, B_T]
        a[i, HAS_VL] = 1.0
        if bcast[b, B_FLAG] > 0 and a[i, FLAG] == 0:
            a[i, FLAG] = 1.0
            a[i, FLAG_T] = t


@kernel
def _index_inbox(i, t, a, rx_pos, rx_sent, valid, rgrid, slots, c):
    """Validity, team count and the neighbour indexes of one inbox (what UGV i received); returns the team
    count (links.heard)."""
    team = heard(rx_sent, t, valid, c)
    if c[GRID_H] > 0.0 and c[SPACING] == PAPER:
        build_grid(rx_pos, valid, c[GRID_H], rgrid[0], rgrid[1], rgrid[2], rgrid[3])
    if c[SPACING] == EVEN and a[i, HAS_VL] > 0:
        tx, ty = known_target(a[i], t, c)
        build_slots(tx, ty, rx_pos, valid, slots)
    return team


@kernel
def _separation(a, grid, c, st):
    """Track the smallest centre distance between two UGVs, from what each sensed of its nearest
    neighbour, or by a search when nobody sensed anybody (only pairs closer than the smallest so far can
    change it); True if two UGVs are closer than two body radii (a collision)."""
    d = a[:, NEAREST].min()
    if not d < c[SENSE_RADIUS] and st[S_MIN_SEP] > c[SENSE_RADIUS]:
        d = closest_pair_below(a[:, X:Y + 1], st[S_MIN_SEP], grid)
    if d < st[S_MIN_SEP]:
        st[S_MIN_SEP] = d
    return d < 2.0 * c[RADIUS]


@kernel
def _sense(a, sensed):
    """What the UGVs sense of each other this step, taken before any decides: positions and the velocities
    of the commands last applied, [x, y, u1 cos psi, u1 sin psi] (N, 4)."""
    for i in range(a.shape[0]):
        sensed[i, 0] = a[i, X]
        sensed[i, 1] = a[i, Y]
        sensed[i, 2] = a[i, U1] * math.cos(a[i, PSI])
        sensed[i, 3] = a[i, U1] * math.sin(a[i, PSI])


@kernel
def obstacle_clearance(a, obstacles, c, st):
    """Track the smallest clearance of a UGV to an obstacle (centre distance to the boundary minus its radius,
    m); True if a UGV touches one (a collision)."""
    if n_obstacles(obstacles) == 0:
        return False
    best = math.inf
    for i in range(a.shape[0]):
        best = min(best, clearance(a[i, X], a[i, Y], obstacles) - c[RADIUS])
    if best < st[S_MIN_CLEARANCE]:
        st[S_MIN_CLEARANCE] = best
    return best < 0.0


@kernel
def _grid_of_positions(a, c, grid):
    keys, order, meta, table = grid
    if c[GRID_H] > 0.0:
        build_grid(a[:, X:Y + 1], np.ones(a.shape[0], dtype=np.bool_), c[GRID_H], keys, order, meta, table)


@kernel(parallel=True)
def decide_all(t, a, talking, rx_pos, rx_status, rx_valid, rgrid, slots, parked, team, sensed, sgrid, near,
               obstacles, c):
    """Every working UGV decides (mission.decide) from the same received messages, in parallel: each reads
    what it received and senses, and writes only its own row, so the order does not matter and the result is
    the same on any number of threads."""
    for i in prange(a.shape[0]):
        if talking[i]:
            decide(i, t, a, rx_pos, rx_status, rx_valid, rgrid, slots, parked, team, sensed, sgrid,
                   near[get_thread_id()], obstacles, c)


@kernel
def finish(st, a, uav, w, ref, att, ugv_log, ugv_phase, uav_log, grid, c):
    """Check and log the final state once the run has stopped, whatever stopped it."""
    d = closest_pair_below(a[:, X:Y + 1], max(st[S_MIN_SEP], 2.0 * c[RADIUS]), grid)
    if d < st[S_MIN_SEP]:
        st[S_MIN_SEP] = d
    if d < 2.0 * c[RADIUS] and st[S_STATUS] != COLLISION:
        st[S_COLLISIONS] += 1
        st[S_STATUS] = COLLISION
    _log_ugv(st, st[S_T_END], a, ugv_log, ugv_phase)
    _log_uav(st, st[S_T_END], uav, w, ref, att, uav_log)


@kernel
def run_steps(k_end, st, a, uav, integ, path, p, kg, c, net, ugv_log, ugv_phase, uav_log, ugv_every, uav_every,
              w, ref, att, near, obstacles):
    """Advance the mission from step st[S_K] to k_end (exclusive) or until it stops; in place.

    net: the network's state (_network_state); w (4,), ref (9,), att (3,) hold what the UAV applied over
    its last step (kept across calls); near (threads, K, 4) is scratch for the neighbours each thread's UGV
    senses; obstacles: the static obstacles (sim.layout.pack_obstacles)."""
    (hist, hist_status, hist_t, bcast, bc_last, got, inbox_pos, inbox_status, inbox_t, inbox_step, fail_t,
     outages, seed) = net
    n = a.shape[0]
    dt = c[UGV_DT]
    uav_dt = c[UAV_DT]
    n_sub = int(c[N_SUB])
    delay_steps = int(c[UGV_DELAY_STEPS])
    n_max = int(round(c[DURATION] / dt))
    per_link = c[PER_LINK] > 0
    ring_dt = hist.shape[0] * dt  # the longest a message takes, and one step
    n_wp = int(path[8])
    target_path = path[9:9 + 3 * n_wp].reshape((n_wp, 3))
    rx_valid = np.zeros(n, dtype=np.bool_)
    talking = np.ones(n, dtype=np.bool_)
    not_heard = np.full(n, -1.0)
    sensed = np.empty((n, 4))
    x_before = np.zeros(12)
    cap = 1
    while cap < 2 * n:
        cap *= 2
    sgrid = (np.arange(n), np.arange(n), np.zeros(5), np.full((cap, 3), -1))
    rgrid = (np.arange(n), np.arange(n), np.zeros(5), np.full((cap, 3), -1))
    slots = empty_slots(n)
    _grid_of_positions(a, c, sgrid)
    k = int(st[S_K])
    while k < k_end and st[S_STATUS] == RUNNING:
        t = k * dt
        for i in range(n):
            talking[i] = t < fail_t[i]
        _maybe_broadcast(st, t, uav, ref, bcast, c)
        _receive_broadcasts(st, t, a, bcast, bc_last, got, talking, seed, outages, c)
        # UGV messages: publish this step's; deliver what has arrived.
        publish(hist, hist_status, hist_t, k, t, a[:, X:Y + 1], a[:, PHASE], a[:, TEAM], talking)
        _sense(a, sensed)
        if per_link:
            deliver(k, hist, hist_status, hist_t, inbox_pos, inbox_status, inbox_t, inbox_step, seed, c)
            for i in range(n):
                if talking[i]:
                    team = _index_inbox(i, t, a, inbox_pos[i], inbox_t[i], rx_valid, rgrid, slots, c)
                    parked = count_parked(inbox_status[i], rx_valid, team)
                    decide(i, t, a, inbox_pos[i], inbox_status[i], rx_valid, rgrid, slots, parked, team, sensed,
                           sgrid, near[0], obstacles, c)
        else:
            # Every UGV received the same messages, sent delay_steps ago: one shared inbox.
            slot = received_slot(k, delay_steps, hist.shape[0])
            s = max(slot, 0)
            rx_sent = hist_t[s] if slot >= 0 else not_heard
            first = 0
            while first < n - 1 and not talking[first]:
                first += 1
            team = _index_inbox(first, t, a, hist[s], rx_sent, rx_valid, rgrid, slots, c)
            parked = count_parked(hist_status[s], rx_valid, team)
            if c[PARALLEL] > 0:
                decide_all(t, a, talking, hist[s], hist_status[s], rx_valid, rgrid, slots, parked, team, sensed,
                           sgrid, near, obstacles, c)
            else:
                for i in range(n):
                    if talking[i]:
                        decide(i, t, a, hist[s], hist_status[s], rx_valid, rgrid, slots, parked, team, sensed,
                               sgrid, near[0], obstacles, c)
        # A failed UGV stands where it is. The mission is done when every working UGV is, and the others
        # have had the time to notice every failure (its last message delivered, then the timeout).
        all_done = True
        for i in range(n):
            if not talking[i]:
                a[i, PHASE] = FAILED
                for col in (U1, U2, U1R, U2R):
                    a[i, col] = 0.0
                if t < fail_t[i] + c[UGV_TIMEOUT] + ring_dt:
                    all_done = False
            elif a[i, PHASE] != DONE:
                all_done = False
        if _separation(a, sgrid, c, st):
            st[S_COLLISIONS] += 1
            st[S_STATUS] = COLLISION
            break
        if k % ugv_every == 0:
            _log_ugv(st, t, a, ugv_log, ugv_phase)
        # UAV substeps, broadcasting at its own rate.
        for sub in range(n_sub):
            tu = (k * n_sub + sub) * uav_dt
            if sub > 0:
                _maybe_broadcast(st, tu, uav, ref, bcast, c)
            x_before[:] = uav
            st[S_SAT_STEPS] += uav_step(tu, uav, integ, path, uav_dt, p, kg, ref, w, att) > 0
            if sub == 0 and k % uav_every == 0:
                _log_uav(st, t, x_before, w, ref, att, uav_log)
            if st[S_ON_TARGET] == 0:
                gx, gy, gvx, gvy = c[TARGET_X], c[TARGET_Y], 0.0, 0.0
                if n_wp > 0:
                    gx, gy, gvx, gvy = target_at(tu + uav_dt, target_path)
                if (math.hypot(uav[0] - gx, uav[1] - gy) < c[ON_TARGET_TOL]
                        and math.sqrt((uav[6] - gvx) ** 2 + (uav[7] - gvy) ** 2 + uav[8] ** 2) < c[ON_TARGET_SPEED]):
                    st[S_ON_TARGET] = 1.0
                    st[S_T_ON_TARGET] = tu + uav_dt
        # UGVs move with the commands they chose; reference robots with theirs.
        for i in range(n):
            a[i, X], a[i, Y], a[i, PSI] = unicycle_step(a[i, X], a[i, Y], a[i, PSI], a[i, U1], a[i, U2], dt)
            a[i, XR], a[i, YR], a[i, PSIR] = unicycle_step(a[i, XR], a[i, YR], a[i, PSIR], a[i, U1R],
                                                           a[i, U2R], dt)
        k += 1
        t = k * dt
        st[S_K] = k
        st[S_T_END] = t
        _grid_of_positions(a, c, sgrid)
        bad = -2
        for v in range(12):
            if not math.isfinite(uav[v]):
                bad = -1
        for i in range(n):
            for col in (X, Y, PSI):
                if not math.isfinite(a[i, col]) and bad == -2:
                    bad = i
        if bad != -2:
            st[S_STATUS] = DIVERGED
            st[S_BAD] = bad
        elif obstacle_clearance(a, obstacles, c, st):
            st[S_COLLISIONS] += 1
            st[S_STATUS] = COLLISION
        elif all_done:
            st[S_STATUS] = DONE_
            st[S_T_FORMATION] = t - dt
        elif k >= n_max:
            st[S_STATUS] = TIMEOUT
    if st[S_STATUS] != RUNNING:
        finish(st, a, uav, w, ref, att, ugv_log, ugv_phase, uav_log, sgrid, c)


def _network_state(scenario: Scenario, c: np.ndarray, seed: int) -> tuple:
    """Arrays of the simulated network: the ring of sent UGV messages (positions, [phase, team count], send
    times), the UAV broadcast log and what each UGV last received of it, per-link inboxes (one per receiver,
    only when the links differ), failure times, UAV link outages and the seed of the link draws."""
    n = scenario.n_ugv
    ring = ring_steps(scenario)
    m = n if c[PER_LINK] > 0 else 1
    fail_t = np.full(n, np.inf)
    for f in scenario.failures:
        fail_t[scenario.ugv_names.index(f.ugv)] = f.at
    outages = np.array(scenario.network.outages, dtype=np.float64).reshape(-1, 2)
    n_bcast = int(math.ceil(scenario.duration * scenario.network.uav_rate_hz)) + 2
    return (np.zeros((ring, n, 2)), np.zeros((ring, n, 2)), np.full((ring, n), -1.0),
            np.zeros((n_bcast, N_BCAST_COLUMNS)), np.full(n, -1, dtype=np.int64), np.full(n, -1, dtype=np.int64),
            np.zeros((m, m, 2)), np.zeros((m, m, 2)), np.full((m, m), -1.0), np.full((m, m), -1, dtype=np.int64),
            fail_t, outages, np.int64(seed))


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


def _log_every(rate_hz: float, dt: float) -> int:
    """Log every this many control steps so that the log rate is at least rate_hz."""
    return max(1, int(math.floor(1.0 / (rate_hz * dt) + 1e-9)))


def simulate(scenario: Scenario, seed: int | None = None, chunk_steps: int = 2000) -> SimResult:
    """Run the whole mission of a scenario and return its SimResult (trajectories, broadcasts, outcome).

    seed overrides the scenario's seed. The same scenario and seed give a bit-identical result. Ctrl-C
    (SIGINT) ends the run early with status INTERRUPTED and everything logged so far.
    """
    seed = scenario.seed if seed is None else int(seed)
    c = pack_config(scenario)
    obstacles = pack_obstacles(scenario)
    n = scenario.n_ugv
    a = new_agents(scenario.ugv.poses)
    qp = quadrotor_params(scenario.uav.params)
    target = np.array(scenario.target.position)
    goal = np.array([target[0], target[1], scenario.uav.altitude])
    path = transfer_path(scenario.uav.position, goal, scenario.uav.cruise_speed, scenario.uav.max_accel,
                         waypoints=scenario.target.path(scenario.duration) if scenario.target.moves else None)
    uav = np.zeros(12)
    uav[:3] = scenario.uav.position
    integ = np.zeros(N_INTEGRATORS)
    dt = scenario.sim.ugv_dt
    n_max = int(round(scenario.duration / dt))
    net = _network_state(scenario, c, seed)
    bcast = net[3]
    ugv_every = _log_every(scenario.log.ugv_rate_hz, dt)
    uav_every = _log_every(scenario.log.uav_rate_hz, dt)
    st = np.zeros(N_STATE)
    st[S_MIN_SEP] = math.inf
    st[S_T_FORMATION] = math.nan
    st[S_T_ON_TARGET] = math.nan
    st[S_BAD] = -2
    p = qp.as_array()
    kg = scenario.uav_control.gains().as_array()
    w = np.zeros(4)
    ref = np.zeros(9)
    att = np.zeros(3)
    # Logs are filled chunk by chunk, so memory follows the simulated time actually run.
    ugv_log = np.zeros((chunk_steps // ugv_every + 2, n, 6))
    ugv_phase = np.zeros((chunk_steps // ugv_every + 2, n))
    uav_log = np.zeros((chunk_steps // uav_every + 2, UAV_LOG_COLUMNS))
    ugv_parts, phase_parts, uav_parts = [], [], []

    def keep_chunk():
        ugv_parts.append(ugv_log[: int(st[S_N_UGV_LOG])].copy())
        phase_parts.append(ugv_phase[: int(st[S_N_UGV_LOG])].astype(np.int8))
        uav_parts.append(uav_log[: int(st[S_N_UAV_LOG])].copy())
        st[S_N_UGV_LOG] = 0
        st[S_N_UAV_LOG] = 0

    near = np.empty((get_num_threads(), 64, 4))
    grid = empty_grid(n)
    st[S_MIN_SEP] = closest_pair(a[:, X:Y + 1], c[GRID_H], grid)
    st[S_MIN_CLEARANCE] = math.inf
    obstacle_clearance(a, obstacles, c, st)
    with _sigint_as_flag() as interrupted:
        while st[S_STATUS] == RUNNING:
            run_steps(min(int(st[S_K]) + chunk_steps, n_max), st, a, uav, integ, path, p, kg, c, net, ugv_log,
                      ugv_phase, uav_log, ugv_every, uav_every, w, ref, att, near, obstacles)
            keep_chunk()
            if interrupted() and st[S_STATUS] == RUNNING:
                st[S_STATUS] = INTERRUPTED
                _grid_of_positions(a, c, grid)
                finish(st, a, uav, w, ref, att, ugv_log, ugv_phase, uav_log, grid, c)
                keep_chunk()
    ugv_all = np.concatenate(ugv_parts)
    uav_all = np.concatenate(uav_parts)
    nb = int(st[S_N_BCAST])
    result = SimResult(
        scenario=scenario, seed=seed, status=Status(int(st[S_STATUS])), t_end=float(st[S_T_END]),
        t_formation=None if math.isnan(st[S_T_FORMATION]) else float(st[S_T_FORMATION]),
        t_on_target=None if math.isnan(st[S_T_ON_TARGET]) else float(st[S_T_ON_TARGET]),
        ugv_t=ugv_all[:, 0, 0], ugv_pose=ugv_all[:, :, 1:4], ugv_u=ugv_all[:, :, 4:6],
        ugv_phase=np.concatenate(phase_parts),
        uav_t=uav_all[:, 0], uav_x=uav_all[:, 1:13], uav_w=uav_all[:, 13:17], uav_ref=uav_all[:, 17:23],
        broadcasts=np.column_stack([bcast[:nb, B_T], bcast[:nb, B_T] + scenario.network.uav_delay_s,
                                    bcast[:nb, B_X], bcast[:nb, B_Y], bcast[:nb, B_FLAG]]),
        min_separation=float(st[S_MIN_SEP]), collisions=int(st[S_COLLISIONS]),
        saturated_time=float(st[S_SAT_STEPS]) * scenario.sim.uav_dt,
        diverged_vehicle=None if st[S_BAD] == -2 else ("UAV" if st[S_BAD] == -1 else f"R{int(st[S_BAD]) + 1}"),
        uav_goal=goal,
        min_obstacle_clearance=float(st[S_MIN_CLEARANCE]) if scenario.obstacles else None,
    )
    if scenario.target.velocity is not None and result.status == Status.TIMEOUT:
        _judge_escort(result)
    return result


def _judge_escort(result: SimResult) -> None:
    """A target that never stops makes the mission an escort that lasts the whole run: it is done when the
    formation holds at the end (every working UGV within parking.radius_tol of the circle, neighbour
    distances within parking.neigh_tol), and t_formation is when it last started to hold."""
    pk = result.scenario.parking
    track = tracking(result)
    held = (track[:, 4] < pk.radius_tol) & (track[:, 5] < 100.0 * pk.neigh_tol)
    if held[-1]:
        start = len(held) - np.argmin(held[::-1]) if not held.all() else 0
        result.status = Status.DONE
        result.t_formation = float(track[start, 0])
