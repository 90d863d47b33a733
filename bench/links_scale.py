"""Faulty links at scale (issue 17): control steps per second of the swarm with and without link faults, at
N = 300, 1,000 and 10,000 in the same run.

Three link settings per N, all else the swarm's defaults (`swarm_scenario(N)`):
  clean    no loss, no jitter, unlimited range: every UGV receives the same messages (one shared inbox)
  faulty   network.loss = 0.1, network.jitter_s = 0.1: each receiver its own inbox, from every sender
  ranged   the same and network.ugv_range = 5 m: each receiver its own inbox, from the senders in range

A measurement is engine.init, one untimed step, then engine.step over the next control steps until about
--seconds of wall time have passed (at least --min-steps); from the start of the mission, so that the
settings are timed over the same simulated seconds. Each setting is measured --rounds times, the settings
interleaved (clean, faulty, ranged, clean, ...); the table shows medians and the ratios faulty / clean and
ranged / clean, of wall-time rates and of CPU seconds per step (the steadier when the machine is shared).
One untimed warm-up per process first (the kernels compile, or load from the cache).

    python bench/links_scale.py                       # N = 300, 1000, 10000; 3 rounds (about 10 minutes)
    python bench/links_scale.py --ns 300,1000 --rounds 5
"""

import argparse
import json
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from common import load_average, machine, median  # noqa: E402

SETTINGS = {
    "clean": {},
    "faulty": {"network.loss": 0.1, "network.jitter_s": 0.1},
    "ranged": {"network.loss": 0.1, "network.jitter_s": 0.1, "network.ugv_range": 5.0},
}
TARGETS = {1000: 1000.0, 10000: 100.0}  # issue 17: faulty links at these steps/s, as without faults


def scenario(n: int, setting: str):
    from airground.swarm import swarm_scenario

    return swarm_scenario(n).replace(**SETTINGS[setting])


def steps_per_s(sc, seconds: float, min_steps: int) -> dict:
    """Control steps per wall second of engine.step from the start of the mission (after one untimed step)."""
    from airground.sim import engine

    state = engine.init(sc)
    engine.step(state, 1)
    steps = 0
    t0 = time.perf_counter()
    c0 = time.process_time()
    while (steps < min_steps or time.perf_counter() - t0 < seconds) and state.status.label == "running":
        engine.step(state, 1)
        steps += 1
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    return {"steps": steps, "wall_s": wall, "steps_per_s": steps / wall, "cpu_s_per_step": cpu / steps,
            "t_end": state.t}


def warm_up() -> float:
    from airground.sim import engine

    t0 = time.perf_counter()
    for setting in SETTINGS:
        for n in (10, 300):
            state = engine.init(scenario(n, setting))
            engine.step(state, 3)
    return time.perf_counter() - t0


def run(ns, rounds: int, seconds: float, min_steps: int) -> dict:
    from numba import get_num_threads

    print(f"== faulty links at scale: engine.step of swarm_scenario(N) with {', '.join(SETTINGS)} links, "
          f"{get_num_threads()} threads; load {load_average():.2f}")
    print(f"   warm-up {warm_up():.1f} s")
    out = {n: {s: [] for s in SETTINGS} for n in ns}
    for r in range(rounds):
        for n in ns:
            for s in SETTINGS:
                m = steps_per_s(scenario(n, s), seconds, min_steps)
                out[n][s].append(m)
            print(f"   round {r + 1}/{rounds}, N = {n:>6,}: " + "  ".join(
                f"{s} {out[n][s][-1]['steps_per_s']:,.1f}" for s in SETTINGS) + " steps/s", flush=True)
    table = {}
    for n in ns:
        row = {s: median(m["steps_per_s"] for m in out[n][s]) for s in SETTINGS}
        row["faulty_over_clean"] = row["faulty"] / row["clean"]
        row["ranged_over_clean"] = row["ranged"] / row["clean"]
        # The same ratios from CPU seconds per step (both threads): steadier than wall time on a shared machine.
        cpu = {s: median(m["cpu_s_per_step"] for m in out[n][s]) for s in SETTINGS}
        row["faulty_over_clean_cpu"] = cpu["clean"] / cpu["faulty"]
        row["ranged_over_clean_cpu"] = cpu["clean"] / cpu["ranged"]
        row["target_faulty"] = TARGETS.get(n)
        table[n] = row
    return {"table": table, "rounds": {str(n): out[n] for n in ns}, "settings": SETTINGS,
            "threads": get_num_threads(), "machine": machine(), "load_after": load_average()}


def print_table(res: dict) -> None:
    print()
    print("| N | clean links, steps/s | loss 0.1 + jitter 0.1 s | and ugv_range 5 m | faulty / clean "
          "| ranged / clean | the same from CPU time | goal |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    for n, row in res["table"].items():
        goal = f"{row['target_faulty']:,.0f}" if row["target_faulty"] else ""
        print(f"| {n:,} | {row['clean']:,.1f} | {row['faulty']:,.1f} | {row['ranged']:,.1f} | "
              f"{row['faulty_over_clean']:.3f} | {row['ranged_over_clean']:.3f} | "
              f"{row['faulty_over_clean_cpu']:.3f}, {row['ranged_over_clean_cpu']:.3f} | {goal} |")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--ns", default="300,1000,10000", help="comma-separated team sizes (default 300,1000,10000)")
    p.add_argument("--rounds", type=int, default=3, help="measurements per setting and N (default 3)")
    p.add_argument("--seconds", type=float, default=2.0, help="wall seconds per measurement, at least (default 2)")
    p.add_argument("--min-steps", type=int, default=5, help="control steps per measurement, at least (default 5)")
    p.add_argument("--out", type=Path, default=HERE / "links_scale.json", help="JSON results")
    args = p.parse_args(argv)
    try:
        ns = tuple(int(s) for s in args.ns.split(","))
    except ValueError:
        p.error(f"--ns {args.ns!r} is not a list of team sizes, e.g. 300,1000")
    if min(ns) < 2 or args.rounds < 1 or args.seconds <= 0 or args.min_steps < 1:
        p.error("team sizes are at least 2 UGVs (a swarm needs two), --rounds and --min-steps at least 1, "
                "--seconds above 0")
    res = run(ns, args.rounds, args.seconds, args.min_steps)
    print_table(res)
    args.out.write_text(json.dumps(res, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
