"""Time to DONE / t_bound (metrics.t_bound, issue 16) of the even law on random teams of 3 to 50 UGVs
(tests/helpers.py's random_scenario, team k of K: n = 3 + k % 48, seed 5000 + k), and the figure of the
README comparing two laws.

    python tools/even_speed.py --teams 100 --out results/even-speed-new.csv
    python tools/even_speed.py --teams 500 --set tracking.k_psi=5 --out /tmp/k_psi5.csv  # a variant
    PYTHONPATH=/path/to/old/src python tools/even_speed.py --teams 100 --out results/even-speed-old.csv
    python tools/even_speed.py --plot results/even-speed-old.csv results/even-speed-new.csv --figure docs/even-speed.png

A run writes one row per team: n, seed, status, t_formation, t_uav_on_target and the formation errors,
the same whatever --workers (each team is a run of its own); the ratio is computed when plotting, by this
checkout's metrics.t_bound_of, so that an older source tree (without t_bound) can be measured the same way.
A run also prints how many teams ended done, how many above 1.5 t_bound, the median, the worst and the
largest formation errors. The figure also marks, for every team, the time no law can finish before, over
t_bound: the larger of t_bound and metrics.t_reach_of (the longest straight way to a slot of the best even
polygon, at v_max); the plot prints how far above that the new law finished. --set overrides a scenario key
of every team (an experiment; the ratios are then those of the overridden teams).
"""

import argparse
import csv
import math
import multiprocessing
import os
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from contextlib import nullcontext
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def team(k: int, overrides=()):
    """Team k of the random teams, its scenario keys overridden by overrides ((key, value) pairs)."""
    from helpers import random_scenario

    n = 3 + k % 48
    sc = random_scenario(n, 5000 + k).replace(**{"log.ugv_rate_hz": 1.0, "log.uav_rate_hz": 1.0})
    return sc.replace(**dict(overrides)) if overrides else sc


def run_one(job) -> dict:
    """The row of team k (job = (k, overrides))."""
    from airground import simulate
    from helpers import final_formation

    k, overrides = job
    sc = team(k, overrides)
    r = simulate(sc)
    neighbour, radius, heading = final_formation(r)
    return {"k": k, "n": sc.n_ugv, "seed": sc.seed, "status": r.status.label,
            "t_formation": "" if r.t_formation is None else r.t_formation,
            "t_uav_on_target": "" if r.t_on_target is None else r.t_on_target,
            "neighbour_pct": neighbour, "radius_m": radius, "heading_deg": heading, "collisions": r.collisions}


def run(teams: int, out: Path, workers: int = 1, overrides=()) -> None:
    jobs = [(k, overrides) for k in range(teams)]
    rows = []
    # Spawned, not forked: a process that has run the parallel kernels must not fork (their thread pool).
    spawn = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=spawn) if workers > 1 else nullcontext() as pool:
        for row in (pool.map(run_one, jobs, chunksize=4) if pool else map(run_one, jobs)):
            rows.append(row)
            print(f"{len(rows)}/{teams}: n={row['n']} {row['status']} t={row['t_formation']}", file=sys.stderr)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    rs = [r for _, r in ratios(out, overrides)]
    finite = sorted(r for r in rs if math.isfinite(r)) or [math.nan]
    print(f"{out}: {sum(map(math.isfinite, rs))}/{len(rs)} done, {sum(r > 1.5 for r in rs)} above 1.5 t_bound, "
          f"median {statistics.median(finite):.4f}, worst {max(finite):.3f}, {sum(r['collisions'] for r in rows)} "
          f"collisions; largest errors: neighbour {max(r['neighbour_pct'] for r in rows):.3f} %, distance to T "
          f"{max(r['radius_m'] for r in rows) * 1000:.2f} mm, heading {max(r['heading_deg'] for r in rows):.3f} deg"
          + (f" (overrides {dict(overrides)})" if overrides else ""))


def _teams(path: Path, overrides=()):
    """(row, scenario, t_bound) of every team of a run's CSV (t_bound None when the UAV never came on target)."""
    from airground.metrics import t_bound_of

    for row in csv.DictReader(open(path)):
        sc = team(int(row["k"]), overrides)
        yield row, sc, t_bound_of(sc, float(row["t_uav_on_target"]) if row["t_uav_on_target"] else None)


def ratios(path: Path, overrides=()) -> list[tuple[int, float]]:
    """(n, t_formation / t_bound) of every team of a run's CSV, inf when it did not end done."""
    out = []
    for row, _, bound in _teams(path, overrides):
        done = row["status"] == "done" and row["t_formation"] and bound
        out.append((int(row["n"]), float(row["t_formation"]) / bound if done else math.inf))
    return out


def lower_bounds(path: Path) -> list[tuple[int, float, float]]:
    """(n, max(t_bound, t_reach) / t_bound, t_formation / max(t_bound, t_reach)) of every team of a run's
    CSV: how far above t_bound no law can finish (metrics.t_reach_of counts the way along the circle to a
    free slot, which t_bound does not), and how far the law finished above that."""
    from airground.metrics import t_reach_of

    out = []
    for row, sc, bound in _teams(path):
        if not bound:
            continue
        low = max(bound, t_reach_of(sc))
        done = row["status"] == "done" and row["t_formation"]
        out.append((int(row["n"]), low / bound, float(row["t_formation"]) / low if done else math.inf))
    return out


# What the README's figure compares: the law before and after its last change (--labels to name others).
LABELS = ("before (the shuttle along the slot's line backs away first)", "after (its way by the shorter turn)")


def plot(old: Path, new: Path, figure: Path, labels=LABELS) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    top = 1.0
    for path, label, marker in ((old, labels[0], "x"), (new, labels[1], "o")):
        rs = ratios(path)
        finite = [r for _, r in rs if math.isfinite(r)]
        median = statistics.median(finite)  # (as the run prints it; the upper middle value was taken here)
        top = max(top, max(finite))
        ax.scatter([n for n, r in rs if math.isfinite(r)], finite, s=14, marker=marker,
                   label=f"{label}: median {median:.2f}, worst {max(finite):.2f}, {len(finite)}/{len(rs)} done")
        print(f"{path}: {len(finite)}/{len(rs)} done, median {median:.4f}, "
              f"worst {max(finite):.2f}")
    low = lower_bounds(new)
    above = sum(r > 1.5 for _, r, _ in low)
    top = max(top, max(r for _, r, _ in low))
    ax.scatter([n for n, _, _ in low], [r for _, r, _ in low], s=18, marker="_", color="black", lw=1.0, zorder=3,
               label=f"no law earlier: max(t_bound, t_reach) / t_bound; above 1.5 on {above} of {len(low)}")
    worst = max(x for _, _, x in low)
    print(f"{new}: no law could finish within 1.5 t_bound on {above}/{len(low)} teams; "
          f"t_formation / max(t_bound, t_reach): median {statistics.median(x for _, _, x in low):.2f}, "
          f"worst {worst:.2f}")
    ax.axhline(1.5, color="grey", lw=0.8, ls="--", label="issue 16's goal, 1.5")
    ax.set_xlabel("UGVs")
    ax.set_ylabel("time to DONE / t_bound")
    ax.set_ylim(0.9, 1.0 + 1.3 * (top - 1.0))  # room above the points for the legend, and below for the dashes at 1
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title("Even spacing on random teams (tools/even_speed.py)", fontsize=9)
    fig.tight_layout()
    fig.savefig(figure, dpi=120)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--teams", type=int, default=100)
    ap.add_argument("--out", type=Path, default=Path("results/even-speed.csv"))
    ap.add_argument("--plot", nargs=2, type=Path, metavar=("OLD", "NEW"))
    ap.add_argument("--figure", type=Path, default=Path(__file__).resolve().parents[1] / "docs" / "even-speed.png")
    ap.add_argument("--labels", nargs=2, metavar=("OLD", "NEW"), default=LABELS, help="legend of the two runs")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="processes (default 2)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a scenario key for every team, e.g. tracking.k_psi=5 (experiments)")
    args = ap.parse_args()
    if args.plot:
        plot(*args.plot, args.figure, args.labels)
    else:
        from airground.scenario import ScenarioError, override_of

        try:
            overrides = [override_of(text) for text in args.set]
            team(0, overrides)
        except ScenarioError as e:
            ap.error(str(e))
        run(args.teams, args.out, args.workers, tuple(overrides))
    return 0


if __name__ == "__main__":
    sys.exit(main())
