"""Scenario files: TOML -> frozen, validated Scenario. Unknown keys and bad values are errors that name
the file, the key, the value and what is allowed. Every key is declared once, in the dataclasses below,
with its default, its allowed range and its meaning; docs/scenario.md documents the same keys."""

import dataclasses
import inspect
import math
import os
import re
import tomllib
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from .geometry import chord
from .strategies import AVOIDANCE, FALLBACK, PAPER_PARKING, SPACING
from .uav.params import UAVGains
from .values import is_integer, is_number, shortened

BUILTIN_PACKAGE = "airground.scenarios"


class ScenarioError(ValueError):
    """A scenario file or dictionary that cannot be used; the message is one sentence for people."""


def check_seed(seed) -> int:
    """seed as an int if it is an integer from 0 to 2^63 - 1 (a Python or numpy one: the link draws take it as
    64 bits), else a ScenarioError in one sentence."""
    if not (is_integer(seed) and 0 <= seed <= MAX_SEED):
        raise ScenarioError(f"seed = {seed!r} is not allowed; it must be an integer from 0 to 2^63 - 1.")
    return int(seed)


# Bounds on the values that size memory or time, or that no robot could reach (checked with the other keys).
MAX_COORD = 1e6  # m: positions and lengths
MAX_ANGLE = 1e3  # rad: start headings
MAX_SPEED = 1e3  # m/s, rad/s, m/s^2: speed, turn-rate and acceleration limits, the target's velocity
MAX_DELAY = 3600.0  # s: link delays and jitter size the ring of sent messages
MAX_TIME = 1e6  # s: way-point and outage times
MAX_UGV = 100_000  # UGVs in a team
MAX_OBSTACLES = 1000
MAX_VERTICES = 1000  # corners of one polygon (checked pairwise for crossings)
MAX_WAYPOINTS = 10_000  # way-points and outages (looked through at every UAV step)
MAX_NAME = 128  # characters of a scenario or sweep name: a folder name, with room for a sibling's suffix


def key(default, doc, *, gt=None, ge=None, le=None, lt=None, choices=None, kind=None, bound=None):
    """Declare a scenario key: its default (dataclasses.MISSING for required), meaning and allowed range
    (bound: (the largest |component| of a vector key, its unit))."""
    meta = dict(doc=doc, gt=gt, ge=ge, le=le, lt=lt, choices=choices, kind=kind, bound=bound)
    if isinstance(default, (list, tuple)):
        return field(default_factory=lambda: tuple(default), metadata=meta)
    if default is dataclasses.MISSING:
        return field(metadata=meta)
    return field(default=default, metadata=meta)


REQUIRED = dataclasses.MISSING


@dataclass(frozen=True)
class Target:
    position: tuple = key(REQUIRED, "target position (x, y) on the ground at t = 0, m", kind="vec2",
                          bound=(MAX_COORD, "m"))
    velocity: tuple | None = key(None, "a target moving at this constant velocity (vx, vy) forever, m/s; the "
                                 "run then lasts the whole duration", kind="vec2", bound=(MAX_SPEED, "m/s"))
    waypoints: tuple = key((), "a target moving in straight lines through these [t, x, y] (s, m, m; times "
                           "increasing, the first > 0, t <= 1e6, x and y within +-1e6; at most 10000) and "
                           "stopping at the last", kind="waypoints")

    @property
    def moves(self) -> bool:
        return self.velocity is not None or len(self.waypoints) > 0

    def path(self, duration: float) -> np.ndarray:
        """The target's way-points (K, 3) = [t, x, y] from t = 0, through which it moves in straight lines;
        it rests at the last one (a constant velocity is one way-point past the end of the run)."""
        rows = [(0.0, *self.position)]
        if self.velocity is not None:
            t = duration + 1.0
            rows.append((t, self.position[0] + self.velocity[0] * t, self.position[1] + self.velocity[1] * t))
        rows += [tuple(w) for w in self.waypoints]
        return np.array(rows, dtype=np.float64)


@dataclass(frozen=True)
class Formation:
    d_targ: float = key(2.0, "radius of the circle around the target, m", gt=0, le=MAX_COORD)
    d_relax: float = key(3.0, "inside this distance to the target the second neighbour is ignored (eq 2), m",
                         gt=0, le=MAX_COORD)
    d_neigh: float | None = key(None, "desired neighbour distance, m; default 2 d_targ sin(pi/n), the even polygon's "
                                "side, which the even law keeps (it takes d_neigh only within 1 % of it)", gt=0,
                                le=MAX_COORD)
    spacing: str = key("even", "spacing law: " + SPACING.doc(), choices=SPACING.names)


@dataclass(frozen=True)
class Coordination:
    k_lin: float = key(0.5, "gain of eqs 1-2, 1/s", gt=0)
    approach_gain: float = key(1.5, "even spacing: gain of the approach to the slot while the reference robot heads "
                               "at it and no failed UGV or obstacle is within sensing (less as it turns, k_lin when "
                               "the slot is behind, docs/design.md 'The even law'), 1/s", gt=0, le=100)
    eps: float = key(0.05, "regulariser of the adaptive coefficients k_VL, k_neigh", gt=0)


@dataclass(frozen=True)
class Avoidance:
    method: str = key("region-nearest", "collision avoidance strategy (docs/avoidance.md): " + AVOIDANCE.doc(),
                      choices=AVOIDANCE.names)
    base_radius: float = key(0.6, "collision prediction region radius at rest, m", ge=0, le=MAX_COORD)
    speed_gain: float = key(1.0, "growth of the region radius with speed, s; also how far ahead a UGV looks for "
                            "obstacles: it turns along one it would reach within this time", ge=0, le=1e3)
    half_angle_deg: float = key(45.0, "half-angle of the sector, degrees", gt=0, le=180)
    max_turns: int = key(3, "region: rotations of -90 degrees tried before stopping", ge=0, le=3)
    safety_margin: float = key(0.1, "no UGV steps closer than 2 radius + this to where another stood as the step "
                               "began, nor closer than radius + this to an obstacle, m; more than ugv.v_max "
                               "sim.ugv_dt", ge=0, le=MAX_COORD)
    time_horizon_s: float = key(2.0, "orca: time horizon tau of the velocity obstacles, s", gt=0, le=1e3)
    cbf_gamma: float = key(1.0, "cbf: decay rate gamma of the barriers, dh/dt >= -gamma h, 1/s", gt=0)


@dataclass(frozen=True)
class UGV:
    poses: tuple = key(REQUIRED, "start pose [x, y, psi] of each UGV (m, m, rad; x and y within +-1e6, psi "
                          "within +-1000); at least 2, at most 100000", kind="poses")
    v_max: float = key(1.0, "speed limit |u1|, m/s", gt=0, le=MAX_SPEED)
    w_max: float = key(math.pi / 3, "turn-rate limit |u2|, rad/s", gt=0, le=MAX_SPEED)
    radius: float = key(0.2, "body radius, m; two UGVs closer than 2 radius have collided", gt=0, le=MAX_COORD)


# The reference robot's default fraction of v_max and w_max, by spacing law: the paper's law leaves eq 5 a
# margin to catch up; the even law's reference runs at the limits (the unicycle has no drift: a robot
# that lags behind it only arrives a little later), which took the median of 500 random teams from 1.45 to
# 1.36 t_bound (docs/design.md, "The even law: docking onto the slot").
REF_FRACTION = {"paper": 0.9, "even": 1.0}


@dataclass(frozen=True)
class Tracking:
    k1: float = key(1.0, "longitudinal gain of eq 5, 1/s", gt=0)
    k2: float = key(2.0, "heading gain of eq 5, 1/s", gt=0)
    k_psi: float = key(3.0, "heading gain of the virtual reference robot, 1/s", gt=0)
    ref_fraction: float | None = key(None, "the reference robot uses this fraction of v_max and w_max; default "
                                     "0.9 under the paper's law, 1 under the even law (docs/design.md)", gt=0, le=1)
    dock_radius: float = key(1.0, "even spacing: this close to its slot (and within 0.3 of the polygon's side) a UGV "
                             "docks onto it, arriving there facing the target (a pose law, forwards or backwards), "
                             "instead of tracking, m", ge=0, le=MAX_COORD)
    dock_gain: float = key(3.0, "even spacing: rate of the docking law, 1/s", gt=0, le=100)


@dataclass(frozen=True)
class Parking:
    k3: float = key(1.0, "longitudinal gain of eq 6, 1/s", gt=0)
    k4: float = key(1.0, "heading gain of eq 6, 1/s", gt=0)
    radius_tol: float = key(0.05, "PARK when |d_i2VL - d_targ| is below this, m", gt=0)
    paper_rule: str = key("settled", "paper spacing, when to PARK (docs/paper-law.md): " + PAPER_PARKING.doc(),
                          choices=PAPER_PARKING.names)
    settle_tol: float = key(0.005, "paper spacing, settled: PARK once |v_coord| / k_lin (how far eqs 1-3 still "
                            "steer the UGV) stays below this on the circle, m", gt=0)
    settle_s: float = key(2.0, "paper spacing, settled: for this long without a break, s", ge=0)
    neigh_tol: float = key(0.03, "paper spacing, neighbours: PARK when |d_i2cl - d_neigh| is below this fraction "
                           "of d_neigh, for both nearest neighbours; also the escort's test of the formation", gt=0)
    gap_tol: float = key(0.0003, "even spacing: PARK when closer to its slot on the circle than this fraction "
                                 "of the arc between two slots", gt=0)
    fallback_s: float = key(30.0, "the fallback starts if not parked this long after the park flag, s", gt=0)
    fallback: str = key("double-tolerances", "what the fallback does: " + FALLBACK.doc(), choices=FALLBACK.names)
    turn_tol: float = key(0.2, "in ORIENT, turn in place while |e3| exceeds this, rad", gt=0)
    heading_tol: float = key(0.008, "DONE when |e3| is below this, rad", gt=0)
    radius_done_tol: float = key(0.001, "and |distance to target - d_targ| below this, m", gt=0)


@dataclass(frozen=True)
class UAV:
    position: tuple = key(REQUIRED, "start position (x, y, z), hovering, z >= 0 (up), m", kind="vec3",
                          bound=(MAX_COORD, "m"))
    altitude: float = key(3.0, "flight altitude over the target, m", gt=0, le=MAX_COORD)
    params: str = key("bresciani", "quadrotor parameter set", choices=("bresciani", "os4"))
    cruise_speed: float = key(2.0, "peak speed of the reference path, m/s", gt=0, le=MAX_SPEED)
    max_accel: float = key(1.0, "peak acceleration of the reference path, m/s^2", gt=0, le=MAX_SPEED)
    on_target_tol: float = key(0.05, "on target when |p_xy - T| is below this, m", gt=0)
    on_target_speed: float = key(0.05, "and the speed below this, m/s", gt=0)


_G = UAVGains()


@dataclass(frozen=True)
class UAVControl:
    """Gains of the cascaded controller (docs/design.md, "Quadrotor"); defaults are airground.uav.UAVGains'."""
    kp_xy: float = key(_G.kp_xy, "x, y position P gain (eq 11), 1/s^2", ge=0)
    ki_xy: float = key(_G.ki_xy, "x, y position I gain, 1/s^3", ge=0)
    kd_xy: float = key(_G.kd_xy, "x, y position D gain, 1/s", ge=0)
    kp_z: float = key(_G.kp_z, "z position P gain, 1/s^2", ge=0)
    ki_z: float = key(_G.ki_z, "z position I gain, 1/s^3", ge=0)
    kd_z: float = key(_G.kd_z, "z position D gain, 1/s", ge=0)
    pos_int_limit: float = key(_G.pos_int_limit, "clamp of each position error integral, m s", ge=0)
    kp_att: float = key(_G.kp_att, "attitude P gain (eq 10), 1/s^2", ge=0)
    ki_att: float = key(_G.ki_att, "attitude I gain, 1/s^3", ge=0)
    kd_att: float = key(_G.kd_att, "attitude D gain, 1/s", ge=0)
    att_int_limit: float = key(_G.att_int_limit, "clamp of each attitude error integral, rad s", ge=0)
    tilt_max_deg: float = key(math.degrees(_G.tilt_max), "limit on the commanded tilt, degrees", gt=0, lt=90)
    psi_d_deg: float = key(math.degrees(_G.psi_d), "constant yaw reference, degrees", ge=-180, le=180)

    def gains(self) -> UAVGains:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["tilt_max"] = math.radians(d.pop("tilt_max_deg"))
        d["psi_d"] = math.radians(d.pop("psi_d_deg"))
        return UAVGains(**d)


@dataclass(frozen=True)
class Network:
    uav_rate_hz: float = key(1.0, "UAV broadcast rate, Hz", gt=0, le=100)
    uav_delay_s: float = key(0.5, "UAV -> UGV delivery delay, s", ge=0, le=MAX_DELAY)
    ugv_delay_s: float = key(0.1, "UGV -> UGV delivery delay, s", ge=0, le=MAX_DELAY)
    loss: float = key(0.0, "probability that a message is lost, drawn for every message on every link", ge=0,
                      lt=1)
    jitter_s: float = key(0.0, "every message is delayed by its link's delay plus a uniform draw in [0, this), s",
                          ge=0, le=MAX_DELAY)
    outages: tuple = key((), "[t0, t1] intervals, s (<= 1e6), during which every UAV broadcast is "
                          "lost; at most 10000", kind="intervals")
    ugv_range: float | None = key(None, "UGVs hear only UGVs within this distance, m; unlimited when not set",
                                  gt=0, le=MAX_COORD)
    ugv_timeout_s: float = key(1.0, "a UGV counts another as gone (failed, out of range) after hearing nothing "
                               "from it for this long, s; more than ugv_delay_s + jitter_s", gt=0)

    @property
    def per_link(self) -> bool:
        """Whether receivers hear different messages (loss, jitter or a range limit), so that each needs its
        own inbox; otherwise every UGV receives the same delayed messages."""
        return self.loss > 0 or self.jitter_s > 0 or self.ugv_range is not None


@dataclass(frozen=True)
class Failure:
    """`failures = [{ugv = "R2", at = 40.0}, ...]`: UGVs that fail during the run. A failed UGV stops where it
    is, stops talking and stays an obstacle; the others notice from its silence (network.ugv_timeout_s)."""
    ugv: str = key(REQUIRED, "name of the UGV that fails, R1 .. Rn")
    at: float = key(REQUIRED, "time it fails, s", ge=0)


@dataclass(frozen=True)
class Sim:
    uav_dt: float = key(0.001, "UAV integration step (RK4), s", ge=1e-5, le=0.01)
    ugv_dt: float = key(0.01, "UGV control and integration step, s; a whole multiple of uav_dt", ge=1e-4, le=0.1)
    neighbour_search: str = key("auto", "how neighbour queries find robots: a grid of cells, a scan of every "
                                "robot, or auto (the grid from 64 UGVs on); the answers are the same",
                                choices=("auto", "grid", "scan"))
    parallel: str = key("auto", "UGVs decide on all CPU threads: on, off, or auto (from 256 UGVs on); the "
                        "answers are the same", choices=("auto", "on", "off"))


@dataclass(frozen=True)
class Log:
    ugv_rate_hz: float = key(20.0, "rows per second per UGV in ugv.csv, Hz", ge=1e-6)
    uav_rate_hz: float = key(50.0, "rows per second in uav.csv, Hz", ge=1e-6)


@dataclass(frozen=True)
class Paper:
    """Published numbers to print beside ours (optional)."""
    source: str = key("", "where the numbers come from")
    distance_actual: tuple = key((), "final distance of each UGV to the target, m", kind="floats")
    neighbour_pairs: tuple = key((), "labels of the neighbour pairs, e.g. \"R1-R2\"", kind="strings")
    neighbour_actual: tuple = key((), "final neighbour distances, m", kind="floats")
    neighbour_error_pct: tuple = key((), "their errors, %", kind="floats")


@dataclass(frozen=True)
class Obstacle:
    """A static obstacle, one `[[obstacles]]` table each: a circle (`center`, `radius`) or a simple polygon
    (`vertices`), convex or not. The UGVs drive around it and never closer than ugv.radius +
    avoidance.safety_margin to its boundary. No UGV may start within ugv.radius of it, and it must keep
    clear of the circle where the UGVs park: the annulus d_targ +- (ugv.radius + avoidance.safety_margin)
    around the target."""
    center: tuple | None = key(None, "circle: centre [x, y], m; a circle needs center and radius", kind="vec2",
                               bound=(MAX_COORD, "m"))
    radius: float | None = key(None, "circle: radius, m", gt=0, le=MAX_COORD)
    vertices: tuple = key((), "polygon: corners [[x, y], ...] in order (either sense), at least 3 and at "
                              "most 1000, sides not crossing, m; a polygon has vertices only", kind="points",
                          bound=(MAX_COORD, "m"))

    def to_dict(self) -> dict:
        if self.vertices:
            return {"vertices": [list(v) for v in self.vertices]}
        return {"center": list(self.center), "radius": self.radius}

    @property
    def signed_area(self) -> float:
        """A polygon's area, m^2: positive when its vertices run counter-clockwise."""
        v = self.vertices
        return 0.5 * sum(a[0] * b[1] - b[0] * a[1] for a, b in zip(v, v[1:] + v[:1]))

    def distance(self, points) -> np.ndarray:
        """Signed distance (m) from points (K, 2) to the boundary: negative inside (the kernels' own,
        coordination.obstacles.clearance)."""
        from .coordination.obstacles import clearances, pack

        p = np.ascontiguousarray(np.asarray(points, dtype=float).reshape(-1, 2))
        return clearances(p, pack([self]), np.empty(len(p)))

    def distance_range(self, point) -> tuple[float, float]:
        """Nearest and farthest distance (m) from point (x, y) to the obstacle's area (0 when inside)."""
        p = np.asarray(point, dtype=float)
        near = max(float(self.distance(p)[0]), 0.0)
        if not self.vertices:
            return near, float(np.hypot(*(p - np.asarray(self.center)))) + self.radius
        return near, float(np.hypot(*(np.asarray(self.vertices) - p).T).max())


SECTIONS = {"target": Target, "formation": Formation, "coordination": Coordination, "avoidance": Avoidance,
            "ugv": UGV, "tracking": Tracking, "parking": Parking, "uav": UAV, "uav_control": UAVControl,
            "network": Network,
            "sim": Sim, "log": Log, "paper": Paper}
# Top-level lists of tables: key -> the dataclass of one entry.
LISTS = {"failures": Failure}


@dataclass(frozen=True)
class Scenario:
    """A validated scenario. Sections are frozen dataclasses; see docs/scenario.md for every key."""

    name: str
    description: str
    seed: int
    duration: float
    target: Target
    formation: Formation
    coordination: Coordination
    avoidance: Avoidance
    ugv: UGV
    tracking: Tracking
    parking: Parking
    uav: UAV
    uav_control: UAVControl
    network: Network
    sim: Sim
    log: Log
    paper: Paper
    failures: tuple = ()
    obstacles: tuple = ()
    source: str = "<dict>"

    @property
    def n_ugv(self) -> int:
        return len(self.ugv.poses)

    @property
    def d_neigh(self) -> float:
        """Desired neighbour distance: the chord of an even n-gon unless the file sets it."""
        if self.formation.d_neigh is not None:
            return self.formation.d_neigh
        return chord(self.formation.d_targ, self.n_ugv)

    @property
    def ref_fraction(self) -> float:
        """The reference robot's fraction of v_max and w_max: the file's, or the spacing law's default
        (REF_FRACTION)."""
        if self.tracking.ref_fraction is not None:
            return self.tracking.ref_fraction
        return REF_FRACTION[self.formation.spacing]

    @property
    def ugv_names(self) -> list[str]:
        return [f"R{i + 1}" for i in range(self.n_ugv)]

    def to_dict(self) -> dict:
        """Plain dictionary of every key (defaults filled in); scenario_from_dict(to_dict()) round-trips."""
        out: dict[str, Any] = {"name": self.name, "description": self.description, "seed": self.seed,
                               "duration": self.duration}
        for sec in SECTIONS:
            d = {}
            for f in fields(getattr(self, sec)):
                v = getattr(getattr(self, sec), f.name)
                if v is None:
                    continue
                d[f.name] = [list(p) for p in v] if f.metadata["kind"] == "poses" else (
                    list(v) if isinstance(v, tuple) else v)
            out[sec] = d
        for name_ in LISTS:
            out[name_] = [{f.name: getattr(e, f.name) for f in fields(e)} for e in getattr(self, name_)]
        if self.obstacles:
            out["obstacles"] = [o.to_dict() for o in self.obstacles]
        return out

    def replace(self, **changes) -> "Scenario":
        """A new validated scenario with dotted keys changed, e.g. replace(**{"network.uav_delay_s": 1.0}); None
        gives a key back its default (a section's name: every key of it). A table for a section changes the keys
        it holds and keeps the others:
        replace(network={"loss": 0.1}) is replace(**{"network.loss": 0.1}), not a [network] of defaults but
        loss (which silently dropped a scenario's jitter and range)."""
        return scenario_from_dict(self._changed_dict(changes), self.source)

    def drafted(self, **changes) -> "Scenario":
        """replace(**changes) with every key and section validated but not the whole checked against itself
        (the team against the formation, the start poses against the obstacles and the target): a step of a
        scenario built in two, as a sweep's axes before the team it places (sweep._tasks). Not for running."""
        return _unchecked(self._changed_dict(changes), self.source)

    def _changed_dict(self, changes: dict) -> dict:
        changes = dict(_flattened(changes))
        d = self.to_dict()
        for dotted, value in changes.items():
            parts = dotted.split(".")
            node = d
            for k, p in enumerate(parts[:-1]):
                node = node.setdefault(p, {})
                if not isinstance(node, dict):
                    key = ".".join(parts[:k + 1])
                    raise ScenarioError(f"{self.source}: {dotted} is not a scenario key: {key} is a value, not a "
                                        "section (docs/scenario.md lists the keys).")
            if value is None:
                node.pop(parts[-1], None)
            else:
                node[parts[-1]] = value
        return d


def _flattened(changes: dict):
    """(dotted key, value) of Scenario.replace's changes, a table given for a section spelled key by key."""
    for key, value in changes.items():
        if key in SECTIONS and isinstance(value, dict):
            yield from ((f"{key}.{k}", v) for k, v in value.items())
        else:
            yield key, value


def override_of(text: str) -> tuple[str, Any]:
    """A KEY=VALUE of an experiment tool's --set (a dotted scenario key, a TOML value), for Scenario.replace;
    raises ScenarioError naming what is allowed."""
    key, eq, value = text.partition("=")
    try:
        if not (eq and key.strip()):
            raise tomllib.TOMLDecodeError("no KEY=")
        return key.strip(), tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        raise ScenarioError(f"--set {text} is not allowed; give KEY=VALUE with a TOML value, e.g. "
                            "sim.ugv_dt=0.1 or formation.spacing=\"even\".") from None


def delay_steps(delay_s: float, dt: float) -> int:
    """Control steps between sending and delivery: the first step at or after send time + delay."""
    return int(math.ceil(delay_s / dt - 1e-9))


MAX_DURATION = 36000.0  # s: ten hours of simulated time bounds the memory a run may need
MAX_SEED = 2**63 - 1  # seeds feed the link draws as 64-bit integers

TOP_LEVEL = {"name": "scenario name", "description": "free text",
             "seed": "random seed, integer from 0 to 2^63 - 1",
             "duration": "upper bound on simulated time, s, at most 36000",
             "obstacles": "static obstacles, one [[obstacles]] table each (see below)"}


def _fail(source, keypath, value, allowed):
    raise ScenarioError(f"{source}: {keypath} = {_as_toml(value)} is not allowed; {allowed}.")


def _as_toml(value) -> str:
    """A value as it reads in a TOML file (true, 1979-05-27, [1, 2]), for the messages: not Python's repr
    (True, datetime.date(1979, 5, 27))."""
    import datetime

    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (datetime.date, datetime.time)):  # (a datetime is a date)
        return value.isoformat()
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_as_toml(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_as_toml(v)}" for k, v in value.items()) + "}"
    if isinstance(value, np.generic):
        value = value.item()
    return repr(value)


def _number(source, keypath, v, meta, integer=False):
    if not (is_integer(v) if integer else is_number(v)):
        _fail(source, keypath, v, "it must be " + ("an integer" if integer else "a number"))
    if not math.isfinite(v):
        _fail(source, keypath, v, "it must be a finite number")
    bounds = [(meta.get("gt"), lambda a, b: a > b, ">"), (meta.get("ge"), lambda a, b: a >= b, ">="),
              (meta.get("lt"), lambda a, b: a < b, "<"), (meta.get("le"), lambda a, b: a <= b, "<=")]
    ok = all(b is None or cmp(v, b) for b, cmp, _ in bounds)
    if not ok:
        rng = " and ".join(f"{op} {b:g}" for b, _, op in bounds if b is not None)
        _fail(source, keypath, v, f"it must be {'an integer' if integer else 'a number'} {rng}")
    return int(v) if integer else float(v)


def _vector(source, keypath, v, n, what, limits=()):
    """A list of n finite numbers; limits: (name, largest |value|, unit) per component, or () for none."""
    if not isinstance(v, (list, tuple)) or len(v) != n or any(
            not is_number(c) or not math.isfinite(c) for c in v):
        _fail(source, keypath, v, f"it must be a list of {n} finite numbers ({what})")
    for c, (name, limit, unit) in zip(v, limits):
        if abs(c) > limit:
            _fail(source, keypath, list(v), f"|{name}| must be at most {limit:g} {unit}")
    return tuple(float(c) for c in v)


def _count(source, keypath, v, most, what):
    if len(v) > most:
        _fail(source, keypath, f"<a list of {len(v)}>", f"it may hold at most {most} {what}")


POSE_LIMITS = (("x", MAX_COORD, "m"), ("y", MAX_COORD, "m"), ("psi", MAX_ANGLE, "rad"))
XY_LIMITS = (("x", MAX_COORD, "m"), ("y", MAX_COORD, "m"))


def _value(source, keypath, v, f):
    meta = f.metadata
    kind = meta["kind"]
    limit, unit = meta.get("bound") or (math.inf, "")
    if kind == "vec2":
        return _vector(source, keypath, v, 2, "x, y", tuple((c, limit, unit) for c in "xy"))
    if kind == "vec3":
        return _vector(source, keypath, v, 3, "x, y, z", tuple((c, limit, unit) for c in "xyz"))
    if kind == "poses":
        if not isinstance(v, (list, tuple)) or len(v) < 2:
            _fail(source, keypath, v, "it must be a list of at least 2 poses [x, y, psi]")
        _count(source, keypath, v, MAX_UGV, "poses (UGVs)")
        return tuple(_vector(source, f"{keypath}[{i}]", p, 3, "x, y, psi", POSE_LIMITS) for i, p in enumerate(v))
    if kind == "waypoints":
        if not isinstance(v, (list, tuple)):
            _fail(source, keypath, v, "it must be a list of way-points [t, x, y]")
        _count(source, keypath, v, MAX_WAYPOINTS, "way-points")
        rows = tuple(_vector(source, f"{keypath}[{i}]", w, 3, "t, x, y", (("t", MAX_TIME, "s"), *XY_LIMITS))
                     for i, w in enumerate(v))
        for i, w in enumerate(rows):
            if w[0] <= (rows[i - 1][0] if i else 0.0):
                _fail(source, f"{keypath}[{i}]", list(w), "way-point times must increase, from more than 0")
        return rows
    if kind == "intervals":
        if not isinstance(v, (list, tuple)):
            _fail(source, keypath, v, "it must be a list of intervals [t0, t1]")
        _count(source, keypath, v, MAX_WAYPOINTS, "intervals")
        rows = tuple(_vector(source, f"{keypath}[{i}]", w, 2, "t0, t1", (("t0", MAX_TIME, "s"), ("t1", MAX_TIME, "s")))
                     for i, w in enumerate(v))
        for i, w in enumerate(rows):
            if not 0 <= w[0] < w[1]:
                _fail(source, f"{keypath}[{i}]", list(w), "an interval needs 0 <= t0 < t1")
        return rows
    if kind == "points":
        if not isinstance(v, (list, tuple)) or len(v) < 3:
            _fail(source, keypath, v, "it must be a list of at least 3 points [x, y]")
        _count(source, keypath, v, MAX_VERTICES, "points")
        return tuple(_vector(source, f"{keypath}[{i}]", p, 2, "x, y", XY_LIMITS) for i, p in enumerate(v))
    if kind == "floats":
        if not isinstance(v, (list, tuple)):
            _fail(source, keypath, v, "it must be a list of numbers")
        return tuple(_number(source, f"{keypath}[{i}]", c, {}) for i, c in enumerate(v))
    if kind == "strings":
        if not isinstance(v, (list, tuple)) or not all(isinstance(c, str) for c in v):
            _fail(source, keypath, v, "it must be a list of strings")
        return tuple(v)
    if meta["choices"] is not None:
        if v not in meta["choices"]:
            _fail(source, keypath, v, "allowed: " + ", ".join(repr(c) for c in meta["choices"]))
        return v
    typ = f.type
    if typ is str or typ == "str":
        if not isinstance(v, str):
            _fail(source, keypath, v, "it must be a string")
        return v
    return _number(source, keypath, v, meta, integer=typ is int or typ == "int")


def _section(source, name, cls, raw):
    if not isinstance(raw, dict):
        _fail(source, f"[{name}]", raw, "it must be a table")
    known = {f.name: f for f in fields(cls)}
    for k in raw:
        if k not in known:
            raise ScenarioError(f"{source}: unknown key {name}.{k}; allowed keys in [{name}]: "
                                f"{', '.join(known)}.")
    values = {}
    for k, f in known.items():
        if k in raw:
            values[k] = _value(source, f"{name}.{k}", raw[k], f)
        elif f.default is REQUIRED and f.default_factory is REQUIRED:
            raise ScenarioError(f"{source}: missing required key {name}.{k} ({f.metadata['doc']}).")
    return cls(**values)


def name_and_description(d: dict, source: str, default_name: str) -> tuple[str, str]:
    """The validated name (a folder name: no slashes) and description of a scenario or sweep file."""
    name = d.get("name", default_name)
    if (not isinstance(name, str) or not name or any(c in name for c in "/\\") or name.strip() != name
            or name in (".", "..") or len(name) > MAX_NAME or any(ord(c) < 32 or ord(c) == 127 for c in name)):
        shown = name if not isinstance(name, str) or len(name) <= 40 else f"{name[:20]}...({len(name)} characters)"
        _fail(source, "name", shown, f"it names a folder: a string of 1 to {MAX_NAME} characters, not . or .., "
              "without slashes, control characters or spaces at either end")
    description = d.get("description", "")
    if not isinstance(description, str):
        _fail(source, "description", description, "it must be a string")
    return name, description


def scenario_from_dict(d: dict, source: str = "<dict>", default_name: str = "scenario") -> Scenario:
    """Validate a plain dictionary (as read from TOML) into a Scenario; raises ScenarioError."""
    sc = _unchecked(d, source, default_name)
    _check_consistency(sc)
    return sc


def _unchecked(d: dict, source: str, default_name: str = "scenario") -> Scenario:
    """scenario_from_dict without the checks of the whole against itself (_check_consistency)."""
    if not isinstance(d, dict):
        raise ScenarioError(f"{source}: a scenario must be a table of keys, got {type(d).__name__}.")
    for k in d:
        if k not in TOP_LEVEL and k not in SECTIONS and k not in LISTS:
            raise ScenarioError(f"{source}: unknown key {k}; allowed top-level keys: "
                                f"{', '.join(list(TOP_LEVEL) + list(SECTIONS) + list(LISTS))}.")
    name, description = name_and_description(d, source, default_name)
    seed = _number(source, "seed", d.get("seed", 0), {"ge": 0}, integer=True)
    if seed > MAX_SEED:
        _fail(source, "seed", seed, "it must be an integer from 0 to 2^63 - 1")
    duration = _number(source, "duration", d.get("duration", 300.0), {"gt": 0, "le": MAX_DURATION})
    for required in ("target", "ugv", "uav"):
        if required not in d:
            raise ScenarioError(f"{source}: missing required table [{required}].")
    sections = {name_: _section(source, name_, cls, d.get(name_, {})) for name_, cls in SECTIONS.items()}
    for name_, cls in LISTS.items():
        raw = d.get(name_, [])
        if not isinstance(raw, list):
            _fail(source, name_, raw, "it must be a list of tables")
        sections[name_] = tuple(_section(source, f"{name_}[{i}]", cls, e) for i, e in enumerate(raw))
    obstacles = _obstacles(source, d.get("obstacles", []))
    return Scenario(name=name, description=description, seed=seed, duration=duration, source=source,
                    obstacles=obstacles, **sections)


def _crosses(p1, p2, p3, p4) -> bool:
    """Whether the closed segments p1-p2 and p3-p4 have a point in common."""
    def orient(a, b, c):
        v = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        return (v > 0) - (v < 0)

    def on(a, b, c):  # c, collinear with a-b, lies on the segment
        return min(a[0], b[0]) <= c[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= c[1] <= max(a[1], b[1])

    o1, o2, o3, o4 = orient(p1, p2, p3), orient(p1, p2, p4), orient(p3, p4, p1), orient(p3, p4, p2)
    if o1 != o2 and o3 != o4 and 0 not in (o1, o2, o3, o4):
        return True
    return ((o1 == 0 and on(p1, p2, p3)) or (o2 == 0 and on(p1, p2, p4)) or (o3 == 0 and on(p3, p4, p1))
            or (o4 == 0 and on(p3, p4, p2)))


def _check_polygon(source, keypath, o: "Obstacle"):
    v = o.vertices
    n = len(v)
    sides = [(v[k], v[(k + 1) % n]) for k in range(n)]
    for k, (a, b) in enumerate(sides):
        if a == b:
            _fail(source, keypath, [list(p) for p in v], f"corners {k} and {(k + 1) % n} are the same point")
    if abs(o.signed_area) < 1e-9:
        _fail(source, keypath, [list(p) for p in v], "the polygon must enclose an area")
    for k in range(n):
        for j in range(k + 1, n):
            if j == k + 1 or (k == 0 and j == n - 1):
                # Neighbouring sides share a corner; they may not fold back over each other.
                a, b = sides[k] if j == k + 1 else sides[j]
                c = sides[j][1] if j == k + 1 else sides[k][1]
                cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])
                dot = (b[0] - a[0]) * (c[0] - b[0]) + (b[1] - a[1]) * (c[1] - b[1])
                if cross == 0 and dot < 0:
                    _fail(source, keypath, [list(p) for p in v], f"sides {k} and {j} fold back over each other; "
                          "the polygon must be simple")
            elif _crosses(*sides[k], *sides[j]):
                _fail(source, keypath, [list(p) for p in v], f"sides {k} and {j} cross; the polygon must be simple")


def _obstacles(source, raw) -> tuple:
    what = "center and radius (a circle) or vertices (a polygon)"
    if not isinstance(raw, (list, tuple)):
        _fail(source, "obstacles", raw, f"it must be a list of [[obstacles]] tables, each with {what}")
    _count(source, "obstacles", raw, MAX_OBSTACLES, "obstacles")
    out = []
    for k, entry in enumerate(raw):
        name = f"obstacles[{k}]"
        if not isinstance(entry, dict):
            _fail(source, name, entry, f"it must be a table with {what}")
        o = _section(source, name, Obstacle, entry)
        circle = o.center is not None or o.radius is not None
        if circle and o.vertices:
            _fail(source, name, entry, f"an obstacle has {what}, not both")
        if circle and (o.center is None or o.radius is None):
            raise ScenarioError(f"{source}: missing key {name}.{'radius' if o.radius is None else 'center'}; a "
                                "circle needs both center and radius.")
        if not circle and not o.vertices:
            _fail(source, name, entry, f"it must have {what}")
        if o.vertices:
            _check_polygon(source, f"{name}.vertices", o)
        out.append(o)
    return tuple(out)


def _obstacle_value(o: Obstacle):
    return list(o.center) if o.center is not None else [list(p) for p in o.vertices]


def _check_obstacles(sc: Scenario):
    src = sc.source
    r, margin = sc.ugv.radius, sc.avoidance.safety_margin
    poses = np.array(sc.ugv.poses)[:, :2]
    band = r + margin
    d_targ = sc.formation.d_targ
    for k, o in enumerate(sc.obstacles):
        name = f"obstacles[{k}]"
        d = o.distance(poses)
        i = int(np.argmin(d))
        if d[i] < r:
            where = f"inside {name}" if d[i] < 0 else f"{d[i]:.3g} m from the boundary of {name}"
            _fail(src, f"ugv.poses[{i}]", list(sc.ugv.poses[i]), f"UGV {i + 1} starts {where}; it must start at "
                  f"least ugv.radius = {r:g} m outside every obstacle")
        # Where the UGVs park: around the target, and around the last way-point of a moving one.
        for where, centre in [("target", sc.target.position)] + (
                [("target's last way-point", sc.target.waypoints[-1][1:])] if sc.target.waypoints else []):
            near, far = o.distance_range(centre)
            if near < d_targ + band and far > d_targ - band:
                which = "center" if o.center is not None else "vertices"
                _fail(src, f"{name}.{which}", _obstacle_value(o), "the obstacle overlaps the formation circle, the "
                      f"annulus d_targ +- (ugv.radius + avoidance.safety_margin) = {d_targ:g} +- {band:g} m around "
                      f"the {where} where the UGVs park; move it or shrink it")


def _check_consistency(sc: Scenario):
    src = sc.source
    ratio = sc.sim.ugv_dt / sc.sim.uav_dt
    if abs(ratio - round(ratio)) > 1e-9 * ratio:
        _fail(src, "sim.ugv_dt", sc.sim.ugv_dt, f"it must be a whole multiple of sim.uav_dt = {sc.sim.uav_dt:g}")
    if sc.duration < sc.sim.ugv_dt:
        _fail(src, "duration", sc.duration, f"it must be at least sim.ugv_dt = {sc.sim.ugv_dt:g}")
    for sec, rate in (("log.ugv_rate_hz", sc.log.ugv_rate_hz), ("log.uav_rate_hz", sc.log.uav_rate_hz)):
        if rate * sc.sim.ugv_dt > 1 + 1e-9:
            _fail(src, sec, rate, f"it must be at most the control rate 1/sim.ugv_dt = {1 / sc.sim.ugv_dt:g} Hz")
    poses = np.array(sc.ugv.poses)[:, :2]
    pairs = cKDTree(poses).query_pairs(2 * sc.ugv.radius, output_type="ndarray")
    if len(pairs):
        j, i = sorted(map(int, min(pairs, key=lambda p: (max(p), min(p)))))
        gap = math.dist(poses[i], poses[j])
        _fail(src, f"ugv.poses[{i}]", list(sc.ugv.poses[i]),
              f"UGVs {j + 1} and {i + 1} start {gap:.3g} m apart, closer than 2 ugv.radius = "
              f"{2 * sc.ugv.radius:g} m")
    on_target = np.hypot(*(poses - np.array(sc.target.position)[:2]).T) < sc.ugv.radius
    if on_target.any():
        i = int(np.argmax(on_target))
        _fail(src, f"ugv.poses[{i}]", list(sc.ugv.poses[i]),
              f"UGV {i + 1} starts {math.dist(poses[i], sc.target.position[:2]):.3g} m from the target, within "
              f"ugv.radius = {sc.ugv.radius:g} m: the target would be under it, and the UGVs surround it")
    if sc.target.velocity is not None and sc.target.waypoints:
        _fail(src, "target.waypoints", [list(w) for w in sc.target.waypoints],
              "set either target.velocity or target.waypoints, not both")
    nw = sc.network
    longest = delay_steps(nw.ugv_delay_s + nw.jitter_s, sc.sim.ugv_dt) * sc.sim.ugv_dt
    if nw.ugv_timeout_s <= longest:
        _fail(src, "network.ugv_timeout_s", nw.ugv_timeout_s,
              f"it must exceed the longest delivery, network.ugv_delay_s + network.jitter_s rounded up to control "
              f"steps = {longest:g} s, or every UGV would count the others as gone")
    seen = set()
    for i, f in enumerate(sc.failures):
        if f.ugv not in sc.ugv_names:
            _fail(src, f"failures[{i}].ugv", f.ugv, f"it must name one of the UGVs, R1 .. R{sc.n_ugv}")
        if f.ugv in seen:
            _fail(src, f"failures[{i}].ugv", f.ugv, "each UGV can fail once")
        seen.add(f.ugv)
    if sc.uav.position[2] < 0.0:
        _fail(src, "uav.position", list(sc.uav.position), "the UAV starts on or above the ground: z >= 0 (z is up)")
    paper = sc.paper
    for name in ("neighbour_actual", "neighbour_error_pct"):
        values = getattr(paper, name)
        if values and len(values) != len(paper.neighbour_pairs):
            _fail(src, f"paper.{name}", list(values), f"it must hold one number per pair of paper.neighbour_pairs "
                                                      f"({len(paper.neighbour_pairs)})")
    for i, label in enumerate(paper.neighbour_pairs):
        a, sep, b = label.partition("-")
        if not (sep and re.fullmatch(r"\s*R\d+\s*", a) and re.fullmatch(r"\s*R\d+\s*", b)):
            _fail(src, f"paper.neighbour_pairs[{i}]", label, "it must name two UGVs, e.g. \"R1-R2\"")
    if sc.failures and len(seen) >= sc.n_ugv:
        _fail(src, "failures", [f.ugv for f in sc.failures], "at least one UGV must survive")
    side, d_set = chord(sc.formation.d_targ, sc.n_ugv), sc.formation.d_neigh
    if sc.formation.spacing == "even" and d_neigh_off_the_polygon(sc):
        _fail(src, "formation.d_neigh", d_set, f"the even law spaces {sc.n_ugv} UGVs on the circle of "
              f"formation.d_targ = {sc.formation.d_targ:g} m {side:.4g} m apart (the even polygon's side), and "
              f"the formation is measured against d_neigh; leave it out or set it within "
              f"{100 * NEIGH_SIDE_TOL:g} % of {side:.4g} m")
    if sc.d_neigh <= 2 * sc.ugv.radius:
        _fail(src, *(("formation.d_targ", sc.formation.d_targ) if d_set is None else ("formation.d_neigh", d_set)),
              f"with {sc.n_ugv} UGVs the neighbour distance {sc.d_neigh:.3g} m would not exceed two "
              f"body radii ({2 * sc.ugv.radius:g} m)")
    step = sc.ugv.v_max * sc.sim.ugv_dt
    if sc.avoidance.safety_margin <= step:  # (docs/design.md, "Collision avoidance")
        _fail(src, "avoidance.safety_margin", sc.avoidance.safety_margin, f"it must exceed one step of travel, "
              f"ugv.v_max sim.ugv_dt = {step:g} m, so that the safety brakes stop a UGV before it touches another "
              "(each brakes on where the others stood as the step began, and both may take one step more) or an "
              "obstacle")
    _check_obstacles(sc)


NEIGH_SIDE_TOL = 0.01  # a formation.d_neigh set this close (relative) to the even polygon's side is taken as it


def d_neigh_off_the_polygon(sc: Scenario) -> bool:
    """Whether the file sets a formation.d_neigh more than NEIGH_SIDE_TOL off the side of the even polygon of its
    UGVs on the circle, which no formation on that circle meets (refused under the even law, a caution under the
    paper's)."""
    side, d_set = chord(sc.formation.d_targ, sc.n_ugv), sc.formation.d_neigh
    return d_set is not None and abs(d_set - side) > NEIGH_SIDE_TOL * side

# Units a key's meaning ends with (", m"), as docs/scenario.md shows them.
UNITS = ("m", "s", "m/s", "m/s^2", "rad", "rad/s", "deg", "degrees", "Hz", "%", "1/s", "1/s^2", "1/s^3", "m s",
         "rad s")
_TOP_LEVEL_UNITS = {"duration": "s"}


def key_unit(dotted: str) -> str:
    """The unit of a scenario key, "network.uav_delay_s" -> "s", read from its meaning ("..., s", or "..., s
    (<= 1e6), ..."); the units of a list's entries when they differ ("ugv.poses" -> "m, m, rad", from "(m, m,
    rad; ..."); "" when it has none (a count, a fraction, a name) or is not a scenario key."""
    if dotted in _TOP_LEVEL_UNITS:
        return _TOP_LEVEL_UNITS[dotted]
    section, _, name = dotted.partition(".")
    cls = SECTIONS.get(section) or LISTS.get(section) or (Obstacle if section == "obstacles" else None)
    f = {f.name: f for f in fields(cls)}.get(name) if cls else None
    if f is None:
        return ""
    doc = f.metadata["doc"]
    for group in re.findall(r"\(([^();]*)[;)]", doc):
        parts = group.split(", ")
        if len(parts) > 1 and all(p in UNITS for p in parts):
            return group
    after = [p.split(" (")[0].strip() for p in doc.split(";")[0].split(", ")[1:]]
    return next((u for u in reversed(after) if u in UNITS), "")


def builtin_names() -> list[str]:
    """Names of the built-in scenarios."""
    return sorted(p.name[:-5] for p in resources.files(BUILTIN_PACKAGE).iterdir() if p.name.endswith(".toml"))


def read_toml(name_or_path, package: str, kind: str, error=None):
    """Read a TOML file by path, or a built-in one of package by name.

    Returns (table, source, folder, stem): source names it in messages, folder is where a relative path
    in it points (None for a built-in). kind ("scenario", "sweep") words the errors, raised as error.
    """
    error = error or ScenarioError
    names = sorted(p.name[:-5] for p in resources.files(package).iterdir() if p.name.endswith(".toml"))
    if not str(name_or_path).strip():
        raise error(f"the {kind} is an empty name; give a {kind} file (.toml) or a built-in {kind}: "
                    f"{', '.join(names)}.")
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if path.is_dir():
            raise error(f"{path} is a folder; give a {kind} file (.toml) or a built-in {kind}.")
        if not path.is_file():
            raise error(f"{path}: {'no such' if not path.exists() else 'not a regular'} {kind} file.")
        text, source, folder = path.read_bytes(), str(path), path.resolve().parent
    elif str(name_or_path) in names:
        text = resources.files(package).joinpath(f"{name_or_path}.toml").read_bytes()
        source, folder = f"built-in {kind} {name_or_path}", None
    else:
        raise error(f"{name_or_path}: no such {kind} file or built-in {kind}; built-ins: {', '.join(names)}.")
    try:
        return tomllib.loads(text.decode("utf-8")), source, folder, path.stem
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        if text.startswith(b"\xef\xbb\xbf"):
            raise error(f"{source}: not valid TOML: it starts with a byte order mark (BOM), which TOML does not "
                        "allow; save it as UTF-8 without one.") from None
        raise error(f"{source}: not valid TOML ({e}).") from None


def load_scenario(name_or_path) -> Scenario:
    """A built-in scenario by name (e.g. "paper-3") or a scenario file by path; raises ScenarioError."""
    if not isinstance(name_or_path, (str, os.PathLike)):
        raise ScenarioError(f"{shortened(repr(name_or_path))} is not a scenario; give a built-in name (a str) or the "
                            "path of a scenario file (.toml).")
    raw, source, _, stem = read_toml(name_or_path, BUILTIN_PACKAGE, "scenario")
    return scenario_from_dict(raw, source, default_name=stem)


def cautions(sc: Scenario) -> list[str]:
    """What a valid scenario sets that its user is unlikely to mean, one sentence each, without the file's name
    (the command line prints them, after it, as warnings before a run; summary.json keeps them): a formation.d_neigh
    that no formation on the circle meets (the paper's law; the even law refuses it), and a
    network.ugv_timeout_s so short, for the control step, loss and jitter, that lost messages make working UGVs
    count each other gone (network.silence). (Failures and outages scheduled after the run's end are told
    after it, as events not reached: the command line's _not_reached.)"""
    from .network.silence import false_gone_rate, timeout_for

    out = []
    side, d_set = chord(sc.formation.d_targ, sc.n_ugv), sc.formation.d_neigh
    if d_neigh_off_the_polygon(sc):  # (the even law refuses it)
        out.append(f"formation.d_neigh = {d_set:g} m is not the {side:.4g} m between neighbours of {sc.n_ugv} UGVs "
                   f"evenly on the circle of formation.d_targ = {sc.formation.d_targ:g} m, and no formation has every "
                   f"UGV on that circle with both its nearest neighbours d_neigh away: the paper's law settles "
                   f"between the two, and the neighbour errors are measured against d_neigh.")
    nw, dt, n = sc.network, sc.sim.ugv_dt, sc.n_ugv
    links = n * (n - 1)
    per_s = links * false_gone_rate(dt, nw.ugv_timeout_s, nw.ugv_delay_s, nw.jitter_s, nw.loss)
    if per_s * sc.duration >= 1.0:
        enough = timeout_for(dt, nw.ugv_delay_s, nw.jitter_s, nw.loss, links, sc.duration)
        out.append(f"network.ugv_timeout_s = {nw.ugv_timeout_s:g} s is {nw.ugv_timeout_s / dt:.3g} control "
                   f"steps of sim.ugv_dt = {dt:g} s, so with network.loss = {nw.loss:g} and network.jitter_s = "
                   f"{nw.jitter_s:g} s a working UGV will be counted gone about {per_s:.2g} times a second across "
                   f"the team (each time the formation waits for the team counts to agree again); {enough:g} s or "
                   f"more makes that less than once in the run's {sc.duration:g} s.")
    return out

# ---------------------------------------------------------------------------------------------------
# JSON Schema of scenario files, from the declarations above (as docs/scenario.md)

SCHEMA_TITLE = "airground scenario"
_ARRAYS = {"vec2": (2, "x, y"), "vec3": (3, "x, y, z"), "poses": (3, "x, y, psi"), "waypoints": (3, "t, x, y"),
           "intervals": (2, "t0, t1"), "points": (2, "x, y")}


def _numbers(n: int) -> dict:
    return {"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n}


def _key_schema(f) -> dict:
    meta = f.metadata
    kind = meta["kind"]
    if kind in ("vec2", "vec3"):
        out = _numbers(_ARRAYS[kind][0])
    elif kind in _ARRAYS:
        out = {"type": "array", "items": _numbers(_ARRAYS[kind][0])}
        if kind == "poses":
            out["minItems"] = 2
        if kind == "points":
            out["minItems"] = 3
    elif kind == "floats":
        out = {"type": "array", "items": {"type": "number"}}
    elif kind == "strings":
        out = {"type": "array", "items": {"type": "string"}}
    elif meta["choices"] is not None:
        out = {"type": "string", "enum": list(meta["choices"])}
    elif f.type in (str, "str"):
        out = {"type": "string"}
    else:
        out = {"type": "integer" if f.type in (int, "int") else "number"}
        for k, word in (("gt", "exclusiveMinimum"), ("ge", "minimum"), ("lt", "exclusiveMaximum"), ("le", "maximum")):
            if meta[k] is not None:
                out[word] = meta[k]
    default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
    doc = meta["doc"]
    if default is not dataclasses.MISSING and default is not None:
        out["default"] = [list(v) if isinstance(v, tuple) else v for v in default] if isinstance(
            default, tuple) else default
    elif default is None:
        doc += " (not set by default)"
    return {"description": doc, **out}


def _table_schema(cls, description: str = "") -> dict:
    keys = fields(cls)
    out = {"type": "object", "additionalProperties": False,
           "properties": {f.name: _key_schema(f) for f in keys}}
    required = [f.name for f in keys if f.default is REQUIRED and f.default_factory is REQUIRED]
    if required:
        out["required"] = required
    doc = description or inspect.cleandoc(cls.__doc__ or "")
    if doc and not doc.startswith(cls.__name__ + "("):
        out["description"] = doc
    return out


def json_schema() -> dict:
    """A JSON Schema (draft 7) of scenario files, made from the key declarations above, as docs/scenario.md
    is: editors that read JSON Schema for TOML (Taplo, Even Better TOML: a first line `#:schema PATH`)
    complete and check the keys. It checks each key and value alone; what only the whole scenario can tell
    (UGVs that start too close, a failure naming no UGV) is left to load_scenario."""
    obstacle = _table_schema(Obstacle)
    obstacle["oneOf"] = [{"required": ["center", "radius"], "not": {"required": ["vertices"]}},
                         {"required": ["vertices"], "not": {"anyOf": [{"required": ["center"]},
                                                                       {"required": ["radius"]}]}}]
    properties = {
        "name": {"type": "string", "minLength": 1, "pattern": r"^[^/\\\s]([^/\\]*[^/\\\s])?$",
                 "description": TOP_LEVEL["name"] + " (default: the file's stem; no slashes)"},
        "description": {"type": "string", "description": TOP_LEVEL["description"], "default": ""},
        "seed": {"type": "integer", "minimum": 0, "maximum": MAX_SEED, "default": 0,
                 "description": TOP_LEVEL["seed"]},
        "duration": {"type": "number", "exclusiveMinimum": 0, "maximum": MAX_DURATION, "default": 300.0,
                     "description": TOP_LEVEL["duration"]},
        **{name: _table_schema(cls) for name, cls in SECTIONS.items()},
        **{name: {"type": "array", "items": _table_schema(cls), "description": inspect.cleandoc(cls.__doc__)}
           for name, cls in LISTS.items()},
        "obstacles": {"type": "array", "items": obstacle, "description": TOP_LEVEL["obstacles"]},
    }
    return {"$schema": "http://json-schema.org/draft-07/schema#", "title": SCHEMA_TITLE,
            "description": "A scenario file of airground (docs/scenario.md), made by 'airground schema'.",
            "type": "object", "additionalProperties": False, "required": ["target", "ugv", "uav"],
            "properties": properties}
