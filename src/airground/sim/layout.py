"""The packed float64 configuration vector that the compiled kernels read: one index constant per value,
filled from a Scenario by pack_config (the only place that maps scenario keys to kernel inputs)."""

import math

import numpy as np

from ..scenario import Scenario, delay_steps  # noqa: F401  (delay_steps: the kernels' step rounding)

(D_TARG, D_NEIGH, D_RELAX, K_LIN, EPS, AV_METHOD, AV_BASE, AV_GAIN, AV_HALF_ANGLE, AV_TURNS, V_MAX,
 W_MAX, RADIUS, K1, K2, K_PSI, REF_FRACTION, K3, K4, RADIUS_TOL, NEIGH_TOL, FALLBACK_S, TURN_TOL,
 HEADING_TOL, RADIUS_DONE_TOL, TARGET_X, TARGET_Y, ALTITUDE, ON_TARGET_TOL, ON_TARGET_SPEED,
 UAV_PERIOD, UAV_DELAY, UGV_DELAY_STEPS, UAV_DT, UGV_DT, N_SUB, DURATION, SPACING, SAFE_DISTANCE,
 GAP_TOL, RELAX_FALLBACK, GRID_H, SENSE_RADIUS, PARALLEL, UGV_DELAY, LOSS, JITTER, UGV_RANGE, UGV_TIMEOUT,
 PER_LINK, MOVING, D_NEIGH_SET, APPROACH_RADIUS, AV_TIME_HORIZON, AV_GAMMA, SETTLE_TOL, SETTLE_S,
 PAPER_RULE) = range(58)
N_CONFIG = 58

AVOIDANCE_METHODS = ("none", "region", "region-nearest", "orca", "cbf")
SPACING_METHODS = ("paper", "even")
PAPER_RULES = ("settled", "neighbours")


def sense_radius(sc: Scenario) -> float:
    """How far a UGV senses others, m: the largest radius its queries reach (the collision prediction
    region at full speed, the safety distance plus one step). Also the cell size of the neighbour grid, so
    that a sensing query looks one ring of cells out."""
    av, ug = sc.avoidance, sc.ugv
    return max(av.base_radius + av.speed_gain * ug.v_max, 2 * ug.radius + av.safety_margin + ug.v_max *
               sc.sim.ugv_dt, 0.5)


GRID_FROM = 64  # UGVs: below this a scan of every robot is cheaper than building a grid each step
PARALLEL_FROM = 256  # UGVs: below this, waking the threads costs more than deciding in parallel saves


def uses_grid(sc: Scenario) -> bool:
    """Whether neighbour queries go through a grid (sim.neighbour_search, "auto" by team size)."""
    return sc.sim.neighbour_search == "grid" or (sc.sim.neighbour_search == "auto" and sc.n_ugv >= GRID_FROM)


def ring_steps(sc: Scenario) -> int:
    """Length of the ring of sent UGV messages: the longest delivery delay in control steps, plus one."""
    return delay_steps(sc.network.ugv_delay_s + sc.network.jitter_s, sc.sim.ugv_dt) + 1


def pack_config(sc: Scenario) -> np.ndarray:
    c = np.zeros(N_CONFIG)
    f, co, av, ug, tr, pk, ua, nw, sm = (sc.formation, sc.coordination, sc.avoidance, sc.ugv, sc.tracking,
                                         sc.parking, sc.uav, sc.network, sc.sim)
    values = {
        D_TARG: f.d_targ, D_NEIGH: sc.d_neigh, D_RELAX: f.d_relax, K_LIN: co.k_lin, EPS: co.eps,
        AV_METHOD: AVOIDANCE_METHODS.index(av.method), AV_BASE: av.base_radius, AV_GAIN: av.speed_gain,
        AV_HALF_ANGLE: math.radians(av.half_angle_deg), AV_TURNS: av.max_turns,
        V_MAX: ug.v_max, W_MAX: ug.w_max, RADIUS: ug.radius,
        K1: tr.k1, K2: tr.k2, K_PSI: tr.k_psi, REF_FRACTION: tr.ref_fraction,
        K3: pk.k3, K4: pk.k4, RADIUS_TOL: pk.radius_tol, NEIGH_TOL: pk.neigh_tol,
        FALLBACK_S: pk.fallback_s, TURN_TOL: pk.turn_tol, HEADING_TOL: pk.heading_tol,
        RADIUS_DONE_TOL: pk.radius_done_tol,
        TARGET_X: sc.target.position[0], TARGET_Y: sc.target.position[1], ALTITUDE: ua.altitude,
        ON_TARGET_TOL: ua.on_target_tol, ON_TARGET_SPEED: ua.on_target_speed,
        UAV_PERIOD: 1.0 / nw.uav_rate_hz, UAV_DELAY: nw.uav_delay_s,
        UGV_DELAY_STEPS: delay_steps(nw.ugv_delay_s, sm.ugv_dt),
        UAV_DT: sm.uav_dt, UGV_DT: sm.ugv_dt, N_SUB: round(sm.ugv_dt / sm.uav_dt),
        DURATION: sc.duration, SPACING: SPACING_METHODS.index(f.spacing),
        SAFE_DISTANCE: 2.0 * ug.radius + av.safety_margin, GAP_TOL: pk.gap_tol,
        RELAX_FALLBACK: pk.fallback == "restore-second-neighbour",
        GRID_H: sense_radius(sc) if uses_grid(sc) else 0.0, SENSE_RADIUS: sense_radius(sc),
        PARALLEL: sm.parallel == "on" or (sm.parallel == "auto" and sc.n_ugv >= PARALLEL_FROM),
        UGV_DELAY: nw.ugv_delay_s, LOSS: nw.loss, JITTER: nw.jitter_s,
        UGV_RANGE: math.inf if nw.ugv_range is None else nw.ugv_range, UGV_TIMEOUT: nw.ugv_timeout_s,
        PER_LINK: nw.per_link, MOVING: sc.target.moves, D_NEIGH_SET: f.d_neigh is not None,
        APPROACH_RADIUS: tr.approach_radius, AV_TIME_HORIZON: av.time_horizon_s, AV_GAMMA: av.cbf_gamma,
        SETTLE_TOL: pk.settle_tol, SETTLE_S: pk.settle_s, PAPER_RULE: PAPER_RULES.index(pk.paper_rule),
    }
    assert sorted(values) == list(range(N_CONFIG)), "every configuration slot is filled once"
    for index, v in values.items():
        c[index] = v
    return c


def pack_obstacles(sc: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The scenario's obstacles for the kernels (coordination.obstacles): circles (C, 3) [x, y, radius],
    the edges (E, 4) [x1, y1, x2, y2] of every polygon one after the other, counter-clockwise (the outside
    on the right of each edge), and polygons (P, 2) [first, stop) rows of edges."""
    circles = [(*o.center, o.radius) for o in sc.obstacles if o.radius is not None]
    edges, polygons = [], []
    for o in sc.obstacles:
        if o.vertices:
            v = o.vertices
            if o.signed_area < 0:
                v = v[::-1]
            polygons.append((len(edges), len(edges) + len(v)))
            edges += [(*v[k], *v[(k + 1) % len(v)]) for k in range(len(v))]
    return (np.array(circles, dtype=np.float64).reshape(-1, 3), np.array(edges, dtype=np.float64).reshape(-1, 4),
            np.array(polygons, dtype=np.int64).reshape(-1, 2))
