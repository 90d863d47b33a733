"""The same workloads on two revisions of airground, interleaved: is a change slower than what it replaced?

For a refactor that must not cost speed. Each workload is `simulate()` of the swarm scenario with N UGVs
(airground.swarm.swarm_scenario) and of paper-3; each side runs in its own process from its own source
tree (a git worktree of the revision, made in a temporary folder), A B A B, and reports the CPU time a run
takes (process CPU time, every thread: on a shared machine it moves much less with the others' load than
wall time). The table has the medians and their ratio; below 1.0 the new side is slower.

A rate in control steps per second compares like with like only when both sides move the robots the same:
a law that finishes sooner has fewer of the cheap idle steps at the end. So every workload runs the
paper's spacing law by default (the reproduction, which a refactor must not change), over durations in
which both sides' robots still move identically, and each row says whether the final poses agree.

How to run (from the repository root):
    python bench/revisions.py e74a861               # that revision against the working tree
    python bench/revisions.py e74a861 HEAD --ns 10,30,100,1000 --rounds 5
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
import hashlib, json, math, sys, time
from airground import simulate
from airground.scenario import load_scenario
from airground.swarm import swarm_scenario
name, duration, spacing = sys.argv[1], float(sys.argv[2]), sys.argv[3]
sc = load_scenario(name) if not name.isdigit() else swarm_scenario(int(name))
sc = sc.replace(duration=duration, **({"formation.spacing": spacing} if spacing else {}))
simulate(sc.replace(duration=1.0))
t = time.process_time()
simulate(sc)
reps = max(3, math.ceil(1.0 / max(time.process_time() - t, 1e-6)))  # about a second of CPU in all
times = []
for _ in range(reps):
    t = time.process_time()
    r = simulate(sc)
    times.append(time.process_time() - t)
print(json.dumps({"cpu_s": sorted(times)[len(times) // 2], "steps": round(r.t_end / sc.sim.ugv_dt),
                  "poses": hashlib.sha256(r.final_poses.tobytes()).hexdigest()}))
"""


def measure(src: Path, name: str, duration: float, spacing: str) -> dict:
    env = {"PYTHONPATH": str(src), "PATH": "/usr/bin:/bin"}
    out = subprocess.run([sys.executable, "-c", WORKLOAD, name, str(duration), spacing], env=env,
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
    p.add_argument("--spacing", default="paper",
                   help="spacing law of every workload (default paper: the law that must move the robots the same "
                        "on both sides; '' keeps each scenario's own)")
    p.add_argument("--out", type=Path, default=ROOT / "bench" / "revisions.json", help="JSON results")
    args = p.parse_args(argv)
    ns = [s.strip() for s in args.ns.split(",") if s.strip()]
    if not all(s.isdigit() and int(s) >= 2 for s in ns):
        p.error("--ns takes whole numbers of at least 2 separated by commas, e.g. 10,100")
    # name and simulated seconds; each measurement repeats the run for about a second of CPU.
    loads = [("paper-3", 20.0)] + [(n, 20.0 if int(n) < 300 else 10.0) for n in ns]
    rows = []
    try:  # (the worktrees are pruned once their folder is gone: pruned before, git kept them as "prunable")
        with tempfile.TemporaryDirectory() as tmp:
            src = {side: worktree(rev, Path(tmp)) for side, rev in (("old", args.old), ("new", args.new))}
            for name, duration in loads:
                rate = {"old": [], "new": []}
                poses = {}
                for _ in range(args.rounds):
                    for side in ("old", "new"):
                        m = measure(src[side], name, duration, args.spacing)
                        rate[side].append(m["steps"] / m["cpu_s"])
                        poses[side] = m["poses"]
                old, new = statistics.median(rate["old"]), statistics.median(rate["new"])
                same = poses["old"] == poses["new"]
                rows.append({"workload": name if not name.isdigit() else f"swarm N={name}", "duration_s": duration,
                             "old_steps_per_cpu_s": old, "new_steps_per_cpu_s": new, "ratio": new / old,
                             "same_final_poses": same})
                print(f"{rows[-1]['workload']:>14}, {duration:g} s: {old:12,.0f} -> {new:12,.0f} control steps per CPU "
                      f"second, x{new / old:.2f}" + ("" if same else "  (the robots moved differently: not like "
                                                     "with like)"), flush=True)
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "prune"], check=False)
    args.out.write_text(json.dumps({"old": args.old, "new": args.new, "rounds": args.rounds, "spacing": args.spacing,
                                    "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
