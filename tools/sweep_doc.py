"""Regenerate the numbers of docs/sweep.md's built-in example from a run of the delay-vs-team sweep.

    python tools/sweep_doc.py          # run the 300 runs (in this process) and rewrite the marked part
    python tools/sweep_doc.py --check  # exit 1 if the page is out of date

The runs are deterministic (the same scenario and seed give the same numbers), so the page is current
exactly when this reproduces it; tests/test_sweep.py checks that.
"""

import argparse
import sys
import textwrap
from pathlib import Path

import numpy as np

from airground.sweep import load_sweep, run_one

PAGE = Path(__file__).resolve().parents[1] / "docs" / "sweep.md"
START, END = "<!-- delay-vs-team -->", "<!-- /delay-vs-team -->"
SWEEP = "delay-vs-team"
DELAY, N = "network.uav_delay_s", "n_ugv"


def rows() -> list[dict]:
    """Every run's row of the sweep, in task order."""
    return [run_one(task) for task in load_sweep(SWEEP).tasks]


def _median(rows, column, **where) -> float:
    values = [r[column] for r in rows if r.get(column) is not None and all(r[k] == v for k, v in where.items())]
    return float(np.median(values))


def text(rows: list[dict]) -> str:
    """The measured part of the page: what ended done, a table of medians, the effect of the delay."""
    sw = load_sweep(SWEEP)
    delays, sizes = sw.axes[DELAY], sw.axes[N]
    done = sum(r["status"] == "done" for r in rows)
    line = " | ".join

    def medians(column, fmt, **where):
        return line(format(_median(rows, column, n_ugv=n, **where), fmt) for n in sizes)

    table = [f"| UGVs | {line(str(n) for n in sizes)} |", "| --- |" + " --- |" * len(sizes),
             f"| formation reached (s), no delay | {medians('t_formation', '.1f', **{DELAY: delays[0]})} |",
             f"| formation reached (s), {delays[-1]:g} s delay | "
             f"{medians('t_formation', '.1f', **{DELAY: delays[-1]})} |",
             f"| largest neighbour error (%), every delay | {medians('max_neighbour_error_pct', '.3f')} |",
             f"| closest two UGVs (m), every delay | {medians('min_separation', '.2f')} |"]
    # The delay's effect: least-squares slope of the median formation time against the delay, per team size.
    slopes = [np.polyfit(delays, [_median(rows, "t_formation", n_ugv=n, **{DELAY: d}) for d in delays], 1)[0]
              for n in sizes]

    def spread(column):  # largest difference between the medians of the delays, over the team sizes
        return max(np.ptp([_median(rows, column, n_ugv=n, **{DELAY: d}) for d in delays]) for n in sizes)

    lo, hi = f"{min(slopes):.2f}", f"{max(slopes):.2f}"
    slope_range = lo if lo == hi else f"{lo} to {hi}"
    return "\n".join([
        fill(f"Measured by `python tools/sweep_doc.py`, which runs the sweep and rewrites this part (a test keeps "
        f"it current): {done} of {len(rows)} runs end `done`. Medians over the seeds:"),
        "",
        *table,
        "",
        fill(f"Each second of UAV delay adds {slope_range} s to the median formation "
        f"time (least-squares slope over the {len(delays)} delays, for each team size). The delay leaves the "
        f"spacing and the closest approach as they are: for a team size, the medians of the {len(delays)} "
        f"delays differ by at most {spread('max_neighbour_error_pct'):.3f} % and "
        f"{spread('min_separation'):.2f} m."),
    ]) + "\n"


def fill(paragraph: str) -> str:
    return textwrap.fill(paragraph, width=104, break_on_hyphens=False)


def render(page: str, rows: list[dict]) -> str:
    head, rest = page.split(START, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{START}\n{text(rows)}{END}{tail}"


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the page is out of date, and write nothing "
                                                         "(it still runs the 300 runs)")
    args = ap.parse_args()
    page = PAGE.read_text()
    new = render(page, rows())
    if args.check:
        sys.exit(0 if new == page else 1)
    PAGE.write_text(new)
