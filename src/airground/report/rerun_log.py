"""Rerun recording (.rrd) of a run, on the `sim_time` timeline (s); written to a file only: no viewer, no network.

Entities: world/target (its start), world/target/path (a moving target's), world/circle, world/obstacles,
world/ugv/<name>/path, world/uav/path, world/uav/reference_path (static);
world/ugv/<name> (point), world/ugv/<name>/heading (arrow), world/uav, world/virtual_leader,
world/received_broadcast (the virtual leader the UGVs hold, from its arrival); time series plots/... of the
distances to the target, the final angular neighbours' distances, phases and the UAV; state/ugv/<name>/pose
[x, y, psi] as float64 scalars (the exact values; 3D positions are float32)."""

import uuid
from pathlib import Path

import numpy as np
from matplotlib.colors import to_rgb

from ..brain.records import PHASE_NAMES
from ..metrics import target_position
from ..sim.result import SimResult
from .common import require, whole_or_absent
from .figures import neighbour_pairs
from .style import (
    BROADCAST_COLOR,
    OBSTACLE_COLOR,
    REFERENCE_COLOR,
    TARGET_COLOR,
    UAV_COLOR,
    circle_xy,
    obstacle_outline,
    ugv_colors,
)

TIMELINE = "sim_time"


def _rgb(color) -> list[int]:
    return [round(255 * c) for c in to_rgb(color)]


def _z0(xy: np.ndarray) -> np.ndarray:
    """Points (..., 3) on the ground from (..., 2)."""
    return np.concatenate([xy, np.zeros(xy.shape[:-1] + (1,))], axis=-1)


@whole_or_absent
def write_rerun(result: SimResult, path) -> Path:
    """Write the run as a Rerun recording at path (.rrd); needs the `logs` extra."""
    rr = require("rerun", "write_rerun")
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    sc = result.scenario
    names = sc.ugv_names
    colors = [_rgb(c) for c in ugv_colors(result.n_ugv)]
    rec = rr.RecordingStream("airground", recording_id=uuid.uuid4())
    rec.save(out)
    rec.send_recording_name(f"{sc.name} (seed {result.seed})")

    def series(entity, times, values, color, name):
        rec.log(entity, rr.SeriesLines(colors=[color], names=[name]), static=True)
        rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, duration=times)],
                         columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)))

    # Static scene.
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    target = np.asarray(sc.target.position, dtype=float)
    rec.log("world/target", rr.Points3D([_z0(target)], colors=[_rgb(TARGET_COLOR)], radii=0.15,
                                        labels=["target T"]), static=True)
    rec.log("world/circle", rr.LineStrips3D([_z0(circle_xy(target, sc.formation.d_targ))],
                                            colors=[_rgb(TARGET_COLOR)], radii=0.02,
                                            labels=[f"d_targ = {sc.formation.d_targ:g} m"]), static=True)
    if sc.target.moves:
        rec.log("world/target/path", rr.LineStrips3D([_z0(target_position(result, result.ugv_t))],
                                                     colors=[_rgb(TARGET_COLOR)], radii=0.01), static=True)
    if sc.obstacles:
        rec.log("world/obstacles", rr.LineStrips3D([_z0(obstacle_outline(o)) for o in sc.obstacles],
                                                   colors=[_rgb(OBSTACLE_COLOR)], radii=0.03), static=True)
    x = result.uav_x
    rec.log("world/uav/path", rr.LineStrips3D([x[:, :3]], colors=[_rgb(UAV_COLOR)], radii=0.02), static=True)
    rec.log("world/uav/reference_path", rr.LineStrips3D([result.uav_ref[:, :3]], colors=[_rgb(REFERENCE_COLOR)],
                                                        radii=0.01), static=True)

    # UGVs: position, heading, path; pose and phase as exact scalars.
    t = result.ugv_t
    pose = result.ugv_pose
    target_d = np.linalg.norm(pose[:, :, :2] - target_position(result, t)[:, None, :], axis=2)
    time = [rr.TimeColumn(TIMELINE, duration=t)]
    for i, (name, c) in enumerate(zip(names, colors)):
        entity = f"world/ugv/{name}"
        p = _z0(pose[:, i, :2])
        rec.log(entity, rr.Points3D.from_fields(colors=[c], radii=[0.2], labels=[name]), static=True)
        rec.send_columns(entity, indexes=time, columns=rr.Points3D.columns(positions=p))
        rec.log(f"{entity}/heading", rr.Arrows3D.from_fields(colors=[c], radii=[0.04]), static=True)
        heading = 0.6 * np.column_stack([np.cos(pose[:, i, 2]), np.sin(pose[:, i, 2]), np.zeros(len(t))])
        rec.send_columns(f"{entity}/heading", indexes=time,
                         columns=rr.Arrows3D.columns(origins=p, vectors=heading))
        rec.log(f"{entity}/path", rr.LineStrips3D([p], colors=[c], radii=0.015), static=True)
        rec.send_columns(f"state/ugv/{name}/pose", indexes=time,
                         columns=rr.Scalars.columns(scalars=pose[:, i].ravel()).partition([3] * len(t)))
        series(f"plots/distance_to_target/{name}", t, target_d[:, i], c, name)
        series(f"plots/phase/{name}", t, result.ugv_phase[:, i].astype(np.float64), c, name)
    series("plots/distance_to_target/d_targ", t[[0, -1]], [sc.formation.d_targ] * 2, [90, 90, 90], "d_targ")
    for i, j in neighbour_pairs(result):
        dij = np.linalg.norm(pose[:, i, :2] - pose[:, j, :2], axis=1)
        series(f"plots/neighbour_distance/{names[i]}-{names[j]}", t, dij, colors[i], f"{names[i]}-{names[j]}")
    ph = result.ugv_phase
    changes = [(k, i) for k in range(1, len(t)) for i in np.flatnonzero(ph[k] != ph[k - 1])]
    if changes:
        rec.send_columns("log/phase", indexes=[rr.TimeColumn(TIMELINE, duration=[t[k] for k, _ in changes])],
                         columns=rr.TextLog.columns(text=[f"{names[i]}: {PHASE_NAMES[ph[k - 1, i]]} -> "
                                                          f"{PHASE_NAMES[ph[k, i]]}" for k, i in changes]))

    # UAV and virtual leader (its ground projection); the broadcast the UGVs hold from its arrival.
    tu = [rr.TimeColumn(TIMELINE, duration=result.uav_t)]
    rec.log("world/uav", rr.Points3D.from_fields(colors=[_rgb(UAV_COLOR)], radii=[0.25], labels=["UAV"]),
            static=True)
    rec.send_columns("world/uav", indexes=tu, columns=rr.Points3D.columns(positions=x[:, :3]))
    rec.log("world/virtual_leader", rr.Points3D.from_fields(colors=[_rgb(UAV_COLOR)], radii=[0.12],
                                                            labels=["virtual leader"]), static=True)
    rec.send_columns("world/virtual_leader", indexes=tu, columns=rr.Points3D.columns(positions=_z0(x[:, :2])))
    b = result.broadcasts[result.broadcasts[:, 1] <= result.t_end]
    if len(b):
        rec.log("world/received_broadcast", rr.Points3D.from_fields(
            colors=[_rgb(BROADCAST_COLOR)], radii=[0.18], labels=["last broadcast received"]), static=True)
        rec.send_columns("world/received_broadcast", indexes=[rr.TimeColumn(TIMELINE, duration=b[:, 1])],
                         columns=rr.Points3D.columns(positions=_z0(b[:, 2:4])))
        series("plots/network/park_flag", b[:, 1], b[:, 4], _rgb(BROADCAST_COLOR), "park flag received")
    for k, axis in enumerate("xyz"):
        series(f"plots/uav/position/{axis}", result.uav_t, x[:, k], _rgb(UAV_COLOR), axis)
    for k, angle in enumerate(("phi", "theta", "psi")):
        series(f"plots/uav/attitude_deg/{angle}", result.uav_t, np.degrees(x[:, 3 + k]), _rgb(UAV_COLOR), angle)
    rec.flush()
    rec.disconnect()
    return out
