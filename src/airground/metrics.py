"""Final distance errors (the paper's Tables I and II), collisions, time to formation: summary.json."""

import math

import numpy as np

from .geometry import wrap
from .sim.result import SimResult


def error_pct(actual: float, desired: float) -> float:
    """100 |actual - desired| / desired."""
    return 100.0 * abs(actual - desired) / desired


def angular_neighbours(positions, target) -> list[tuple[int, int]]:
    """The n pairs of UGVs adjacent in angular order around the target (index pairs, smaller first)."""
    rel = np.asarray(positions)[:, :2] - np.asarray(target)
    order = np.argsort(np.arctan2(rel[:, 1], rel[:, 0]), kind="stable")
    n = len(order)
    if n == 2:
        return [tuple(sorted((int(order[0]), int(order[1]))))]
    return [tuple(sorted((int(order[k]), int(order[(k + 1) % n])))) for k in range(n)]


def summary(result: SimResult) -> dict:
    """The metrics of summary.json (see docs/outputs.md)."""
    sc = result.scenario
    target = np.array(sc.target.position)
    final = result.final_poses
    names = sc.ugv_names
    d_targ = sc.formation.d_targ
    d_neigh = sc.d_neigh
    to_target = []
    headings = []
    for i, (x, y, psi) in enumerate(final):
        d = math.hypot(x - target[0], y - target[1])
        to_target.append({"ugv": names[i], "desired": d_targ, "actual": d, "error_pct": error_pct(d, d_targ)})
        facing = math.atan2(target[1] - y, target[0] - x)
        headings.append({"ugv": names[i], "value": math.degrees(abs(wrap(facing - psi)))})
    neighbours = []
    for i, j in angular_neighbours(final, target):
        d = float(np.hypot(*(final[i, :2] - final[j, :2])))
        neighbours.append({"pair": [names[i], names[j]], "desired": d_neigh, "actual": d,
                           "error_pct": error_pct(d, d_neigh)})
    uav_final = result.uav_x[-1, :3]
    return {
        "scenario": sc.name,
        "n_ugv": result.n_ugv,
        "seed": result.seed,
        "status": result.status.label,
        "t_end": result.t_end,
        "t_formation": result.t_formation,
        "t_uav_on_target": result.t_on_target,
        "d_targ": d_targ,
        "d_neigh": d_neigh,
        "target": [float(target[0]), float(target[1])],
        "distance_to_target": to_target,
        "neighbour_distance": neighbours,
        "heading_error_deg": headings,
        "max_distance_error_pct": max(r["error_pct"] for r in to_target),
        "max_neighbour_error_pct": max(r["error_pct"] for r in neighbours),
        "mean_neighbour_error_pct": float(np.mean([r["error_pct"] for r in neighbours])),
        "max_heading_error_deg": max(r["value"] for r in headings),
        "min_separation": result.min_separation,
        "min_obstacle_clearance": result.min_obstacle_clearance,
        "collisions": result.collisions,
        "uav_final_error": float(np.linalg.norm(uav_final - result.uav_goal)),
        "uav_saturated_time": result.saturated_time,
        "diverged_vehicle": result.diverged_vehicle,
    }
