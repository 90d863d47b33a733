"""Safety check of a saved run, like the Robotarium's before an experiment may run on real robots:
actuator limits, collisions, near misses, obstacle clearance, rotor saturation, an optional arena boundary."""

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from .sim.io import load_result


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


def check_run(run_dir, near_miss: float | None = None, max_saturation_s: float = 0.5,
              bounds: tuple[float, float, float, float] | None = None) -> CheckReport:
    """Check the run in run_dir against the safety rules.

    near_miss: separation (m) below which two UGVs count as a near miss; default 2 radius + 0.05.
    max_saturation_s: allowed time with a UAV rotor at a limit, s. bounds: (x_min, x_max, y_min, y_max)
    of the arena, m, or None for no boundary rule.
    """
    r = load_result(run_dir)
    sc = r.scenario
    rep = CheckReport(str(run_dir))
    rep.rules.append(Rule("completed", r.status.label == "done", f"status {r.status.label} at t = {r.t_end:g} s"))

    u = r.ugv_u
    over_v = np.abs(u[:, :, 0]) > sc.ugv.v_max * (1 + 1e-9)
    over_w = np.abs(u[:, :, 1]) > sc.ugv.w_max * (1 + 1e-9)
    n_over = int(over_v.sum() + over_w.sum())
    rep.rules.append(Rule("actuator limits", n_over == 0,
                          f"max |u1| {np.abs(u[:, :, 0]).max():.3f} <= {sc.ugv.v_max:g} m/s, max |u2| "
                          f"{np.abs(u[:, :, 1]).max():.3f} <= {sc.ugv.w_max:.4g} rad/s, {n_over} samples over"))

    contact = 2 * sc.ugv.radius
    threshold = contact + 0.05 if near_miss is None else near_miss
    near = set()
    closest = np.inf
    for k, poses in enumerate(r.ugv_pose):
        tree = cKDTree(poses[:, :2])
        d, _ = tree.query(poses[:, :2], k=2)
        closest = min(closest, float(d[:, 1].min()))
        for i, j in tree.query_pairs(threshold):
            near.add((min(i, j), max(i, j), round(float(r.ugv_t[k]), 6)))
    closest = min(closest, r.min_separation)
    rep.rules.append(Rule("collisions", r.collisions == 0 and closest >= contact,
                          f"{r.collisions} collisions, closest approach {closest:.3f} m (contact {contact:g} m)"))
    pairs = sorted({(i, j) for i, j, _ in near})
    names = sc.ugv_names
    rep.rules.append(Rule("near misses", not near,
                          f"{len(near)} samples below {threshold:g} m"
                          + (": " + ", ".join(f"{names[i]}-{names[j]}" for i, j in pairs[:10]) if near else "")))

    if sc.obstacles:
        xy = r.ugv_pose[:, :, :2].reshape(-1, 2)
        logged = min(float(o.distance(xy).min()) for o in sc.obstacles) - sc.ugv.radius
        clearance = min(logged, r.min_obstacle_clearance if r.min_obstacle_clearance is not None else logged)
        rep.rules.append(Rule("obstacles", clearance > 0.0, f"closest approach {clearance:.3f} m to an obstacle "
                              f"(beyond the body radius; {len(sc.obstacles)} obstacles)"))

    w = r.uav_w
    w_max = 400.0
    from .uav import quadrotor_params

    w_max = quadrotor_params(sc.uav.params).w_max
    at_limit = np.any((w <= 0.0) | (w >= w_max), axis=1)
    rep.rules.append(Rule("rotor saturation", r.saturated_time <= max_saturation_s,
                          f"{r.saturated_time:.3f} s with a rotor at 0 or {w_max:g} rad/s (allowed "
                          f"{max_saturation_s:g} s; {int(at_limit.sum())} logged samples)"))
    if bounds is not None:
        x0, x1, y0, y1 = bounds
        p = r.ugv_pose
        outside = (p[:, :, 0] < x0) | (p[:, :, 0] > x1) | (p[:, :, 1] < y0) | (p[:, :, 1] > y1)
        rep.rules.append(Rule("arena", not outside.any(),
                              f"{int(outside.sum())} samples outside x [{x0:g}, {x1:g}], y [{y0:g}, {y1:g}]"))
    return rep
