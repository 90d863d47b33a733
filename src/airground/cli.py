"""airground: coordinated motion of UGVs and a quadrotor UAV. Every command is a library call plus printing.

Bad input (a scenario file, an argument) gets one sentence on stderr and exit code 2.
"""

import argparse
import math
import os
import shlex
import signal
import sys
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .scenario import MAX_COORD, MAX_SEED, ScenarioError, cautions, load_scenario

EXIT_BAD_INPUT = 2
MAX_FLY_S = 600.0  # s: fly logs every 1 ms step, about 0.2 MB per simulated second
MAX_NEAR_MISS = 100.0  # m: check --near-miss


def _number_in(option: str, v: float, lo: float, hi: float, lo_open: bool = False, unit: str = "") -> float:
    """An option's number, finite and in [lo, hi] ((lo, hi] with lo_open); else one sentence (ScenarioError)."""
    ok = math.isfinite(v) and (lo < v if lo_open else lo <= v) and v <= hi
    if not ok:
        rng = f"more than {lo:g} and at most {hi:g}{unit}" if lo_open else f"from {lo:g} to {hi:g}{unit}"
        raise ScenarioError(f"{option} {v:g} is not allowed; it must be a number {rng}.")
    return v


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: {message}; see '{self.prog} --help'.\n")


def _named(text: str) -> str:
    """--out's value: an empty name is no folder or file (it read as the current folder), and is refused."""
    if not text:
        raise argparse.ArgumentTypeError("an empty name is neither a folder nor a file")
    return text


TABLE_ROWS = 12  # past this many UGVs the table shows the largest errors only (summary.json has every row)
WORST_ROWS = 5


def _rows(rows: list) -> tuple[list, str]:
    """(index, row) of rows to print, and a line that says what was left out ("" when nothing)."""
    if len(rows) <= TABLE_ROWS:
        return list(enumerate(rows)), ""
    worst = sorted(range(len(rows)), key=lambda k: -rows[k]["error_pct"])[:WORST_ROWS]
    return [(k, rows[k]) for k in sorted(worst)], (f"  ... and {len(rows) - WORST_ROWS} more with smaller errors "
                                                    "(summary.json has every row)")


def format_table(s: dict, paper) -> str:
    """The paper's Table I/II layout: desired, actual and error per distance, the paper's numbers beside ours
    matched by UGV and by pair label (metrics.published_pairs); pairs the paper lists that are not neighbours
    in our final formation follow as "paper only" rows. A big team shows the rows with the largest errors
    (summary.json has them all)."""
    from .metrics import error_pct, published_pairs

    has_paper = bool(paper.neighbour_actual)
    head = f"{'distance':<14}{'desired':>9}{'actual':>9}{'error %':>9}"
    if has_paper:
        head += f"   {'paper':<8}{'actual':>8}{'error %':>9}"
    lines = [head, "-" * len(head)]
    rows, left_out = _rows(s["distance_to_target"])
    for _, r in rows:
        line = f"{r['ugv'] + ' to T':<14}{r['desired']:9.3f}{r['actual']:9.3f}{r['error_pct']:9.2f}"
        k = int(r["ugv"][1:]) - 1
        if has_paper and k < len(paper.distance_actual):
            pa = paper.distance_actual[k]
            line += f"   {'':<8}{pa:8.2f}{error_pct(pa, r['desired']):9.2f}"
        lines.append(line)
    if left_out:
        lines.append(left_out)
    published = published_pairs(paper)
    rows, left_out = _rows(s["neighbour_distance"])
    for _, r in rows:
        a, b = r["pair"]
        line = f"{a + ' to ' + b:<14}{r['desired']:9.3f}{r['actual']:9.3f}{r['error_pct']:9.2f}"
        if has_paper and frozenset((a, b)) in published:
            label, pa, pe = published.pop(frozenset((a, b)))
            line += f"   {label:<8}{pa:8.2f}{pe:9.2f}"
        lines.append(line)
    if left_out:
        lines.append(left_out)
    if has_paper:
        for label, pa, pe in published.values():
            lines.append(f"{'(paper only)':<14}{'':>9}{'':>9}{'':>9}   {label:<8}{pa:8.2f}{pe:9.2f}")
    lines.append("-" * len(head))
    if s["neighbour_distance"]:
        ours = (f"neighbour error max {s['max_neighbour_error_pct']:.2f} %, mean "
                f"{s['mean_neighbour_error_pct']:.2f} %")
    else:
        ours = f"no neighbour pairs: {len(s['survivors'])} UGV left"
    if has_paper and paper.neighbour_error_pct:
        pe = paper.neighbour_error_pct
        ours += f"   (paper: max {max(pe):.2f} %, mean {sum(pe) / len(pe):.2f} %)"
    lines.append(ours)
    against = " (against the target's motion)" if s.get("heading_reference") == "motion" else ""
    lines.append(f"heading error max {s['max_heading_error_deg']:.2f} deg{against}, min separation "
                 f"{s['min_separation']:.3f} m, collisions {s['collisions']}, UAV final error "
                 f"{s['uav_final_error'] * 100:.2f} cm")
    if s["min_obstacle_clearance"] is not None:
        lines.append(f"min clearance to obstacles {s['min_obstacle_clearance']:.3f} m")
    return "\n".join(lines)


COMPILING = ("airground: compiling the simulator, once after installing, editing or checking it out "
             "(one to two minutes on two cores)...")


@contextmanager
def _compile_notice(quiet: bool):
    """Say COMPILING on stderr (once) when numba starts to compile a kernel, that is when its cache does not
    hold it, whatever else the cache holds."""
    if quiet:
        yield
        return
    from numba.core import event

    class Notice(event.Listener):
        said = False

        def on_start(self, ev):
            if not self.said:
                self.said = True
                from tqdm import tqdm

                tqdm.write(COMPILING, file=sys.stderr)

        def on_end(self, ev):
            pass

    listener = Notice()
    event.register("numba:compile", listener)
    try:
        yield
    finally:
        event.unregister("numba:compile", listener)


# ---- what a run will take, before it runs -------------------------------------------------------------------

BASE_MEMORY = 300e6  # bytes: Python, numpy, numba and the compiled kernels
# Bytes per logged row, measured on airground's own files and arrays (a 1-hour escort and swarm-1000):
UGV_ROW_BYTES_RAW = 6 * 8 + 1  # pose and commands as float64, the phase as int8
UAV_ROW_BYTES_RAW = 23 * 8
# Up to sim.logstore.SPILL_BYTES of logs are kept in memory, then joined (twice that at most); past it every
# chunk goes to disk and the result reads it through memory maps, a chunk at a time (sim.logstore).
TRACKING_MEMORY = 128  # per UGV and logged time, the temporaries of metrics.tracking (a moving target)
SAVE_MEMORY = 600  # per CSV row of a chunk being written (sim.io.CHUNK_ROWS rows at a time): Python's strings
FIGURE_MEMORY = 64  # per UGV and logged time, matplotlib's copies of the lines it draws
MCAP_MEMORY = 2000  # per message: MCAP messages are built and sorted in memory
UGV_ROW_BYTES, UAV_ROW_BYTES, TRACKING_ROW_BYTES, BROADCAST_ROW_BYTES = 125, 420, 125, 95
MCAP_BYTES, RERUN_BYTES = 400, 60


def _log_rows(duration: float, dt: float, rate_hz: float) -> int:
    """Rows a log at rate_hz takes over duration (the engine logs every floor(1 / (rate dt)) control steps,
    and the final state)."""
    every = max(1, int(math.floor(1.0 / (rate_hz * dt) + 1e-9)))
    return int(round(duration / dt)) // every + 2


def estimate_run(sc, figures: bool = True, animate: bool = False, mcap: bool = False, rerun: bool = False) -> dict:
    """What a run of scenario sc will take at most (it may end before its duration): {"memory": bytes,
    "output": bytes, "scratch": bytes, "parts": {what: memory bytes}}, from the duration, the log rates, the
    team size and the network's ring of messages (longer, to cover network.ugv_timeout_s, when loss, jitter or
    range make links differ). The logs stream to disk in chunks (sim.logstore), so their memory is bounded;
    "scratch" is the disk they take beside the results folder during the run (freed at its end)."""
    from numba import get_num_threads

    from .brain.records import BROADCAST
    from .metrics import TRACKING_ROWS
    from .sim.build import held_steps, ring_steps
    from .sim.engine import UAV_LOG_COLUMNS, _log_every
    from .sim.io import CHUNK_ROWS
    from .sim.logstore import SPILL_BYTES

    n = sc.n_ugv
    dt = sc.sim.ugv_dt
    t_ugv = _log_rows(sc.duration, dt, sc.log.ugv_rate_hz)
    t_uav = _log_rows(sc.duration, dt, sc.log.uav_rate_hz)
    n_bcast = int(math.ceil(sc.duration * sc.network.uav_rate_hz)) + 2
    ring = ring_steps(sc)
    logs = t_ugv * n * UGV_ROW_BYTES_RAW + t_uav * UAV_ROW_BYTES_RAW
    chunk = 2000  # control steps: the engine's log buffers hold one chunk (simulate's chunk_steps)
    buffers = ((chunk // _log_every(sc.log.ugv_rate_hz, dt) + 3) * n * UGV_ROW_BYTES_RAW
               + (chunk // _log_every(sc.log.uav_rate_hz, dt) + 3) * UAV_LOG_COLUMNS * 8)
    parts = {
        "the logs (one chunk of sim.ugv_dt steps x team size, and up to 16 MiB kept in memory)":
            buffers + 2 * min(logs, SPILL_BYTES + buffers),
        "writing the CSV files (a chunk of rows at a time)": CHUNK_ROWS * SAVE_MEMORY,
        "the ring of UGV messages ((network.ugv_delay_s + network.jitter_s) / sim.ugv_dt x team size)":
            ring * n * 5 * 8,
        "the UAV broadcasts (duration x network.uav_rate_hz)": n_bcast * BROADCAST.itemsize * 2,
        "what the UGVs sense (a row per UGV for each thread)": get_num_threads() * n * 6 * 8,
    }
    if sc.network.per_link:
        held = held_steps(sc) - ring
        parts["the ring's messages kept for network.ugv_timeout_s (as network.loss, jitter_s or ugv_range is set)"] = (
            held * n * 5 * 8)
    if sc.network.ugv_range is not None:  # (per-link then)
        parts["the ring by sender that network.ugv_range reads (positions, send times, travel)"] = (
            held_steps(sc) * n * 4 * 8)
    if sc.target.moves:
        parts["the tracking errors of a moving target (a chunk of logged times at a time)"] = (
            min(t_ugv * n, TRACKING_ROWS + n) * TRACKING_MEMORY)
    if figures or animate:  # an upper bound: the rows they draw page in most of the memory maps, strided
        parts["the figures (duration x log.ugv_rate_hz x team size)"] = t_ugv * n * FIGURE_MEMORY + logs
    messages = t_ugv * (n + 2) + t_uav + n_bcast
    if mcap:
        parts["MCAP messages (--mcap)"] = messages * MCAP_MEMORY
    output = (t_ugv * n * UGV_ROW_BYTES + t_uav * UAV_ROW_BYTES + t_ugv * TRACKING_ROW_BYTES
              + n_bcast * BROADCAST_ROW_BYTES + 400 * n + 10_000)
    output += (2e6 if figures else 0) + (2e7 if animate else 0) + (messages * MCAP_BYTES if mcap else 0) + (
        messages * RERUN_BYTES if rerun else 0)
    scratch = logs if logs > SPILL_BYTES else 0
    return {"memory": BASE_MEMORY + sum(parts.values()), "output": output, "scratch": scratch, "parts": parts}


def machine_memory() -> float:
    """Physical memory of this machine, bytes (inf if unknown)."""
    try:
        return float(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return math.inf


def _size(text: str) -> float:
    """--max-memory: a size with its unit, such as 16G, 800M, 2T or 300000000B (decimal units; GB, MB, ... too).
    A bare number is refused: it read as GB, so 300000000 (bytes meant) was 300 PB, and 64B was 64 GB."""
    import re

    m = re.fullmatch(r"\s*(\d+(?:\.\d*)?|\.\d+)\s*(?:([kKmMgGtT])[bB]?|([bB]))\s*", text)
    if not m:
        raise argparse.ArgumentTypeError(f"{text!r} is not a size; give one with its unit, like 16G, 800M, 2T or "
                                         f"300000000B")
    value = float(m.group(1)) * {"": 1.0, "k": 1e3, "m": 1e6, "g": 1e9, "t": 1e12}[(m.group(2) or "").lower()]
    if not 0 < value <= 1e15:
        raise argparse.ArgumentTypeError(f"{text!r} is not allowed; give a size like 16G, from 1 byte to 1000T")
    return value


def _gb(v: float) -> str:
    return f"{v / 1e9:.3g} GB" if v >= 1e9 else f"{v / 1e6:.3g} MB"


def _check_budget(sc, out: Path, max_memory: float | None, **views) -> None:
    """Refuse, in one sentence, a run that would need more memory than allowed (half the machine's, or
    --max-memory) or write more than the free space where it goes."""
    import shutil

    est = estimate_run(sc, **views)
    limit = max_memory if max_memory is not None else machine_memory() / 2
    if est["memory"] > limit:
        what = max(est["parts"], key=est["parts"].get)
        allowed = (f"--max-memory {_gb(limit)}" if max_memory is not None else
                   f"half of this machine's {_gb(machine_memory())}")
        raise ScenarioError(f"{sc.source}: the run would need about {_gb(est['memory'])} of memory (the largest part, "
                            f"{_gb(est['parts'][what])}, for {what}), and {allowed} is allowed; shorten it, log less "
                            f"often, or raise the limit with --max-memory.")
    parent = Path(os.path.abspath(out))
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    try:
        usage = shutil.disk_usage(parent)
    except OSError:
        return
    if usage.total == 0:  # /proc, /sys: a file system of no size, which holds no results (root may "write" there)
        raise ScenarioError(f"{out} cannot be written: {parent} is on a file system of no size (such as /proc), "
                            "which holds no files; choose another --out.")
    free = usage.free
    if est["output"] + est["scratch"] > free:
        scratch = f" (and {_gb(est['scratch'])} of logs during the run)" if est["scratch"] else ""
        raise ScenarioError(f"{sc.source}: the run would write about {_gb(est['output'])}{scratch} into {out}, and "
                            f"{parent} has {_gb(free)} free; shorten it, log less often or choose another --out.")


def _warn(sc) -> None:
    """Print the scenario's cautions (scenario.cautions) on stderr, with --quiet too: they are about the run."""
    for text in cautions(sc):
        print(f"airground: warning: {sc.source}: {text}", file=sys.stderr)


def _cmd_run(args) -> int:
    from .report.progress import RunProgress
    from .sim.engine import simulate
    from .sim.io import DamagedRunError, ResultsWriter, drawable, save_files

    sc = load_scenario(args.scenario)
    _warn(sc)
    if args.seed is not None and not 0 <= args.seed <= MAX_SEED:
        raise ScenarioError(f"--seed {args.seed} is not allowed; it must be an integer from 0 to 2^63 - 1.")
    out = Path(args.out) if args.out is not None else Path("results") / sc.name
    _check_gif(args)
    _check_extras(mcap=args.mcap, rerun=args.rerun)
    _check_budget(sc, out, args.max_memory, figures=not args.no_figures, animate=args.animate, mcap=args.mcap,
                  rerun=args.rerun)
    # Everything that can refuse the run does so before it: the folder, its lock, the extras, the memory.
    with ResultsWriter(out, force=args.force) as writer:
        with _Signals() as signals:
            try:
                with RunProgress(sc.duration, sc.name, quiet=args.quiet) as progress:
                    # The logs stream to anonymous files in the fresh folder (sim.logstore): on the disk of
                    # the results, invisible, gone with the process.
                    result = simulate(sc, seed=args.seed, progress=progress, logs_dir=writer.stage)
            except KeyboardInterrupt:  # before its loop started (inside it, a signal stops the run cleanly)
                print(f"airground: interrupted before the run started; nothing was written to {out}.",
                      file=sys.stderr)
                return 130
            signals.hold()  # from here on until the files are whole, a signal is noted, not obeyed
            interrupted = result.status.label == "interrupted"
            saving = _SaveProgress(out, result) if interrupted or _big(result) else None
            save_files(result, writer.stage, saving)
            writer.commit()  # first: the run is kept whatever happens to the printing and the views
            if saving is not None:
                saving.done()
            held = signals.release()
        s = _print_outcome(result)
        if held:
            print(f"airground: stopped by a signal while saving; the run is whole in {out}/, its figures and "
                  f"logs were not drawn ('airground figures {out}' draws them).", file=sys.stderr)
            return 130
        try:
            part = drawable(result, out)
        except DamagedRunError as e:  # a run that diverged at once: saved, with nothing to draw
            print(f"airground: {e}", file=sys.stderr)
            part = None
        if part is not None and part is not result:
            print(f"airground: the run diverged at t = {result.t_end:g} s; its figures and logs show it up to t = "
                  f"{part.t_end:g} s, its last finite state.", file=sys.stderr)
        try:
            if part is not None:
                _write_views(part, out, figures=not args.no_figures, animate=args.animate, gif=args.gif,
                             mcap=args.mcap, rerun=args.rerun, quiet=args.quiet)
        except KeyboardInterrupt:
            print(f"airground: interrupted while drawing; the run is whole in {out}/, some of its figures and logs "
                  f"were not drawn.", file=sys.stderr)
            return 130
    print(f"wrote {out}/")
    if interrupted:
        return 130
    return 0 if s["status"] == "done" else 1


def _print_outcome(result) -> dict:
    """Print a run's outcome line (with why it diverged or stalled) and its table; returns its summary."""
    from .metrics import summary

    sc = result.scenario
    s = summary(result)
    tf = f"formation at {s['t_formation']:.2f} s" if s["t_formation"] is not None else "no formation"
    print(f"{sc.name}: {s['status']} at t = {s['t_end']:.2f} s ({tf}), {s['n_ugv']} UGVs, seed {s['seed']}")
    if result.diverged_vehicle:
        print(f"diverged: {result.diverged_vehicle} at t = {s['t_end']:.2f} s")
    if result.stall:
        print(f"stalled: {result.stall}")
    for event in _not_reached(sc, result.t_end):
        print(f"not reached: {event}")
    print(format_table(s, sc.paper))
    return s


def _not_reached(sc, t_end: float) -> list[str]:
    """The scheduled events of scenario sc that the run, ended at t_end, did not reach (a failure or an outage
    of the UAV link at or after its end, as when a shorter duration is tried): said, so that nobody reads the
    run as one with them."""
    out = [f"{f.ugv}'s failure at {f.at:g} s (the run ended at {t_end:.2f} s)" for f in sc.failures if f.at >= t_end]
    out += [f"the UAV link's outage from {t0:g} s (the run ended at {t_end:.2f} s)" for t0, _ in sc.network.outages
            if t0 >= t_end]
    return out


def _print_run(result, out: Path, args) -> int:
    """The outcome line and the table of a saved run, its views, and the exit code of launch."""
    s = _print_outcome(result)
    _write_views(result, out, figures=not args.no_figures, animate=args.animate, gif=args.gif, mcap=args.mcap,
                 rerun=args.rerun, quiet=getattr(args, "quiet", False))
    print(f"wrote {out}/")
    if result.status.label == "interrupted":
        return 130
    return 0 if s["status"] == "done" else 1


class _Signals:
    """SIGINT and SIGTERM for one run: before hold() both act as Ctrl-C (KeyboardInterrupt; inside simulate()
    its own handlers stop the run cleanly); between hold() and release() they are noted and ignored, so that
    the files being saved come out whole. Outside the main thread nothing changes."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.holding = False
        self.noted = []
        self.previous = {}

    def _handler(self, signum, frame):
        if self.holding:
            self.noted.append(signum)
            return
        raise KeyboardInterrupt

    def __enter__(self):
        try:
            for signum in self.SIGNALS:
                self.previous[signum] = signal.signal(signum, self._handler)
        except ValueError:  # not the main thread
            pass
        return self

    def hold(self):
        self.holding = True

    def release(self) -> list:
        """Stop holding; the signals noted meanwhile."""
        self.holding = False
        return self.noted

    def __exit__(self, *exc):
        for signum, handler in self.previous.items():
            signal.signal(signum, handler)
        return False


BIG_SAVE_ROWS = 500_000  # CSV rows: a save this large shows its progress


def _big(result) -> bool:
    return len(result.ugv_t) * result.n_ugv + len(result.uav_t) >= BIG_SAVE_ROWS


class _SaveProgress:
    """Progress of a save on stderr: one line per file (redrawn in place on a terminal)."""

    def __init__(self, out, result, stream=None):
        self.stream = stream if stream is not None else sys.stderr
        self.tty = getattr(self.stream, "isatty", lambda: False)()
        self.last = None
        self.shown = 0.0
        what = (f"interrupted at t = {result.t_end:.2f} s; saving what has run"
                if result.status.label == "interrupted" else "saving the run")
        self.stream.write(f"airground: {what} into {out}/ (further Ctrl-C or SIGTERM is ignored until the files "
                          f"are whole)\n")
        self.stream.flush()

    def __call__(self, name: str, fraction: float):
        import time

        now = time.monotonic()
        if name != self.last:
            if self.tty and self.last is not None:
                self.stream.write("\n")
            self.last, self.shown = name, -math.inf
        if self.tty and (now - self.shown >= 0.2 or fraction >= 1.0):
            self.stream.write(f"\rairground: saving {name} {100 * fraction:3.0f} %")
            self.shown = now
        elif not self.tty and fraction >= 1.0:
            self.stream.write(f"airground: saved {name}\n")
        self.stream.flush()

    def done(self):
        if self.tty:
            self.stream.write("\n")
        self.stream.write("airground: saved, the files are whole\n")
        self.stream.flush()




def _deploy_scenario(args):
    """The scenario and seed of a deploy command, checked before any network is opened."""
    sc = load_scenario(args.scenario)
    if args.seed is not None and not 0 <= args.seed <= MAX_SEED:
        raise ScenarioError(f"--seed {args.seed} is not allowed; it must be an integer from 0 to 2^63 - 1.")
    if getattr(args, "speed", 1.0) <= 0 or not np.isfinite(getattr(args, "speed", 1.0)):
        raise ScenarioError(f"--speed {args.speed} is not allowed; it must be a positive number.")
    for name, zero in (("wait", False), ("timeout", False), ("patience", True)):
        v = getattr(args, name, None)
        if v is not None and not (math.isfinite(v) and (v >= 0.0 if zero else v > 0.0)):
            raise ScenarioError(f"--{name} {v} is not allowed; it must be a {'non-negative' if zero else 'positive'} "
                                "number of seconds.")
    port = getattr(args, "port", None)
    if port is not None and not 1 <= port <= 65535:
        raise ScenarioError(f"--port {port} is not allowed; it must be a TCP port from 1 to 65535 (without --port, a "
                            "free one).")
    from .deploy.wire import check_prefix

    try:
        check_prefix(args.prefix)
    except ValueError as e:
        raise ScenarioError(str(e)) from None
    _check_gif(args)
    return sc, sc.seed if args.seed is None else args.seed


def _check_gif(args) -> None:
    """--gif makes the animation a GIF: without --animate there is none, and it is refused, not ignored."""
    if getattr(args, "gif", False) and not getattr(args, "animate", False):
        raise ScenarioError("--gif makes the animation a GIF instead of an MP4; it goes with --animate: pass both.")


def _log(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def _cmd_node(args) -> int:
    """A node's life; it then leaves at once: Zenoh's runtime can take seconds to wind down at interpreter exit,
    and a node must be gone within 2 s of the world."""
    code = _node(args)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _node(args) -> int:
    from .deploy.net import DeployError, check_endpoint

    sc, seed = _deploy_scenario(args)
    if args.role == "world":  # the world node runs the medium; a brain's node leaves the warning to it
        _warn(sc)
    try:
        if args.role == "ugv":
            if args.name not in sc.ugv_names:
                raise DeployError(f"{args.name} is not a UGV of {sc.name}; its UGVs are {sc.ugv_names[0]} .. "
                                  f"{sc.ugv_names[-1]}.", EXIT_BAD_INPUT)
        if args.role == "world":
            from .sim.io import check_results_folder

            out = Path(args.out)
            check_results_folder(out, args.force)
            check_endpoint(args.listen, "--listen")
            from .deploy import world

            result = world.run(sc, seed, args.listen, out, args.clock, args.speed, args.prefix, args.wait, args.force,
                               patience=args.patience, log=_log, launcher=args.launcher)
            if not args.no_figures:
                _write_views(result, out)
            _log(f"world: {sc.name} {result.status.label} at t = {result.t_end:.2f} s; wrote {out}/")
            return 130 if result.status.label == "interrupted" else (0 if result.status.label == "done" else 1)
        check_endpoint(args.connect, "--connect")
        check_endpoint(args.listen, "--listen")
        if args.role == "ugv":
            from .deploy import ugv_node

            return ugv_node.run(sc, args.name, seed, args.connect, args.listen, args.clock, args.prefix, args.timeout,
                                log=_log)
        from .deploy import uav_node

        return uav_node.run(sc, seed, args.connect, args.listen, args.clock, args.prefix, args.timeout, log=_log)
    except DeployError as e:
        print(f"airground: {e}", file=sys.stderr)
        return e.code


def _cmd_launch(args) -> int:
    from .deploy.launch import Launch, check_logs_folder, check_port
    from .deploy.net import DeployError
    from .jit import cache_is_warm
    from .sim.io import check_results_folder, load_result

    sc, seed = _deploy_scenario(args)
    _warn(sc)
    out = Path(args.out) if args.out else Path("results") / sc.name
    check_results_folder(out, args.force)  # before any node starts: the results are written at the end
    check_logs_folder(out, args.force)
    import zenoh  # noqa: F401  (fail here, with the extra's name, rather than in every node)

    try:
        check_port(args.port)
    except DeployError as e:
        print(f"airground: {e}", file=sys.stderr)
        return e.code

    if not cache_is_warm():
        print(COMPILING, file=sys.stderr)
    from .deploy import uav_node, ugv_node

    ugv_node.warm_up(sc)  # compile once here rather than in every node at the same time
    uav_node.warm_up(sc)
    old = _identity(out / "summary.json")  # --force: an old run stays whole until the new one replaces it
    launch = Launch(args.scenario, sc, out, args.seed, args.clock, args.speed, args.prefix, args.port, args.wait,
                    args.force, patience=args.patience)
    try:
        launch.start()
        rc = launch.wait()
    except DeployError as e:
        launch.stop()
        print(f"airground: {e}", file=sys.stderr)
        return e.code
    except KeyboardInterrupt:
        launch.stop()
        rc = 130
    if _identity(out / "summary.json") in (None, old):  # none, or still the old run's
        how = f", killed by {signal.Signals(-rc).name}" if rc is not None and rc < 0 else ""
        print(f"airground: the world wrote no results{how} ({launch.logs / 'world.log'}: "
              f"{_last(launch.logs / 'world.log')}).", file=sys.stderr)
        return 1 if rc is None or rc <= 0 else rc  # a world killed by a signal (rc < 0) is another end: 1
    return _print_run(load_result(out), out, args)


def _identity(path: Path):
    """What tells one file at path from another written there later (a run replaces its folder whole): its
    inode and modification time, or None when there is none."""
    try:
        st = path.stat()
    except OSError:
        return None
    return st.st_ino, st.st_mtime_ns


def _last(path: Path) -> str:
    from .deploy.launch import _last_line

    return _last_line(path)


def _check_extras(mcap=False, rerun=False):
    """The optional packages the asked-for logs need, before anything runs (ImportError naming the extra)."""
    from .report.common import require

    if mcap:
        require("mcap.writer", "--mcap")
    if rerun:
        require("rerun", "--rerun")


def _write_views(result, out: Path, figures=True, animate=False, gif=False, mcap=False, rerun=False, quiet=False):
    """Figures, animation and robotics logs of a run, into its results folder (each file whole or absent;
    progress bars unless quiet); a file that cannot be written is one sentence (ResultsFolderError)."""
    from . import report
    from .report.figures import FIGURES
    from .sim.io import ResultsFolderError, keep_user_file

    names = ([f"{name}.png" for name in FIGURES] if figures else []) + [
        name for name, on in (("mission.gif", animate and gif), ("mission.mp4", animate and not gif),
                              ("mission.mcap", mcap), ("mission.rrd", rerun)) if on]
    for name in names:
        keep_user_file(out / name)
    try:
        if figures:
            report.write_figures(result, out, progress=not quiet)
        if animate:
            report.write_animation(result, out / ("mission.gif" if gif else "mission.mp4"), progress=not quiet)
        if mcap:
            report.write_mcap(result, out / "mission.mcap")
        if rerun:
            report.write_rerun(result, out / "mission.rrd")
    except OSError as e:
        raise ResultsFolderError(f"{e.filename or out}: cannot be written ({e.strerror or e}).") from None


def _saved_run(run_dir, to_draw: bool = False):
    """The run saved in run_dir (DamagedRunError, one sentence, if it cannot be read); to_draw: the part of it
    that can be drawn (a diverged run up to its last finite state, said on stderr)."""
    from .sim.io import drawable, first_not_drawable, load_result

    result = load_result(run_dir)
    if not to_draw:
        return result
    part = drawable(result, run_dir)
    if part is not result:
        # A diverged run ends where it diverged; a damaged one is told at its first state not finite.
        diverged = result.status.label == "diverged"
        what = "diverged" if diverged else "has states that are not finite"
        t_bad = result.t_end if diverged else first_not_drawable(result)
        print(f"airground: {run_dir}: the run {what} at t = {t_bad:g} s; drawn up to t = {part.t_end:g} s, "
              "its last finite state.", file=sys.stderr)
    return part


def _cmd_animate(args) -> int:
    from .sim.io import results_lock

    with results_lock(args.run_dir):
        _write_views(_saved_run(args.run_dir, to_draw=True), Path(args.run_dir), figures=False, animate=True,
                     gif=args.gif,
                     quiet=args.quiet)
    print(f"wrote {Path(args.run_dir) / ('mission.gif' if args.gif else 'mission.mp4')}")
    return 0


def _cmd_figures(args) -> int:
    from .sim.io import results_lock

    with results_lock(args.run_dir):
        _write_views(_saved_run(args.run_dir, to_draw=True), Path(args.run_dir), quiet=args.quiet)
    print(f"wrote the figures into {args.run_dir}/")
    return 0


def _cmd_report(args) -> int:
    from .report import write_report
    from .report.figures import FIGURES
    from .sim.io import ResultsFolderError, keep_user_file, results_lock

    with results_lock(args.run_dir):
        _saved_run(args.run_dir, to_draw=True)  # says so if it is drawn in part
        for name in ["index.html", *(f"{f}.png" for f in FIGURES)]:  # (it draws the figures that are missing)
            keep_user_file(Path(args.run_dir) / name)
        try:
            path = write_report(args.run_dir)
        except OSError as e:
            raise ResultsFolderError(f"{e.filename or args.run_dir}: cannot be written ({e.strerror or e}).") from None
    print(f"wrote {path}")
    return 0


def _cmd_export(args) -> int:
    if not (args.mcap or args.rerun):
        raise ScenarioError("export needs --mcap, --rerun or both.")
    from .sim.io import results_lock

    _check_extras(mcap=args.mcap, rerun=args.rerun)
    with results_lock(args.run_dir):
        _write_views(_saved_run(args.run_dir, to_draw=True), Path(args.run_dir), figures=False, mcap=args.mcap,
                     rerun=args.rerun)
    print(f"wrote {', '.join(n for n, on in (('mission.mcap', args.mcap), ('mission.rrd', args.rerun)) if on)} "
          f"into {args.run_dir}/")
    return 0


def _cmd_sweep(args) -> int:
    from .jit import cache_is_warm
    from .sweep import check_out_folder, load_sweep, out_folder, run_sweep

    sw = load_sweep(args.sweep)
    check_out_folder(out_folder(sw, args.out))  # refused before the compile notice, as before any run
    warned = [(t, said[0]) for t in sw.tasks if (said := cautions(t.scenario))]
    if warned:
        first, text = warned[0]
        print(f"airground: warning: {len(warned)} of the sweep's {len(sw.tasks)} runs, the first with "
              f"{first.params}: {first.scenario.source}: {text}", file=sys.stderr)
    if not args.quiet and not cache_is_warm():  # the workers compile, out of sight of _compile_notice
        print(COMPILING, file=sys.stderr)
    try:
        out = run_sweep(sw, out_dir=args.out, scheduler=args.scheduler, workers=args.workers,
                        progress=not args.quiet, plot=not args.no_plot)
    except KeyboardInterrupt:  # the progress bar said where the finished runs are
        return 130
    print(f"wrote {out / 'runs.csv'}" + ("" if args.no_plot else f" and {out / 'sweep.png'}"))
    return 0


def _cmd_check(args) -> int:
    from .check import check_run

    if args.near_miss is not None:
        _number_in("--near-miss", args.near_miss, 0.0, MAX_NEAR_MISS, lo_open=True, unit=" m")
    _number_in("--max-saturation", args.max_saturation, 0.0, 1e9, unit=" s")
    if args.bounds is not None:
        for v in args.bounds:
            _number_in("--bounds", v, -MAX_COORD, MAX_COORD, unit=" m")
        x0, x1, y0, y1 = args.bounds
        if not (x0 < x1 and y0 < y1):
            raise ScenarioError(f"--bounds {x0:g} {x1:g} {y0:g} {y1:g} is not allowed; it must be XMIN XMAX YMIN "
                                "YMAX with XMIN < XMAX and YMIN < YMAX.")
    report = check_run(args.run_dir, near_miss=args.near_miss, max_saturation_s=args.max_saturation,
                       bounds=args.bounds)
    print(report.format())
    return 0 if report.passed else 1


def _cmd_fly(args) -> int:
    from .uav import fly, quadrotor_params, tilt

    _number_in("--duration", args.duration, 0.01, MAX_FLY_S, unit=" s")
    for option, point in (("--start", args.start), ("--goal", args.goal)):
        for v in point:
            _number_in(option, v, -MAX_COORD, MAX_COORD, unit=" m")
        if point[2] < 0.0:  # as a scenario's uav.position
            raise ScenarioError(f"{option} {' '.join(f'{v:g}' for v in point)} is below the ground; its z must be >= 0 "
                                "(up), m.")
    f = fly(args.start, args.goal, args.duration, quadrotor_params(args.params))
    print(f"final error {f.final_error * 100:.3f} cm, max tilt {np.degrees(tilt(f.x).max()):.2f} deg, "
          f"rotor speeds {np.array2string(f.w[-1], precision=2)} rad/s")
    return 0


def _cmd_list(args) -> int:
    import shutil
    import textwrap

    from .scenario import builtin_names

    names = builtin_names()
    width = max(map(len, names)) + 2
    # On a terminal, descriptions wrap under themselves; into a pipe, one line per scenario (for grep).
    columns = shutil.get_terminal_size().columns if sys.stdout.isatty() else 0
    for name in names:
        text = load_scenario(name).description
        if columns > width + 20:
            text = "\n".join(textwrap.wrap(text, columns - width - 1)).replace("\n", "\n" + " " * width)
        print(f"{name:<{width}}{text}")
    return 0


SCHEMA_FILE = "scenario.schema.json"


def _schema_text() -> str:
    import json

    from .scenario import json_schema

    return json.dumps(json_schema(), indent=2) + "\n"


def _schema_is_ours(path: Path) -> bool:
    """Whether path holds a JSON Schema that airground wrote (by its title): a newer one may replace it."""
    import json

    from .scenario import SCHEMA_TITLE

    try:
        return json.loads(path.read_text(encoding="utf-8")).get("title") == SCHEMA_TITLE
    except (OSError, ValueError, AttributeError):
        return False


def _write_text(path: Path, text: str, new: bool) -> None:
    """Write text into path, a new file when new (else a file of ours being replaced, or none): one sentence
    where it cannot be written."""
    if path.is_dir():
        raise ScenarioError(f"{path} is a folder; give the name of a file to write.")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ScenarioError(f"{path} cannot be written: its folder {path.parent} cannot be made "
                            f"({e.strerror or e}; is a part of the path a file?).") from None
    try:
        with open(path, "x" if new else "w", encoding="utf-8") as f:
            f.write(text)
    except FileExistsError:
        raise ScenarioError(f"{path} already exists (or is a link); airground never replaces a file it did not "
                            "write: give another name.") from None
    except OSError as e:
        raise ScenarioError(f"{path} cannot be written ({e.strerror or e}): give a place you can write to.") from None


def _cmd_schema(args) -> int:
    text = _schema_text()
    if args.out in (None, "-"):  # ("-": standard output, as the tools of the field read it, not a file named -)
        sys.stdout.write(text)
        return 0
    out = Path(args.out)
    ours = _schema_is_ours(out)
    if not ours and (out.exists() or out.is_symlink()) and not out.is_dir():
        raise ScenarioError(f"{out} already exists and is not airground's schema; 'airground schema' replaces only "
                            "a schema it wrote: give another name.")
    _write_text(out, text, new=not ours)
    print(f"wrote {args.out}")
    return 0


def _cmd_new(args) -> int:
    from importlib import resources

    path = Path(args.file)
    if path.suffix != ".toml":
        raise ScenarioError(f"{path}: a scenario file must end in .toml.")
    if path.exists() or path.is_symlink():
        raise ScenarioError(f"{path} already exists; 'airground new' never replaces a file: give another name.")
    starter = resources.files("airground").joinpath("starter.toml").read_text(encoding="utf-8")
    _write_text(path, f"#:schema ./{SCHEMA_FILE}\n" + starter, new=True)
    schema = path.parent / SCHEMA_FILE
    ours = _schema_is_ours(schema)
    absent = not (schema.exists() or schema.is_symlink())
    if ours or absent:  # an earlier one of ours, or none: (re)written for this version's keys
        _write_text(schema, _schema_text(), new=absent)
        print(f"wrote {path} and {schema}")
    else:
        print(f"wrote {path}; kept {schema}, which is not airground's schema", file=sys.stderr)
    print(f"next: edit it, then: airground run {shlex.quote(str(path))}")  # (pasted into a shell as it is)
    return 0


def _quiet(p, *aliases):
    p.add_argument("--quiet", *aliases, dest="quiet", action="store_true",
                   help="no progress bars and no compile notice on stderr (bars are drawn only on a terminal "
                        "anyway)")


def _run_dir(p):
    p.add_argument("run_dir", help="a results folder written by 'airground run' (it holds summary.json)")


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("airground")
    except PackageNotFoundError:  # run from a source tree that is not installed
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="airground", description=__doc__.splitlines()[0],
                     epilog="'airground COMMAND --help' tells each command's options. Start with 'airground list' "
                            "and 'airground run paper-3', or 'airground new my-team.toml' for a scenario of your "
                            "own (docs/scenario.md).")
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")
    p = sub.add_parser("run", help="run a scenario, print the table of final errors and write the results",
                       description="Run a scenario, print the table of final errors and write the results folder "
                                   "(docs/outputs.md).")
    p.add_argument("scenario", help="a built-in scenario name (see 'airground list') or a scenario file (.toml)")
    p.add_argument("--out", type=_named, metavar="DIR",
                   help="results folder (default: results/<scenario name>/ in the current folder)")
    p.add_argument("--seed", type=int, help="random seed, an integer from 0 to 2^63 - 1 (default: the scenario's "
                                            "seed key, 0 unless it sets one)")
    p.add_argument("--force", action="store_true", help="replace a results folder that already holds a run "
                                                        "(default: refuse)")
    p.add_argument("--no-figures", action="store_true", help="do not draw the figures (default: draw them)")
    p.add_argument("--animate", action="store_true", help="also write the top-view animation mission.mp4 "
                                                          "(default: no animation)")
    p.add_argument("--gif", action="store_true", help="with --animate: mission.gif instead of mission.mp4")
    p.add_argument("--mcap", action="store_true", help="also write mission.mcap, for Foxglove (extra 'logs')")
    p.add_argument("--rerun", action="store_true", help="also write mission.rrd, for Rerun (extra 'logs')")
    p.add_argument("--max-memory", type=_size, metavar="SIZE",
                   help="the memory a run may need, with its unit: 32G, 800M, 2T or bytes as 300000000B (default: "
                        "half of this machine's); larger runs are refused before they start")
    _quiet(p)
    p.set_defaults(func=_cmd_run)
    p = sub.add_parser("new", help="write a commented starter scenario file to edit",
                       description="Write a commented starter scenario (four UGVs, a UAV, a target) to FILE, and the "
                                   f"JSON Schema of the keys as {SCHEMA_FILE} beside it, for editors. Never "
                                   "replaces an existing FILE.")
    p.add_argument("file", metavar="FILE", help="the scenario file to write, e.g. my-team.toml")
    p.set_defaults(func=_cmd_new, compiles=False)
    p = sub.add_parser("schema", help="write the JSON Schema of scenario files, for editors (Taplo, Even Better "
                                      "TOML)",
                       description="Write the JSON Schema of scenario files, made from the same key table as "
                                   "docs/scenario.md. An editor that reads JSON Schema for TOML (Taplo, Even Better "
                                   "TOML) completes and checks the keys of a file whose first line is "
                                   f"'#:schema ./{SCHEMA_FILE}'.")
    p.add_argument("--out", type=_named, metavar="FILE", help="write it to FILE, a new file or a schema airground "
                                                              "wrote before, which it replaces (default: print it on "
                                                              "stdout, as with -)")
    p.set_defaults(func=_cmd_schema, compiles=False)
    p = sub.add_parser("list", help="list the built-in scenarios")
    p.set_defaults(func=_cmd_list, compiles=False)
    p = sub.add_parser("animate", help="write the animation of a saved run")
    _run_dir(p)
    p.add_argument("--gif", action="store_true", help="write mission.gif instead of mission.mp4")
    _quiet(p)
    p.set_defaults(func=_cmd_animate)
    p = sub.add_parser("figures", help="draw the figures of a saved run (PNG, into its folder)")
    _run_dir(p)
    _quiet(p)
    p.set_defaults(func=_cmd_figures)
    p = sub.add_parser("report", help="write index.html: one self-contained page of a saved run")
    _run_dir(p)
    p.set_defaults(func=_cmd_report)
    p = sub.add_parser("export", help="write robotics logs of a saved run: MCAP (Foxglove), Rerun (.rrd)")
    _run_dir(p)
    p.add_argument("--mcap", action="store_true", help="write mission.mcap, for Foxglove (extra 'logs')")
    p.add_argument("--rerun", action="store_true", help="write mission.rrd, for Rerun (extra 'logs')")
    p.set_defaults(func=_cmd_export)
    p = sub.add_parser("sweep", help="run a base scenario over parameter axes and seeds; one table of metrics",
                       description="Run a base scenario for every combination of axis values and seeds; write "
                                   "runs.csv and sweep.png (docs/sweep.md). Runs already done are not run again.")
    p.add_argument("sweep", help="a sweep file (.toml) or a built-in sweep name: " + ", ".join(_builtin_sweeps()))
    p.add_argument("--out", type=_named, metavar="DIR", help="results folder (default: results/sweep-<name>/)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on the Dask cluster at this scheduler address, "
                                                          "e.g. tcp://host:8786 (extra 'dask'; default: local "
                                                          "processes)")
    p.add_argument("--workers", type=int, metavar="N", help="local worker processes (default: one per CPU)")
    p.add_argument("--no-plot", action="store_true", help="do not draw sweep.png (default: draw it)")
    _quiet(p, "--no-progress")
    p.set_defaults(func=_cmd_sweep)
    p = sub.add_parser("check", help="check a saved run against safety rules; exit 1 if one is broken")
    _run_dir(p)
    p.add_argument("--near-miss", type=float, metavar="M", help="two UGVs closer than this are a near miss, m "
                                                                "(default: 2 ugv.radius + 0.05)")
    p.add_argument("--max-saturation", type=float, default=0.5, metavar="S",
                   help="time a UAV rotor may spend at its speed limit, s (default: 0.5)")
    p.add_argument("--bounds", type=float, nargs=4, metavar=("XMIN", "XMAX", "YMIN", "YMAX"),
                   help="the arena, m: every UGV must stay inside it (default: no arena)")
    p.set_defaults(func=_cmd_check)
    p = sub.add_parser("node", help="run one robot's brain, or the world, as a process on a Zenoh network "
                                    "(docs/deploy.md; extra 'deploy')")
    roles = p.add_subparsers(dest="role", required=True, parser_class=_Parser,
                             help="which node: ugv (one UGV's brain), uav (the UAV's) or world (the bodies)")
    for role, text in (("ugv", "one UGV's brain"), ("uav", "the UAV's brain (mission side and controller)"),
                       ("world", "the stand-in for the robots' bodies: plants, sensing, the medium's failures, "
                                 "the results folder")):
        r = roles.add_parser(role, help=text)
        if role == "ugv":
            r.add_argument("name", help="which UGV: R1 .. Rn")
        r.add_argument("scenario", help="a built-in scenario name or a scenario file (the same on every node)")
        r.add_argument("--seed", type=int, help="override the scenario's seed (the same on every node)")
        r.add_argument("--clock", choices=["wall", "lockstep"], default="wall",
                       help="wall: real time; lockstep: step by step with the world (default wall)")
        r.add_argument("--prefix", default="airground", help="the team's key-expression prefix (default airground)")
        if role == "world":
            r.add_argument("--listen", default="tcp/127.0.0.1:7447",
                           help="the endpoint the nodes connect to (default tcp/127.0.0.1:7447)")
            r.add_argument("--out", type=_named, required=True, help="results directory")
            r.add_argument("--force", action="store_true", help="replace an existing results directory")
            r.add_argument("--no-figures", action="store_true", help="do not draw the figures")
            r.add_argument("--speed", type=float, default=1.0, help="wall clock: times real time (default 1)")
            r.add_argument("--wait", type=float, default=60.0, help="how long to wait for the team to join, s")
            r.add_argument("--patience", type=float, default=0.1,
                           help="wall clock: how long to wait for a late UGV command before the robot keeps its last "
                                "one, s of wall time (the clock slips by the wait); 0: never wait (default 0.1)")
            r.add_argument("--launcher", type=int, metavar="PID",
                           help="end the run as Ctrl-C does once the process PID, this node's parent, is gone "
                                "(airground launch passes its own; default: none)")
        else:
            r.add_argument("--connect", default="tcp/127.0.0.1:7447", help="the world's endpoint")
            r.add_argument("--listen", default="tcp/127.0.0.1:0",
                           help="this node's endpoint, for the other nodes (default tcp/127.0.0.1:0; on a network: "
                                "tcp/0.0.0.0:0)")
            r.add_argument("--timeout", type=float, default=4.0, help="give up reaching the world after this, s")
        r.set_defaults(func=_cmd_node)
    p = sub.add_parser("launch", help="run a scenario with every robot in its own process over Zenoh on loopback, "
                                      "print the table of final errors and write the results (extra 'deploy')")
    p.add_argument("scenario", help="a built-in scenario name (see 'airground list') or a scenario file (.toml)")
    p.add_argument("--out", type=_named, metavar="DIR", help="results folder (default: results/<scenario name>/)")
    p.add_argument("--seed", type=int, help="random seed, an integer from 0 to 2^63 - 1 (default: the scenario's)")
    p.add_argument("--force", action="store_true", help="replace a results folder that already holds a run")
    p.add_argument("--no-figures", action="store_true", help="do not draw the figures")
    p.add_argument("--animate", action="store_true", help="also write mission.mp4")
    p.add_argument("--gif", action="store_true", help="with --animate: a GIF instead of an MP4")
    p.add_argument("--mcap", action="store_true", help="also write mission.mcap (Foxglove); extra 'logs'")
    p.add_argument("--rerun", action="store_true", help="also write mission.rrd (Rerun); extra 'logs'")
    p.add_argument("--clock", choices=["wall", "lockstep"], default="wall",
                   help="wall: every node in real time; lockstep: the world waits for every command of each step, "
                        "and the results are airground run's, byte for byte (default wall)")
    p.add_argument("--speed", type=float, default=1.0,
                   help="wall clock: run this many times faster than real time (default: 1)")
    p.add_argument("--prefix", default="airground",
                   help="the team's Zenoh key-expression prefix (default: airground)")
    p.add_argument("--port", type=int, help="the world's loopback TCP port (default: a free one)")
    p.add_argument("--wait", type=float, default=120.0,
                   help="how long the world waits for the nodes to come up, s (default: 120)")
    p.add_argument("--patience", type=float, default=0.1,
                   help="wall clock: how long the world waits for a late UGV command, s of wall time (default 0.1)")
    p.set_defaults(func=_cmd_launch)
    p = sub.add_parser("fly", help="fly the quadrotor alone from a start to a goal and print the result",
                       description="Fly the quadrotor alone, from hovering at START along a minimum-jerk path to "
                                   "GOAL (cruise 2 m/s, acceleration 1 m/s^2; UAV 1 ms RK4 steps), and print the "
                                   "final position error, the largest tilt and the final rotor speeds.")
    p.add_argument("--start", type=float, nargs=3, default=[-12.0, -9.0, 3.0], metavar=("X", "Y", "Z"),
                   help="start position, hovering, m (default: -12 -9 3)")
    p.add_argument("--goal", type=float, nargs=3, default=[0.0, 0.0, 3.0], metavar=("X", "Y", "Z"),
                   help="goal position, m (default: 0 0 3, a 15 m transfer from the default start)")
    p.add_argument("--duration", type=float, default=25.0, metavar="S",
                   help="simulated flight time, s (default: 25)")
    p.add_argument("--params", default="bresciani", choices=["bresciani", "os4"],
                   help="quadrotor parameter set (default: bresciani)")
    p.set_defaults(func=_cmd_fly)
    return parser


def _builtin_sweeps() -> list[str]:
    from .sweep import builtin_sweeps

    return builtin_sweeps()


def _sigterm_as_ctrl_c(signum, frame):
    raise KeyboardInterrupt


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from .sim.io import DamagedRunError, ResultsExistError, ResultsFolderError

    try:  # SIGTERM does what Ctrl-C does, in every command; and SIGINT does it even where the shell that
        # started airground ignored it (a background job of a script), which Python would otherwise keep
        previous = signal.signal(signal.SIGTERM, _sigterm_as_ctrl_c)
        previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    except ValueError:  # not the main thread
        previous = previous_int = None
    try:
        if not str(getattr(args, "run_dir", "x")).strip():  # Path("") would be the current folder
            raise ScenarioError("the results folder is an empty name; give the folder of a run.")
        with _compile_notice(getattr(args, "quiet", False) or not getattr(args, "compiles", True)):
            return args.func(args)
    except KeyboardInterrupt:
        print(f"airground: {args.command} interrupted.", file=sys.stderr)
        return 130
    except (ScenarioError, ResultsExistError, ResultsFolderError, DamagedRunError) as e:
        print(f"airground: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ImportError as e:  # an optional extra that is not installed; the message names it
        if getattr(e, "name", None) == "zenoh":
            e = "the deploy commands need eclipse-zenoh: pip install 'airground[deploy]'."
        print(f"airground: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # the reader of our output went away (e.g. | head): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
            signal.signal(signal.SIGINT, previous_int)


if __name__ == "__main__":
    sys.exit(main())
