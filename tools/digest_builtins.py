"""sha256 of the outputs of every built-in scenario (ugv.csv, uav.csv, broadcasts.csv, tracking.csv,
summary.json), to show that a refactor changes no number: run before and after, then compare.

    python tools/digest_builtins.py > before.json
    python tools/digest_builtins.py --compare before.json
"""

import argparse
import hashlib
import json
import sys
import tempfile
from pathlib import Path

from airground import load_scenario, simulate
from airground.scenario import builtin_names
from airground.sim.io import save_result

FILES = ("ugv.csv", "uav.csv", "broadcasts.csv", "tracking.csv", "summary.json")


def digests(names) -> dict:
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            folder = Path(tmp) / name
            save_result(simulate(load_scenario(name)), folder)
            out[name] = {f: hashlib.sha256((folder / f).read_bytes()).hexdigest() for f in FILES
                         if (folder / f).exists()}
            print(f"{name}: done", file=sys.stderr)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compare", help="a JSON file written by an earlier run; exit 1 if any digest differs")
    ap.add_argument("names", nargs="*", help="built-in scenarios (default: all)")
    args = ap.parse_args()
    unknown = sorted(set(args.names) - set(builtin_names()))
    if unknown:
        ap.error(f"{', '.join(unknown)}: not a built-in scenario; the built-in ones are {', '.join(builtin_names())}")
    now = digests(args.names or builtin_names())
    if not args.compare:
        print(json.dumps(now, indent=1, sort_keys=True))
        return 0
    before = json.loads(Path(args.compare).read_text())
    changed = [(n, f) for n in now for f in now[n] if before.get(n, {}).get(f) != now[n][f]]
    for n, f in changed:
        print(f"changed: {n}/{f}")
    print(f"{sum(len(v) for v in now.values()) - len(changed)} files identical, {len(changed)} changed")
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
