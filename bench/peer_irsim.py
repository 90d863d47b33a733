"""Peer: ir-sim (PyPI ir-sim, import irsim), N diff-drive robots with its 'dash' or 'rvo' behaviour.

The world is a YAML file written into a temporary folder: N circular diff-drive robots (radius and
speed limits of airground's UGVs) placed where airground's swarm puts them, each with a goal on the
circle around the target, step_time = airground's ugv_dt, default collision mode ('stop'). One step is
``env.step()``: every robot's behaviour (dash: turn and drive to the goal; rvo: reciprocal velocity
obstacles against all other robots, in Python), the kinematics, collision checks and status. Run
headless: no figure, no window (``headless=True``), MPLBACKEND=Agg.
"""

import contextlib
import io
import os
import tempfile
from pathlib import Path

MODULE = "irsim"
DISTRIBUTION = "ir-sim"
COMPUTES = {
    "dash": "ir-sim env.step(): per robot turn-and-drive to its goal ('dash'), diff-drive kinematics, "
            "collision checks, status",
    "rvo": "ir-sim env.step(): per robot reciprocal velocity obstacles against all other robots ('rvo'), "
           "diff-drive kinematics, collision checks, status",
}


def world_yaml(poses, goals, behavior: str, dt: float, radius: float, v_max: float, w_max: float) -> dict:
    """An ir-sim world: one robot group of len(poses) diff-drive robots with manual states and goals."""
    xs = [p[0] for p in poses] + [g[0] for g in goals]
    ys = [p[1] for p in poses] + [g[1] for g in goals]
    x0, y0 = min(xs) - 5.0, min(ys) - 5.0
    size = max(max(xs) - x0, max(ys) - y0) + 5.0
    behaviour = {"name": behavior}
    if behavior == "rvo":
        behaviour.update(vxmax=v_max, vymax=v_max, acce=1.0, factor=1.0)
    return {
        "world": {"height": size, "width": size, "offset": [x0, y0], "step_time": dt, "sample_time": dt,
                  "collision_mode": "stop", "control_mode": "auto"},
        "robot": [{
            "number": len(poses),
            "distribution": {"name": "manual"},
            "kinematics": {"name": "diff"},
            "shape": {"name": "circle", "radius": radius},
            "state": [[float(x), float(y), float(psi)] for x, y, psi in poses],
            "goal": [[float(x), float(y), 0.0] for x, y in goals],
            "behavior": behaviour,
            "vel_min": [-v_max, -w_max],
            "vel_max": [v_max, w_max],
        }],
    }


def make(poses, goals, behavior: str, dt: float, radius: float, v_max: float, w_max: float, folder: Path):
    """A headless ir-sim environment for this world; returns a function making one step."""
    import yaml

    os.environ.setdefault("MPLBACKEND", "Agg")
    with contextlib.redirect_stdout(io.StringIO()):  # irsim prints which GUI backends it failed to load
        import irsim
    path = Path(folder) / f"irsim_{behavior}_{len(poses)}.yaml"
    path.write_text(yaml.safe_dump(world_yaml(poses, goals, behavior, dt, radius, v_max, w_max)))
    env = irsim.make(str(path), headless=True, log_level="ERROR")
    return env.step


def temp_folder():
    return tempfile.TemporaryDirectory(prefix="irsim-bench-")
