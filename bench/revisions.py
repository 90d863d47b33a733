"""The same workloads on two revisions of airground, interleaved: is a change slower than what it replaced?

For a refactor that must not cost speed. Each workload is `simulate()` of the swarm scenario with N UGVs
(airground.swarm.swarm_scenario) and of paper-3; each side runs in its own process from its own source
tree (a git worktree of the revision, made in a temporary folder), A B A B, and reports the CPU time a run
takes (process CPU time, every thread: on a shared machine it moves much less with the others' load than
wall time). The table has the medians and their ratio; below 1.0 the new side is slower.

How to run (from the repository root):
    python bench/revisions.py e74a861               # that revision against the working tree
    python bench/revisions.py e74a861 HEAD --ns 10,100,1000 --rounds 5
"""

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# One measurement, in a fresh process: warm the kernels, then the CPU time of `reps` runs.
WORKLOAD = """
import json, sys, time
from airground import simulate
from airground.scenario import load_scenario
from airground.swarm import swarm_scenario
name, duration, reps = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
sc = load_scenario(name) if not name.isdigit() else swarm_scenario(int(name))
sc = sc.replace(duration=duration)
simulate(sc.replace(duration=1.0))
times = []
for _ in range(reps):
    t = time.process_time()
    r = simulate(sc)
    times.append(time.process_time() - t)
print(json.dumps({"cpu_s": sorted(times)[len(times) // 2], "steps": round(r.t_end / sc.sim.ugv_dt)}))
"""


def measure(src: Path, name: str, duration: float, reps: int) -> dict:
    env = {"PYTHONPATH": str(src), "PATH": "/usr/bin:/bin"}
    out = subprocess.run([sys.executable, "-c", WORKLOAD, name, str(duration), str(reps)], env=env,
                         capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"revisions.py: the workload {name} failed on {src}: {out.stderr.strip().splitlines()[-1]}")
    return json.loads(out.stdout)


def worktree(rev: str, parent: Path) -> Path:
    """The source folder of rev: the working tree itself for 'WORKTREE', else a git worktree made here."""
    if rev == "WORKTREE":
        return ROOT / "src"
    path = parent / rev.replace("/", "_")
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(path), rev], check=True)
    return path / "src"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split("\n", 2)[2])
    p.add_argument("old", help="the revision to compare against (a commit, tag or branch)")
    p.add_argument("new", nargs="?", default="WORKTREE", help="the revision measured (default: the working tree)")
    p.add_argument("--ns", default="10,100,1000", help="team sizes of the swarm workload (default 10,100,1000)")
    p.add_argument("--rounds", type=int, default=3, help="A B rounds (default 3)")
    p.add_argument("--out", type=Path, default=ROOT / "bench" / "revisions.json", help="JSON results")
    args = p.parse_args(argv)
    ns = [s.strip() for s in args.ns.split(",") if s.strip()]
    if not all(s.isdigit() and int(s) >= 2 for s in ns):
        p.error("--ns takes whole numbers of at least 2 separated by commas, e.g. 10,100")
    # name, simulated seconds, runs per measurement: each measurement takes about a second of CPU.
    loads = [("paper-3", 60.0, 5)] + [(n, 100.0 if int(n) < 300 else 20.0, 5 if int(n) < 300 else 1) for n in ns]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        try:
            src = {side: worktree(rev, Path(tmp)) for side, rev in (("old", args.old), ("new", args.new))}
            for name, duration, reps in loads:
                rate = {"old": [], "new": []}
                for _ in range(args.rounds):
                    for side in ("old", "new"):
                        m = measure(src[side], name, duration, reps)
                        rate[side].append(m["steps"] / m["cpu_s"])
                old, new = statistics.median(rate["old"]), statistics.median(rate["new"])
                rows.append({"workload": name if not name.isdigit() else f"swarm N={name}", "old_steps_per_cpu_s": old,
                             "new_steps_per_cpu_s": new, "ratio": new / old})
                print(f"{rows[-1]['workload']:>14}: {old:12,.0f} -> {new:12,.0f} control steps per CPU second, "
                      f"x{new / old:.2f}", flush=True)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "prune"], check=False)
    args.out.write_text(json.dumps({"old": args.old, "new": args.new, "rounds": args.rounds, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
