"""Benchmark: airground's closed-loop quadrotor against rotorpy's full simulation, both at 1 ms.

What is compared
----------------
* airground: ``airground.uav.fly`` -- minimum-jerk reference, cascaded controller and a fixed-step RK4
  plant, all in numba-compiled kernels -- flying a 15 m transfer from (-12, -9, 3) to (0, 0, 3) for
  20 s of simulated time (20,000 steps at dt = 1 ms). One untimed warm-up call loads the kernels from
  numba's cache (or compiles them); its time is reported separately.
* rotorpy: ``rotorpy.environments.Environment`` with the Crazyflie ``Multirotor``, ``SE3Control`` and a
  ``MinSnap`` trajectory over the same transfer, ``sim_rate=1000`` (1 ms), run for a few seconds of
  simulated time with rotorpy's defaults (scipy ``solve_ivp`` RK45 per step, aerodynamics, IMU and
  motion-capture models). One short untimed warm-up run comes first.

The two are measured alternately (A B A B ...) for several rounds, so that load from other processes
on a shared machine hits both alike. Each measurement is steps per second of wall time; the table
shows the median of each and the ratio airground / rotorpy. Results also go to
``bench/results_uav.json``.

How to run (from the repository root)
-------------------------------------
    pip install -e '.[bench]'
    python bench/bench_uav.py                 # about 30 s on a 2-core machine
    python bench/bench_uav.py --rounds 3 --rotorpy-seconds 2

Exits with code 2 and a one-line hint if rotorpy is not installed.
"""

import argparse
import importlib.metadata
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

START = (-12.0, -9.0, 3.0)
GOAL = (0.0, 0.0, 3.0)
DT = 1e-3  # s, both simulators
RESULTS = Path(__file__).resolve().parent / "results_uav.json"


def parse_args():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--rounds", type=int, default=5, help="A/B rounds (at least 3; default 5)")
    p.add_argument("--airground-seconds", type=float, default=20.0,
                   help="simulated seconds per airground flight (default 20)")
    p.add_argument("--airground-repeats", type=int, default=10,
                   help="airground flights per measurement, timed together (default 10)")
    p.add_argument("--rotorpy-seconds", type=float, default=3.0,
                   help="simulated seconds per rotorpy run (default 3)")
    p.add_argument("--out", type=Path, default=RESULTS, help=f"JSON output (default {RESULTS})")
    args = p.parse_args()
    if args.rounds < 3:
        p.error("--rounds must be at least 3")
    return args


# ---------------------------------------------------------------------------------------------- airground

def airground_warmup(duration):
    """First call: loads (or compiles) the numba kernels. Returns (seconds, 'cache load' or 'compile')."""
    from airground.uav import QuadrotorParams, fly
    from airground.uav import flight as flight_module

    t0 = time.perf_counter()
    fly(START, GOAL, duration, params=QuadrotorParams(), dt=DT)
    seconds = time.perf_counter() - t0
    stats = getattr(getattr(flight_module, "_fly", None), "stats", None)
    kind = "cache load" if stats is not None and sum(stats.cache_hits.values()) > 0 else "compile"
    return seconds, kind


def airground_measure(duration, repeats):
    """Steps per second over `repeats` consecutive closed-loop flights of `duration` s each."""
    from airground.uav import QuadrotorParams, fly

    params = QuadrotorParams()
    steps = 0
    t0 = time.perf_counter()
    for _ in range(repeats):
        flight = fly(START, GOAL, duration, params=params, dt=DT)
        steps += len(flight.t) - 1
    seconds = time.perf_counter() - t0
    final_error = float(np.linalg.norm(flight.x[-1, :3] - np.asarray(GOAL)))
    return {"steps": steps, "seconds": seconds, "steps_per_s": steps / seconds,
            "final_error_m": final_error}


# ------------------------------------------------------------------------------------------------ rotorpy

def rotorpy_environment():
    """A fresh rotorpy Environment: Crazyflie, SE3 controller, min-snap transfer START -> GOAL, 1 kHz."""
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.environments import Environment
    from rotorpy.trajectories.minsnap import MinSnap
    from rotorpy.vehicles.crazyflie_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor

    start = np.array(START)
    # v_avg = 1 m/s over one segment peaks near 2.2 m/s, close to airground's 2 m/s cruise speed.
    trajectory = MinSnap(points=np.vstack([start, GOAL]), v_avg=1.0, verbose=False)
    initial_state = {"x": start, "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]),
                     "w": np.zeros(3), "wind": np.zeros(3),
                     "rotor_speeds": np.full(4, 1788.53)}  # Crazyflie hover speed (rotorpy's default)
    vehicle = Multirotor(quad_params, initial_state=initial_state)
    return Environment(vehicle=vehicle, controller=SE3Control(quad_params), trajectory=trajectory,
                       sim_rate=round(1.0 / DT))


def rotorpy_measure(sim_seconds):
    """Steps per second of one rotorpy run of `sim_seconds` (building the environment is not timed)."""
    env = rotorpy_environment()
    t0 = time.perf_counter()
    result = env.run(t_final=sim_seconds, use_mocap=False, terminate=False, plot=False,
                     animate_bool=False, verbose=False)
    seconds = time.perf_counter() - t0
    steps = len(result["time"]) - 1
    return {"steps": steps, "seconds": seconds, "steps_per_s": steps / seconds,
            "exit": str(result["exit"].value)}


# --------------------------------------------------------------------------------------------------- main

def main():
    args = parse_args()
    try:
        import rotorpy  # noqa: F401
    except ImportError:
        print("rotorpy is not installed: run `pip install -e '.[bench]'` from the repository root "
              "and try again.", file=sys.stderr)
        return 2

    versions = {name: importlib.metadata.version(name) for name in ("airground", "rotorpy", "numpy",
                                                                     "numba", "scipy")}
    print(f"Python {platform.python_version()} on {platform.machine()}, {os.cpu_count()} CPUs; "
          + ", ".join(f"{k} {v}" for k, v in versions.items()))
    if os.environ.get("OPENBLAS_CORETYPE"):
        print(f"(OPENBLAS_CORETYPE={os.environ['OPENBLAS_CORETYPE']} is set; left as is)")

    warm_seconds, warm_kind = airground_warmup(args.airground_seconds)
    print(f"airground first call ({warm_kind} + one flight): {warm_seconds:.3f} s")
    t0 = time.perf_counter()
    rotorpy_measure(0.2)  # warm-up: imports, first-call overheads
    print(f"rotorpy warm-up (0.2 s of sim): {time.perf_counter() - t0:.3f} s")

    rounds = []
    for i in range(args.rounds):
        a = airground_measure(args.airground_seconds, args.airground_repeats)
        b = rotorpy_measure(args.rotorpy_seconds)
        rounds.append({"airground": a, "rotorpy": b})
        print(f"round {i + 1}/{args.rounds}: airground {a['steps_per_s']:>12,.0f} steps/s   "
              f"rotorpy {b['steps_per_s']:>8,.1f} steps/s   ratio {a['steps_per_s'] / b['steps_per_s']:,.0f}x")

    med_a = statistics.median(r["airground"]["steps_per_s"] for r in rounds)
    med_b = statistics.median(r["rotorpy"]["steps_per_s"] for r in rounds)
    ratio = med_a / med_b
    per_round = [r["airground"]["steps_per_s"] / r["rotorpy"]["steps_per_s"] for r in rounds]
    # The first call did the kernel load/compile plus one ordinary flight; subtract a typical flight.
    flight_seconds = statistics.median(r["airground"]["seconds"] / args.airground_repeats for r in rounds)
    load_seconds = max(warm_seconds - flight_seconds, 0.0)

    print()
    print(f"{'simulator (dt = 1 ms)':<34}{'median steps/s':>16}")
    print(f"{'airground (numba, RK4)':<34}{med_a:>16,.0f}")
    print(f"{'rotorpy ' + versions['rotorpy'] + ' (Environment.run)':<34}{med_b:>16,.1f}")
    print(f"{'ratio airground / rotorpy':<34}{ratio:>15,.0f}x")
    print(f"{'airground ' + warm_kind + ' (one-off)':<34}{load_seconds:>15.3f}s")
    print(f"(per-round ratios {min(per_round):,.0f}x .. {max(per_round):,.0f}x; target >= 1000x)")

    report = {
        "benchmark": "closed-loop quadrotor, dt = 1 ms",
        "scenario": {"start": START, "goal": GOAL, "dt": DT,
                     "airground_seconds": args.airground_seconds,
                     "airground_repeats": args.airground_repeats,
                     "rotorpy_seconds": args.rotorpy_seconds, "rounds": args.rounds},
        "machine": {"python": platform.python_version(), "machine": platform.machine(),
                    "cpus": os.cpu_count(), "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE")},
        "versions": versions,
        "airground_first_call": {"seconds": warm_seconds, "kind": warm_kind,
                                 "load_seconds_estimate": load_seconds},
        "median_steps_per_s": {"airground": med_a, "rotorpy": med_b},
        "ratio": ratio,
        "per_round_ratio": per_round,
        "rounds": rounds,
    }
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
