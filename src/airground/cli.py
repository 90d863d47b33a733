"""airground: coordinated motion of UGVs and a quadrotor UAV. Every command is a library call plus printing.

Bad input (a scenario file, an argument) gets one sentence on stderr and exit code 2.
"""

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from .scenario import MAX_SEED, ScenarioError, load_scenario

EXIT_BAD_INPUT = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: {message}; see '{self.prog} --help'.\n")


def format_table(s: dict, paper) -> str:
    """The paper's Table I/II layout: desired, actual and error per distance, the paper's numbers beside."""
    has_paper = bool(paper.neighbour_actual)
    head = f"{'distance':<14}{'desired':>9}{'actual':>9}{'error %':>9}"
    if has_paper:
        head += f"   {'paper':<8}{'actual':>8}{'error %':>9}"
    lines = [head, "-" * len(head)]
    for k, r in enumerate(s["distance_to_target"]):
        line = f"{r['ugv'] + ' to T':<14}{r['desired']:9.3f}{r['actual']:9.3f}{r['error_pct']:9.2f}"
        if has_paper and k < len(paper.distance_actual):
            line += f"   {'':<8}{paper.distance_actual[k]:8.2f}{0.0:9.2f}"
        lines.append(line)
    for k, r in enumerate(s["neighbour_distance"]):
        a, b = r["pair"]
        line = f"{a + ' to ' + b:<14}{r['desired']:9.3f}{r['actual']:9.3f}{r['error_pct']:9.2f}"
        if has_paper and k < len(paper.neighbour_actual):
            line += (f"   {paper.neighbour_pairs[k] if k < len(paper.neighbour_pairs) else '':<8}"
                     f"{paper.neighbour_actual[k]:8.2f}{paper.neighbour_error_pct[k]:9.2f}")
        lines.append(line)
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


def _cmd_run(args) -> int:
    from .jit import cache_is_warm
    from .sim.engine import simulate
    from .sim.io import ResultsExistError, save_result

    sc = load_scenario(args.scenario)
    if args.seed is not None and not 0 <= args.seed <= MAX_SEED:
        raise ScenarioError(f"--seed {args.seed} is not allowed; it must be an integer from 0 to 2^63 - 1.")
    out = Path(args.out) if args.out else Path("results") / sc.name
    if (out / "summary.json").exists() and not args.force:
        raise ResultsExistError(f"{out} already holds a run; pass --force to replace it or --out to choose "
                                f"another directory.")
    if not cache_is_warm():
        print("airground: compiling the simulator, once after installing or editing it (about half a minute)...",
              file=sys.stderr)
    result = simulate(sc, seed=args.seed)
    save_result(result, out, force=args.force)  # first: the run is kept whatever happens to the printing
    return _print_run(result, out, args)


def _print_run(result, out: Path, args) -> int:
    """The outcome line and the table of a saved run, its views, and the exit code of run and launch."""
    from .metrics import summary

    sc = result.scenario
    s = summary(result)
    tf = f"formation at {s['t_formation']:.2f} s" if s["t_formation"] is not None else "no formation"
    print(f"{sc.name}: {s['status']} at t = {s['t_end']:.2f} s ({tf}), {s['n_ugv']} UGVs, seed {s['seed']}")
    if result.diverged_vehicle:
        print(f"diverged: {result.diverged_vehicle} at t = {s['t_end']:.2f} s")
    print(format_table(s, sc.paper))
    _write_views(result, out, figures=not args.no_figures, animate=args.animate, gif=args.gif, mcap=args.mcap,
                 rerun=args.rerun)
    print(f"wrote {out}/")
    if result.status.label == "interrupted":
        return 130
    return 0 if s["status"] == "done" else 1


def _deploy_scenario(args):
    """The scenario and seed of a deploy command, checked before any network is opened."""
    sc = load_scenario(args.scenario)
    if args.seed is not None and not 0 <= args.seed <= MAX_SEED:
        raise ScenarioError(f"--seed {args.seed} is not allowed; it must be an integer from 0 to 2^63 - 1.")
    if getattr(args, "speed", 1.0) <= 0 or not np.isfinite(getattr(args, "speed", 1.0)):
        raise ScenarioError(f"--speed {args.speed} is not allowed; it must be a positive number.")
    return sc, sc.seed if args.seed is None else args.seed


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
    try:
        if args.role == "ugv":
            if args.name not in sc.ugv_names:
                raise DeployError(f"{args.name} is not a UGV of {sc.name}; its UGVs are {sc.ugv_names[0]} .. "
                                  f"{sc.ugv_names[-1]}.", EXIT_BAD_INPUT)
        if args.role == "world":
            from .sim.io import ResultsExistError

            out = Path(args.out)
            if (out / "summary.json").exists() and not args.force:
                raise ResultsExistError(f"{out} already holds a run; pass --force to replace it or --out to choose "
                                        f"another directory.")
            check_endpoint(args.listen, "--listen")
            from .deploy import world

            result = world.run(sc, seed, args.listen, out, args.clock, args.speed, args.prefix, args.wait, args.force,
                               patience=args.patience, log=_log)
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
    from .deploy.launch import Launch
    from .deploy.net import DeployError
    from .jit import cache_is_warm
    from .sim.io import ResultsExistError, load_result

    sc, seed = _deploy_scenario(args)
    out = Path(args.out) if args.out else Path("results") / sc.name
    if (out / "summary.json").exists() and not args.force:
        raise ResultsExistError(f"{out} already holds a run; pass --force to replace it or --out to choose "
                                f"another directory.")
    import zenoh  # noqa: F401  (fail here, with the extra's name, rather than in every node)

    if not cache_is_warm():
        print("airground: compiling the simulator, once after installing or editing it (about half a minute)...",
              file=sys.stderr)
    from .deploy import uav_node, ugv_node

    ugv_node.warm_up(sc)  # compile once here rather than in every node at the same time
    uav_node.warm_up(sc)
    if (out / "summary.json").exists():
        (out / "summary.json").unlink()  # --force: a run that ends early must not leave the old summary behind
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
    if not (out / "summary.json").is_file():
        print(f"airground: the world wrote no results ({launch.logs / 'world.log'}: "
              f"{_last(launch.logs / 'world.log')}).", file=sys.stderr)
        return 1 if rc in (0, None) else rc
    return _print_run(load_result(out), out, args)


def _last(path: Path) -> str:
    from .deploy.launch import _last_line

    return _last_line(path)


def _write_views(result, out: Path, figures=True, animate=False, gif=False, mcap=False, rerun=False):
    """Figures, animation and robotics logs of a run, into its results folder."""
    from . import report

    if figures:
        report.write_figures(result, out)
    if animate:
        report.write_animation(result, out / ("mission.gif" if gif else "mission.mp4"))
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
    _write_views(_saved_run(args.run_dir), Path(args.run_dir), figures=False, animate=True, gif=args.gif)
    print(f"wrote {Path(args.run_dir) / ('mission.gif' if args.gif else 'mission.mp4')}")
    return 0


def _cmd_figures(args) -> int:
    _write_views(_saved_run(args.run_dir), Path(args.run_dir))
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
    from .sweep import run_sweep

    try:
        out = run_sweep(args.sweep, out_dir=args.out, scheduler=args.scheduler, workers=args.workers,
                        progress=not args.no_progress, plot=not args.no_plot)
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
    from .scenario import builtin_names

    for name in builtin_names():
        print(f"{name:<12} {load_scenario(name).description}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="airground", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("run", help="run a scenario, print the table of final errors and write the results")
    p.add_argument("scenario", help="a built-in scenario name (see 'airground list') or a scenario file")
    p.add_argument("--out", help="results directory (default results/<scenario name>/)")
    p.add_argument("--seed", type=int, help="override the scenario's seed")
    p.add_argument("--force", action="store_true", help="replace an existing results directory")
    p.add_argument("--no-figures", action="store_true", help="do not draw the figures")
    p.add_argument("--animate", action="store_true", help="also write mission.mp4")
    p.add_argument("--gif", action="store_true", help="with --animate: a GIF instead of an MP4")
    p.add_argument("--mcap", action="store_true", help="also write mission.mcap (Foxglove); extra 'logs'")
    p.add_argument("--rerun", action="store_true", help="also write mission.rrd (Rerun); extra 'logs'")
    p.set_defaults(func=_cmd_run)
    p = sub.add_parser("animate", help="write the animation of a saved run")
    p.add_argument("run_dir")
    p.add_argument("--gif", action="store_true", help="a GIF instead of an MP4")
    p.set_defaults(func=_cmd_animate)
    p = sub.add_parser("figures", help="draw the figures of a saved run")
    p.add_argument("run_dir")
    p.set_defaults(func=_cmd_figures)
    p = sub.add_parser("report", help="write index.html: one self-contained page of a saved run")
    p.add_argument("run_dir")
    p.set_defaults(func=_cmd_report)
    p = sub.add_parser("export", help="write robotics logs of a saved run: MCAP (Foxglove), Rerun (.rrd)")
    p.add_argument("run_dir")
    p.add_argument("--mcap", action="store_true")
    p.add_argument("--rerun", action="store_true")
    p.set_defaults(func=_cmd_export)
    p = sub.add_parser("sweep", help="run a base scenario over parameter axes and seeds; one table of metrics")
    p.add_argument("sweep", help="a sweep file or a built-in sweep name (see docs/sweep.md)")
    p.add_argument("--out", help="results directory (default results/sweep-<name>/)")
    p.add_argument("--scheduler", help="a Dask scheduler address, e.g. tcp://host:8786 (extra 'dask')")
    p.add_argument("--workers", type=int, help="local worker processes (default: one per CPU)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-plot", action="store_true", help="do not draw sweep.png")
    p.set_defaults(func=_cmd_sweep)
    p = sub.add_parser("check", help="check a saved run against safety rules; exit 1 if one is broken")
    p.add_argument("run_dir", help="a results folder written by 'airground run'")
    p.add_argument("--near-miss", type=float, help="near-miss separation, m (default 2 radius + 0.05)")
    p.add_argument("--max-saturation", type=float, default=0.5, help="allowed rotor saturation time, s")
    p.add_argument("--bounds", type=float, nargs=4, metavar=("XMIN", "XMAX", "YMIN", "YMAX"),
                   help="arena boundary, m")
    p.set_defaults(func=_cmd_check)
    p = sub.add_parser("node", help="run one robot's brain, or the world, as a process on a Zenoh network "
                                    "(docs/deploy.md; extra 'deploy')")
    roles = p.add_subparsers(dest="role", required=True, parser_class=_Parser)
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
            r.add_argument("--out", required=True, help="results directory")
            r.add_argument("--force", action="store_true", help="replace an existing results directory")
            r.add_argument("--no-figures", action="store_true", help="do not draw the figures")
            r.add_argument("--speed", type=float, default=1.0, help="wall clock: times real time (default 1)")
            r.add_argument("--wait", type=float, default=60.0, help="how long to wait for the team to join, s")
            r.add_argument("--patience", type=float, default=0.1,
                           help="wall clock: how long to wait for a late UGV command before the robot keeps its last "
                                "one, s of wall time (the clock slips by the wait); 0: never wait (default 0.1)")
        else:
            r.add_argument("--connect", default="tcp/127.0.0.1:7447", help="the world's endpoint")
            r.add_argument("--listen", default="tcp/127.0.0.1:0",
                           help="this node's endpoint, for the other nodes (default tcp/127.0.0.1:0; on a network: "
                                "tcp/0.0.0.0:0)")
            r.add_argument("--timeout", type=float, default=4.0, help="give up reaching the world after this, s")
        r.set_defaults(func=_cmd_node)
    p = sub.add_parser("launch", help="run a scenario with every robot in its own process over Zenoh on loopback, "
                                      "print the table of final errors and write the results (extra 'deploy')")
    p.add_argument("scenario", help="a built-in scenario name (see 'airground list') or a scenario file")
    p.add_argument("--out", help="results directory (default results/<scenario name>/)")
    p.add_argument("--seed", type=int, help="override the scenario's seed")
    p.add_argument("--force", action="store_true", help="replace an existing results directory")
    p.add_argument("--no-figures", action="store_true", help="do not draw the figures")
    p.add_argument("--animate", action="store_true", help="also write mission.mp4")
    p.add_argument("--gif", action="store_true", help="with --animate: a GIF instead of an MP4")
    p.add_argument("--mcap", action="store_true", help="also write mission.mcap (Foxglove); extra 'logs'")
    p.add_argument("--rerun", action="store_true", help="also write mission.rrd (Rerun); extra 'logs'")
    p.add_argument("--clock", choices=["wall", "lockstep"], default="wall",
                   help="wall: every node in real time; lockstep: the world waits for every command of each step, "
                        "and the results are airground run's, byte for byte (default wall)")
    p.add_argument("--speed", type=float, default=1.0, help="wall clock: run this many times faster than real time")
    p.add_argument("--prefix", default="airground", help="the team's key-expression prefix (default airground)")
    p.add_argument("--port", type=int, help="the world's loopback port (default: a free one)")
    p.add_argument("--wait", type=float, default=120.0, help="how long the world waits for the nodes to come up, s")
    p.add_argument("--patience", type=float, default=0.1,
                   help="wall clock: how long the world waits for a late UGV command, s of wall time (default 0.1)")
    p.set_defaults(func=_cmd_launch)
    p = sub.add_parser("list", help="list the built-in scenarios")
    p.set_defaults(func=_cmd_list)
    p = sub.add_parser("fly", help="fly the quadrotor alone from a start to a goal and print the result")
    p.add_argument("--start", type=float, nargs=3, default=[-12.0, -9.0, 3.0])
    p.add_argument("--goal", type=float, nargs=3, default=[0.0, 0.0, 3.0])
    p.add_argument("--duration", type=float, default=25.0)
    p.add_argument("--params", default="bresciani", choices=["bresciani", "os4"])
    p.set_defaults(func=_cmd_fly)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from .sim.io import ResultsExistError

    try:
        return args.func(args)
    except (ScenarioError, ResultsExistError) as e:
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


if __name__ == "__main__":
    sys.exit(main())
