"""Progress bars for long jobs (a run, a sweep, animation frames, figures), all drawn by tqdm on stderr.

A bar is drawn only on a terminal, only once its job has taken DELAY_S (quick jobs print nothing), and
never with quiet=True (the command line's --quiet). It lives in report/ with the other views of a run,
out of the source hash that keys the compiled kernels (airground.jit)."""

import sys
import time

from tqdm import tqdm

DELAY_S = 0.5  # a job shorter than this shows no bar


def is_terminal(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


def progress_bar(total, desc: str, unit: str, quiet: bool = False, file=None, delay: float | None = None,
                 **options) -> tqdm:
    """A tqdm bar on file (default stderr) shown after delay s (default DELAY_S); disabled (every call a
    no-op) when quiet or file is not a terminal."""
    file = sys.stderr if file is None else file
    return tqdm(total=total, desc=desc, unit=unit, file=file, disable=quiet or not is_terminal(file),
                delay=DELAY_S if delay is None else delay, dynamic_ncols=True, **options)


class RunProgress:
    """progress(t_sim, duration) for simulate(): simulated time of the whole duration, the speed (simulated s
    per wall-clock s) and the time left if the run went on to its duration (a mission that ends sooner takes
    less).

    Use it as a context manager, so that the bar is cleared however the run ends."""

    def __init__(self, duration: float, desc: str, quiet: bool = False, file=None, delay: float | None = None,
                 **options):
        self.bar = progress_bar(duration, desc, "s", quiet=quiet, file=file, delay=delay, leave=False, **options,
                                bar_format="{desc}: {n:.1f} of {total:g} s simulated{postfix}, up to {remaining} "
                                           "left |{bar}|")
        self.bar.set_postfix_str("speed ?", refresh=False)
        self.t_last, self.wall_last, self.speed = 0.0, time.perf_counter(), None

    def __call__(self, t_sim: float, duration: float):
        now = time.perf_counter()
        step, wall = t_sim - self.t_last, now - self.wall_last
        if step > 0 and wall > 0:
            # The first chunk also holds any compiling: later chunks soon outweigh it.
            self.speed = step / wall if self.speed is None else 0.7 * self.speed + 0.3 * step / wall
            speed = f"{self.speed:,.0f}" if self.speed >= 10 else f"{self.speed:.2g}"
            self.bar.set_postfix_str(f"{speed}x real time", refresh=False)
        self.t_last, self.wall_last = t_sim, now
        self.bar.update(min(t_sim, duration) - self.bar.n)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.bar.close()
        return False
