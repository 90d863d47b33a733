"""Where a control step's CPU time goes, by compiled kernel: Linux perf samples of the engine's steps,
attributed to the kernels numba compiled (and to the C library's functions, such as atan2, by perf's own
symbols).

Compiled code carries no symbols perf can read, so the kernels are compiled in this process into a fresh
cache folder (a minute or two), their functions' addresses read from the compiled libraries, and each
sample given to the function whose code starts nearest below it. The swarm and link settings are those of
bench/links_scale.py.

    python tools/profile_kernels.py                          # 1,000 UGVs, loss 0.1 and jitter 0.1 s
    python tools/profile_kernels.py --n 300 --setting ranged --seconds 10
"""

import argparse
import bisect
import collections
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))


def kernel_name(symbol: str) -> str:
    """airground.network.links._newest_heard from numba's mangled name of it (its argument types dropped)."""
    at = symbol.find("_ZN")
    if at < 0:
        return symbol
    parts, rest = [], symbol[at + 3:]
    while m := re.match(r"\d+", rest):
        size = int(m.group())
        parts.append(rest[m.end():m.end() + size])
        rest = rest[m.end() + size:]
    return ".".join(parts) or symbol


def compiled_functions():
    """(address, name) of every function in the libraries of airground's compiled kernels, sorted."""
    import importlib
    import pkgutil

    from numba.core.registry import CPUDispatcher

    import airground

    found = set()
    for info in pkgutil.walk_packages(airground.__path__, "airground."):
        try:
            module = importlib.import_module(info.name)
        except ImportError:  # an extra that is not installed
            continue
        for value in vars(module).values():
            if not isinstance(value, CPUDispatcher):
                continue
            for cres in value.overloads.values():
                library = cres.library
                for name in re.findall(r'^define [^@]*@"?([^"(]+)"?\(', library.get_llvm_str(), re.M):
                    address = library.get_pointer_to_function(name)
                    if address:
                        found.add((address, name))
    return sorted(found)


def samples(data: Path) -> collections.Counter:
    """Samples per function of perf's recording data: perf's symbol where it has one, else the compiled
    function whose code starts nearest below the sample's address."""
    functions = compiled_functions()
    starts = [a for a, _ in functions]
    script = subprocess.run(["perf", "script", "-i", str(data), "-F", "ip,sym"], capture_output=True, text=True)
    counts = collections.Counter()
    for line in script.stdout.splitlines():
        fields = line.split()
        if not fields:
            continue
        symbol = " ".join(fields[1:])
        if symbol and symbol != "[unknown]":
            counts[kernel_name(symbol)] += 1
            continue
        k = bisect.bisect_right(starts, int(fields[0], 16)) - 1
        counts[kernel_name(functions[k][1]) if k >= 0 else "(unknown)"] += 1
    return counts


def main(argv=None) -> int:
    from links_scale import SETTINGS

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000, help="UGVs in the swarm, at least 2 (default 1000)")
    ap.add_argument("--setting", default="faulty", choices=list(SETTINGS),
                    help="the links, as in bench/links_scale.py (default faulty)")
    ap.add_argument("--seconds", type=float, default=8.0, help="wall seconds of samples (default 8)")
    ap.add_argument("--top", type=int, default=15, help="rows of the table (default 15)")
    args = ap.parse_args(argv)
    if args.n < 2 or not args.seconds > 0:
        ap.error("--n must be at least 2 and --seconds above 0")
    if shutil.which("perf") is None:
        print("profile_kernels: needs Linux perf on the PATH (Debian package linux-perf)", file=sys.stderr)
        return 2
    work = Path(tempfile.mkdtemp(prefix="airground-profile-"))
    try:
        return profile(args, work)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def profile(args, work: Path) -> int:
    os.environ["AIRGROUND_CACHE_DIR"] = str(work / "cache")  # compiled here, so that the code has names
    from links_scale import scenario

    from airground.sim import engine

    print("compiling into a fresh cache (a minute or two) ...", file=sys.stderr)
    state = engine.init(scenario(args.n, args.setting))
    engine.step(state, 2)
    data = work / "perf.data"
    perf = subprocess.Popen(["perf", "record", "-q", "-F", "499", "-p", str(os.getpid()), "-o", str(data), "--",
                             "sleep", str(args.seconds)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    done = threading.Event()
    threading.Thread(target=lambda: (perf.wait(), done.set()), daemon=True).start()
    steps = 0
    while not done.is_set() and state.status.label == "running":
        engine.step(state, 1)
        steps += 1
    perf.wait()
    counts = samples(data) if perf.returncode == 0 else collections.Counter()
    total = sum(counts.values())
    if total == 0:
        reason = perf.stderr.read().strip().splitlines()
        print(f"profile_kernels: perf recorded no samples ({reason[-1] if reason else 'no message'}); "
              "see /proc/sys/kernel/perf_event_paranoid", file=sys.stderr)
        return 2
    print(f"swarm of {args.n}, {args.setting} links: {steps} control steps to t = {state.t:.2f} s, "
          f"{total} samples")
    for name, count in counts.most_common(args.top):
        print(f"{100.0 * count / total:6.1f} %  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
