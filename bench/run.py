"""airground's benchmark suite (issue 5, "Speed and scale"): every part side by side with its peers.

Parts (all by default, in this order):
  uav      the quadrotor with its controller at 1 ms against rotorpy's full simulation
  mission  paper-3 whole mission: real-time factor in process, JIT cache load in a fresh process, and
           `airground run paper-3 --no-figures --out <tmp> --force` end to end from the shell
  scaling  ground robots under the full mission law, steps/s at N = 10 .. 10,000, peak RSS at 10,000
  peers    ground robots at equal N against the Robotarium simulator (N = 50), ir-sim 'dash' and 'rvo'
           (N = 500) and pyrvo (N = 1,000)

Each comparison is measured A B A B for --rounds rounds; the table shows medians and their ratios.
Writes bench/results.json and bench/scaling.png (both git-ignored). A peer whose package is missing is
skipped with one sentence; install them all with `pip install -e '.[bench]'`.

How to run (from the repository root; about 3 minutes on a quiet 2-core machine):
    pip install -e '.[bench]'
    python bench/run.py
    python bench/run.py --only scaling,peers --rounds 3
"""

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
os.environ.setdefault("MPLBACKEND", "Agg")

from common import fmt_rate, fmt_ratio, load_average, machine, version  # noqa: E402

PARTS = ("uav", "mission", "scaling", "peers")
DISTRIBUTIONS = ("airground", "numpy", "numba", "scipy", "matplotlib", "rotorpy", "ir-sim", "pyrvo",
                 "robotarium-python-simulator", "cvxopt")


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split("\n", 2)[2])
    p.add_argument("--only", default=",".join(PARTS),
                   help=f"comma-separated parts to run, from {', '.join(PARTS)} (default: all)")
    p.add_argument("--rounds", type=int, default=5, help="A/B rounds per comparison (at least 3; default 5)")
    p.add_argument("--ns", default=None, help="scaling part: comma-separated N (default 10,30,100,300,1000,3000,10000)")
    p.add_argument("--memory-full", action="store_true",
                   help="scaling part: also measure peak RSS over the swarm's whole default duration at N = 10,000 "
                        "(about 6 more minutes)")
    p.add_argument("--out", type=Path, default=HERE / "results.json", help="JSON results (default bench/results.json)")
    p.add_argument("--png", type=Path, default=HERE / "scaling.png", help="scaling figure (default bench/scaling.png)")
    args = p.parse_args(argv)
    args.only = [s.strip() for s in args.only.split(",") if s.strip()]
    bad = [s for s in args.only if s not in PARTS]
    if bad:
        p.error(f"--only: unknown part {', '.join(bad)}; choose from {', '.join(PARTS)}")
    if args.rounds < 3:
        p.error("--rounds must be at least 3")
    if args.ns:
        try:
            args.ns = tuple(int(s) for s in args.ns.split(","))
        except ValueError:
            p.error("--ns takes whole numbers separated by commas, e.g. 10,100,1000")
        if min(args.ns) < 2:
            p.error("--ns: a swarm needs at least 2 UGVs")
    return args


def kernel_cache_dir_now() -> str:
    """The numba cache folder a fresh process would use now (it is named by a hash of the source)."""
    code = "import airground.jit, numba; print(numba.config.CACHE_DIR)"  # (the package itself loads lazily)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.strip()


# ------------------------------------------------------------------------------------------------- table

def summary_rows(parts: dict) -> list[dict]:
    """One row per headline number: what, airground's value, the other side's, ratio, target, met."""
    rows = []

    def row(part, what, ours, other="", ratio="", target="", met=None):
        rows.append({"part": part, "what": what, "airground": ours, "other": other, "ratio": ratio,
                     "target": target, "met": "" if met is None else ("yes" if met else "NO")})

    u = parts.get("uav")
    if u:
        m = u["median_steps_per_s"]
        row("uav", "quadrotor + controller, dt 1 ms (steps/s)", fmt_rate(m["airground"]),
            f"rotorpy {version('rotorpy')}: {fmt_rate(m['rotorpy'])}", fmt_ratio(u["ratio"]),
            f">= {u['target_ratio']:,.0f}x", u["ratio"] >= u["target_ratio"])
    mi = parts.get("mission")
    if mi:
        row("mission", f"paper-3 to {mi['rounds'][0]['in_process']['status']} at t = {mi['mission_t_end']:.1f} s, "
            "in process (x real time)", fmt_ratio(mi["median_realtime_factor"]), "", "",
            f">= {mi['target_realtime_factor']:,.0f}x", mi["median_realtime_factor"] >= mi["target_realtime_factor"])
        row("mission", "fresh process: import airground / JIT cache load", f"{mi['median_import_s']:.2f} s / "
            f"{mi['median_cache_load_s']:.3f} s")
        row("mission", "airground run paper-3 --no-figures (shell, end to end)", f"{mi['median_cli_seconds']:.2f} s",
            "", "", f"< {mi['target_cli_seconds']:g} s", mi["median_cli_seconds"] < mi["target_cli_seconds"])
    s = parts.get("scaling")
    if s:
        t = s["targets"]
        for n, d in sorted(s["per_n"].items(), key=lambda kv: int(kv[0])):
            n = int(n)
            target, met = "", None
            goal = {1000: t["steps_per_s_at_1000"], 10000: t["steps_per_s_at_10000"]}.get(n)
            if goal is not None:
                target, met = f">= {goal:,.0f}/s", d["median_steps_per_s"] >= goal
            row("scaling", f"N = {n:,} (D = {d['duration']:g} s): steps/s, ms/step",
                f"{fmt_rate(d['median_steps_per_s'])}  {d['median_ms_per_step']:#.3g} ms", "", "", target, met)
        g = s.get("cost_growth_1000_to_10000")
        if g is not None:
            row("scaling", "cost per step, N = 10,000 / N = 1,000", f"{g:.1f}x", "", "",
                f"<= {t['cost_growth_1000_to_10000']:g}x", g <= t["cost_growth_1000_to_10000"])
        for m in s.get("memory_10000", []):
            row("memory", f"peak RSS, N = 10,000, D = {m['duration']:g} s (subprocess)", f"{m['peak_rss_mb']:,.0f} MB",
                "", "", f"< {t['peak_rss_mb_at_10000'] / 1024:g} GB", m["peak_rss_mb"] < t["peak_rss_mb_at_10000"])
        x = s.get("memory_10000_estimate")
        if x:
            row("memory", f"  estimate for D = {x['duration']:g} s (+{x['peak_mb_per_simulated_s']:.2f} MB per "
                "sim. s; --memory-full measures it)", f"~{x['peak_rss_mb']:,.0f} MB", "", "",
                f"< {t['peak_rss_mb_at_10000'] / 1024:g} GB", x["peak_rss_mb"] < t["peak_rss_mb_at_10000"])
    p = parts.get("peers")
    if p:
        for c in p["comparisons"]:
            row("peers", f"N = {c['n']:,} (steps/s)", fmt_rate(c["airground_steps_per_s"]),
                f"{c['peer']} {c['version']}: {fmt_rate(c['peer_steps_per_s'])}", fmt_ratio(c["ratio"]),
                "> 1x", c["ratio"] > 1)
    return rows


def print_table(rows: list[dict]) -> None:
    cols = [("part", "part", "<"), ("what", "measurement (medians)", "<"), ("airground", "airground", ">"),
            ("other", "other side", ">"), ("ratio", "ratio", ">"), ("target", "target", ">"), ("met", "met", ">")]
    widths = {k: max(len(title), *(len(str(r[k])) for r in rows)) for k, title, _ in cols}
    line = "  ".join(f"{title:{a}{widths[k]}}" for k, title, a in cols)
    print(line)
    print("-" * len(line))
    for r in rows:
        print("  ".join(f"{str(r[k]):{a}{widths[k]}}" for k, _, a in cols))


# -------------------------------------------------------------------------------------------------- main

def main(argv=None) -> int:
    args = parse_args(argv)
    t_start = time.perf_counter()
    import numba

    from airground.jit import cache_is_warm  # (importing airground.jit configures numba's cache folder)

    versions = {d: version(d) for d in DISTRIBUTIONS}
    cache_dir = numba.config.CACHE_DIR
    warm = cache_is_warm()
    mach = machine()
    print(f"Python {mach['python']} on {mach['machine']}, {mach['cpus']} CPUs, load average "
          f"{load_average():.2f}; " + ", ".join(f"{k} {v}" for k, v in versions.items() if v))
    if not warm:
        print("(the compiled kernels are not cached for this source yet: the first call compiles them, untimed)")
    if load_average() > 0.5 * (os.cpu_count() or 1):
        print("(other processes are busy on this machine: timings are noisier, parallel kernels most of all)")

    import part_mission
    import part_peers
    import part_scaling
    import part_uav

    parts, loads = {}, {}
    for name in args.only:
        before = load_average()
        t0 = time.perf_counter()
        if name == "uav":
            parts[name] = part_uav.run(args.rounds)
        elif name == "mission":
            parts[name] = part_mission.run(args.rounds)
        elif name == "scaling":
            durations = (3.0, 30.0) + ((part_scaling.swarm_scenario_duration(),) if args.memory_full else ())
            parts[name] = part_scaling.run(args.rounds, ns=args.ns or part_scaling.NS, memory_durations=durations)
        elif name == "peers":
            parts[name] = part_peers.run(args.rounds)
        loads[name] = {"load_before": before, "load_after": load_average(), "seconds": time.perf_counter() - t0}
        if parts[name] is not None:
            print(f"   ({name}: {loads[name]['seconds']:.0f} s)")
    parts = {k: v for k, v in parts.items() if v is not None}
    if not parts:
        print("Nothing ran: every part asked for was skipped.")
        return 2

    try:
        threading_layer = numba.threading_layer()  # known once a parallel kernel has run
    except ValueError:
        threading_layer = None
    source_changed = kernel_cache_dir_now() != cache_dir

    rows = summary_rows(parts)
    print()
    print(f"Results ({args.rounds} rounds, medians; ratio = airground / other):")
    print_table(rows)
    if "peers" in parts:
        print()
        print("Per step, airground computes: " + parts["peers"]["airground_computes"] + ".")
        for c in parts["peers"]["comparisons"]:
            print(f"Per step, {c['peer']} computes: {c['peer_computes']}.")
    if source_changed:
        print("\nNote: airground's source changed during this run (its kernel cache folder moved); a subprocess "
              "may have compiled, so the mission numbers of this run can be too slow.")

    figure = None
    if "scaling" in parts:
        from figure import scaling_figure

        figure = scaling_figure(parts["scaling"], parts.get("peers"), args.png)
    report = {
        "benchmark": "airground suite (issue 5: speed and scale)",
        "command": "python " + " ".join([Path(sys.argv[0]).as_posix()] + sys.argv[1:]),
        "rounds": args.rounds,
        "machine": mach,
        "versions": versions,
        "numba_threading_layer": threading_layer,
        "kernel_cache_warm_at_start": warm,
        "source_changed_during_run": source_changed,
        "parts_wall_time_and_load": loads,
        "summary": rows,
        "parts": parts,
        "total_seconds": time.perf_counter() - t_start,
    }
    args.out.write_text(json.dumps(report, indent=2, default=str) + "\n")
    print(f"\nwrote {args.out}" + (f" and {figure}" if figure else "")
          + f" ({report['total_seconds']:.0f} s in all)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
