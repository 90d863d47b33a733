"""Soak test: thousands of random teams, the invariants checked on each, failures kept as scenario files.

    python bench/soak.py                      # 10,000 cases on every CPU
    python bench/soak.py --cases 500 --workers 1 --out results/soak-small
    python bench/soak.py --faults             # 10,000 cases with faulty links, failures and obstacles

Each case is a team of 3 to 12 UGVs at random start poses and headings in a 24 x 20 m region around the
target (at least 0.8 m apart and 4.5 m from the target), drawn from the case's seed, run to the end.
A case passes when it ends `done` within its duration, no command exceeds the speed and turn-rate limits,
no state is NaN and no two UGVs come closer than 2 body radii. Prints the success rate, the worst minimum
separation and the failing seeds; writes OUT/soak.csv and OUT/failures/seed-<seed>.toml, a scenario file
that reproduces each failure with `airground run`. --set KEY=VALUE overrides a key of every case (an
experiment, e.g. a control rate of 10 Hz: docs/trust.md); a case that does not allow it fails as `refused`
(no run, no file). Exit code 1 when any case failed.

With --faults each case is harder (docs/design.md, "Failures"): 3 to 40 UGVs, links that lose up to 60 %
of the messages, with jitter and, in a third of the cases, a range limit; two UGVs that fail at random
times between 5 and 30 s; up to three round obstacles between the team and the target; and one of the
avoidance methods (region, region-nearest, orca, cbf). It passes on the same terms: `done`, no collision.
"""

import argparse
import csv
import math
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


AVOIDANCE = ("region", "region-nearest", "orca", "cbf")


def faults_case(seed: int):
    """The scenario of one soak case with faults (module docstring)."""
    from airground.scenario import scenario_from_dict
    from airground.swarm import random_poses

    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 41))
    d_targ = max(2.0, 0.35 * n)
    half = 12.0 + 0.3 * n
    poses = random_poses(rng, n, [-half, -half], [half, half], 0.8, keep_out=([0.0, 0.0], d_targ + 2.5))
    obstacles = []
    for _ in range(int(rng.integers(0, 4))):
        # A disc between the circle and the starts, away from every start.
        for _ in range(100):
            r = float(rng.uniform(0.3, 1.0))
            bearing = rng.uniform(-np.pi, np.pi)
            dist = rng.uniform(d_targ + 1.5 + r, half)
            c = np.array([dist * np.cos(bearing), dist * np.sin(bearing)])
            if np.min(np.hypot(*(poses[:, :2] - c).T)) > r + 1.0 and all(
                    np.hypot(*(c - np.array(o["center"]))) > r + o["radius"] + 1.0 for o in obstacles):
                obstacles.append({"center": c.tolist(), "radius": r})
                break
    network = {"loss": float(rng.uniform(0.0, 0.6)), "jitter_s": float(rng.uniform(0.0, 0.2))}
    if rng.random() < 1 / 3:
        network["ugv_range"] = float(rng.uniform(2.5, 4.0) * d_targ)
    failed = rng.choice(n, size=2, replace=False)  # n >= 3: one survives at least
    return scenario_from_dict({
        "name": f"soak-faults-{seed}", "seed": seed, "duration": 600.0,
        "target": {"position": [0.0, 0.0]},
        "formation": {"d_targ": d_targ},
        "avoidance": {"method": AVOIDANCE[int(rng.integers(0, len(AVOIDANCE)))]},
        "ugv": {"poses": poses.tolist()},
        "uav": {"position": [-half, -half + 1.0, 3.0]},
        "network": network,
        "failures": [{"ugv": f"R{int(j) + 1}", "at": float(rng.uniform(5.0, 30.0))} for j in failed],
        "obstacles": obstacles,
    }, f"soak faults case {seed}")


def scenario_of(seed: int, faults: bool, overrides=()):
    """The scenario of one case, its keys overridden by overrides ((key, value) pairs, --set); raises
    ScenarioError when the case does not allow them."""
    sc = faults_case(seed) if faults else case(seed)
    return sc.replace(**dict(overrides)) if overrides else sc


REFUSED = "refused"  # the status of a case whose overrides it does not allow


def run_case(seed: int, faults: bool = False, overrides=()) -> dict:
    from airground import simulate
    from airground.scenario import ScenarioError

    try:
        sc = scenario_of(seed, faults, overrides)
    except ScenarioError as e:  # a failure of the experiment, not of the laws: said, with nothing to run
        print(f"seed {seed}: {e}", file=sys.stderr)
        return {"seed": seed, "n_ugv": scenario_of(seed, faults).n_ugv, "status": REFUSED, "t_end": 0.0,
                "min_separation": math.inf, "limits_held": True, "finite": True, "passed": False}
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
    ap.add_argument("--out", default=None, help="folder of the results (default results/soak, results/soak-faults)")
    ap.add_argument("--faults", action="store_true", help="faulty links, two failures, obstacles, every avoidance")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a scenario key of every case, e.g. sim.ugv_dt=0.1 (repeatable)")
    args = ap.parse_args(argv)
    from airground.scenario import ScenarioError, override_of

    try:
        overrides = tuple(override_of(text) for text in args.set)
    except ScenarioError as e:
        ap.error(str(e))
    args.out = args.out or ("results/soak-faults" if args.faults else "results/soak")
    out = Path(args.out)
    (out / "failures").mkdir(parents=True, exist_ok=True)
    seeds = range(args.first_seed, args.first_seed + args.cases)
    rows = []
    start = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        for k, row in enumerate(pool.map(run_case, seeds, [args.faults] * len(seeds), [overrides] * len(seeds),
                                         chunksize=20), 1):
            rows.append(row)
            if not row["passed"] and row["status"] != REFUSED:
                (out / "failures" / f"seed-{row['seed']}.toml").write_text(
                    tomli_w.dumps(scenario_of(row["seed"], args.faults, overrides).to_dict()))
            if k % 500 == 0 or k == len(seeds):
                print(f"{k}/{len(seeds)} cases, {sum(not r['passed'] for r in rows)} failed, "
                      f"{time.perf_counter() - start:.0f} s", file=sys.stderr)
    with open(out / "soak.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    failed = [r for r in rows if not r["passed"]]
    ran = [r for r in rows if r["status"] != REFUSED]
    print(f"{len(rows) - len(failed)}/{len(rows)} cases passed ({100 * (1 - len(failed) / len(rows)):.2f} %)")
    if ran:
        worst = min(ran, key=lambda r: r["min_separation"])
        print(f"worst minimum separation {worst['min_separation']:.3f} m (seed {worst['seed']}, "
              f"{worst['n_ugv']} UGVs; contact at 0.4 m)")
    print("failing seeds: " + (", ".join(f"{r['seed']} ({r['status']})" for r in failed[:50]) or "none"))
    if len(failed) > len(rows) - len(ran):  # (a refused case has no scenario to run)
        print(f"each run that failed reproduces with: airground run {out / 'failures'}/seed-<seed>.toml")
    if len(ran) < len(rows):
        print(f"{len(rows) - len(ran)} cases do not allow the --set overrides (status {REFUSED}): no run, no file")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
