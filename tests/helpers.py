"""Random but valid scenarios for tests that must hold beyond the built-in ones."""

import importlib
import math
import sys
from pathlib import Path

import numpy as np

from airground.scenario import scenario_from_dict
from airground.swarm import random_poses
from airground.uav.path import target_at


def random_scenario(n: int, seed: int, slow_links: bool = False):
    """n UGVs at random poses in a 24 x 20 m region around a random target, a random UAV start, a random
    circle radius and body radius; slow_links makes the network slower and later."""
    rng = np.random.default_rng(seed)
    target = rng.uniform(-20, 20, size=2)
    radius = float(rng.uniform(0.1, 0.3))
    d_targ = float(max(rng.uniform(1.5, 4.0), 1.3 * (2 * radius + 0.5) / (2 * math.sin(math.pi / n))))
    poses = random_poses(rng, n, target - [12, 10], target + [12, 10], 1.0, keep_out=(target, d_targ + 1.0)).tolist()
    d = {
        "name": f"random-{n}-{seed}", "seed": seed,
        "ugv": {"poses": poses, "radius": radius},
        "target": {"position": [float(v) for v in target]},
        "formation": {"d_targ": d_targ, "d_relax": d_targ + 1.0},
        "uav": {"position": [float(target[0] + rng.uniform(-15, 15)), float(target[1] + rng.uniform(-15, 15)),
                             float(rng.uniform(1.0, 6.0))],
                "altitude": float(rng.uniform(2.0, 8.0))},
    }
    if slow_links:
        d["network"] = {"uav_rate_hz": 0.5, "uav_delay_s": 1.5, "ugv_delay_s": 0.3}
    return scenario_from_dict(d, f"random scenario n={n} seed={seed}")


def final_formation(result, alive=None):
    """Largest neighbour error (%) against the even polygon of the UGVs in alive, radius error (m) and
    heading error (deg), computed here from the final poses and the true target."""
    sc = result.scenario
    p = result.final_poses if alive is None else result.final_poses[alive]
    target = np.array(target_at(result.t_end, sc.target.path(sc.duration))[:2])
    rel = p[:, :2] - target
    th = np.sort(np.arctan2(rel[:, 1], rel[:, 0]))
    m = len(p)
    gaps = np.diff(np.r_[th, th[0] + 2 * np.pi])
    chord = 2 * sc.formation.d_targ * np.sin(gaps / 2)
    even = 2 * sc.formation.d_targ * math.sin(math.pi / m)
    radius = np.abs(np.hypot(rel[:, 0], rel[:, 1]) - sc.formation.d_targ)
    facing = np.arctan2(-rel[:, 1], -rel[:, 0])
    heading = np.degrees(np.abs(np.angle(np.exp(1j * (facing - p[:, 2])))))
    return 100 * np.abs(chord - even).max() / even, radius.max(), heading.max()


def paper_sweep_team(n: int, seed: int, spacing: str = "paper", duration: float = 600.0):
    """A random team as a researcher would try the paper's law on one (tools/paper_sweep.py):
    target (0, 0); n UGVs at random positions in the 24 x 20 m rectangle around it, at least 0.8 m apart and
    at least 2 m outside the circle, random headings; d_targ = max(2, 0.9 n / pi); the UAV starts hovering
    at (-12, -9, 3) like the paper's; every other key at its default; logs at 1 Hz."""
    rng = np.random.default_rng(seed)
    d_targ = max(2.0, 0.9 * n / math.pi)
    poses = random_poses(rng, n, [-12, -10], [12, 10], 0.8, keep_out=([0.0, 0.0], d_targ + 2.0))
    return scenario_from_dict({
        "name": f"paper-sweep-{n}-{seed}", "seed": seed, "duration": duration,
        "target": {"position": [0.0, 0.0]},
        "formation": {"d_targ": d_targ, "spacing": spacing},
        "ugv": {"poses": poses.tolist()},
        "uav": {"position": [-12.0, -9.0, 3.0]},
        "log": {"ugv_rate_hz": 1.0, "uav_rate_hz": 1.0},
    }, f"paper sweep team n={n} seed={seed}")


def alive(pid: int) -> bool:
    """Whether process pid is running (Linux /proc): false once it has ended, a zombie included."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def wait_for_cpu(pid: int, seconds: float, timeout: float = 300.0) -> None:
    """Wait until process pid has used this much CPU time (Linux /proc): past its imports and the loading of
    the compiled kernels, however loaded the machine is."""
    import os
    import time

    tick = os.sysconf("SC_CLK_TCK")
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        if (int(fields[11]) + int(fields[12])) / tick >= seconds:
            return
        time.sleep(0.1)
    raise TimeoutError(f"process {pid} did not use {seconds} s of CPU within {timeout} s")


def repo_module(folder: str, name: str):
    """Module name of the repository's tools/ or bench/ folder (scripts beside the package, not in it),
    imported from that folder."""
    path = str(Path(__file__).resolve().parents[1] / folder)
    sys.path.insert(0, path)
    try:
        return importlib.import_module(name)
    finally:
        sys.path.remove(path)


def slow_scenario(base: str = "paper-3", **changes):
    """A run that lasts: about 45 s of CPU for paper-3 (900 s simulated, the UAV at 10 us, never quite on
    target, so that no UGV parks and the team never stalls). Tests that stop a run part-way start this one;
    at 300 s simulated it took 15 s of CPU on 2026-12-20, and each faster engine step eats into a test's
    margin before its signal, hence the length."""
    from airground import load_scenario

    return load_scenario(base).replace(**{
        "sim.uav_dt": 1e-5, "parking.paper_rule": "neighbours", "parking.neigh_tol": 1e-9, "parking.gap_tol": 1e-12,
        "uav.on_target_tol": 1e-9, "duration": 900.0, "name": "slow", **changes})
