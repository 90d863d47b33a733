"""MCAP log of a run for Foxglove: JSON messages with Foxglove's well-known JSON schemas where one fits.

Topics: /ugv/<name>/pose, /uav/pose, /uav/reference, /virtual_leader (foxglove.PoseInFrame, frame "world");
/tf (foxglove.FrameTransforms: world -> each UGV and the UAV); /network/uav_broadcast (airground.UavBroadcast:
what a broadcast carries, broadcasts.csv's columns; log time = arrival, publish time = sending; broadcasts
still in flight at the end are left out); /ugv/phase
(airground.UgvPhases, at each change). Log times are simulated time in ns from 0."""

import json
from pathlib import Path

import numpy as np
import tomli_w

from .. import __version__
from ..brain.records import PHASE_NAMES
from ..sim.result import SimResult
from .common import quaternion_zyx, require, whole_or_absent

FRAME = "world"


def _object(title, properties, required=None, description=None):
    out = {"type": "object", "properties": properties, "required": required or list(properties)}
    if title:
        out["title"] = title
    if description:
        out["description"] = description
    return out


_NUMBER = {"type": "number"}
_MAYBE = {"type": ["number", "null"]}
TIME = _object("time", {"sec": {"type": "integer", "minimum": 0},
                        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}})
VECTOR3 = _object("foxglove.Vector3", {k: _NUMBER for k in "xyz"})
QUATERNION = _object("foxglove.Quaternion", {k: _NUMBER for k in "xyzw"})
POSE = _object("foxglove.Pose", {"position": VECTOR3, "orientation": QUATERNION})
POSE_IN_FRAME = _object("foxglove.PoseInFrame", {"timestamp": TIME, "frame_id": {"type": "string"}, "pose": POSE},
                        description="A timestamped pose for an object or reference frame in 3D space")
FRAME_TRANSFORM = _object("foxglove.FrameTransform", {
    "timestamp": TIME, "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
    "translation": VECTOR3, "rotation": QUATERNION})
FRAME_TRANSFORMS = _object("foxglove.FrameTransforms", {"transforms": {"type": "array", "items": FRAME_TRANSFORM}},
                           description="An array of FrameTransform messages")
UAV_BROADCAST = _object("airground.UavBroadcast", {
    "timestamp": TIME, "t_send": {"type": "number", "description": "sending time, s"},
    "t_arrival": {"type": "number", "description": "arrival time at the UGVs, s"},
    "delay": {"type": "number", "description": "t_arrival - t_send, s"},
    "virtual_leader": VECTOR3, "park_flag": {"type": "boolean"},
    "velocity": _object(None, {k: _MAYBE for k in "xy"}, description="the UAV's reference velocity, m/s"),
    "target": _object(None, {k: _MAYBE for k in "xy"}, description="where the UAV's flight ends, m")},
    description="The UAV's broadcast of the virtual leader (its ground projection) as the UGVs receive it "
                "(velocity and target null when read from a results folder that did not log them)")
UGV_PHASES = _object("airground.UgvPhases", {
    "timestamp": TIME,
    "phases": {"type": "array", "items": _object(None, {"ugv": {"type": "string"}, "phase": {
        "type": "string", "enum": list(PHASE_NAMES)}, "code": {"type": "integer"}})}},
    description="Mission phase of every UGV: COORD, PARK, ORIENT, DONE, FAILED (codes 0-4)")


def _maybe(v: float) -> float | None:
    """A number for JSON: None where it is unknown (NaN)."""
    return None if np.isnan(v) else float(v)


def _ns(t: float) -> int:
    return int(round(float(t) * 1e9))


def _stamp(t: float) -> dict:
    sec, nsec = divmod(_ns(t), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def _pose(t, xyz, q) -> dict:
    return {"timestamp": _stamp(t), "frame_id": FRAME, "pose": {
        "position": dict(zip("xyz", map(float, xyz))), "orientation": dict(zip("xyzw", map(float, q)))}}


def _transform(t, child, xyz, q) -> dict:
    return {"timestamp": _stamp(t), "parent_frame_id": FRAME, "child_frame_id": child,
            "translation": dict(zip("xyz", map(float, xyz))), "rotation": dict(zip("xyzw", map(float, q)))}


def _messages(result: SimResult):
    """(topic, time in s, publish time in s, message dict) of every message, in no particular order."""
    names = result.scenario.ugv_names
    pose = result.ugv_pose
    xyz_ugv = np.concatenate([pose[:, :, :2], np.zeros(pose.shape[:2] + (1,))], axis=2)
    q_ugv = quaternion_zyx(0.0 * pose[:, :, 2], 0.0 * pose[:, :, 2], pose[:, :, 2])
    for k, t in enumerate(result.ugv_t):
        for i, name in enumerate(names):
            yield f"/ugv/{name}/pose", t, t, _pose(t, xyz_ugv[k, i], q_ugv[k, i])
        yield "/tf", t, t, {"transforms": [_transform(t, name, xyz_ugv[k, i], q_ugv[k, i])
                                           for i, name in enumerate(names)]}
    x = result.uav_x
    ref = result.uav_ref
    q_uav = quaternion_zyx(x[:, 3], x[:, 4], x[:, 5])
    q_ref = quaternion_zyx(ref[:, 3], ref[:, 4], ref[:, 5])
    q_vl = quaternion_zyx(0.0 * x[:, 5], 0.0 * x[:, 5], x[:, 5])
    for m, t in enumerate(result.uav_t):
        yield "/uav/pose", t, t, _pose(t, x[m, :3], q_uav[m])
        yield "/uav/reference", t, t, _pose(t, ref[m, :3], q_ref[m])
        yield "/virtual_leader", t, t, _pose(t, (x[m, 0], x[m, 1], 0.0), q_vl[m])
        yield "/tf", t, t, {"transforms": [_transform(t, "uav", x[m, :3], q_uav[m])]}
    # A broadcast still in flight when the run ended never arrived: it is left out.
    for t_send, t_arrival, x, y, flag, vx, vy, tx, ty in result.broadcasts[result.broadcasts[:, 1] <= result.t_end]:
        yield "/network/uav_broadcast", t_arrival, t_send, {
            "timestamp": _stamp(t_arrival), "t_send": float(t_send), "t_arrival": float(t_arrival),
            "delay": float(t_arrival - t_send), "virtual_leader": {"x": float(x), "y": float(y), "z": 0.0},
            "park_flag": bool(flag > 0), "velocity": {"x": _maybe(vx), "y": _maybe(vy)},
            "target": {"x": _maybe(tx), "y": _maybe(ty)}}
    ph = result.ugv_phase
    changed = np.flatnonzero(np.any(np.diff(ph, axis=0) != 0, axis=1)) + 1
    for k in sorted({0, len(ph) - 1, *changed.tolist()}):
        t = result.ugv_t[k]
        yield "/ugv/phase", t, t, {"timestamp": _stamp(t), "phases": [
            {"ugv": name, "phase": PHASE_NAMES[c], "code": int(c)} for name, c in zip(names, ph[k])]}


def _schema_of(topic: str) -> dict:
    if topic == "/tf":
        return FRAME_TRANSFORMS
    if topic == "/network/uav_broadcast":
        return UAV_BROADCAST
    if topic == "/ugv/phase":
        return UGV_PHASES
    return POSE_IN_FRAME


@whole_or_absent
def write_mcap(result: SimResult, path) -> Path:
    """Write the run as an MCAP file at path (JSON messages, Foxglove schemas); needs the `logs` extra."""
    writer_mod = require("mcap.writer", "write_mcap")
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    messages = sorted(_messages(result), key=lambda m: _ns(m[1]))
    sc = result.scenario
    with open(out, "wb") as f:
        w = writer_mod.Writer(f)
        w.start(profile="", library=f"airground {__version__}")
        schemas, channels = {}, {}
        for topic, t, t_pub, msg in messages:
            if topic not in channels:
                schema = _schema_of(topic)
                if schema["title"] not in schemas:
                    schemas[schema["title"]] = w.register_schema(name=schema["title"], encoding="jsonschema",
                                                                 data=json.dumps(schema).encode())
                channels[topic] = w.register_channel(topic=topic, message_encoding="json",
                                                     schema_id=schemas[schema["title"]])
            w.add_message(channel_id=channels[topic], log_time=_ns(t), publish_time=_ns(t_pub),
                          data=json.dumps(msg, separators=(",", ":")).encode())
        w.add_metadata("airground", {
            "scenario": sc.name, "description": sc.description, "seed": str(result.seed),
            "status": result.status.label, "t_end": repr(float(result.t_end)), "ugvs": ",".join(sc.ugv_names),
            "d_targ": repr(sc.formation.d_targ), "d_neigh": repr(sc.d_neigh),
            "target": json.dumps(list(sc.target.position))})
        w.add_attachment(create_time=0, log_time=0, name="scenario.toml", media_type="application/toml",
                         data=tomli_w.dumps(sc.to_dict()).encode())
        w.finish()
    return out
