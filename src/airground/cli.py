"""airground: coordinated motion of UGVs and a quadrotor UAV. Every command is a library call plus printing.

Bad input (a scenario file, an argument) gets one sentence on stderr and exit code 2.
"""

import argparse
import os
import sys
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .scenario import MAX_SEED, ScenarioError, load_scenario

EXIT_BAD_INPUT = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: {message}; see '{self.prog} --help'.\n")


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
    """The paper's Table I/II layout: desired, actual and error per distance, the paper's numbers beside.
    A big team shows the rows with the largest errors (summary.json has them all)."""
    has_paper = bool(paper.neighbour_actual)
    head = f"{'distance':<14}{'desired':>9}{'actual':>9}{'error %':>9}"
    if has_paper:
        head += f"   {'paper':<8}{'actual':>8}{'error %':>9}"
    lines = [head, "-" * len(head)]
    rows, left_out = _rows(s["distance_to_target"])
    for k, r in rows:
        line = f"{r['ugv'] + ' to T':<14}{r['desired']:9.3f}{r['actual']:9.3f}{r['error_pct']:9.2f}"
        if has_paper and k < len(paper.distance_actual):
            line += f"   {'':<8}{paper.distance_actual[k]:8.2f}{0.0:9.2f}"
        lines.append(line)
    if left_out:
        lines.append(left_out)
    rows, left_out = _rows(s["neighbour_distance"])
    for k, r in rows:
        a, b = r["pair"]
        line = f"{a + ' to ' + b:<14}{r['desired']:9.3f}{r['actual']:9.3f}{r['error_pct']:9.2f}"
        if has_paper and k < len(paper.neighbour_actual):
            line += (f"   {paper.neighbour_pairs[k] if k < len(paper.neighbour_pairs) else '':<8}"
                     f"{paper.neighbour_actual[k]:8.2f}{paper.neighbour_error_pct[k]:9.2f}")
        lines.append(line)
    if left_out:
        lines.append(left_out)
    lines.append("-" * len(head))
    ours = f"neighbour error max {s['max_neighbour_error_pct']:.2f} %, mean {s['mean_neighbour_error_pct']:.2f} %"
    if has_paper and paper.neighbour_error_pct:
        pe = paper.neighbour_error_pct
        ours += f"   (paper: max {max(pe):.2f} %, mean {sum(pe) / len(pe):.2f} %)"
    lines.append(ours)
    lines.append(f"heading error max {s['max_heading_error_deg']:.2f} deg, min separation "
                 f"{s['min_separation']:.3f} m, collisions {s['collisions']}, UAV final error "
                 f"{s['uav_final_error'] * 100:.2f} cm")
    if s["min_obstacle_clearance"] is not None:
        lines.append(f"min clearance to obstacles {s['min_obstacle_clearance']:.3f} m")
    return "\n".join(lines)


COMPILING = ("airground: compiling the simulator, once after installing, editing or checking it out "
             "(about a minute)...")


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


def _cmd_run(args) -> int:
    from .metrics import summary
    from .report.progress import RunProgress
    from .sim.engine import simulate
    from .sim.io import ResultsExistError, save_result

    sc = load_scenario(args.scenario)
    if args.seed is not None and not 0 <= args.seed <= MAX_SEED:
        raise ScenarioError(f"--seed {args.seed} is not allowed; it must be an integer from 0 to 2^63 - 1.")
    out = Path(args.out) if args.out else Path("results") / sc.name
    if (out / "summary.json").exists() and not args.force:
        raise ResultsExistError(f"{out} already holds a run; pass --force to replace it or --out to choose "
                                f"another directory.")
    with RunProgress(sc.duration, sc.name, quiet=args.quiet) as progress:
        result = simulate(sc, seed=args.seed, progress=progress)
    save_result(result, out, force=args.force)  # first: the run is kept whatever happens to the printing
    s = summary(result)
    tf = f"formation at {s['t_formation']:.2f} s" if s["t_formation"] is not None else "no formation"
    print(f"{sc.name}: {s['status']} at t = {s['t_end']:.2f} s ({tf}), {s['n_ugv']} UGVs, seed {s['seed']}")
    if result.diverged_vehicle:
        print(f"diverged: {result.diverged_vehicle} at t = {s['t_end']:.2f} s")
    if result.stall:
        print(f"stalled: {result.stall}")
    print(format_table(s, sc.paper))
    _write_views(result, out, figures=not args.no_figures, animate=args.animate, gif=args.gif,
                 mcap=args.mcap, rerun=args.rerun, quiet=args.quiet)
    print(f"wrote {out}/")
    if result.status.label == "interrupted":
        return 130
    return 0 if s["status"] == "done" else 1


def _write_views(result, out: Path, figures=True, animate=False, gif=False, mcap=False, rerun=False, quiet=False):
    """Figures, animation and robotics logs of a run, into its results folder (progress bars unless quiet)."""
    from . import report

    if figures:
        report.write_figures(result, out, progress=not quiet)
    if animate:
        report.write_animation(result, out / ("mission.gif" if gif else "mission.mp4"), progress=not quiet)
    if mcap:
        report.write_mcap(result, out / "mission.mcap")
    if rerun:
        report.write_rerun(result, out / "mission.rrd")


def _saved_run(run_dir):
    from .sim.io import load_result

    if not (Path(run_dir) / "summary.json").is_file():
        raise ScenarioError(f"{run_dir}: no saved run here (no summary.json); give a folder written by "
                            f"'airground run'.")
    return load_result(run_dir)


def _cmd_animate(args) -> int:
    _write_views(_saved_run(args.run_dir), Path(args.run_dir), figures=False, animate=True, gif=args.gif,
                 quiet=args.quiet)
    print(f"wrote {Path(args.run_dir) / ('mission.gif' if args.gif else 'mission.mp4')}")
    return 0


def _cmd_figures(args) -> int:
    _write_views(_saved_run(args.run_dir), Path(args.run_dir), quiet=args.quiet)
    print(f"wrote the figures into {args.run_dir}/")
    return 0


def _cmd_report(args) -> int:
    from .report import write_report

    _saved_run(args.run_dir)
    print(f"wrote {write_report(args.run_dir)}")
    return 0


def _cmd_export(args) -> int:
    if not (args.mcap or args.rerun):
        raise ScenarioError("export needs --mcap, --rerun or both.")
    _write_views(_saved_run(args.run_dir), Path(args.run_dir), figures=False, mcap=args.mcap, rerun=args.rerun)
    print(f"wrote {', '.join(n for n, on in (('mission.mcap', args.mcap), ('mission.rrd', args.rerun)) if on)} "
          f"into {args.run_dir}/")
    return 0


def _cmd_sweep(args) -> int:
    from .jit import cache_is_warm
    from .sweep import load_sweep, run_sweep

    sw = load_sweep(args.sweep)
    if not args.quiet and not cache_is_warm():  # the workers compile, out of sight of _compile_notice
        print(COMPILING, file=sys.stderr)
    try:
        out = run_sweep(sw, out_dir=args.out, scheduler=args.scheduler, workers=args.workers,
                        progress=not args.quiet, plot=not args.no_plot)
    except KeyboardInterrupt:
        return 130
    print(f"wrote {out / 'runs.csv'}" + ("" if args.no_plot else f" and {out / 'sweep.png'}"))
    return 0


def _cmd_check(args) -> int:
    from .check import check_run

    _saved_run(args.run_dir)
    report = check_run(args.run_dir, near_miss=args.near_miss, max_saturation_s=args.max_saturation,
                       bounds=args.bounds)
    print(report.format())
    return 0 if report.passed else 1


def _cmd_fly(args) -> int:
    from .uav import fly, quadrotor_params, tilt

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


def _cmd_schema(args) -> int:
    text = _schema_text()
    if args.out is None:
        sys.stdout.write(text)
        return 0
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(text, encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


def _cmd_new(args) -> int:
    import json
    from importlib import resources

    from .scenario import SCHEMA_TITLE

    path = Path(args.file)
    if path.suffix != ".toml":
        raise ScenarioError(f"{path}: a scenario file must end in .toml.")
    if path.exists():
        raise ScenarioError(f"{path} already exists; 'airground new' never replaces a file: give another name.")
    starter = resources.files("airground").joinpath("starter.toml").read_text(encoding="utf-8")
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "x", encoding="utf-8") as f:
        f.write(f"#:schema ./{SCHEMA_FILE}\n" + starter)
    schema = path.parent / SCHEMA_FILE
    text = _schema_text()
    try:
        ours = json.loads(schema.read_text(encoding="utf-8")).get("title") == SCHEMA_TITLE
    except (OSError, ValueError, AttributeError):
        ours = not schema.exists()
    if ours:  # absent, or an earlier one of ours: (re)written for this version's keys
        schema.write_text(text, encoding="utf-8")
        print(f"wrote {path} and {schema}")
    else:
        print(f"wrote {path}; kept {schema}, which is not airground's schema", file=sys.stderr)
    print(f"next: edit it, then 'airground run {path}'")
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
    p.add_argument("--out", metavar="DIR", help="results folder (default: results/<scenario name>/ in the current "
                                                "folder)")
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
    p.add_argument("--out", metavar="FILE", help="write it to FILE, replacing it (default: print it on stdout)")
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
    p.add_argument("--out", metavar="DIR", help="results folder (default: results/sweep-<name>/)")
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


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from .sim.io import ResultsExistError

    try:
        with _compile_notice(getattr(args, "quiet", False) or not getattr(args, "compiles", True)):
            return args.func(args)
    except (ScenarioError, ResultsExistError) as e:
        print(f"airground: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ImportError as e:  # an optional extra that is not installed; the message names it
        print(f"airground: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # the reader of our output went away (e.g. | head): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    sys.exit(main())
