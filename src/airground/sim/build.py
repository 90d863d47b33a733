"""Scenario -> the records the brains, the medium and the engine run on: the one place that maps scenario
keys to kernel inputs (docs/design.md, "Records")."""

import math

import numpy as np

from ..brain.records import UAV_PARAMS, UGV_PARAMS
from ..coordination.obstacles import pack
from ..geometry import chord
from ..network.links import LINK_PARAMS
from ..scenario import Scenario, delay_steps
from ..strategies import AVOIDANCE, FALLBACK, PAPER_PARKING, SPACING
from ..uav.flight import transfer_path
from ..uav.params import quadrotor_params

# The world's verdict on a run (docs/design.md, "Engine").
VERDICT_SPACING = 0.001  # even spacing promises every neighbour distance within 0.1 % of the chord
VERDICT_RADIUS = 0.01  # every UGV within 1 % of d_targ of the circle around the true target
VERDICT_HEADING_DEG = 1.0  # and facing it within 1 degree
STALL_S = 30.0  # s without a working UGV moving more than STALL_MOVE: stalled
STALL_MOVE = 1e-4  # m

GRID_FROM = 64  # UGVs: below this a scan of every robot is cheaper than building a grid each step
PARALLEL_FROM = 256  # UGVs: below this, waking the threads costs more than deciding in parallel saves

WORLD_PARAMS = np.dtype([
    ("dt", "f8"),              # UGV control and integration step, s
    ("uav_dt", "f8"),          # UAV step, s
    ("n_sub", "i8"),           # UAV steps per UGV step
    ("n_steps", "i8"),         # control steps of the whole duration
    ("radius", "f8"),          # UGV body radius, m: closer than 2 radius is a collision
    ("sense_radius", "f8"),    # how far a UGV senses the others, m
    ("grid_cell", "f8"),       # cell of the sensing grid, m; 0: scan every robot
    ("parallel", "?"),         # UGVs decide on all threads
    ("per_link", "?"),         # every receiver keeps its own inbox (loss, jitter or range)
    ("ugv_timeout", "f8"),     # a UGV silent this long is counted gone, s
    ("ring_dt", "f8"),         # the longest a UGV message takes, and one step, s
    ("events_until", "f8"),    # the last scheduled event (failure noticed, outage over, last way-point), s
    ("target_x", "f8"), ("target_y", "f8"),  # the target at t = 0, m
    # The world's verdict (docs/design.md, "Engine"): DONE needs the true formation, a stall is called.
    ("d_targ", "f8"),
    ("spacing", "i8"),         # strategies.SPACING code
    ("verdict_spacing", "f8"), # even spacing: the largest neighbour error allowed, a fraction of the chord
    ("verdict_radius", "f8"),  # the largest distance from the circle allowed, m
    ("verdict_heading", "f8"), # the largest heading error allowed, rad
    ("stall_steps", "i8"),     # a team none of whose working UGVs moved for this many steps has stalled
    ("stall_move", "f8"),      # moved: farther than this, m, or turned more than stall_move / radius
])


def sense_radius(sc: Scenario) -> float:
    """How far a UGV senses others, m: the largest radius its queries reach (the collision prediction
    region at full speed, the safety distance plus one step). Also the cell size of the neighbour grid, so
    that a sensing query looks one ring of cells out."""
    av, ug = sc.avoidance, sc.ugv
    return max(av.base_radius + av.speed_gain * ug.v_max, 2 * ug.radius + av.safety_margin + ug.v_max *
               sc.sim.ugv_dt, 0.5)


def uses_grid(sc: Scenario) -> bool:
    """Whether neighbour queries go through a grid (sim.neighbour_search, "auto" by team size)."""
    return sc.sim.neighbour_search == "grid" or (sc.sim.neighbour_search == "auto" and sc.n_ugv >= GRID_FROM)


def ring_steps(sc: Scenario) -> int:
    """Length of the ring of sent UGV messages: the longest delivery delay in control steps, plus one."""
    return delay_steps(sc.network.ugv_delay_s + sc.network.jitter_s, sc.sim.ugv_dt) + 1


def held_steps(sc: Scenario) -> int:
    """Length of the ring of sent UGV messages the engine keeps: ring_steps, and with per-link delivery
    (network.per_link) long enough to hold every message younger than network.ugv_timeout_s, since each
    receiver's inbox is made from it (network.links.newest_arrived); no message is older than the run, so a
    timeout longer than the duration needs the whole run and no more."""
    if not sc.network.per_link:
        return ring_steps(sc)
    held_s = min(sc.network.ugv_timeout_s, sc.duration)
    return max(ring_steps(sc), delay_steps(held_s, sc.sim.ugv_dt) + 2)


def _record(dtype: np.dtype, values: dict) -> np.void:
    missing = set(dtype.names) ^ set(values)
    assert not missing, f"every field of the record is filled once: {sorted(missing)}"
    r = np.zeros(1, dtype)[0]
    for k, v in values.items():
        r[k] = v
    return r


def ugv_params(sc: Scenario) -> np.void:
    """The UGV brain's parameters (brain.records.UGV_PARAMS), the same for every UGV of the team."""
    f, co, av, ug, tr, pk = sc.formation, sc.coordination, sc.avoidance, sc.ugv, sc.tracking, sc.parking
    return _record(UGV_PARAMS, dict(
        d_targ=f.d_targ, d_neigh=chord(f.d_targ, sc.n_ugv) if f.d_neigh is None else f.d_neigh,
        d_neigh_set=f.d_neigh is not None, d_relax=f.d_relax, k_lin=co.k_lin, approach_gain=co.approach_gain,
        eps=co.eps,
        spacing=SPACING.code(f.spacing), avoidance=AVOIDANCE.code(av.method), region_base=av.base_radius,
        region_gain=av.speed_gain, half_angle=math.radians(av.half_angle_deg), max_turns=av.max_turns,
        time_horizon=av.time_horizon_s, cbf_gamma=av.cbf_gamma, safe_distance=2.0 * ug.radius + av.safety_margin,
        sense_radius=sense_radius(sc), grid_cell=sense_radius(sc) if uses_grid(sc) else 0.0,
        v_max=ug.v_max, w_max=ug.w_max, radius=ug.radius, k1=tr.k1, k2=tr.k2, k_psi=tr.k_psi,
        ref_fraction=sc.ref_fraction, dock_radius=tr.dock_radius, dock_gain=tr.dock_gain, k3=pk.k3, k4=pk.k4,
        radius_tol=pk.radius_tol, paper_rule=PAPER_PARKING.code(pk.paper_rule), settle_tol=pk.settle_tol,
        settle_s=pk.settle_s, neigh_tol=pk.neigh_tol, gap_tol=pk.gap_tol, fallback_s=pk.fallback_s,
        fallback=FALLBACK.code(pk.fallback), turn_tol=pk.turn_tol, heading_tol=pk.heading_tol,
        radius_done_tol=pk.radius_done_tol, dt=sc.sim.ugv_dt, ugv_timeout=sc.network.ugv_timeout_s,
        moving=sc.target.moves))


def uav_params(sc: Scenario) -> np.void:
    """The UAV brain's parameters (brain.records.UAV_PARAMS): mission side, quadrotor and controller."""
    q = quadrotor_params(sc.uav.params)
    g = sc.uav_control.gains()
    values = dict(period=1.0 / sc.network.uav_rate_hz, dt=sc.sim.uav_dt, target_x=sc.target.position[0],
                  target_y=sc.target.position[1], on_target_tol=sc.uav.on_target_tol,
                  on_target_speed=sc.uav.on_target_speed)
    values.update(q.fields())
    values.update(g.fields())
    return _record(UAV_PARAMS, values)


def link_params(sc: Scenario) -> np.void:
    """The medium's parameters (network.links.LINK_PARAMS)."""
    nw = sc.network
    return _record(LINK_PARAMS, dict(
        dt=sc.sim.ugv_dt, uav_delay=nw.uav_delay_s, ugv_delay=nw.ugv_delay_s,
        ugv_delay_steps=delay_steps(nw.ugv_delay_s, sc.sim.ugv_dt), loss=nw.loss, jitter=nw.jitter_s,
        ugv_range=math.inf if nw.ugv_range is None else nw.ugv_range))


def world_params(sc: Scenario) -> np.void:
    """The engine's own parameters (WORLD_PARAMS)."""
    sm = sc.sim
    return _record(WORLD_PARAMS, dict(
        dt=sm.ugv_dt, uav_dt=sm.uav_dt, n_sub=round(sm.ugv_dt / sm.uav_dt), n_steps=int(round(sc.duration / sm.ugv_dt)),
        radius=sc.ugv.radius, sense_radius=sense_radius(sc), grid_cell=sense_radius(sc) if uses_grid(sc) else 0.0,
        parallel=sm.parallel == "on" or (sm.parallel == "auto" and sc.n_ugv >= PARALLEL_FROM),
        per_link=sc.network.per_link, ugv_timeout=sc.network.ugv_timeout_s, ring_dt=ring_steps(sc) * sm.ugv_dt,
        events_until=events_until(sc), target_x=sc.target.position[0], target_y=sc.target.position[1],
        d_targ=sc.formation.d_targ, spacing=SPACING.code(sc.formation.spacing), verdict_spacing=VERDICT_SPACING,
        verdict_radius=VERDICT_RADIUS * sc.formation.d_targ, verdict_heading=math.radians(VERDICT_HEADING_DEG),
        stall_steps=int(round(STALL_S / sm.ugv_dt)), stall_move=STALL_MOVE))


def flight_plan(sc: Scenario) -> np.ndarray:
    """The UAV's reference path (uav.flight.transfer_path): from its start to the point at flight altitude
    above the target, then on along the target's way-points when it moves. Every host flies this one."""
    target = sc.target.position
    goal = np.array([target[0], target[1], sc.uav.altitude])
    return transfer_path(sc.uav.position, goal, sc.uav.cruise_speed, sc.uav.max_accel,
                         waypoints=sc.target.path(sc.duration) if sc.target.moves else None)


def events_until(sc: Scenario) -> float:
    """When the last scheduled event is over, s: every failure noticed by the others (the timeout after its
    last message), every outage of the UAV link over and its next broadcast arrived, the target at its last
    way-point. The mission cannot be done before."""
    times = [0.0]
    times += [f.at + sc.network.ugv_timeout_s + ring_steps(sc) * sc.sim.ugv_dt for f in sc.failures]
    times += [t1 + 1.0 / sc.network.uav_rate_hz + sc.network.uav_delay_s for _, t1 in sc.network.outages]
    times += [w[0] for w in sc.target.waypoints]
    return max(times)


def pack_obstacles(sc: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The scenario's obstacles for the kernels (coordination.obstacles.pack)."""
    return pack(sc.obstacles)
