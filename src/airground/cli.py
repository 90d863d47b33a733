"""Command-line interface: every command is a library call plus printing."""

import argparse
import sys

import numpy as np


def _cmd_fly(args) -> int:
    from .uav import fly, quadrotor_params, tilt

    f = fly(args.start, args.goal, args.duration, quadrotor_params(args.params))
    print(f"final error {f.final_error * 100:.3f} cm, max tilt {np.degrees(tilt(f.x).max()):.2f} deg, "
          f"rotor speeds {np.array2string(f.w[-1], precision=2)} rad/s")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="airground", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("fly", help="fly the quadrotor alone from a start to a goal and print the result")
    p.add_argument("--start", type=float, nargs=3, default=[-12.0, -9.0, 3.0])
    p.add_argument("--goal", type=float, nargs=3, default=[0.0, 0.0, 3.0])
    p.add_argument("--duration", type=float, default=25.0)
    p.add_argument("--params", default="bresciani", choices=["bresciani", "os4"])
    p.set_defaults(func=_cmd_fly)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
