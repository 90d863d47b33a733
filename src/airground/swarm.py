"""Large teams: n UGVs started in a band outside a circle sized for them (the built-in swarm-N scenarios,
and the benchmarks' scaling runs)."""

import math

import numpy as np

from .scenario import Scenario, scenario_from_dict


def swarm_scenario(n: int, seed: int = 0, d_neigh: float = 1.5, band: tuple[float, float] = (5.0, 15.0),
                   duration: float = 600.0) -> Scenario:
    """n UGVs in a band band[0]..band[1] m outside a circle of neighbour distance d_neigh around the
    target (0, 0), bearings evenly spread with jitter, random headings, reproducible from seed."""
    if n < 2:
        raise ValueError(f"a swarm needs at least 2 UGVs, got {n}")
    rng = np.random.default_rng(seed)
    d_targ = d_neigh / (2.0 * math.sin(math.pi / n))
    bearing = 2 * np.pi * (np.arange(n) + rng.uniform(-0.3, 0.3, n)) / n
    radius = d_targ + rng.uniform(*band, n)
    poses = np.column_stack([radius * np.cos(bearing), radius * np.sin(bearing), rng.uniform(-np.pi, np.pi, n)])
    return scenario_from_dict({
        "name": f"swarm-{n}", "seed": seed, "duration": duration,
        "description": f"{n} UGVs in a band outside a circle of radius {d_targ:.1f} m, spaced {d_neigh} m apart.",
        "target": {"position": [0.0, 0.0]},
        "formation": {"d_targ": d_targ, "d_relax": d_targ + 1.0},
        "ugv": {"poses": poses.tolist()},
        "uav": {"position": [-12.0, -9.0, 3.0]},
        "log": {"ugv_rate_hz": 1.0, "uav_rate_hz": 10.0},
    }, f"swarm of {n}")
