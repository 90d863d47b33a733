"""Random but valid scenarios for tests that must hold beyond the built-in ones."""

import math

import numpy as np

from airground.scenario import scenario_from_dict
from airground.swarm import random_poses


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
