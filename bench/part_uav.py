"""Part 'uav': the quadrotor with its controller at 1 ms, airground against rotorpy's full simulation.

The measurements are bench_uav.py's own functions (same flight, same rotorpy Environment); this part
only runs them inside the suite, A B A B, and returns its numbers.
"""

import time

import bench_uav
from common import med, missing, version

TARGET_RATIO = 1000.0
# Shorter than bench_uav's defaults, so that the whole suite stays within minutes.
AIRGROUND_SECONDS = 20.0  # simulated seconds per airground flight
AIRGROUND_REPEATS = 10  # flights per measurement
ROTORPY_SECONDS = 2.0  # simulated seconds per rotorpy run


def run(rounds: int) -> dict | None:
    if missing("rotorpy", "rotorpy"):
        return None
    print("== uav: closed-loop quadrotor at dt = 1 ms, airground vs rotorpy "
          f"{version('rotorpy')} (Environment.run: solve_ivp RK45, aerodynamics, SE3 control, min-snap)")
    warm_seconds, warm_kind = bench_uav.airground_warmup(AIRGROUND_SECONDS)
    t0 = time.perf_counter()
    bench_uav.rotorpy_measure(0.2)
    rotorpy_warm = time.perf_counter() - t0
    print(f"   airground first call ({warm_kind} + one flight) {warm_seconds:.3f} s; "
          f"rotorpy warm-up {rotorpy_warm:.3f} s")
    out = []
    for i in range(rounds):
        a = bench_uav.airground_measure(AIRGROUND_SECONDS, AIRGROUND_REPEATS)
        b = bench_uav.rotorpy_measure(ROTORPY_SECONDS)
        out.append({"airground": a, "rotorpy": b})
        print(f"   round {i + 1}/{rounds}: airground {a['steps_per_s']:>12,.0f} steps/s   "
              f"rotorpy {b['steps_per_s']:>7,.1f} steps/s   ratio {a['steps_per_s'] / b['steps_per_s']:,.0f}x")
    a, b = med(out, "airground"), med(out, "rotorpy")
    return {
        "what": "closed-loop quadrotor (reference, controller, plant) at dt = 1 ms; steps/s of wall time",
        "airground_computes": "minimum-jerk reference, cascaded controller, RK4 plant (numba)",
        "rotorpy_computes": "rotorpy Environment.run: Crazyflie Multirotor (solve_ivp RK45 per step, "
                            "aerodynamics), SE3Control, MinSnap trajectory, sim_rate 1000 Hz",
        "settings": {"airground_seconds": AIRGROUND_SECONDS, "airground_repeats": AIRGROUND_REPEATS,
                     "rotorpy_seconds": ROTORPY_SECONDS},
        "airground_first_call": {"seconds": warm_seconds, "kind": warm_kind},
        "median_steps_per_s": {"airground": a, "rotorpy": b},
        "ratio": a / b,
        "per_round_ratio": [r["airground"]["steps_per_s"] / r["rotorpy"]["steps_per_s"] for r in out],
        "target_ratio": TARGET_RATIO,
        "rounds": out,
    }
