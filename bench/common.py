"""Small helpers shared by the benchmark suite: timing loops, medians, versions, machine facts."""

import importlib.metadata
import importlib.util
import os
import platform
import statistics
import time

INSTALL_HINT = "run `pip install -e '.[bench]'` from the repository root to include it"


def installed(module: str) -> bool:
    """Whether `module` can be imported, without importing it."""
    return importlib.util.find_spec(module) is not None


def missing(peer: str, module: str) -> bool:
    """True (after one sentence saying so and how to fix it) when a peer's package is not installed."""
    if installed(module):
        return False
    print(f"{peer} is not installed ({module} cannot be imported): {INSTALL_HINT}; skipping it.")
    return True


def version(distribution: str) -> str | None:
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return None


def machine() -> dict:
    return {"python": platform.python_version(), "machine": platform.machine(), "cpus": os.cpu_count(),
            "platform": platform.platform(), "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE")}


def load_average() -> float:
    """One-minute load average (how busy the shared machine was)."""
    try:
        return os.getloadavg()[0]
    except OSError:
        return float("nan")


def time_steps(step, min_seconds: float, min_steps: int = 3) -> dict:
    """Call step() until at least min_steps calls and min_seconds of wall time; steps per second.

    step() may return the number of control steps it made (a whole simulate() call makes many);
    None counts as one.
    """
    steps = 0
    calls = 0
    t0 = time.perf_counter()
    while True:
        made = step()
        steps += 1 if made is None else int(made)
        calls += 1
        seconds = time.perf_counter() - t0
        if calls >= min_steps and seconds >= min_seconds:
            break
    return {"steps": steps, "calls": calls, "seconds": seconds, "steps_per_s": steps / seconds}


def median(values) -> float:
    return statistics.median(list(values))


def med(rounds: list[dict], key: str, field: str = "steps_per_s") -> float:
    """Median over rounds of rounds[i][key][field]."""
    return median(r[key][field] for r in rounds if key in r)


def fmt_rate(x: float) -> str:
    if x >= 100:
        return f"{x:,.0f}"
    if x >= 10:
        return f"{x:.1f}"
    return f"{x:.2f}"


def fmt_ratio(x: float) -> str:
    return f"{x:,.0f}x" if x >= 10 else f"{x:.1f}x"
