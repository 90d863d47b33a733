"""Soak test: thousands of random teams, the invariants checked on each, failures kept as scenario files.

    python bench/soak.py                      # 10,000 cases on every CPU
    python bench/soak.py --cases 500 --workers 1 --out results/soak-small

Each case is a team of 3 to 12 UGVs at random start poses and headings in a 24 x 20 m region around the
target (at least 0.8 m apart and 4.5 m from the target), drawn from the case's seed, run to the end.
A case passes when it ends `done` within its duration, no command exceeds the speed and turn-rate limits,
no state is NaN and no two UGVs come closer than 2 body radii. Prints the success rate, the worst minimum
separation and the failing seeds; writes OUT/soak.csv and OUT/failures/seed-<seed>.toml, a scenario file
that reproduces each failure with `airground run`.
"""

import argparse
import csv
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import tomli_w


def case(seed: int):
    """The scenario of one soak case."""
    from airground.scenario import scenario_from_dict
    from airground.swarm import random_poses

    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 13))
    poses = random_poses(rng, n, [-12, -10], [12, 10], 0.8, keep_out=([0.0, 0.0], 4.5))
    return scenario_from_dict({
        "name": f"soak-{seed}", "seed": seed, "duration": 300.0,
        "target": {"position": [0.0, 0.0]},
        "formation": {"d_targ": max(2.0, 0.35 * n)},
        "ugv": {"poses": poses.tolist()},
        "uav": {"position": [-12.0, -9.0, 3.0]},
        "log": {"ugv_rate_hz": 100.0},
    }, f"soak case {seed}")


def run_case(seed: int) -> dict:
    from airground import simulate

    sc = case(seed)
    r = simulate(sc)
    finite = bool(np.all(np.isfinite(r.ugv_pose)) and np.all(np.isfinite(r.uav_x)))
    within = bool(np.max(np.abs(r.ugv_u[:, :, 0])) <= sc.ugv.v_max + 1e-12
                  and np.max(np.abs(r.ugv_u[:, :, 1])) <= sc.ugv.w_max + 1e-12)
    apart = r.min_separation > 2 * sc.ugv.radius
    ok = r.status.label == "done" and finite and within and apart
    return {"seed": seed, "n_ugv": sc.n_ugv, "status": r.status.label, "t_end": r.t_end,
            "min_separation": r.min_separation, "limits_held": within, "finite": finite, "passed": ok}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=10_000)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--out", default="results/soak")
    args = ap.parse_args(argv)
    out = Path(args.out)
    (out / "failures").mkdir(parents=True, exist_ok=True)
    seeds = range(args.first_seed, args.first_seed + args.cases)
    rows = []
    start = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        for k, row in enumerate(pool.map(run_case, seeds, chunksize=20), 1):
            rows.append(row)
            if not row["passed"]:
                (out / "failures" / f"seed-{row['seed']}.toml").write_text(tomli_w.dumps(case(row["seed"]).to_dict()))
            if k % 500 == 0 or k == len(seeds):
                print(f"{k}/{len(seeds)} cases, {sum(not r['passed'] for r in rows)} failed, "
                      f"{time.perf_counter() - start:.0f} s", file=sys.stderr)
    with open(out / "soak.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    failed = [r for r in rows if not r["passed"]]
    worst = min(rows, key=lambda r: r["min_separation"])
    print(f"{len(rows) - len(failed)}/{len(rows)} cases passed ({100 * (1 - len(failed) / len(rows)):.2f} %)")
    print(f"worst minimum separation {worst['min_separation']:.3f} m (seed {worst['seed']}, "
          f"{worst['n_ugv']} UGVs; contact at 0.4 m)")
    print("failing seeds: " + (", ".join(f"{r['seed']} ({r['status']})" for r in failed[:50]) or "none"))
    if failed:
        print(f"each reproduces with: airground run {out / 'failures'}/seed-<seed>.toml")
    return 0


if __name__ == "__main__":
    sys.exit(main())
