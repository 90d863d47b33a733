"""Many runs (seeds x parameters) of one base scenario on a parallel engine: one tidy table and a plot.

A sweep file (docs/sweep.md) names a base scenario, the seeds and the axes (dotted scenario keys ->
values). load_sweep() validates it and builds every run's scenario up front; run_sweep() runs what is
not already in DIR/runs.partial.jsonl on local processes or a Dask cluster, through one function
run_one(task) -> row, and writes DIR/runs.csv (one row per run, in task order) and DIR/sweep.png.
"""

import csv
import dataclasses
import hashlib
import itertools
import json
import math
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from .scenario import (
    MAX_SEED,
    MAX_UGV,
    Scenario,
    ScenarioError,
    key_unit,
    load_scenario,
    name_and_description,
    read_toml,
)
from .swarm import random_poses
from .values import is_integer, is_number, listed, shortened

BUILTIN_PACKAGE = "airground.sweeps"
PARTIAL = "runs.partial.jsonl"
TABLE = "runs.csv"
FIGURE = "sweep.png"
N_UGV = "n_ugv"
OUTPUTS = (PARTIAL, TABLE, FIGURE)  # all that a sweep writes into its folder (and hidden temporary files)
TOP_LEVEL = {"name": "sweep name, used in the default output folder results/sweep-<name>/",
             "description": "free text",
             "base": "built-in scenario name or path to a scenario file (relative to the sweep file)",
             "seeds": "a count n (seeds 0..n-1) or a list of seeds",
             "set": "table of dotted scenario keys -> one value, applied to the base for every run",
             "axes": "table of dotted scenario keys (or n_ugv) -> list of values"}
MAX_RUNS = 100_000  # runs in one sweep: every run's scenario is built and validated up front
MAX_WORKERS = 256  # local worker processes
MIN_START_SIDE = 2.0  # m, the n_ugv start rectangle is at least this wide and tall
MIN_START_GAP = 1.0  # m, and UGVs start at least this (and 4 ugv.radius) apart
# Summary keys that describe a run rather than measure it: in the table, not plotted.
NOT_PLOTTED = {"seed", "n_ugv", "d_targ", "d_neigh"}
# The columns of runs.csv as sweep.png labels them: column -> (what it is, unit). Scenario keys (the axes)
# take their unit from the key's declaration (scenario.key_unit).
_TRACKING = {"uav_error": ("UAV from the target", "m"), "max_radius_error": ("largest radius error", "m"),
             "max_neighbour_error_pct": ("largest neighbour error", "%"),
             "centroid_error": ("UGV centroid from the target", "m")}
COLUMNS = {
    "n_ugv": ("team size", "UGVs"),
    "seed": ("seed", ""),
    "t_end": ("end of the run", "s"),
    "t_formation": ("formation reached", "s"),
    "t_uav_on_target": ("UAV on target", "s"),
    "t_bound": ("earliest possible formation", "s"),
    "t_done_over_t_bound": ("formation time / earliest possible", "x t_bound"),
    "d_targ": ("circle radius", "m"),
    "d_neigh": ("neighbour distance", "m"),
    "max_distance_error_pct": ("largest distance error", "%"),
    "max_neighbour_error_pct": ("largest neighbour error", "%"),
    "mean_neighbour_error_pct": ("mean neighbour error", "%"),
    "max_heading_error_deg": ("largest heading error", "deg"),
    "min_separation": ("closest two UGVs", "m"),
    "min_obstacle_clearance": ("closest to an obstacle", "m"),
    "collisions": ("collisions", "count"),
    "uav_final_error": ("UAV final error", "m"),
    "uav_saturated_time": ("UAV rotors saturated", "s"),
    "wall_time_s": ("wall-clock time", "s"),
    **{f"tracking_final_{k}": (f"final: {what}", unit) for k, (what, unit) in _TRACKING.items()},
    **{f"tracking_max_{k}": (f"in formation, max: {what}", unit) for k, (what, unit) in _TRACKING.items()},
}


def column_label(column: str) -> str:
    """An axis label of a runs.csv column with its unit: "t_formation: formation reached (s)",
    "network.uav_delay_s (s)"; the bare name when its unit is not known."""
    if column in COLUMNS:
        what, unit = COLUMNS[column]
        return f"{column}: {what}" + (f" ({unit})" if unit else "")
    unit = key_unit(column)
    return f"{column} ({unit})" if unit else column


def _unit_after(column: str) -> str:
    """" s" after a value of column, or "" (no unit, a count)."""
    unit = COLUMNS[column][1] if column in COLUMNS else key_unit(column)
    if unit in ("", "count", "UGVs") or ", " in unit:  # (a list's entries in several units: the label has them)
        return ""
    return unit if unit == "%" else f" {unit}"


class SweepError(ScenarioError):
    """A sweep file or sweep option that cannot be used; the message is one sentence for people."""


@dataclass(frozen=True)
class Task:
    """One run: the axis values, the seed and the scenario they make; key identifies it for resuming."""

    params: dict
    seed: int
    scenario: Scenario = field(repr=False)
    key: str


@dataclass(frozen=True)
class Sweep:
    """A validated sweep file with every run's scenario built (tasks in the deterministic task order)."""

    name: str
    description: str
    source: str
    base: Scenario = field(repr=False)
    seeds: tuple
    axes: dict
    tasks: tuple = field(repr=False)


# ---------------------------------------------------------------------------------------------------
# The sweep file

def builtin_sweeps() -> list[str]:
    return sorted(p.name[:-5] for p in resources.files(BUILTIN_PACKAGE).iterdir() if p.name.endswith(".toml"))


def load_sweep(path_or_name) -> Sweep:
    """A built-in sweep by name (e.g. "delay-vs-team") or a sweep file by path, validated; raises SweepError.

    Every run's scenario is built and validated here, so a bad axis value fails before anything runs.
    """
    if not isinstance(path_or_name, (str, os.PathLike)):
        raise SweepError(f"{shortened(repr(path_or_name))} is not a sweep; give a built-in name (a str) or the path "
                         "of a sweep file.")
    raw, source, folder, stem = read_toml(path_or_name, BUILTIN_PACKAGE, "sweep", SweepError)
    return sweep_from_dict(raw, source, folder, default_name=stem)


def sweep_from_dict(d: dict, source: str = "<dict>", folder: Path | None = None,
                    default_name: str = "sweep") -> Sweep:
    """Validate a plain dictionary (as read from TOML) into a Sweep; base paths are relative to folder."""
    for k in d:
        if k not in TOP_LEVEL:
            raise SweepError(f"{source}: unknown key {k}; allowed keys: {', '.join(TOP_LEVEL)}.")
    for k in ("base", "seeds"):
        if k not in d:
            raise SweepError(f"{source}: missing required key {k} ({TOP_LEVEL[k]}).")
    try:
        name, description = name_and_description(d, source, default_name)
    except ScenarioError as e:
        raise SweepError(str(e)) from None
    seeds = _seeds(source, d["seeds"])
    base = _base(source, d["base"], folder)
    changes = _flat_table(source, "set", d.get("set", {}))
    if "seed" in changes:
        raise SweepError(f"{source}: [set] cannot set seed; every combination runs once per seed of the top-level "
                         "key seeds (a count n for seeds 0 to n-1, or a list of seeds).")
    axes = {k: _axis_values(source, k, v) for k, v in _flat_table(source, "axes", d.get("axes", {})).items()}
    if changes:  # (with n_ugv, the base's own team runs nowhere: each run's whole is checked with its team)
        base = _changed(base, changes, f"{source} [set]", whole=N_UGV not in axes)
    if "seed" in axes:
        raise SweepError(f"{source}: [axes] cannot sweep seed; list the seeds in the top-level key seeds.")
    for a in axes:
        inner = next((b for b in axes if b.startswith(a + ".")), None)
        if inner is not None:
            raise SweepError(f"{source}: [axes] sweeps both {a} and {inner}, which lies inside it, so that one would "
                             "silently override the other; sweep one of the two.")
    if N_UGV in axes and "ugv.poses" in axes:
        raise SweepError(f"{source}: [axes] cannot sweep both n_ugv and ugv.poses; n_ugv places the UGVs.")
    n_runs = math.prod(len(v) for v in axes.values()) * len(seeds)
    if n_runs > MAX_RUNS:
        raise SweepError(f"{source}: the sweep has {n_runs} runs ({len(seeds)} seeds x "
                         f"{' x '.join(str(len(v)) for v in axes.values()) or '1'} combinations); at most {MAX_RUNS} "
                         "are allowed, split it into several sweeps.")
    return Sweep(name=name, description=description, source=source, base=base, seeds=seeds, axes=axes,
                 tasks=tuple(_tasks(source, base, axes, seeds)))


def _fail(source, keypath, value, allowed):
    raise SweepError(f"{source}: {keypath} = {value!r} is not allowed; {allowed}.")


def _seeds(source, v) -> tuple:
    if is_integer(v) and 1 <= v <= MAX_RUNS:
        return tuple(range(v))
    if (isinstance(v, list) and 0 < len(v) <= MAX_RUNS and all(is_integer(s) and 0 <= s <= MAX_SEED for s in v)
            and len(set(v)) == len(v)):
        return tuple(v)
    shown = v if not isinstance(v, list) or len(v) <= 10 else f"<a list of {len(v)}>"
    _fail(source, "seeds", shown, f"it must be a count from 1 to {MAX_RUNS} or a non-empty list of at most "
          f"{MAX_RUNS} distinct integers from 0 to 2^63 - 1")


def _base(source, v, folder) -> Scenario:
    if not isinstance(v, str) or not v:
        _fail(source, "base", v, "it must be a built-in scenario name or a path to a scenario file")
    path = Path(v)
    if path.suffix == ".toml" and folder is not None and not path.is_absolute():
        path = folder / path
    try:
        return load_scenario(path if path.suffix == ".toml" else v)
    except ScenarioError as e:
        raise SweepError(f"{source}: base = {v!r} cannot be used: {e}") from None


def _flat_table(source, name, t, prefix="") -> dict:
    """A table of dotted keys; nested tables (network.uav_delay_s written unquoted) are flattened. A key written
    both ways ("network.uav_delay_s" and network.uav_delay_s) is refused: one of the two would be lost."""
    if not isinstance(t, dict):
        _fail(source, f"[{name}]", t, "it must be a table of dotted scenario keys")
    out = {}
    for k, v in t.items():
        inner = _flat_table(source, name, v, f"{prefix}{k}.") if isinstance(v, dict) else {prefix + k: v}
        for kk, vv in inner.items():
            if kk in out:
                raise SweepError(f"{source}: [{name}] {kk} is written twice (as a quoted key and as a dotted key or "
                                 "table); write it once.")
            out[kk] = vv
    return out


def _axis_values(source, k, v) -> tuple:
    if not isinstance(v, list) or not v:
        _fail(source, f"axes.{k}", v, "it must be a non-empty list of values")
    if len({_same(x) for x in v}) != len(v):
        _fail(source, f"axes.{k}", v, "its values must be distinct")
    if k == N_UGV and not all(is_integer(n) and 2 <= n <= MAX_UGV for n in v):
        _fail(source, f"axes.{k}", v, f"it must be a list of integers from 2 to {MAX_UGV}")
    return tuple(v)


def _same(v):
    """A hashable form of a value as read from TOML or JSON, the same for values that are equal as numbers (1 and
    1.0; NaN and NaN), lists as tuples and tables with their keys sorted: for telling axis values apart and for
    grouping them in the plot."""
    if isinstance(v, bool):
        return ("bool", v)  # not the number 1
    if isinstance(v, float) and math.isnan(v):
        return ("nan",)
    if isinstance(v, (list, tuple)):
        return ("list", tuple(map(_same, v)))
    if isinstance(v, dict):
        return ("table", tuple(sorted((k, _same(x)) for k, x in v.items())))
    return v


def _as_number_equals(v):
    """v with every whole float as an int (0.0 -> 0), in lists and tables too: one spelling of values equal as
    numbers (a sweep file that wrote [0, 0.5] for [0.0, 0.5] ran its saved runs again)."""
    if isinstance(v, dict):
        return {k: _as_number_equals(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_as_number_equals(x) for x in v]
    if isinstance(v, float) and v.is_integer() and abs(v) < 2.0 ** 53:
        return int(v)
    return v


def _changed(sc: Scenario, changes: dict, where: str, whole: bool = True) -> Scenario:
    """sc with dotted keys changed and validated (each key only, not the whole against itself, unless whole:
    Scenario.drafted); a ScenarioError names `where`."""
    try:
        sc = dataclasses.replace(sc, source=where)
        return sc.replace(**changes) if whole else sc.drafted(**changes)
    except ScenarioError as e:
        raise SweepError(str(e)) from None


def place_ugvs(base: Scenario, n: int, seed: int, radius: float, target=None, obstacles=()) -> tuple:
    """Start poses ((x, y, psi), ...) of n UGVs, uniform in the base scenario's start rectangle.

    The rectangle is the bounding box of the base's start positions, widened about its centre to at
    least MIN_START_SIDE per side. Positions are at least max(4 radius, MIN_START_GAP) apart and where a
    scenario may start a UGV: at least radius from the target (x, y) and outside every obstacle by at
    least radius (rejection sampling, 100 n draws at most); headings uniform in [-pi, pi). The generator
    is seeded from (seed, n), so the poses are reproducible; where no position is refused for the target
    or an obstacle, they are those drawn without them.
    """
    xy = np.array([p[:2] for p in base.ugv.poses])
    centre = (xy.min(axis=0) + xy.max(axis=0)) / 2
    half = np.maximum((xy.max(axis=0) - xy.min(axis=0)) / 2, MIN_START_SIDE / 2)
    lo, hi = centre - half, centre + half
    gap = max(4 * radius, MIN_START_GAP)

    def allowed(p) -> bool:
        return ((target is None or math.dist(p, target[:2]) >= radius)
                and all(o.distance(p)[0] >= radius for o in obstacles))

    try:
        poses = random_poses(np.random.default_rng((seed, n)), n, lo, hi, gap, allowed=allowed)
    except ValueError as e:
        clear = [what for what, kept in (("the target", target is not None), ("the obstacles", obstacles)) if kept]
        raise ValueError(f"{e}{' and clear of ' + ' and '.join(clear) if clear else ''} (seed {seed})") from None
    return tuple(tuple(float(v) for v in p) for p in poses)


def _tasks(source, base, axes, seeds):
    """Every (combination, seed) in order: the first axis varies slowest, the seed fastest."""
    for combo in itertools.product(*axes.values()):
        params = dict(zip(axes, combo))
        where = f"{source} [axes] " + ", ".join(f"{k} = {v!r}" for k, v in params.items())
        changes = {k: v for k, v in params.items() if k != N_UGV}
        # With a team of its own the whole is checked with that team (the formation against its size), not the
        # base's: the placement takes the run's radius, target and obstacles from a draft.
        sc = _changed(base, changes, where, whole=N_UGV not in params)
        for seed in seeds:
            run_sc = sc
            if N_UGV in params:
                try:
                    poses = place_ugvs(base, params[N_UGV], seed, sc.ugv.radius, sc.target.position, sc.obstacles)
                except ValueError as e:
                    raise SweepError(f"{where}: {e}.") from None
                # The published numbers in [paper] belong to the base's own UGVs.
                run_sc = _changed(base, {**changes, "ugv.poses": [list(p) for p in poses], "paper": None}, where)
            yield Task(params=params, seed=seed, scenario=run_sc, key=_task_key(params, seed, run_sc))


def _task_key(params, seed, sc) -> str:
    """Hash of the axis values (numbers equal as numbers the same: 0 and 0.0), the seed and the whole scenario
    of the run (base and [set] included)."""
    text = json.dumps([_as_number_equals(params), seed, sc.to_dict()], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


# ---------------------------------------------------------------------------------------------------
# One run

def _plain(v):
    """numpy scalars -> Python scalars, so rows pickle, serialise and repr the same everywhere."""
    return v.item() if isinstance(v, np.generic) else v


def run_one(task: Task) -> dict:
    """Run one task and return its row; an exception becomes status "error" with a message, never raised."""
    from .metrics import summary
    from .sim.engine import simulate
    from .sim.io import json_safe

    start = time.perf_counter()
    try:
        s = json_safe(summary(simulate(task.scenario, seed=task.seed)))  # as summary.json: NaN (diverged) is null
        metrics = {k: _plain(v) for k, v in s.items()
                   if k not in ("scenario", "seed", "tracking") and not isinstance(v, (list, dict, tuple))}
        # A moving target's tracking errors, one column each: tracking_final_<error>, tracking_max_<error>.
        for part, values in (s["tracking"] or {}).items():
            prefix = "tracking_final_" if part == "final" else "tracking_max_"
            metrics.update({prefix + k: _plain(v) for k, v in values.items()})
        message = ""
    except Exception as e:  # noqa: BLE001 - any failure of a run is data, not a crash of the sweep
        metrics = {"status": "error"}
        message = f"{type(e).__name__}: {e}".replace("\n", " ")
    return _row(task, metrics, time.perf_counter() - start, message)


def _row(task: Task, metrics: dict, wall_time_s: float, message: str) -> dict:
    return {**task.params, "seed": task.seed, **metrics, "wall_time_s": wall_time_s, "message": message}


# ---------------------------------------------------------------------------------------------------
# The engines and the whole sweep

@contextmanager
def _engine(scheduler, workers, n_tasks):
    """A concurrent.futures Executor: local processes (spawn), or a Dask cluster at the scheduler address."""
    if scheduler is None:
        n = min(workers or os.cpu_count() or 1, n_tasks)
        ex = ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"),
                                 initializer=_worker_start, initargs=(os.getpid(),))
        try:
            yield ex
        except BaseException:  # interrupted or failed: the runs in flight are not waited for
            _kill_workers(ex)
            raise
        finally:
            ex.shutdown(wait=True, cancel_futures=True)
        return
    try:
        from dask.distributed import Client
    except ImportError:
        raise SweepError("a Dask scheduler was given but Dask is not installed; install the extra with "
                         "pip install 'airground[dask]'.") from None
    try:
        client = Client(scheduler, timeout="20s")
    except (OSError, TimeoutError, ValueError) as e:
        raise SweepError(f"cannot connect to the Dask scheduler at {scheduler} ({e}).") from None
    with client, client.get_executor(pure=False) as ex:
        yield ex


def _worker_start(parent: int):
    """In each local worker process: end with the parent, however it ends (Linux: the kernel kills the worker
    when its parent dies; elsewhere, and as a fallback, a thread checks the parent every second), and leave
    Ctrl-C to the parent, which stops the workers itself (a run in progress still stops cleanly on it)."""
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import ctypes

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):
        pass

    def watch():
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    if os.getppid() != parent:  # the parent died before the kernel was told
        os._exit(1)
    threading.Thread(target=watch, name="airground-parent-watch", daemon=True).start()


def _kill_workers(ex):
    """Stop the worker processes of a ProcessPoolExecutor now, runs in progress and all."""
    for p in list((getattr(ex, "_processes", None) or {}).values()):
        try:
            p.kill()
        except (OSError, ValueError):
            pass


def read_partial(path: Path) -> dict:
    """Rows already finished, by task key, from a runs.partial.jsonl: one {"key": ..., "row": {...}} a line. A line
    that does not hold a whole, well-typed row (_is_whole_row) is ignored, as a line cut short by an interrupt is,
    so that its run is run again; of several whole rows of one key, the last counts."""
    rows = {}
    if path.exists():
        statuses = _saved_statuses()
        for line in path.read_bytes().splitlines():
            rec = _record(line)
            if rec is not None and _is_whole_row(rec.get("row"), statuses):
                rows[rec["key"]] = rec["row"]
    return rows


def _record(line: bytes) -> dict | None:
    """A line of runs.partial.jsonl as a JSON object with a string key, or None."""
    try:
        rec = json.loads(line)
    except (ValueError, RecursionError):  # not JSON, not UTF-8, or nested beyond reading
        return None
    return rec if isinstance(rec, dict) and isinstance(rec.get("key"), str) else None


def _saved_statuses() -> set:
    """The status of a saved row: how a run ended (a run cut short by Ctrl-C is not saved), or error."""
    from .sim.result import Status

    return {s.label for s in Status} - {"running", "interrupted"} | {"error"}


def _is_whole_row(row, statuses: set) -> bool:
    """Whether a row read back is one run_one returns: a table with an integer seed, a status of a run's end or
    error (statuses), wall_time_s a number, message a string and every metric of COLUMNS a finite number or null
    (a run's row has null for NaN: one with NaN was edited or written before, and is run again)."""
    return (isinstance(row, dict) and is_integer(row.get("seed")) and isinstance(row.get("status"), str)
            and row["status"] in statuses and is_number(row.get("wall_time_s"))
            and isinstance(row.get("message"), str)
            and all(row[c] is None or (is_number(row[c]) and math.isfinite(row[c])) for c in COLUMNS if c in row))


def _is_row_of(row: dict, task: Task) -> bool:
    """Whether a whole row read back holds the seed and the axis values of its task."""
    return row["seed"] == task.seed and all(k in row and _same(row[k]) == _same(v) for k, v in task.params.items())


def _is_ours(folder: Path, name: str) -> bool:
    """Whether folder/name is a file that a sweep wrote: runs.partial.jsonl empty or with lines of task keys,
    runs.csv with the header of a sweep's table, sweep.png beside either of those."""
    path = folder / name
    if name not in OUTPUTS or path.is_symlink() or not path.is_file():
        return False
    if name == PARTIAL:
        return _partial_keys(path) is not None
    if name == TABLE:
        with open(path, encoding="utf-8", errors="replace", newline="") as f:
            head = next(csv.reader([f.readline(1 << 20)]), [])
        return (head[-2:] == ["wall_time_s", "message"] and "seed" in head
                and head[head.index("seed") + 1:head.index("seed") + 2] == ["status"])
    return bool(_partial_keys(folder / PARTIAL)) or _is_ours(folder, TABLE)  # the figure of the table beside it


def is_sweep_folder(folder: Path) -> bool:
    """Whether folder holds a sweep's own table or partial file (_is_ours): the folder of a sweep."""
    return any(_is_ours(Path(folder), name) for name in (PARTIAL, TABLE))


def _partial_keys(path: Path) -> int | None:
    """The lines of task keys in a partial file that a sweep wrote (0 when it is empty), or None when the file is
    missing, not a file or not a sweep's: it has lines and none has a task key. A line has one when it is a JSON
    object with a string key, or starts as every line a sweep writes does (a line cut short)."""
    if path.is_symlink() or not path.is_file():
        return None
    lines = [line for line in path.read_bytes().splitlines() if line.strip()]
    n = sum(line.startswith(b'{"key": "') or _record(line) is not None for line in lines)
    return n if n or not lines else None


def out_folder(sw, out_dir=None) -> Path:
    """The output folder of sweep sw: out_dir, by default results/sweep-<name>/."""
    return Path(out_dir) if out_dir is not None else Path("results") / f"sweep-{sw.name}"


def check_out_folder(out: Path) -> None:
    """Check the output folder before anything runs; raises SweepError. Refused: the current folder
    (or one that holds it), a file, a path under a file, a place this user cannot write, and a folder that holds
    anything airground did not write (sim.io.foreign_entries, and of a sweep's own names only what _is_ours
    knows as a sweep's): a sweep never replaces a user's file."""
    from .sim.io import ResultsFolderError, check_out_path, foreign_entries

    if "\0" not in str(out):  # else check_out_path says so
        real = Path(os.path.realpath(out))
        here = Path(os.path.realpath(os.getcwd()))
        if real == here or real in here.parents:
            raise SweepError(f"{out} is the current folder or holds it; give the sweep a folder of its own with "
                             "--out (the default is results/sweep-<name>/).")
    try:
        real = check_out_path(out)
    except ResultsFolderError as e:
        raise SweepError(str(e)) from None
    if real.is_dir():
        try:
            foreign = [name for name in foreign_entries(real) if not _is_ours(real, name)]
        except OSError as e:
            raise SweepError(f"{out} cannot be read ({e.strerror or e}); choose another --out.") from None
        if foreign:
            shown = listed(foreign)
            raise SweepError(f"{out} holds files airground did not write, or that no longer read as a sweep's "
                             f"({shown}), and a sweep never replaces or "
                             "writes beside a user's files; choose another --out (a new or empty folder, or the "
                             "folder of this sweep to resume it).")
        for path in [real, *(real / name for name in OUTPUTS if (real / name).exists())]:
            if not os.access(path, os.W_OK | (os.X_OK if path == real else os.R_OK)):
                raise SweepError(f"{out} cannot be written: {path} is not writable by this user; choose another "
                                 "--out.")


@contextmanager
def _made(out: Path):
    """The output folder, made if it is not there; made here and left empty by a sweep refused on the way (a
    Dask scheduler that does not answer), it is taken away again."""
    made = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise SweepError(f"{out} cannot be made ({e.strerror or e}); choose another --out.") from None
    try:
        yield out
    except SweepError:
        if made:
            try:
                out.rmdir()  # only if empty
            except OSError:
                pass
        raise


def run_sweep(sweep, out_dir=None, scheduler=None, workers=None, progress=True, plot=True) -> Path:
    """Run a sweep (a Sweep, a sweep file path or a built-in sweep name); return the output folder.

    out_dir defaults to results/sweep-<name>/. scheduler: a Dask scheduler address ("tcp://host:8786")
    to run on that cluster instead of local processes; workers: local processes (default os.cpu_count()).
    Runs found in out_dir/runs.partial.jsonl are not run again. Writes runs.csv and, if plot, sweep.png.
    out_dir must be new, empty or a sweep's own (it holds nothing airground did not write) and not being written
    by another sweep or run (the lock of sim.io.results_lock), else SweepError before anything runs.
    progress: a bar of runs done on stderr when it is a terminal (report.progress), and a line when
    resuming or interrupted; False for neither.
    """
    if workers is not None and (not is_integer(workers) or not 1 <= workers <= MAX_WORKERS):
        raise SweepError(f"workers = {workers!r} is not allowed; it must be an integer from 1 to {MAX_WORKERS}.")
    if workers is not None and scheduler is not None:
        raise SweepError(f"workers = {workers} applies to local processes only; a Dask cluster has its own "
                         "workers.")
    for name, value, allowed in (("out_dir", out_dir, (str, os.PathLike)), ("scheduler", scheduler, (str,))):
        if value is not None and not isinstance(value, allowed):
            raise SweepError(f"{name} = {shortened(repr(value))} is not allowed; it must be None or "
                             f"{'a folder path' if name == 'out_dir' else 'a Dask scheduler address such as tcp://host:8786'}.")
    for name, value in (("progress", progress), ("plot", plot)):
        if not isinstance(value, bool):
            raise SweepError(f"{name} = {shortened(repr(value))} is not allowed; it must be True or False.")
    sw = sweep if isinstance(sweep, Sweep) else load_sweep(sweep)
    out = out_folder(sw, out_dir)
    check_out_folder(out)
    from .sim.io import ResultsFolderError, results_lock

    with _made(out), ExitStack() as held:
        try:  # one writer per folder, as for a run: a second sweep (or a run) into it is refused
            held.enter_context(results_lock(out))
        except ResultsFolderError as e:
            raise SweepError(str(e)) from None
        partial = out / PARTIAL
        try:
            stored = read_partial(partial)
        except OSError as e:
            raise SweepError(f"{partial} cannot be read ({e.strerror or e}); choose another --out.") from None
        rows = {t.key: stored[t.key] for t in sw.tasks if t.key in stored and _is_row_of(stored[t.key], t)}
        todo = [t for t in sw.tasks if t.key not in rows]
        from .report.progress import progress_bar

        quiet = not progress
        if rows and not quiet:
            print(f"sweep {sw.name}: {len(rows)} of {len(sw.tasks)} runs already done", file=sys.stderr)
        if todo:
            with (_engine(scheduler, workers, len(todo)) as ex, _append(partial) as log,
                  progress_bar(len(sw.tasks), f"sweep {sw.name}", "run", quiet=quiet, initial=len(rows)) as bar):
                futures = {ex.submit(run_one, t): t for t in todo}
                try:
                    for fut in as_completed(futures):
                        task = futures[fut]
                        try:
                            row = fut.result()
                        except Exception as e:  # noqa: BLE001 - the engine failed, not the run
                            # Not saved in the partial file, so that a resume runs it again.
                            row = _row(task, {"status": "error"}, math.nan, f"engine: {type(e).__name__}: {e}")
                        else:
                            if row.get("status") != "interrupted":  # cut short by Ctrl-C: run it again on resume
                                log.write(json.dumps({"key": task.key, "row": row}) + "\n")
                                log.flush()
                        rows[task.key] = row
                        bar.update()
                except KeyboardInterrupt:
                    for f in futures:
                        f.cancel()
                    bar.close()
                    if not quiet:
                        print(f"sweep {sw.name}: interrupted; finished runs are in {partial}, run again to resume",
                              file=sys.stderr)
                    raise
        table = [rows[t.key] for t in sw.tasks]
        write_table(table, list(sw.axes), out / TABLE)
        if plot:
            plot_sweep(table, sw, out / FIGURE)
    return out


@contextmanager
def _append(path: Path):
    with open(path, "a+", encoding="utf-8") as f:
        f.seek(0, os.SEEK_END)
        if f.tell() > 0:  # a line cut short by an interrupt must not swallow the next row
            f.seek(f.tell() - 1)
            if f.read(1) != "\n":
                f.write("\n")
        yield f


# ---------------------------------------------------------------------------------------------------
# Outputs

def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v)
    return str(v)


def table_columns(rows: list[dict], axes: list[str]) -> list[str]:
    """Axes, seed, status, then every other key in order of first appearance, then wall_time_s, message."""
    head = [*axes, "seed", "status"]
    tail = ["wall_time_s", "message"]
    middle: dict[str, None] = {}
    for r in rows:
        middle.update({k: None for k in r if k not in head and k not in tail})
    return head + list(middle) + tail


def write_table(rows: list[dict], axes: list[str], path: Path):
    """runs.csv: one row per run, floats as repr (they read back exactly), missing values empty; whole or absent
    (written to a hidden name, then renamed)."""
    from .sim.io import atomic_path

    columns = table_columns(rows, axes)

    def write(tmp):
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f, lineterminator="\n")
            w.writerow(columns)
            for r in rows:
                w.writerow([_cell(r.get(c)) for c in columns])

    atomic_path(path, write)


def plot_sweep(rows: list[dict], sw: Sweep, path: Path, dpi: int = 90):
    """sweep.png: the fraction of runs done and each varying metric against each axis; returns the Figure.

    Each series is one combination of the other axes (or all runs, past 8 combinations); markers are
    medians over seeds, thick bars the interquartile range, thin bars min to max. Axes are labelled with
    their units (column_label).
    """
    from matplotlib.figure import Figure

    axes = list(sw.axes) or ["seed"]
    columns = table_columns(rows, list(sw.axes))
    metrics, constant = [], {}
    statuses = {r["status"] for r in rows}
    if len(statuses) == 1:
        constant["status"] = rows[0]["status"]
    for c in columns:
        values = [r.get(c) for r in rows if r.get(c) is not None]
        if c in axes or c in NOT_PLOTTED or c == "wall_time_s" or not values:
            continue
        if not all(map(is_number, values)):
            continue
        if len(set(values)) == 1:
            constant[c] = values[0]
        else:
            metrics.append(c)
    panels = (["done"] if len(statuses) > 1 or not metrics else []) + metrics
    width = 5.5 * len(axes)
    same = _lines(["the same in every run:"] + [f"{c} = {f'{v:.4g}' if isinstance(v, float) else _cell(v)}"
                                                 f"{_unit_after(c)}," for c, v in constant.items()],
                  int(width * 13))  # characters of the 10-point title per inch: it ran off both edges on one line
    fig = Figure(figsize=(width, 2.3 * len(panels) + 0.8 + 0.17 * max(len(same) - 1, 0)), layout="constrained")
    grid = fig.subplots(len(panels), len(axes), squeeze=False, sharex="col")
    title = (f"sweep {sw.name}: {len(rows)} runs of {sw.base.name}, {len(sw.seeds)} "
             f"{'seed' if len(sw.seeds) == 1 else 'seeds'} each point")
    fig.suptitle("\n".join([title, *same] if constant else [title]), fontsize=10)
    for j, a in enumerate(axes):
        _plot_axis(grid[:, j], rows, a, [b for b in axes if b != a and b != "seed"], panels)
    from .sim.io import atomic_path

    atomic_path(path, lambda tmp: fig.savefig(tmp, dpi=dpi))  # whole or absent
    return fig


def _plot_axis(column, rows, a, others, panels):
    import matplotlib

    # Axis values and combinations of the other axes by their hashable form (_same: a list or a table is a value
    # too), each shown as its first row holds it.
    by_value, by_group = {}, {}
    for r in rows:
        by_value.setdefault(_same(r[a]), r[a])
        by_group.setdefault(tuple(_same(r[b]) for b in others), tuple(r[b] for b in others))
    values = list(by_value.values())
    numeric = all(map(is_number, values))
    xs = [float(v) for v in values] if numeric else []
    # Values over three decades or more, all positive, on a log axis; values no axis's ticks can take (beyond
    # 1e100 in size: [0.5, 1e308] overflowed matplotlib's) by position, as text values are.
    if numeric and max(map(abs, xs)) > 1e100:
        numeric = False
    log = numeric and min(xs) > 0 and max(xs) / min(xs) >= 1e3
    if not numeric:
        xs = list(range(len(values)))
    where = np.log10(xs) if log else np.array(xs, dtype=float)
    gap = min(np.diff(np.sort(where)), default=1.0) or 1.0
    groups = list(by_group.items())
    if len(groups) > 8:
        others, groups = [], [((), ())]
    cmap = matplotlib.colormaps["viridis"]
    for k, (same, g) in enumerate(groups):
        label = ", ".join(f"{b} = {_cell(v)}{_unit_after(b)}" for b, v in zip(others, g)) or "all runs"
        color = cmap(0.9 * k / max(len(groups) - 1, 1))
        dx = (k - (len(groups) - 1) / 2) * 0.4 * gap / len(groups)  # (in decades on a log axis)
        sel = [[r for r in rows if _same(r[a]) == v and tuple(_same(r[b]) for b in others) == same]
               for v in by_value]
        for ax, m in zip(column, panels):
            if m == "done":
                ys = [np.mean([r["status"] == "done" for r in s]) if s else math.nan for s in sel]
                ax.plot(_shifted(xs, dx, log), ys, "o-", color=color, ms=3, lw=1, label=label)
                continue
            stats = [np.percentile(v, [0, 25, 50, 75, 100]) if v else [math.nan] * 5
                     for v in ([r[m] for r in s if r.get(m) is not None] for s in sel)]
            lo, q1, med, q3, hi = np.array(stats, dtype=float).T
            x = _shifted(xs, dx, log)
            ax.errorbar(x, med, yerr=[med - lo, hi - med], fmt="none", ecolor=color, elinewidth=0.6, alpha=0.6)
            ax.errorbar(x, med, yerr=[med - q1, q3 - med], fmt="o-", color=color, ms=3, lw=1,
                        elinewidth=2.0, capsize=0, label=label)
    for ax, m in zip(column, panels):
        ax.set_ylabel("fraction of runs done" if m == "done" else "\n".join(column_label(m).split(": ", 1)),
                      fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    column[0].legend(fontsize=6, ncol=2, loc="best")
    bottom = column[-1]
    bottom.set_xlabel(column_label(a))
    if log:
        bottom.set_xscale("log")
    if not numeric:
        bottom.set_xticks(xs, [_cell(v) for v in values])


def _lines(items: list[str], width: int) -> list[str]:
    """items joined by spaces into lines of at most width characters (an item longer than that alone), the
    last item's trailing comma dropped."""
    lines: list[str] = []
    for item in items:
        if lines and len(lines[-1]) + 1 + len(item) <= width:
            lines[-1] += " " + item
        else:
            lines.append(item)
    lines[-1] = lines[-1].removesuffix(",")
    return lines


def _shifted(xs, dx: float, log: bool) -> np.ndarray:
    """Positions xs moved by dx beside one another: in decades on a log axis."""
    return np.asarray(xs, dtype=float) * 10.0 ** dx if log else np.asarray(xs, dtype=float) + dx
