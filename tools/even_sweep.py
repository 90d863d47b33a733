"""Exact even spacing across team sizes: one random team per size n = 3 .. 50 (tests/helpers.py's
random_scenario, seed 100 + n), the worst final errors over all of them.

    python tools/even_sweep.py
"""

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from airground import simulate  # noqa: E402
from airground.metrics import summary  # noqa: E402
from helpers import random_scenario  # noqa: E402


def main():
    worst = {"neighbour %": 0.0, "radius mm": 0.0, "heading deg": 0.0}
    slowest = 0.0
    statuses = []
    for n in range(3, 51):
        sc = random_scenario(n, 100 + n).replace(**{"log.ugv_rate_hz": 1.0, "log.uav_rate_hz": 1.0})
        r = simulate(sc)
        s = summary(r)
        statuses.append(s["status"])
        d = np.hypot(*(r.final_poses[:, :2] - np.array(sc.target.position)).T)
        worst["neighbour %"] = max(worst["neighbour %"], s["max_neighbour_error_pct"])
        worst["radius mm"] = max(worst["radius mm"], 1000 * float(np.abs(d - sc.formation.d_targ).max()))
        worst["heading deg"] = max(worst["heading deg"], s["max_heading_error_deg"])
        slowest = max(slowest, r.t_formation or math.inf)
    done = statuses.count("done")
    print(f"{done}/{len(statuses)} done; worst: " + ", ".join(f"{k} {v:.3f}" for k, v in worst.items())
          + f"; slowest formation {slowest:.1f} s")


if __name__ == "__main__":
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()  # (no options: --help says so)
    main()
