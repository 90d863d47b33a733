"""Part 'mission': the whole paper-3 mission (UAV at 1 ms, UGVs at 10 ms, network delays, all phases).

Per round, side by side:
* in process: ``simulate(load_scenario("paper-3"))`` repeated for about a second, after an untimed
  warm-up; simulated seconds per wall second (the real-time factor);
* fresh process: a new Python imports airground and calls simulate() twice; the first call minus the
  second is the one-off JIT cache load (numba loading the compiled kernels from its cache);
* shell: ``airground run paper-3 --no-figures --out <tmp> --force`` as a subprocess, end to end.
"""

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import median

TARGET_REALTIME = 1000.0
TARGET_CLI_SECONDS = 3.0

FRESH = r"""
import json, time
t0 = time.perf_counter()
import airground
from airground import load_scenario, simulate
from airground.jit import cache_is_warm
t1 = time.perf_counter()
warm = cache_is_warm()
sc = load_scenario("paper-3")
t2 = time.perf_counter()
r = simulate(sc)
t3 = time.perf_counter()
simulate(sc)
t4 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "first_s": t3 - t2, "second_s": t4 - t3, "cache_was_warm": warm,
                  "t_end": r.t_end}))
"""


def airground_cli() -> list[str]:
    """The `airground` console script of this interpreter's environment."""
    script = Path(sys.executable).with_name("airground")
    return [str(script)] if script.exists() else [sys.executable, "-m", "airground.cli"]


def in_process(min_seconds: float = 1.0) -> dict:
    from airground import load_scenario, simulate

    sc = load_scenario("paper-3")
    simulated = 0.0
    runs = 0
    t0 = time.perf_counter()
    while True:
        r = simulate(sc)
        simulated += r.t_end
        runs += 1
        seconds = time.perf_counter() - t0
        if seconds >= min_seconds:
            break
    return {"runs": runs, "simulated_s": simulated, "seconds": seconds, "realtime_factor": simulated / seconds,
            "status": r.status.label, "t_end": r.t_end}


def fresh_process() -> dict:
    p = subprocess.run([sys.executable, "-c", FRESH], capture_output=True, text=True, check=True)
    d = json.loads(p.stdout.strip().splitlines()[-1])
    d["cache_load_s"] = max(d["first_s"] - d["second_s"], 0.0)
    return d


def cli(out_dir: Path) -> dict:
    cmd = airground_cli() + ["run", "paper-3", "--no-figures", "--out", str(out_dir), "--force"]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited {p.returncode}: {p.stderr.strip()[-500:]}")
    return {"seconds": seconds, "compiled": "compiling" in p.stderr}


def run(rounds: int) -> dict:
    from airground import load_scenario, simulate

    print("== mission: paper-3 whole mission (UAV 1 ms, UGVs 10 ms, network, phases)")
    t0 = time.perf_counter()
    simulate(load_scenario("paper-3"))  # untimed warm-up; compiles and caches the kernels if needed
    print(f"   warm-up in this process {time.perf_counter() - t0:.3f} s")
    out = []
    with tempfile.TemporaryDirectory(prefix="airground-bench-") as tmp:
        cli(Path(tmp) / "paper-3")  # untimed: first run of the console script (page cache, .pyc files)
        for i in range(rounds):
            a = in_process()
            b = cli(Path(tmp) / "paper-3")
            c = fresh_process()
            out.append({"in_process": a, "cli": b, "fresh": c})
            print(f"   round {i + 1}/{rounds}: in process {a['realtime_factor']:,.0f}x real time "
                  f"(t_end {a['t_end']:.2f} s, {a['status']})   CLI {b['seconds']:.2f} s   "
                  f"fresh process: import {c['import_s']:.2f} s, cache load {c['cache_load_s']:.3f} s"
                  + ("" if c["cache_was_warm"] else " (cache was cold: compiled)"))
    return {
        "what": "paper-3 mission to DONE: simulated seconds per wall second in process; CLI end to end",
        "command": " ".join(airground_cli() + ["run", "paper-3", "--no-figures", "--out", "<tmp>", "--force"]),
        "median_realtime_factor": median(r["in_process"]["realtime_factor"] for r in out),
        "median_cli_seconds": median(r["cli"]["seconds"] for r in out),
        "median_cache_load_s": median(r["fresh"]["cache_load_s"] for r in out),
        "median_import_s": median(r["fresh"]["import_s"] for r in out),
        "median_mission_s": median(r["fresh"]["second_s"] for r in out),
        "mission_t_end": out[-1]["in_process"]["t_end"],
        "target_realtime_factor": TARGET_REALTIME,
        "target_cli_seconds": TARGET_CLI_SECONDS,
        "rounds": out,
    }
