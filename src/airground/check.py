"""Safety check of a saved run, like the Robotarium's before an experiment may run on real robots:
actuator limits, collisions, near misses, obstacle clearance, rotor saturation, an optional arena boundary,
and whether summary.json says what the logs show (end time, status, collisions, final formation)."""

import json
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from .sim.io import DamagedRunError, load_result, read_summary, read_tracking
from .values import is_number


@dataclass
class Rule:
    name: str
    passed: bool
    detail: str


@dataclass
class CheckReport:
    run_dir: str
    rules: list[Rule] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return all(r.passed for r in self.rules)

    def format(self) -> str:
        width = max(len(r.name) for r in self.rules)
        lines = [f"{'PASS' if r.passed else 'FAIL'}  {r.name:<{width}}  {r.detail}" for r in self.rules]
        lines.append(f"{self.run_dir}: {'all rules hold' if self.passed else 'rules broken'}")
        return "\n".join(lines)


def _close(a, b, tol: float = 1e-9) -> bool:
    if a is None or b is None:
        return a is None and b is None
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return abs(a - b) <= tol * max(1.0, abs(a), abs(b))


def finite_rows(r) -> np.ndarray:
    """Which logged UGV times have every pose finite (a diverged run ends in NaN or infinities)."""
    return np.all(np.isfinite(r.ugv_pose), axis=(1, 2))


PAIRS_AT_ONCE = 2**20  # UGV pairs whose distances separations computes at once (a few arrays of 8 MB)


def separations(poses, rows, threshold: float | None = None):
    """The distances between the UGVs in the logged rows of poses (K, N, 3) listed in rows: the closest two
    in each of them (inf for fewer than two UGVs) and, with threshold, how many (row, pair) samples are within
    it and the pairs (i, j), i < j, that ever are. Small teams, whose rows are many, go many rows at a time;
    big teams one row at a time through a k-d tree."""
    n = poses.shape[1]
    closest = np.full(len(rows), np.inf)
    n_near, pairs = 0, set()
    if n < 2:
        return closest, n_near, pairs
    if n <= 64:
        a, b = np.triu_indices(n, 1)
        per = max(1, PAIRS_AT_ONCE // len(a))
        for q0 in range(0, len(rows), per):
            xy = poses[rows[q0:q0 + per]]
            dx = xy[:, a, 0] - xy[:, b, 0]
            dy = xy[:, a, 1] - xy[:, b, 1]
            d = np.sqrt(dx * dx + dy * dy)
            closest[q0:q0 + per] = d.min(axis=1)
            if threshold is not None:
                near = d <= threshold
                n_near += int(near.sum())
                pairs.update((int(a[q]), int(b[q])) for q in np.flatnonzero(near.any(axis=0)))
        return closest, n_near, pairs
    for q, k in enumerate(rows):
        tree = cKDTree(poses[k, :, :2])
        d, _ = tree.query(poses[k, :, :2], k=2)
        closest[q] = float(d[:, 1].min())
        if threshold is not None:
            near = tree.query_pairs(threshold)
            n_near += len(near)
            pairs.update(near)
    return closest, n_near, pairs


def disagreements(r, written: dict) -> list[str]:
    """What summary.json says that the logs contradict: the end time, the status (what the final logged state
    shows for done, timeout, collision, diverged, interrupted), the collisions and the closest approach, and
    the final formation (recomputed from the final poses); empty when they agree."""
    from .brain.records import DONE, FAILED
    from .metrics import summary

    sc = r.scenario
    out = []
    t_logs = float(r.ugv_t[-1])
    if not _close(written["t_end"], t_logs):
        out.append(f"t_end {written['t_end']:g} s but the logs end at t = {t_logs:g} s")
    status = written["status"]
    final = r.ugv_pose[-1]
    dt = sc.sim.ugv_dt
    ends_at_duration = t_logs >= sc.duration - dt / 2
    finite = bool(np.isfinite(final).all() and np.isfinite(r.uav_x[-1]).all())
    contact = 2 * sc.ugv.radius
    ok = finite_rows(r)
    per_row = separations(r.ugv_pose, np.flatnonzero(ok))[0]
    closest = float(per_row.min(initial=math.inf))
    final_closest = float(per_row[-1]) if ok[-1] else math.inf
    touching = final_closest < contact or bool(finite and sc.obstacles and min(
        float(o.distance(final[:, :2]).min()) for o in sc.obstacles) < sc.ugv.radius)
    if status == "done":
        alive = [i for i in range(sc.n_ugv) if r.ugv_phase[-1, i] != FAILED]
        short = [sc.ugv_names[i] for i in alive if r.ugv_phase[-1, i] != DONE]
        if sc.target.velocity is None and short:
            out.append(f"status done but {', '.join(short[:5])}{' ...' if len(short) > 5 else ''} did not end DONE")
        if sc.target.velocity is not None and not ends_at_duration:
            out.append(f"status done for an escort but the logs end at t = {t_logs:g} s, before duration "
                       f"{sc.duration:g} s")
        if not finite or touching:
            out.append("status done but the final logged state is " + ("not finite" if not finite else "a contact"))
    elif status == "timeout" and not ends_at_duration:
        out.append(f"status timeout but the logs end at t = {t_logs:g} s, before duration {sc.duration:g} s")
    elif status == "collision" and not touching:
        out.append("status collision but no two UGVs, nor a UGV and an obstacle, touch in the final logged state")
    elif status == "diverged" and finite:
        out.append("status diverged but the final logged state is finite")
    elif status == "interrupted" and ends_at_duration:
        out.append(f"status interrupted but the logs reach duration {sc.duration:g} s")
    t_formation = written["t_formation"]
    if written.get("scenario", sc.name) != sc.name:
        out.append(f"scenario {written['scenario']!r} but scenario.toml is {sc.name!r}")
    if t_formation is not None and not t_formation >= 0.0:
        out.append(f"t_formation {t_formation!r} is negative")
    stall = written.get("stall")
    if stall is not None and not (status == "stalled" and isinstance(stall, str)):
        out.append(f"stall {stall!r} but a stall is said only of a stalled run, in words")
    if status == "done" and t_formation is None:
        out.append("status done but t_formation is null")
    if t_formation is not None and t_formation > t_logs + 1e-9:
        out.append(f"t_formation {t_formation:g} s is after the end of the logs, t = {t_logs:g} s")
    if status != "diverged" and not finite:
        out.append(f"status {status} but the final logged state is not finite")
    if closest < contact and written["collisions"] == 0:
        out.append(f"collisions 0 but two UGVs are {closest:.3f} m apart in the logs (contact {contact:g} m)")
    if written["min_separation"] is not None and written["min_separation"] > closest + 1e-9:
        out.append(f"min_separation {written['min_separation']:.6g} m but the logs come as close as {closest:.6g} m")
    if finite:
        mine = summary(r)
        for k in ("max_distance_error_pct", "max_neighbour_error_pct", "mean_neighbour_error_pct",
                  "max_heading_error_deg", "uav_final_error"):
            if k in written and not (written[k] is None and mine[k] is None) and not (
                    is_number(written[k]) and _close(float(written[k]), mine[k], 1e-6)):
                out.append(f"{k} {written[k]!r} but the final logged poses give {mine[k]:.6g}"
                           if mine[k] is not None else f"{k} {written[k]!r} but there is no such value")
        if "target" in written and not (isinstance(written["target"], list) and len(written["target"]) == 2 and all(
                is_number(v) and _close(float(v), w, 1e-9) for v, w in zip(written["target"], mine["target"]))):
            out.append(f"target {written['target']!r} but the scenario's target is at {mine['target']!r} at the end")
        for k in ("distance_to_target", "neighbour_distance"):
            if k in written and not (isinstance(written[k], list) and len(written[k]) == len(mine[k])):
                out.append(f"{k} has {_count(written[k])} but the final logged poses give {len(mine[k])} rows")
        if "survivors" in written and written["survivors"] != mine["survivors"]:
            out.append(f"survivors {written['survivors']!r} but the scenario's failures leave {mine['survivors']!r}")
        if written.get("n_ugv", sc.n_ugv) != sc.n_ugv:
            out.append(f"n_ugv {written['n_ugv']!r} but scenario.toml has {sc.n_ugv} UGVs")
    return out


def check_run(run_dir, near_miss: float | None = None, max_saturation_s: float = 0.5,
              bounds: tuple[float, float, float, float] | None = None) -> CheckReport:
    """Check the run in run_dir against the safety rules, from its logs.

    near_miss: separation (m) below which two UGVs count as a near miss; default 2 radius + 0.05.
    max_saturation_s: allowed time with a UAV rotor at a limit, s. bounds: (x_min, x_max, y_min, y_max)
    of the arena, m, or None for no boundary rule. A folder that cannot be read raises
    sim.io.DamagedRunError; a summary.json that the logs contradict breaks the rule "summary".
    """
    r = load_result(run_dir)
    written = read_summary(run_dir)
    sc = r.scenario
    rep = CheckReport(str(run_dir))
    rep.rules.append(Rule("completed", r.status.label == "done", f"status {r.status.label} at t = {r.t_end:g} s"))
    wrong = disagreements(r, written)
    rep.rules.append(Rule("summary", not wrong, "summary.json agrees with the logs" if not wrong else
                          "summary.json disagrees with the logs: " + "; ".join(wrong[:4])
                          + (f" (and {len(wrong) - 4} more)" if len(wrong) > 4 else "")))
    rep.rules.append(_tracking_rule(r, run_dir))
    ok = finite_rows(r)
    if not ok.all():
        k = int(np.argmin(ok))
        bad = [sc.ugv_names[i] for i in range(sc.n_ugv) if not np.isfinite(r.ugv_pose[k, i]).all()]
        rep.rules.append(Rule("finite states", False, f"{', '.join(bad[:5])} not finite from t = {r.ugv_t[k]:g} s; "
                              "the rules below use the finite samples"))

    u = r.ugv_u[ok]
    with np.errstate(invalid="ignore"):
        over_v = np.abs(u[:, :, 0]) > sc.ugv.v_max * (1 + 1e-9)
        over_w = np.abs(u[:, :, 1]) > sc.ugv.w_max * (1 + 1e-9)
    n_over = int(over_v.sum() + over_w.sum())
    v_sign = ">" if over_v.any() else "<="  # (the sign of what holds: "0.900 <= 0.5" was printed)
    w_sign = ">" if over_w.any() else "<="
    rep.rules.append(Rule("actuator limits", n_over == 0,
                          f"max |u1| {_max(np.abs(u[:, :, 0])):.3f} {v_sign} {sc.ugv.v_max:g} m/s, max |u2| "
                          f"{_max(np.abs(u[:, :, 1])):.3f} {w_sign} {sc.ugv.w_max:.4g} rad/s, {n_over} samples over"))

    contact = 2 * sc.ugv.radius
    threshold = contact + 0.05 if near_miss is None else near_miss
    per_row, n_near, pairs = separations(r.ugv_pose, np.flatnonzero(ok), threshold)
    closest = float(per_row.min(initial=math.inf))
    if math.isfinite(r.min_separation):
        closest = min(closest, r.min_separation)
    rep.rules.append(Rule("collisions", r.collisions == 0 and closest >= contact,
                          f"{r.collisions} collisions, closest approach {closest:.3f} m (contact {contact:g} m)"))
    pairs = sorted((min(i, j), max(i, j)) for i, j in pairs)
    names = sc.ugv_names
    rep.rules.append(Rule("near misses", not n_near,
                          f"{n_near} samples below {threshold:g} m"
                          + (": " + ", ".join(f"{names[i]}-{names[j]}" for i, j in pairs[:10]) if n_near else "")))

    if sc.obstacles:
        xy = r.ugv_pose[ok][:, :, :2].reshape(-1, 2)
        logged = min(float(o.distance(xy).min()) for o in sc.obstacles) - sc.ugv.radius if len(xy) else math.inf
        written_clearance = r.min_obstacle_clearance
        clearance = min(logged, written_clearance if written_clearance is not None else logged)
        rep.rules.append(Rule("obstacles", clearance > 0.0, f"closest approach {clearance:.3f} m to an obstacle "
                              f"(beyond the body radius; {len(sc.obstacles)} obstacles)"))

    from .uav import quadrotor_params

    w = r.uav_w
    w_max = quadrotor_params(sc.uav.params).w_max
    with np.errstate(invalid="ignore"):
        at_limit = np.any((w <= 0.0) | (w >= w_max), axis=1)
    rep.rules.append(Rule("rotor saturation", r.saturated_time <= max_saturation_s,
                          f"{r.saturated_time:.3f} s with a rotor at 0 or {w_max:g} rad/s (allowed "
                          f"{max_saturation_s:g} s; {int(at_limit.sum())} logged samples)"))
    if bounds is not None:
        x0, x1, y0, y1 = bounds
        p = r.ugv_pose[ok]
        outside = (p[:, :, 0] < x0) | (p[:, :, 0] > x1) | (p[:, :, 1] < y0) | (p[:, :, 1] > y1)
        rep.rules.append(Rule("arena", not outside.any(),
                              f"{int(outside.sum())} samples outside x [{x0:g}, {x1:g}], y [{y0:g}, {y1:g}]"))
    return rep


def _tracking_rule(r, run_dir) -> Rule:
    """Whether tracking.csv holds the numbers the logs give (metrics.tracking, chunk by chunk): it is the only
    file no reader reads back, so an edit or damage there would go unseen."""
    from .metrics import tracking_chunks

    try:
        written = read_tracking(run_dir)
    except DamagedRunError as e:
        return Rule("tracking", False, str(e))
    if len(written) != len(r.ugv_t):
        return Rule("tracking", False, f"tracking.csv has {len(written)} rows and ugv.csv {len(r.ugv_t)} times")
    k0 = 0
    for rows in tracking_chunks(r):
        same = (rows == written[k0:k0 + len(rows)]) | (np.isnan(rows) & np.isnan(written[k0:k0 + len(rows)]))
        if not same.all():
            k = k0 + int(np.argmin(same.all(axis=1)))
            return Rule("tracking", False, f"tracking.csv line {k + 2} (t = {r.ugv_t[k]:g} s) disagrees with the "
                                           "errors the logs give")
        k0 += len(rows)
    return Rule("tracking", True, "tracking.csv holds the errors the logs give")


def _count(v) -> str:
    """How many rows a value of summary.json holds, in words (it may not be a list at all)."""
    return f"{len(v)} rows" if isinstance(v, list) else f"no rows ({json.dumps(v)})"


def _max(a) -> float:
    """Largest value, ignoring NaN; 0 for none."""
    a = np.asarray(a)
    a = a[~np.isnan(a)]
    return float(a.max()) if a.size else 0.0
