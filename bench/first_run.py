"""The first run after a fresh install: `airground run SCENARIO --no-figures` with an empty kernel cache.

Right after `pip install`, numba has compiled nothing: the first run compiles what it calls, then every
later run loads it from the cache (~/.cache/airground, moved here to a temporary folder per round by
AIRGROUND_CACHE_DIR). A run compiles only its own way to decide (sim.engine.decide_path): a small team on
clean links never compiles the parallel loops nor the per-link inboxes. Each round times, from the shell,
the cold run and then the same command warm; the table has the medians, and the load average, since the
machine may be shared. Writes bench/results_first_run.json (git-ignored).

How to run (from the repository root; about a minute per round on a quiet 2-core machine):
    python bench/first_run.py
    python bench/first_run.py --scenario lossy-links --rounds 1
"""

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from common import load_average, machine, version  # noqa: E402

GOAL_S = 20.0  # issue 17: the first `airground run paper-3 --no-figures` after installing


def timed_run(scenario: str, cache: Path, out: Path) -> float:
    """Wall seconds of `airground run scenario --no-figures` from the shell, with its kernel cache in cache."""
    env = {**os.environ, "AIRGROUND_CACHE_DIR": str(cache)}
    env.pop("NUMBA_CACHE_DIR", None)
    script = Path(sys.executable).parent / "airground"  # the command the install put beside this interpreter
    cmd = [str(script) if script.exists() else (shutil.which("airground") or "airground"), "run", scenario,
           "--no-figures", "--quiet", "--force", "--out", str(out)]
    t = time.perf_counter()
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    seconds = time.perf_counter() - t
    if done.returncode != 0:
        sys.exit(f"first_run.py: `airground {' '.join(cmd[1:])}` failed: "
                 f"{(done.stderr.strip() or done.stdout.strip() or 'no output').splitlines()[-1]}")
    return seconds


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split("\n", 2)[2])
    p.add_argument("--scenario", default="paper-3", help="built-in name or scenario file (default paper-3)")
    p.add_argument("--rounds", type=int, default=3, help="cold runs, each in an empty cache (default 3)")
    p.add_argument("--out", type=Path, default=HERE / "results_first_run.json", help="JSON results")
    args = p.parse_args(argv)
    if args.rounds < 1:
        p.error("--rounds must be at least 1")
    rows = []
    for r in range(args.rounds):
        with tempfile.TemporaryDirectory() as tmp:
            load = load_average()
            cold = timed_run(args.scenario, Path(tmp) / "cache", Path(tmp) / "run")
            warm = timed_run(args.scenario, Path(tmp) / "cache", Path(tmp) / "run")
            rows.append({"cold_s": cold, "warm_s": warm, "load_before": load})
            print(f"round {r + 1}/{args.rounds}: first run {cold:.1f} s, the next {warm:.2f} s (load {load:.2f})",
                  flush=True)
    cold = statistics.median(x["cold_s"] for x in rows)
    warm = statistics.median(x["warm_s"] for x in rows)
    print(f"airground run {args.scenario} --no-figures: first run after installing {cold:.1f} s (median of "
          f"{len(rows)}; goal {GOAL_S:.0f} s for paper-3: {'met' if cold <= GOAL_S else 'missed'}), then {warm:.2f} s")
    args.out.write_text(json.dumps({"scenario": args.scenario, "machine": machine(),
                                    "versions": {d: version(d) for d in ("airground", "numba", "numpy")},
                                    "rounds": rows, "median_cold_s": cold, "median_warm_s": warm}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
