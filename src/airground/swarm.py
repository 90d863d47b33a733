"""Teams made up for experiments: random start poses (sweeps, soak runs, property tests) and large teams
started in a band outside a circle sized for them (the built-in swarm-N scenarios, the scaling runs)."""

import math

import numpy as np

from .geometry import chord
from .scenario import Scenario, scenario_from_dict


def random_poses(rng: np.random.Generator, n: int, lo, hi, gap: float, keep_out=None, allowed=None,
                 tries_per_ugv: int = 100) -> np.ndarray:
    """Start poses (n, 3) [x, y, psi]: positions uniform in the rectangle lo..hi (x, y), at least gap
    apart, with keep_out = (centre, radius) outside that disc and with allowed (a function of a position
    (x, y) -> bool) only where it is true (rejection sampling: a refused draw is spent like a refused
    gap); then headings uniform in [-pi, pi). Raises ValueError if they do not fit in tries_per_ugv n
    draws, at once when no placement could hold them (most_apart)."""
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    cannot = (f"cannot place {n} UGVs {gap:g} m apart in the start rectangle x in [{lo[0]:g}, {hi[0]:g}], y in "
              f"[{lo[1]:g}, {hi[1]:g}] m")
    if gap > 0 and n > most_apart(*(hi - lo), gap):
        raise ValueError(f"{cannot} (at most {most_apart(*(hi - lo), gap)} fit there)")
    placed = np.empty((n, 2))
    count = 0
    cells: dict[tuple[int, int], list[int]] = {}  # the placed, by square cells of side gap
    for _ in range(tries_per_ugv * n):
        p = rng.uniform(lo, hi)
        if keep_out is not None and np.hypot(*(p - np.asarray(keep_out[0]))) < keep_out[1]:
            continue
        if allowed is not None and not allowed(p):
            continue
        cell = (math.floor((p[0] - lo[0]) / gap), math.floor((p[1] - lo[1]) / gap)) if gap > 0 else (0, 0)
        if gap > 0:  # every placed position closer than gap lies within two cells (one would do, but for rounding)
            near = [j for dx in range(-2, 3) for dy in range(-2, 3)
                    for j in cells.get((cell[0] + dx, cell[1] + dy), ())]
            if not np.all(np.hypot(*(placed[near] - p).T) >= gap):
                continue
        placed[count] = p
        cells.setdefault(cell, []).append(count)
        count += 1
        if count == n:
            break
    else:
        raise ValueError(cannot)
    return np.column_stack([placed, rng.uniform(-math.pi, math.pi, size=n)])


def most_apart(width: float, height: float, gap: float) -> int:
    """An upper bound on how many points at least gap apart a width x height rectangle holds (Oler's
    inequality for a convex region of area A and perimeter P: 2 A / (sqrt(3) gap^2) + P / (2 gap) + 1)."""
    return math.floor(2 * width * height / (math.sqrt(3) * gap ** 2) + (width + height) / gap + 1)


def swarm_scenario(n: int, seed: int = 0, d_neigh: float = 1.5, band: tuple[float, float] = (5.0, 15.0),
                   duration: float = 600.0) -> Scenario:
    """n UGVs in a band band[0]..band[1] m outside a circle of neighbour distance d_neigh around the
    target (0, 0), bearings evenly spread with jitter, random headings, reproducible from seed."""
    if n < 2:
        raise ValueError(f"a swarm needs at least 2 UGVs, got {n}")
    rng = np.random.default_rng(seed)
    d_targ = d_neigh / chord(1.0, n)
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
