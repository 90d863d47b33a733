"""The paper's law (formation.spacing = "paper") on random teams: how many end `done`, and at what
neighbour error, per team size.

    python tools/paper_sweep.py                       # 10 teams per size 3..10, 2 processes
    python tools/paper_sweep.py --per-size 20 --spacing even --workers 1
    python tools/paper_sweep.py --sizes 5 7 --per-size 4 --runs   # one line per run, for diagnosis

Team k of size n: seed 1000 n + k (+ --first-seed), drawn by tests/helpers.py paper_sweep_team: target
(0, 0); n UGVs at random positions in the 24 x 20 m rectangle around it, at least 0.8 m apart and at least
2 m outside the circle, random headings; d_targ = max(2, 0.9 n / pi); the UAV starts hovering at
(-12, -9, 3) like the paper's; every other key at its default (so avoidance is the default
"region-nearest"); 600 s at most. Reproducible: the same arguments print the same table. Median and worst
are over the runs that ended done (over all runs in parentheses when some did not).
"""

import argparse
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from helpers import paper_sweep_team  # noqa: E402


def team(n: int, seed: int, spacing: str = "paper", duration: float = 600.0, overrides=()):
    """The random team of size n drawn from seed (tests/helpers.py paper_sweep_team), keys overridden."""
    sc = paper_sweep_team(n, seed, spacing, duration)
    return sc.replace(**dict(overrides)) if overrides else sc


def run_one(args) -> dict:
    n, seed, spacing, duration, overrides = args
    from airground import simulate
    from airground.brain.records import PHASE_NAMES
    from airground.metrics import summary

    start = time.perf_counter()
    r = simulate(team(n, seed, spacing, duration, overrides))
    s = summary(r)
    return {"n": n, "seed": seed, "status": s["status"], "t_end": s["t_end"],
            "max_pct": s["max_neighbour_error_pct"], "mean_pct": s["mean_neighbour_error_pct"],
            "radius_pct": s["max_distance_error_pct"], "collisions": s["collisions"],
            "min_sep": s["min_separation"], "phases": "".join(PHASE_NAMES[int(p)][0] for p in r.ugv_phase[-1]),
            "wall_s": time.perf_counter() - start}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-size", type=int, default=10, help="teams per size")
    ap.add_argument("--sizes", type=int, nargs="+", default=list(range(3, 11)))
    ap.add_argument("--first-seed", type=int, default=0, help="added to every team's seed")
    ap.add_argument("--spacing", default="paper", choices=("paper", "even"))
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a scenario key for every team, a TOML value as in bench/soak.py, e.g. "
                         "parking.neigh_tol=0.1 or 'parking.fallback=\"restore-second-neighbour\"' (experiments)")
    ap.add_argument("--runs", action="store_true", help="also print one line per run")
    args = ap.parse_args(argv)
    from airground.scenario import ScenarioError, override_of

    try:
        overrides = tuple(override_of(text) for text in args.set)
    except ScenarioError as e:
        ap.error(str(e))
    jobs = [(n, 1000 * n + k + args.first_seed, args.spacing, args.duration, overrides)
            for n in args.sizes for k in range(args.per_size)]
    start = time.perf_counter()
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as pool:
            rows = list(pool.map(run_one, jobs))
    else:
        rows = [run_one(j) for j in jobs]
    wall = time.perf_counter() - start
    if args.runs:
        for r in rows:
            print(f"n={r['n']:2d} seed={r['seed']:6d} {r['status']:8s} t={r['t_end']:6.1f} max={r['max_pct']:6.2f} % "
                  f"mean={r['mean_pct']:5.2f} % radius={r['radius_pct']:.3f} % phases={r['phases']} "
                  f"min_sep={r['min_sep']:.2f} {r['wall_s']:.1f} s")
    print(f"spacing = {args.spacing!r}, {args.per_size} random teams per size"
          + (f", overrides {dict(overrides)}" if overrides else ""))
    print()
    sizes = args.sizes
    print("| UGVs | " + " | ".join(map(str, sizes)) + " | all |")
    print("| --- " * (len(sizes) + 2) + "|")

    def cells(f):
        return [f([r for r in rows if r["n"] == n]) for n in sizes] + [f(rows)]

    def done(rs):
        return [r for r in rs if r["status"] == "done"]

    def stat(rs, g):
        d = [r["max_pct"] for r in done(rs)]
        a = [r["max_pct"] for r in rs]
        out = f"{g(d):.2f}" if d else "-"
        return out if len(d) == len(a) else out + f" ({g(a):.2f})"

    print("| ended `done` | " + " | ".join(cells(lambda rs: f"{len(done(rs))}/{len(rs)}")) + " |")
    print("| median max neighbour error, % | " + " | ".join(cells(lambda rs: stat(rs, statistics.median))) + " |")
    print("| worst max neighbour error, % | " + " | ".join(cells(lambda rs: stat(rs, max))) + " |")
    print("| median time to done, s | " + " | ".join(
        cells(lambda rs: f"{statistics.median([r['t_end'] for r in done(rs)]):.0f}" if done(rs) else "-")) + " |")
    print("| collisions | " + " | ".join(cells(lambda rs: str(sum(r["collisions"] for r in rs)))) + " |")
    print()
    print(f"{len(rows)} runs in {wall:.0f} s wall on {args.workers} process(es), "
          f"{statistics.mean(r['wall_s'] for r in rows):.1f} s per run on average; "
          f"min separation {min(r['min_sep'] for r in rows):.2f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
