"""The named records of the robot brains: parameters, memory and messages (docs/design.md, "Records").

Each record is a numpy structured dtype. Compiled code reads and writes fields by name (`c.d_targ`,
`mem.phase`), which numba compiles to loads at fixed offsets: as fast as a float vector read through index
constants, with none of the constants. A record is built from a Scenario in one place only
(airground.sim.build); nothing here knows the scenario file.

Messages also have a wire form: a fixed header (magic, version, kind, sender, run) followed by the
message's fields, little-endian, packed (docs/design.md, "Wire format"). A receiver refuses a message of
another version or another run.
"""

import numpy as np

# Phases of a UGV (docs/design.md, "Phases").
COORD, PARK, ORIENT, DONE, FAILED = 0, 1, 2, 3, 4
PHASE_NAMES = ("COORD", "PARK", "ORIENT", "DONE", "FAILED")

UGV_PARAMS = np.dtype([
    # Coordination (eqs 1-3) and spacing.
    ("d_targ", "f8"),            # radius of the circle around the target, m
    ("d_neigh", "f8"),           # desired neighbour distance, m
    ("d_neigh_set", "?"),        # whether the scenario fixed d_neigh (else: the chord of the team it counts)
    ("d_relax", "f8"),           # inside this distance to the target the second neighbour is ignored, m
    ("k_lin", "f8"),             # gain of eqs 1-2, 1/s
    ("approach_gain", "f8"),     # even spacing: the approach's gain while the reference robot heads at the slot, 1/s
    ("eps", "f8"),               # regulariser of the adaptive coefficients k_VL, k_neigh
    ("spacing", "i8"),           # strategies.SPACING code
    # Collision avoidance and safety.
    ("avoidance", "i8"),         # strategies.AVOIDANCE code
    ("region_base", "f8"),       # collision prediction region radius at rest, m
    ("region_gain", "f8"),       # its growth with speed, s (also the look-ahead for obstacles)
    ("half_angle", "f8"),        # half-angle of the region's sector, rad
    ("max_turns", "i8"),         # region: rotations of -90 degrees tried before stopping
    ("time_horizon", "f8"),      # orca: time horizon of the velocity obstacles, s
    ("cbf_gamma", "f8"),         # cbf: decay rate of the barriers, 1/s
    ("safe_distance", "f8"),     # never closer than this to another UGV's centre, m (2 radius + margin)
    ("sense_radius", "f8"),      # how far it senses other UGVs, m
    ("grid_cell", "f8"),         # cell of the grid over received positions, m; 0: scan every robot
    # Body, tracking (eq 5) and parking (eq 6).
    ("v_max", "f8"),             # |u1| limit, m/s
    ("w_max", "f8"),             # |u2| limit, rad/s
    ("radius", "f8"),            # body radius, m
    ("k1", "f8"), ("k2", "f8"),  # gains of eq 5, 1/s
    ("k_psi", "f8"),             # heading gain of the virtual reference robot, 1/s
    ("ref_fraction", "f8"),      # the reference robot uses this fraction of v_max and w_max
    ("dock_radius", "f8"),       # even spacing: dock onto the slot, facing the target, within this distance, m
    ("dock_gain", "f8"),         # even spacing: rate of the docking law (and of the approach before it), 1/s
    ("k3", "f8"), ("k4", "f8"),  # gains of eq 6, 1/s
    # Phase rules.
    ("radius_tol", "f8"),        # PARK when |d_i2VL - d_targ| is below this, m
    ("paper_rule", "i8"),        # strategies.PAPER_PARKING code: when a UGV under the paper's law parks
    ("settle_tol", "f8"),        # paper, settled: PARK once |v_coord| / k_lin stays below this, m ...
    ("settle_s", "f8"),          # ... for this long, s, on the circle
    ("neigh_tol", "f8"),         # paper, neighbours: PARK when both neighbours are within this fraction of d_neigh
    ("gap_tol", "f8"),           # even spacing: PARK within this fraction of the arc between two slots
    ("fallback_s", "f8"),        # the fallback starts this long after the park flag, s
    ("fallback", "i8"),          # strategies.FALLBACK code
    ("turn_tol", "f8"),          # ORIENT: turn in place while |e3| exceeds this, rad
    ("heading_tol", "f8"),       # DONE when |e3| is below this, rad
    ("radius_done_tol", "f8"),   # and |distance to target - d_targ| below this, m
    # Time and messages.
    ("dt", "f8"),                # control step, s
    ("ugv_timeout", "f8"),       # a UGV silent for longer than this is gone, s
    ("moving", "?"),             # the target may move: carry the virtual leader on with the UAV's velocity
])

UGV_MEMORY = np.dtype([
    ("id", "i8"),                               # its own index in the team (R1 is 0)
    ("phase", "i8"),                            # COORD .. FAILED
    ("xr", "f8"), ("yr", "f8"), ("psir", "f8"),  # virtual reference robot pose
    ("xg", "f8"), ("yg", "f8"), ("psig", "f8"),  # parking goal pose
    ("vl_x", "f8"), ("vl_y", "f8"),              # the virtual leader it last received, m
    ("vl_vx", "f8"), ("vl_vy", "f8"),            # the UAV's reference velocity with it, m/s
    ("vl_t", "f8"),                              # when that broadcast was sent, s
    ("has_vl", "?"),                             # whether it has received one
    ("target_x", "f8"), ("target_y", "f8"),      # the target that broadcast reported, m
    ("park_flag", "?"),                          # the park flag, latched
    ("park_flag_t", "f8"),                       # when it first received it, s
    ("team", "i8"),                              # how many UGVs it counted in the team last step
    ("unsettled_t", "f8"),                       # paper, settled: the last time its law had not settled, s
    ("host_vx", "f8"), ("host_vy", "f8"),        # a desired velocity a host commands in COORD, m/s (NaN: none)
    ("dock_way", "f8"),                          # the way it docked at the last step (ugv.control.dock_law)
])

UAV_PARAMS = np.dtype([
    # Mission side.
    ("period", "f8"),            # broadcast period, s
    ("dt", "f8"),                # control step, s
    ("target_x", "f8"), ("target_y", "f8"),  # the target (its start when it moves), m
    ("on_target_tol", "f8"),     # on target when |p_xy - T| is below this, m
    ("on_target_speed", "f8"),   # and the speed relative to the target below this, m/s
    # Quadrotor (eqs 7-9).
    ("m", "f8"), ("L", "f8"), ("Ixx", "f8"), ("Iyy", "f8"), ("Izz", "f8"), ("Jp", "f8"),
    ("b", "f8"), ("d", "f8"), ("g", "f8"), ("w_max", "f8"),
    # Cascaded controller (eqs 10-12).
    ("kp_xy", "f8"), ("ki_xy", "f8"), ("kd_xy", "f8"), ("kp_z", "f8"), ("ki_z", "f8"), ("kd_z", "f8"),
    ("pos_int_limit", "f8"), ("kp_att", "f8"), ("ki_att", "f8"), ("kd_att", "f8"), ("att_int_limit", "f8"),
    ("tilt_max", "f8"), ("psi_d", "f8"),
])

UAV_MEMORY = np.dtype([
    ("next_broadcast", "i8"),    # number of the next broadcast (sent at next_broadcast * period)
    ("on_target", "?"),          # the park flag it broadcasts
    ("t_on_target", "f8"),       # when it came on target, s (NaN before)
    ("integ", "f8", (6,)),       # integrators of the position (x, y, z) and attitude errors
    ("ref", "f8", (9,)),         # reference position, velocity, acceleration applied over the last step
    ("att", "f8", (3,)),         # attitude reference phi_d, theta_d, psi_d of the last step
    ("w", "f8", (4,)),           # rotor speeds commanded for the step, rad/s
])

# Messages. A broadcast of the UAV and the status every UGV sends each control step.
BROADCAST = np.dtype([("t", "<f8"), ("x", "<f8"), ("y", "<f8"), ("vx", "<f8"), ("vy", "<f8"), ("park", "<i8"),
                      ("tx", "<f8"), ("ty", "<f8")])
STATUS = np.dtype([("t", "<f8"), ("x", "<f8"), ("y", "<f8"), ("phase", "<i8"), ("team", "<i8")])

WIRE_VERSION = 2  # 2: the broadcast carries the target (tx, ty)
WIRE_MAGIC = b"AG"
KIND_BROADCAST, KIND_STATUS = 1, 2
_KINDS = {KIND_BROADCAST: BROADCAST, KIND_STATUS: STATUS}
WIRE_HEADER = np.dtype([("magic", "S2"), ("version", "u1"), ("kind", "u1"), ("sender", "<i4"), ("run", "<u8")])


class WireError(ValueError):
    """A message that cannot be applied: damaged, of another wire version or of another run."""


# Memory fields that start as NaN, "none yet", where every other field starts at zero.
_NONE_YET = {UGV_MEMORY: ("host_vx", "host_vy"), UAV_MEMORY: ("t_on_target",)}


def new_record(dtype: np.dtype, **fields) -> np.void:
    """A record of dtype with the given fields set, the others at their start: zero, and NaN for a memory's "none
    yet" (a UGV's host velocity, the UAV's time on target; a zero host velocity held the robot still)."""
    r = np.zeros(1, dtype)[0]
    for k in _NONE_YET.get(dtype, ()):
        r[k] = np.nan
    for k, v in fields.items():
        r[k] = v
    return r


def new_memories(poses) -> np.ndarray:
    """The memories (UGV_MEMORY, N) of UGVs at rest at poses (N, 3) [x, y, psi]: reference robots start on the
    robots, in COORD, with no virtual leader yet and no host velocity (the memory every host starts from: the
    engine's, a deployed node's, a user's own)."""
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 2 or poses.shape[1] != 3:
        raise ValueError(f"poses must have shape (N, 3), got {poses.shape}")
    mem = np.zeros(poses.shape[0], UGV_MEMORY)
    mem["id"] = np.arange(poses.shape[0])
    mem["phase"] = COORD
    for i, names in enumerate((("xr", "xg"), ("yr", "yg"), ("psir", "psig"))):
        for f in names:
            mem[f] = poses[:, i]
    for f in _NONE_YET[UGV_MEMORY]:
        mem[f] = np.nan
    return mem


def new_uav_memory() -> np.ndarray:
    """The UAV's memory (UAV_MEMORY, an array of one) before its flight: zeros, not yet on target (NaN)."""
    mem = np.zeros(1, UAV_MEMORY)
    for f in _NONE_YET[UAV_MEMORY]:
        mem[0][f] = np.nan
    return mem


def encode(kind: int, sender: int, run: int, message) -> bytes:
    """The wire bytes of one message record (BROADCAST or STATUS) from sender (-1: the UAV) of run."""
    header = np.zeros(1, WIRE_HEADER)
    header[0] = (WIRE_MAGIC, WIRE_VERSION, kind, sender, run)
    return header.tobytes() + np.asarray(message, dtype=_KINDS[kind]).tobytes()


def decode(data: bytes, run: int) -> tuple[int, int, np.void]:
    """(kind, sender, record) of wire bytes; WireError for damaged bytes, another version or another run."""
    n = WIRE_HEADER.itemsize
    if len(data) < n:
        raise WireError(f"a message of {len(data)} bytes is shorter than the {n}-byte header")
    header = np.frombuffer(data[:n], WIRE_HEADER)[0]
    if header["magic"] != WIRE_MAGIC:
        raise WireError("a message without the airground magic bytes")
    if header["version"] != WIRE_VERSION:
        raise WireError(f"a message of wire version {header['version']}; this is version {WIRE_VERSION}")
    kind = int(header["kind"])
    if kind not in _KINDS:
        raise WireError(f"a message of unknown kind {kind}")
    if int(header["run"]) != run:
        raise WireError(f"a message of run {int(header['run'])}, not of this run {run}")
    dtype = _KINDS[kind]
    if len(data) != n + dtype.itemsize:
        raise WireError(f"a message of kind {kind} must be {n + dtype.itemsize} bytes, got {len(data)}")
    return kind, int(header["sender"]), np.frombuffer(data[n:], dtype)[0].copy()
