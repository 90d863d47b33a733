"""Part 'scaling': ground robots under the full mission law, control steps per second from N = 10 to 10,000.

The code path is the one `airground run` takes: ``sc = swarm_scenario(N).replace(duration=D)`` and
``simulate(sc)`` with every setting at its default. The control steps of a run are t_end / sc.sim.ugv_dt
(each one also makes ugv_dt / uav_dt = 10 UAV steps at 1 ms); a measurement repeats simulate(sc) until
about a second of wall time has passed and divides the steps by the wall time. D is 3 s of simulated
time for N >= 1,000 (the UGVs wait 0.5 s for the first UAV broadcast, then coordinate) and longer for
smaller N so that one run is not dominated by its fixed costs. One untimed warm-up per process first.
Peak memory at N = 10,000 is measured in a subprocess that runs just that.
"""

import json
import subprocess
import sys
import time

from common import median, time_steps

NS = (10, 30, 100, 300, 1000, 3000, 10000)
TARGETS = {"steps_per_s_at_1000": 1000.0, "steps_per_s_at_10000": 100.0, "cost_growth_1000_to_10000": 12.0,
           "peak_rss_mb_at_10000": 2048.0}
MIN_SECONDS = 1.0

MEMORY = r"""
import dataclasses, json, resource, sys, time
import numpy as np
from airground import simulate
from airground.swarm import swarm_scenario


def status_mb(key):
    # VmHWM is this process's own high-water mark; ru_maxrss after exec can carry the parent's size.
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


n, duration = int(sys.argv[1]), float(sys.argv[2])
sc = swarm_scenario(n).replace(duration=duration)
before = status_mb("VmHWM")
t0 = time.perf_counter()
r = simulate(sc)
seconds = time.perf_counter() - t0
arrays = [getattr(r, f.name) for f in dataclasses.fields(r)]
result_mb = sum(a.nbytes for a in arrays if isinstance(a, np.ndarray)) / 2**20
print(json.dumps({"n": n, "duration": duration, "t_end": r.t_end, "status": r.status.label, "seconds": seconds,
                  "hwm_before_simulate_mb": before, "peak_rss_mb": status_mb("VmHWM"),
                  "rss_after_mb": status_mb("VmRSS"), "result_mb": result_mb}))
"""

def swarm_scenario_duration() -> float:
    """The swarm scenarios' default duration (what `airground run swarm-N` simulates)."""
    from airground.swarm import swarm_scenario

    return swarm_scenario(10).duration


def duration_for(n: int) -> float:
    """Simulated seconds per run: 3 s from N = 1,000 on, longer below (300 s at N = 10)."""
    return min(300.0, max(3.0, 3000.0 / n))


def warm_up() -> float:
    """Untimed first calls: load (or compile) the serial and the parallel kernels."""
    from airground import simulate
    from airground.swarm import swarm_scenario

    t0 = time.perf_counter()
    for n in (10, 100):
        simulate(swarm_scenario(n).replace(duration=1.0))
    return time.perf_counter() - t0


def airground_swarm(n: int, min_seconds: float = MIN_SECONDS) -> dict:
    """Control steps per second of simulate(swarm_scenario(n).replace(duration=duration_for(n)))."""
    from airground import simulate
    from airground.swarm import swarm_scenario

    sc = swarm_scenario(n).replace(duration=duration_for(n))
    dt = sc.sim.ugv_dt
    last = {}

    def one_run():
        r = simulate(sc)
        last["status"], last["t_end"] = r.status.label, r.t_end
        return int(round(r.t_end / dt))

    m = time_steps(one_run, min_seconds, min_steps=1)
    m.update(n=n, duration=sc.duration, ugv_dt=dt, status=last["status"], t_end=last["t_end"],
             ms_per_step=1e3 / m["steps_per_s"])
    return m


def memory(n: int, duration: float) -> dict:
    p = subprocess.run([sys.executable, "-c", MEMORY, str(n), str(duration)], capture_output=True, text=True,
                       check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def run(rounds: int, ns=NS, memory_durations=(3.0, 30.0)) -> dict:
    print("== scaling: UGVs under the full mission law (coordination, avoidance, safety brake, network "
          "delays, phases; UAV at 1 ms), simulate(swarm_scenario(N).replace(duration=D)), defaults")
    print(f"   warm-up {warm_up():.3f} s")
    out = []
    for i in range(rounds):
        row = {}
        for n in ns:
            row[n] = airground_swarm(n)
        out.append(row)
        print(f"   round {i + 1}/{rounds}: " + "  ".join(f"N={n}: {row[n]['steps_per_s']:,.0f}" for n in ns)
              + " steps/s")
    per_n = {}
    for n in ns:
        sps = median(r[n]["steps_per_s"] for r in out)
        per_n[n] = {"median_steps_per_s": sps, "median_ms_per_step": 1e3 / sps,
                    "duration": out[0][n]["duration"], "status": out[0][n]["status"],
                    "per_round_steps_per_s": [r[n]["steps_per_s"] for r in out]}
    result = {
        "what": "control steps (10 ms each, with 10 UAV steps at 1 ms) per wall second, whole mission law",
        "code_path": "from airground import simulate; from airground.swarm import swarm_scenario; "
                     "simulate(swarm_scenario(N).replace(duration=D))",
        "per_n": per_n,
        "targets": TARGETS,
        "rounds": [{str(n): m for n, m in r.items()} for r in out],
    }
    if 1000 in per_n and 10000 in per_n:
        result["cost_growth_1000_to_10000"] = per_n[10000]["median_ms_per_step"] / per_n[1000]["median_ms_per_step"]
    if 10000 in ns and memory_durations:
        mem = [memory(10000, d) for d in memory_durations]
        result["memory_10000"] = mem
        for m in mem:
            print(f"   peak RSS, N = 10,000, D = {m['duration']:g} s (subprocess): {m['peak_rss_mb']:,.0f} MB "
                  f"({m['hwm_before_simulate_mb']:,.0f} MB after import and scenario; the result holds "
                  f"{m['result_mb']:,.1f} MB)")
        first, last = mem[0], mem[-1]
        full = swarm_scenario_duration()
        if last["duration"] < full and last["duration"] > first["duration"]:
            # The logs grow linearly with simulated time: extend the line through the two measured peaks.
            per_s = (last["peak_rss_mb"] - first["peak_rss_mb"]) / (last["duration"] - first["duration"])
            result["memory_10000_estimate"] = {
                "duration": full, "peak_mb_per_simulated_s": per_s,
                "peak_rss_mb": last["peak_rss_mb"] + per_s * (full - last["duration"]),
                "how": f"straight line through the peaks at D = {first['duration']:g} s and {last['duration']:g} s"}
    return result
