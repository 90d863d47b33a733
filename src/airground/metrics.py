"""Final distance errors (the paper's Tables I and II), collisions, time to formation, failures and the
tracking errors over time: summary.json and tracking.csv."""

import math

import numpy as np

from .brain.records import FAILED
from .geometry import chord, wrap
from .scenario import cautions
from .sim.result import SimResult
from .uav.path import target_at

TRACKING_COLUMNS = ["t", "target_x", "target_y", "uav_error", "max_radius_error", "max_neighbour_error_pct",
                    "centroid_error"]


def error_pct(actual: float, desired: float) -> float:
    """100 |actual - desired| / desired."""
    return 100.0 * abs(actual - desired) / desired


def angular_neighbours(positions, target) -> list[tuple[int, int]]:
    """The n pairs of UGVs adjacent in angular order around the target (index pairs, smaller first)."""
    rel = np.asarray(positions)[:, :2] - np.asarray(target)
    order = np.argsort(np.arctan2(rel[:, 1], rel[:, 0]), kind="stable")
    n = len(order)
    if n < 2:  # one UGV has no neighbour
        return []
    if n == 2:
        return [tuple(sorted((int(order[0]), int(order[1]))))]
    return [tuple(sorted((int(order[k]), int(order[(k + 1) % n])))) for k in range(n)]


def published_pairs(paper) -> dict:
    """The paper's neighbour numbers by pair: {frozenset of the two names: (label, actual, error_pct)}, in the
    paper's order; labels are "R1-R2" (either order, spaces allowed); one that is not is left out."""
    out = {}
    for label, actual, err in zip(paper.neighbour_pairs, paper.neighbour_actual, paper.neighbour_error_pct):
        a, sep, b = label.partition("-")
        if sep and a.strip() and b.strip():
            out[frozenset((a.strip(), b.strip()))] = (label, actual, err)
    return out


def target_velocity(result: SimResult, t: float) -> tuple[float, float]:
    """How fast the target moves at time t (vx, vy), m/s: zero for a fixed target and after its last way-point."""
    sc = result.scenario
    if not sc.target.moves:
        return 0.0, 0.0
    _, _, vx, vy = target_at(float(t), sc.target.path(sc.duration))
    return float(vx), float(vy)


def target_position(result: SimResult, t) -> np.ndarray:
    """Where the target is at times t (..., 2), m."""
    sc = result.scenario
    t = np.asarray(t, dtype=np.float64)
    if not sc.target.moves:
        return np.broadcast_to(np.array(sc.target.position, dtype=np.float64), t.shape + (2,)).copy()
    wp = sc.target.path(sc.duration)
    return np.array([target_at(float(v), wp)[:2] for v in t.ravel()]).reshape(t.shape + (2,))


def survivor_d_neigh(sc, m: int) -> float:
    """Desired neighbour distance among m surviving UGVs: the chord of an even m-gon, unless the file sets
    formation.d_neigh."""
    return sc.formation.d_neigh if sc.formation.d_neigh is not None else chord(sc.formation.d_targ, m)


def survivors(result: SimResult) -> list[int]:
    """Indices of the UGVs that had not failed by the end of the run."""
    sc = result.scenario
    index = {name: i for i, name in enumerate(sc.ugv_names)}
    failed = {index[f.ugv] for f in sc.failures if f.at < result.t_end}
    return [i for i in range(sc.n_ugv) if i not in failed]


def tracking(result: SimResult, rows: slice | np.ndarray = slice(None)) -> np.ndarray:
    """The formation's errors at every logged UGV time (T, 7), or at those of rows (a slice or increasing
    indices), columns TRACKING_COLUMNS:
    the target, the UAV's horizontal distance to it, and over the UGVs still working: the largest |distance
    to target - d_targ|, the largest neighbour distance error (%) and the distance of their centroid from the
    target. Each row depends on its time only, so rows in chunks give the same numbers."""
    sc = result.scenario
    t = result.ugv_t[rows]
    target = target_position(result, t)
    uav_t, uav_x = _uav_around(result, t)
    uav_xy = np.column_stack([np.interp(t, uav_t, uav_x[:, k]) for k in (0, 1)])
    pos = result.ugv_pose[rows, :, :2]
    working = result.ugv_phase[rows] != FAILED
    rel = pos - target[:, None, :]
    radius_err = np.where(working, np.abs(np.hypot(rel[..., 0], rel[..., 1]) - sc.formation.d_targ), 0.0)
    bearing = np.where(working, np.arctan2(rel[..., 1], rel[..., 0]), np.inf)
    # Working UGVs in angular order at each time (the failed ones last), and each one's successor around
    # the circle: m gaps between m >= 3 UGVs, one between two.
    order = np.argsort(bearing, axis=1, kind="stable")
    m = working.sum(axis=1)
    ordered = np.take_along_axis(pos, order[..., None], axis=1)
    place = np.arange(pos.shape[1])[None, :]
    successor = np.where(place < m[:, None] - 1, place + 1, 0)
    gaps = np.linalg.norm(np.take_along_axis(ordered, successor[..., None], axis=1) - ordered, axis=2)
    counted = (place < m[:, None]) & ((m[:, None] > 2) | (place == 0)) & (m[:, None] >= 2)
    d_neigh = np.array([survivor_d_neigh(sc, int(v)) if v >= 2 else math.nan for v in range(pos.shape[1] + 1)])[m]
    neighbour = np.where(counted, 100.0 * np.abs(gaps - d_neigh[:, None]) / d_neigh[:, None], 0.0).max(axis=1)
    inside = place < m[:, None]
    centre = np.where(inside[..., None], ordered, 0.0).sum(axis=1) / np.maximum(m, 1)[:, None]
    centroid = np.hypot(*(centre - target).T)
    return np.column_stack([t, target, np.hypot(*(uav_xy - target).T), radius_err.max(axis=1), neighbour,
                            centroid])


def t_bound(result: SimResult) -> float | None:
    """A time before which no law can finish the formation, s (issue 16): the UGVs park on the UAV's park flag,
    which cannot arrive before the UAV is over the target and its broadcast has come, none is faster than
    v_max, and a failure is known only once its silence has lasted ugv_timeout_s:

        t_bound = max(t_uav_on_target + uav_delay_s, max_i (|p_i(0) - T| - d_targ) / v_max,
                      last failure time + ugv_timeout_s)

    with T the target at t = 0. None when the UAV never came on target."""
    return t_bound_of(result.scenario, result.t_on_target)


def t_bound_of(sc, t_on_target: float | None) -> float | None:
    """t_bound (above) of scenario sc whose UAV came on target at t_on_target, s (None: never)."""
    if t_on_target is None:
        return None
    start = np.array([p[:2] for p in sc.ugv.poses], dtype=float)
    reach = float(np.max(np.hypot(*(start - np.asarray(sc.target.position, dtype=float)).T))) - sc.formation.d_targ
    bound = max(t_on_target + sc.network.uav_delay_s, reach / sc.ugv.v_max)
    for f in sc.failures:
        bound = max(bound, f.at + sc.network.ugv_timeout_s)
    return float(bound)


def t_reach_of(sc, tol: float = 1e-4) -> float | None:
    """The earliest every UGV can stand on its own slot of one even polygon on the circle, s: from its start,
    straight at v_max, whatever the polygon's turn and whichever UGV takes which slot. No law finishes
    before it, nor before t_bound; unlike t_bound it counts a UGV's way along the circle to a free slot.
    (A UGV that starts where the others crowd must go round to the far side.)

    The smallest over turns theta of the bottleneck assignment (the longest way of the best assignment),
    by branch and bound: it changes by at most d_targ |dtheta| as the polygon turns by dtheta, so an
    interval of turns whose centre's value less d_targ times its half-width is not below the best found
    holds no better turn. The value returned is that lower end, within tol / v_max s below the true one.
    None for a moving target or a scenario with failures (the circle or the polygon changes on the way)."""
    if sc.target.moves or sc.failures:
        return None
    from scipy.optimize import linear_sum_assignment

    start = np.array([p[:2] for p in sc.ugv.poses], dtype=float) - np.asarray(sc.target.position, dtype=float)
    n, d = len(start), sc.formation.d_targ
    slots = 2 * math.pi * np.arange(n) / n

    def longest(theta: float) -> float:
        a = slots + theta
        dist = np.hypot(start[:, None, 0] - d * np.cos(a)[None], start[:, None, 1] - d * np.sin(a)[None])
        # The bottleneck assignment: the smallest of the distances such that every UGV has a slot of its own
        # no farther (an assignment of cost 0 when the ways longer cost 1), by bisection.
        values = np.unique(dist)
        lo, hi = 0, len(values) - 1
        while lo < hi:
            mid = (lo + hi) // 2
            allowed = np.where(dist <= values[mid], 0.0, 1.0)
            rows, cols = linear_sum_assignment(allowed)
            if allowed[rows, cols].sum() == 0.0:
                hi = mid
            else:
                lo = mid + 1
        return float(values[lo])

    period = 2 * math.pi / n
    half = period / 64
    intervals = [(half * (2 * k + 1), half) for k in range(32)]
    best = math.inf
    low_end = math.inf
    while intervals:
        values = [(longest(c), c, h) for c, h in intervals]
        best = min(best, min(v for v, _, _ in values))
        intervals = []
        for v, c, h in values:
            lower = v - d * h
            if lower >= best - tol:  # nothing on it below best - tol
                low_end = min(low_end, lower)
            else:
                intervals += [(c - h / 2, h / 2), (c + h / 2, h / 2)]
    return max(0.0, min(low_end, best)) / sc.ugv.v_max


TRACKING_ROWS = 20_000  # UGV rows (logged times x team size) of tracking errors computed at a time


def row_chunks(result: SimResult):
    """Consecutive slices of the logged UGV times, TRACKING_ROWS UGV rows (times x team size) each, so that
    what is computed over the logs a chunk at a time does not grow with the duration."""
    n_t = len(result.ugv_t)
    per = max(1, TRACKING_ROWS // max(result.n_ugv, 1))
    for k0 in range(0, n_t, per):
        yield slice(k0, min(k0 + per, n_t))


def tracking_chunks(result: SimResult):
    """tracking(result) in consecutive chunks of rows (row_chunks), so that its temporaries (and the pages of
    a long run's logs, SimResult.release) do not grow with the duration; the rows are the same numbers."""
    for rows in row_chunks(result):
        yield tracking(result, rows)
        result.release()


def _uav_around(result: SimResult, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The UAV log rows (times, states) from the last one at or before t's first time to the first one at or
    after its last: np.interp on them gives what it gives on the whole log (it uses the two rows around each
    time), without reading the whole log for a chunk of t."""
    uav_t = result.uav_t
    if len(t) == 0 or not (np.isfinite(t[0]) and np.isfinite(t[-1])):
        return uav_t, result.uav_x
    lo, hi = float(np.min(t)), float(np.max(t))
    k0 = max(int(np.searchsorted(uav_t, lo, side="right")) - 1, 0)
    k1 = min(int(np.searchsorted(uav_t, hi, side="left")) + 1, len(uav_t))
    return uav_t[k0:k1], result.uav_x[k0:k1]


def summary(result: SimResult) -> dict:
    """The metrics of summary.json (see docs/outputs.md). With failures, the final errors are those of the
    survivors, around the even polygon of the survivors. Everything is measured against the target where it
    is at the end; while it still moves (an escort), the headings against the direction of its motion, which
    the UGVs follow. Linear in the team size."""
    sc = result.scenario
    target = target_position(result, result.t_end)
    moving = target_velocity(result, result.t_end)
    alive = survivors(result)
    alive_set = set(alive)
    all_names = sc.ugv_names
    index = {name: i for i, name in enumerate(all_names)}
    final = result.final_poses[alive]
    names = [all_names[i] for i in alive]
    d_targ = sc.formation.d_targ
    d_neigh = survivor_d_neigh(sc, len(alive)) if len(alive) >= 2 else None
    motion = math.hypot(*moving) > 0.0
    to_target = []
    headings = []
    for i, (x, y, psi) in enumerate(final):
        d = math.hypot(x - target[0], y - target[1])
        to_target.append({"ugv": names[i], "desired": d_targ, "actual": d, "error_pct": error_pct(d, d_targ)})
        facing = math.atan2(moving[1], moving[0]) if motion else math.atan2(target[1] - y, target[0] - x)
        headings.append({"ugv": names[i], "value": math.degrees(abs(wrap(facing - psi)))})
    neighbours = []
    for i, j in angular_neighbours(final, target):
        d = float(np.hypot(*(final[i, :2] - final[j, :2])))
        neighbours.append({"pair": [names[i], names[j]], "desired": d_neigh, "actual": d,
                           "error_pct": error_pct(d, d_neigh)})
    uav_final = result.uav_x[-1, :3]
    goal = np.array([target[0], target[1], sc.uav.altitude])
    track = _tracking_summary(result, result.t_formation) if sc.target.moves else None
    bound = t_bound(result)
    return {
        "scenario": sc.name,
        "n_ugv": result.n_ugv,
        "seed": result.seed,
        "status": result.status.label,
        "t_end": result.t_end,
        "t_formation": result.t_formation,
        "t_uav_on_target": result.t_on_target,
        "t_bound": bound,
        "t_done_over_t_bound": None if bound is None or result.t_formation is None else result.t_formation / bound,
        "d_targ": d_targ,
        "d_neigh": d_neigh,
        "target": [float(target[0]), float(target[1])],
        "distance_to_target": to_target,
        "neighbour_distance": neighbours,
        "heading_error_deg": headings,
        "heading_reference": "motion" if motion else "target",
        "max_distance_error_pct": max(r["error_pct"] for r in to_target),
        "max_neighbour_error_pct": max(r["error_pct"] for r in neighbours) if neighbours else None,
        "mean_neighbour_error_pct": float(np.mean([r["error_pct"] for r in neighbours])) if neighbours else None,
        "max_heading_error_deg": max(r["value"] for r in headings),
        "min_separation": result.min_separation,
        "min_obstacle_clearance": result.min_obstacle_clearance,
        "collisions": result.collisions,
        "uav_final_error": float(np.linalg.norm(uav_final - goal)),
        "uav_saturated_time": result.saturated_time,
        "diverged_vehicle": result.diverged_vehicle,
        "stall": result.stall,
        "failures": [{"ugv": f.ugv, "at": f.at, "failed": index[f.ugv] not in alive_set,
                      "position": [float(v) for v in result.final_poses[index[f.ugv], :2]]}
                     for f in sc.failures],
        "survivors": names,
        "tracking": track,
        "cautions": cautions(sc),
    }


def _tracking_summary(result: SimResult, t_formation) -> dict:
    """Final tracking errors, and the largest once the formation was reached (tracking.csv has them all);
    computed chunk by chunk (the largest of the chunks' largest is the largest)."""
    t_from = math.inf if t_formation is None else t_formation
    final, largest = None, None
    for track in tracking_chunks(result):
        after = track[track[:, 0] >= t_from]
        if len(after):
            most = after[:, 3:].max(axis=0)
            largest = most if largest is None else np.maximum(largest, most)
        final = track[-1, 3:]
    out = {"final": dict(zip(TRACKING_COLUMNS[3:], map(float, final)))}
    if largest is not None:
        out["max_in_formation"] = dict(zip(TRACKING_COLUMNS[3:], map(float, largest)))
    return out
