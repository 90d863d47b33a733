"""Writing a SimResult to a results directory: summary.json, ugv.csv, uav.csv, broadcasts.csv, tracking.csv and the
resolved scenario.toml. Every file is written to a temporary name and renamed, so a file is whole or
absent; an existing results directory is only replaced when asked."""

import csv
import io
import json
import math
import os
import tempfile
from pathlib import Path

import tomli_w

from ..brain.records import PHASE_NAMES
from ..metrics import TRACKING_COLUMNS, summary, tracking
from .result import SimResult

UGV_COLUMNS = ["t", "ugv", "x", "y", "psi", "u1", "u2", "phase"]
UAV_COLUMNS = ["t", "x", "y", "z", "phi", "theta", "psi", "vx", "vy", "vz", "phi_dot", "theta_dot", "psi_dot",
               "w1", "w2", "w3", "w4", "x_ref", "y_ref", "z_ref", "phi_ref", "theta_ref", "psi_ref"]
BROADCAST_COLUMNS = ["t_send", "t_arrival", "x", "y", "park_flag"]


class ResultsExistError(FileExistsError):
    """The results directory already holds a run and overwriting was not asked for."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _atomic_write(path: Path, text: str) -> None:
    """Write text to path through a temporary file in the same folder and a rename."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", newline="") as f:
            f.write(text)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def _csv(header, rows) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue()


def _finite(v):
    """The summary with NaN and infinities as null, so that it stays valid JSON (a diverged run has them)."""
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_finite(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _f(v) -> str:
    return repr(float(v))


def save_result(result: SimResult, out_dir, force: bool = False) -> Path:
    """Write the result files into out_dir (created if needed). Raises ResultsExistError if out_dir
    already holds a summary.json and force is false."""
    out = Path(out_dir)
    if (out / "summary.json").exists() and not force:
        raise ResultsExistError(f"{out} already holds a run; pass --force to replace it or --out to choose "
                                f"another directory.")
    out.mkdir(parents=True, exist_ok=True)
    names = result.scenario.ugv_names
    ugv_rows = [[_f(t), names[i], *map(_f, result.ugv_pose[k, i]), *map(_f, result.ugv_u[k, i]),
                 PHASE_NAMES[result.ugv_phase[k, i]]]
                for k, t in enumerate(result.ugv_t) for i in range(result.n_ugv)]
    uav_rows = [[_f(t), *map(_f, result.uav_x[k]), *map(_f, result.uav_w[k]), *map(_f, result.uav_ref[k])]
                for k, t in enumerate(result.uav_t)]
    b_rows = [[_f(r[0]), _f(r[1]), _f(r[2]), _f(r[3]), int(r[4])] for r in result.broadcasts]
    _atomic_write(out / "ugv.csv", _csv(UGV_COLUMNS, ugv_rows))
    _atomic_write(out / "uav.csv", _csv(UAV_COLUMNS, uav_rows))
    _atomic_write(out / "broadcasts.csv", _csv(BROADCAST_COLUMNS, b_rows))
    _atomic_write(out / "tracking.csv", _csv(TRACKING_COLUMNS, [list(map(_f, row)) for row in tracking(result)]))
    _atomic_write(out / "scenario.toml", tomli_w.dumps(result.scenario.to_dict()))
    # summary.json last: its presence marks a complete run.
    _atomic_write(out / "summary.json", json.dumps(_finite(summary(result)), indent=2, allow_nan=False) + "\n")
    return out


def load_result(run_dir) -> SimResult:
    """Read a results directory written by save_result back into a SimResult."""
    import tomllib

    import numpy as np

    from ..scenario import scenario_from_dict
    from .result import Status

    d = Path(run_dir)
    if not (d / "summary.json").is_file():
        raise FileNotFoundError(f"{d} holds no run (no summary.json).")
    s = json.loads((d / "summary.json").read_text())
    sc = scenario_from_dict(tomllib.loads((d / "scenario.toml").read_text()), str(d / "scenario.toml"))
    n = sc.n_ugv
    with open(d / "ugv.csv", newline="") as f:
        rows = list(csv.reader(f))[1:]
    phase_code = {name: k for k, name in enumerate(PHASE_NAMES)}
    t_count = len(rows) // n
    ugv = np.array([[float(v) for v in (r[0], *r[2:7])] for r in rows]).reshape(t_count, n, 6)
    phases = np.array([phase_code[r[7]] for r in rows], dtype=np.int8).reshape(t_count, n)
    uav = np.loadtxt(d / "uav.csv", delimiter=",", skiprows=1, ndmin=2)
    b = np.loadtxt(d / "broadcasts.csv", delimiter=",", skiprows=1, ndmin=2)
    return SimResult(
        scenario=sc, seed=s["seed"], status=Status[s["status"].upper()], t_end=s["t_end"],
        t_formation=s["t_formation"], t_on_target=s.get("t_uav_on_target"),
        ugv_t=ugv[:, 0, 0], ugv_pose=ugv[:, :, 1:4], ugv_u=ugv[:, :, 4:6], ugv_phase=phases,
        uav_t=uav[:, 0], uav_x=uav[:, 1:13], uav_w=uav[:, 13:17], uav_ref=uav[:, 17:23],
        broadcasts=b.reshape(-1, 5), min_separation=s["min_separation"], collisions=s["collisions"],
        saturated_time=s["uav_saturated_time"], diverged_vehicle=s["diverged_vehicle"],
        uav_goal=np.array([s["target"][0], s["target"][1], sc.uav.altitude]),
        min_obstacle_clearance=s.get("min_obstacle_clearance"), stall=s.get("stall"),
    )
