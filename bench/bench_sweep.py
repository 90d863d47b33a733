"""Benchmark: throughput of airground.sweep on 1,000 paper-3 runs, against one process in a loop.

What is measured
----------------
* baseline: ``airground.sweep.run_one`` called in a loop in this process on the first --baseline tasks of
  the sweep (after one untimed warm-up run that loads or compiles the kernels): runs per second of one
  core with no engine at all.
* sweep: ``run_sweep`` of the whole sweep -- paper-3 with network.uav_delay_s in 10 values x
  coordination.k_lin in 5 values x 20 seeds = 1,000 runs -- on local processes (default: one per core)
  or, with --dask, on a LocalCluster of as many single-threaded worker processes. No figure is drawn.
  The time includes starting the workers and writing runs.partial.jsonl and runs.csv into a fresh
  temporary folder, so nothing is resumed.

Printed: runs/s of each, total time of the sweep and the ratio sweep / baseline (ideally the number of
workers). Results also go to ``bench/results_sweep.json``. Target on the 2-core machine: under 2 minutes.

How to run (from the repository root)
-------------------------------------
    python bench/bench_sweep.py                  # about 1 minute on a 2-core machine
    python bench/bench_sweep.py --dask           # the same on a Dask LocalCluster (pip install -e '.[dask]')
"""

import argparse
import csv
import json
import os
import platform
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

from airground.sweep import load_sweep, run_one, run_sweep

RESULTS = Path(__file__).resolve().parent / "results_sweep.json"
SWEEP = """
name = "bench"
base = "paper-3"
seeds = 20
[axes]
"network.uav_delay_s" = [0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.25]
"coordination.k_lin" = [0.3, 0.4, 0.5, 0.6, 0.7]
"""


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--workers", type=int, default=os.cpu_count(), help="worker processes (default: cores)")
    p.add_argument("--dask", action="store_true", help="run on a Dask LocalCluster instead of local processes")
    p.add_argument("--baseline", type=int, default=50, help="runs in the one-process baseline (default 50)")
    p.add_argument("--out", type=Path, default=RESULTS, help=f"JSON output (default {RESULTS})")
    args = p.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.toml"
        path.write_text(SWEEP)
        sw = load_sweep(path)
        n = len(sw.tasks)

        run_one(sw.tasks[0])  # warm-up: kernels loaded or compiled in this process
        t0 = time.perf_counter()
        for task in sw.tasks[:args.baseline]:
            run_one(task)
        baseline = args.baseline / (time.perf_counter() - t0)

        t0 = time.perf_counter()
        if args.dask:
            try:
                from dask.distributed import LocalCluster
            except ImportError:
                sys.exit("bench_sweep: --dask needs Dask; pip install -e '.[dask]'")
            with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                              dashboard_address=None) as cluster:
                start = time.perf_counter()  # the cluster is up; its start-up is reported apart
                out = run_sweep(sw, Path(tmp) / "out", scheduler=cluster.scheduler_address, progress=False,
                                plot=False)
                engine_start = start - t0
                total = time.perf_counter() - start
        else:
            out = run_sweep(sw, Path(tmp) / "out", workers=args.workers, progress=False, plot=False)
            engine_start = 0.0
            total = time.perf_counter() - t0
        with open(out / "runs.csv", newline="") as f:
            statuses = dict(Counter(r["status"] for r in csv.DictReader(f)))

    engine = "dask LocalCluster" if args.dask else "local processes"
    rate = n / total
    print(f"baseline, one process in a loop: {baseline:6.2f} runs/s ({args.baseline} runs)")
    print(f"sweep, {engine} x {args.workers}: {rate:6.2f} runs/s, {n} runs in {total:.1f} s"
          + (f" (cluster start-up {engine_start:.1f} s apart)" if args.dask else ""))
    print(f"ratio sweep / baseline: {rate / baseline:.2f} (workers: {args.workers}); statuses: {statuses}")
    args.out.write_text(json.dumps({
        "engine": engine, "workers": args.workers, "runs": n, "total_s": total, "runs_per_s": rate,
        "baseline_runs_per_s": baseline, "ratio": rate / baseline, "cluster_start_s": engine_start,
        "statuses": statuses, "cpu_count": os.cpu_count(), "python": platform.python_version(),
    }, indent=2) + "\n")


if __name__ == "__main__":
    main()
