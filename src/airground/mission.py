"""Phases of each UGV (SPEC 6) and the decision of one UGV at one control step, written once.

A UGV's memory is one row of the agent array (columns below). Each step it decides from that row (its
sensed pose, its reference robot, what the UAV broadcast told it), the messages it received from the
others (positions and phases, delayed) and the positions it senses around it. The simulator calls
decide() for every row; a real robot calls it for its own row.
"""

import math

import numpy as np

from .coordination.avoidance import avoid, brake, obstacle_standoff
from .coordination.index import neighbours_within
from .coordination.obstacles import n_obstacles, obstacle_brake
from .coordination.velocity import EVEN, PAPER, coordination_velocity
from .geometry import robot_frame_errors, sat
from .jit import kernel
from .network.links import M_PHASE, M_TEAM
from .sim.layout import (
    APPROACH_RADIUS,
    D_TARG,
    FALLBACK_S,
    HEADING_TOL,
    K1,
    K2,
    K3,
    K4,
    K_LIN,
    K_PSI,
    MOVING,
    PAPER_RULE,
    RADIUS_DONE_TOL,
    RADIUS_TOL,
    REF_FRACTION,
    RELAX_FALLBACK,
    SAFE_DISTANCE,
    SENSE_RADIUS,
    SETTLE_S,
    SETTLE_TOL,
    SPACING,
    TURN_TOL,
    UGV_DT,
    V_MAX,
    W_MAX,
)
from .ugv.control import approach_law, parking_law, reference_inputs, tracking_law

COORD, PARK, ORIENT, DONE, FAILED = 0, 1, 2, 3, 4
PHASE_NAMES = ("COORD", "PARK", "ORIENT", "DONE", "FAILED")

# Columns of one UGV's memory: pose, reference robot pose, parking goal, phase, the virtual leader it
# knows (and whether it has heard one), the latched park flag and when it first heard it, the commands
# it applies (u1, u2) and those of its reference robot (u1r, u2r), the distance to the nearest robot it
# senses (inf when none is within its sensing radius), the UAV's reference velocity and the send time of
# the broadcast it knows the virtual leader from, how many UGVs it counted in the team last step, and the
# last time the paper's law had not settled for it (UNSETTLED_T, the parking rule of paper spacing).
(X, Y, PSI, XR, YR, PSIR, XG, YG, PSIG, PHASE, VLX, VLY, HAS_VL, FLAG, FLAG_T,
 U1, U2, U1R, U2R, NEAREST, VLVX, VLVY, VL_T, TEAM, UNSETTLED_T) = range(25)
N_COLUMNS = 25


def new_agents(poses) -> np.ndarray:
    """Agent rows for UGVs at rest at poses (N, 3): reference robots start on the robots."""
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 2 or poses.shape[1] != 3:
        raise ValueError(f"poses must have shape (N, 3), got {poses.shape}")
    a = np.zeros((poses.shape[0], N_COLUMNS))
    a[:, X:PSI + 1] = poses
    a[:, XR:PSIR + 1] = poses
    a[:, XG:PSIG + 1] = poses
    a[:, PHASE] = COORD
    a[:, NEAREST] = np.inf
    return a


@kernel
def known_target(r, t, c):
    """Where UGV r (its row) places the target at time t: the virtual leader it last received, carried on
    with the UAV's reference velocity since it was sent when the target moves (target.velocity or
    way-points; a fixed target is the paper's, the broadcast position as it is)."""
    if c[MOVING] > 0:
        return r[VLX] + r[VLVX] * (t - r[VL_T]), r[VLY] + r[VLVY] * (t - r[VL_T])
    return r[VLX], r[VLY]


@kernel
def parked_in_team(status, team):
    """Whether a received message (network.links M_PHASE, M_TEAM) says PARK or later with this team count: a
    UGV that counts another team is still to notice a change (or this one is), and is not parked with it."""
    return status[M_PHASE] >= PARK and status[M_TEAM] == team


@kernel
def count_parked(rx_status, rx_valid, team):
    """How many valid received messages say PARK or later with the receiver's team count (parked_in_team)."""
    n = 0
    for j in range(rx_status.shape[0]):
        if rx_valid[j] and parked_in_team(rx_status[j], team):
            n += 1
    return n


@kernel
def decide(i, t, a, rx_pos, rx_status, rx_valid, rx_grid, rx_slots, rx_parked, rx_team, sensed, sensed_grid, near,
           obstacles, c):
    """One control step of UGV i: phase transition and commands, written into its row a[i].

    t: time, s; a: agent rows (N, N_COLUMNS); rx_pos (N, 2), rx_status (N, 2) = [phase, team count],
    rx_valid (N,): the newest messages it received from each UGV (itself too), valid for those heard within
    the timeout, with the neighbour grid rx_grid and the even slots rx_slots (coordination.index; built
    around known_target) of those positions, how many of them are parked with its team (rx_parked,
    count_parked with rx_team) and how many UGVs it counts in the team (rx_team, network.links.heard);
    sensed (N, 4): positions and velocities [x, y, vx, vy] it senses now (collision sensing; its own row
    too) and their grid; near (K, 4): scratch for the neighbours it senses; obstacles: the static obstacles
    (coordination.obstacles). The grids only make the queries fast; the answers are a full scan's.
    """
    r = a[i]
    px, py, psi = r[X], r[Y], r[PSI]
    tx, ty = known_target(r, t, c)
    m, nearest = neighbours_within(i, px, py, c[SENSE_RADIUS], sensed, sensed_grid, near)
    r[NEAREST] = nearest
    u1 = 0.0
    u2 = 0.0
    vx = 0.0
    vy = 0.0
    u1r = 0.0
    u2r = 0.0
    phase = int(r[PHASE])
    if phase >= ORIENT and rx_team != r[TEAM]:
        # The team it counts changed (a UGV fell silent, or one came within range): space again.
        phase = COORD
        r[XR], r[YR], r[PSIR] = px, py, psi
    r[TEAM] = rx_team
    if phase <= PARK and r[HAS_VL] > 0:
        # Fallback (our design) fallback_s after the park flag: double the tolerances, or give the
        # second neighbour back its effect near the target so that no gap is left that nobody closes.
        late = r[FLAG] > 0 and t - r[FLAG_T] > c[FALLBACK_S]
        relax = not (late and c[RELAX_FALLBACK] > 0)
        tol_scale = 2.0 if late and c[RELAX_FALLBACK] == 0 else 1.0
        vx, vy, d_vl, spaced = coordination_velocity(i, px, py, tx, ty, rx_pos, rx_valid, rx_grid, rx_slots,
                                                     relax, tol_scale, rx_team, c)
        on_circle = abs(d_vl - c[D_TARG]) < tol_scale * c[RADIUS_TOL]
        if c[SPACING] == PAPER and c[PAPER_RULE] == 0:
            # parking.paper_rule "settled": park where the paper's law has settled, on the circle with
            # |v_coord| < k_lin settle_tol for settle_s without a break. Both neighbours within neigh_tol
            # (SPEC 6) can hold nowhere once some UGVs are parked; the law's own rest on the circle always
            # comes, so the fallback does not scale settle_tol (docs/paper-law.md).
            if not (on_circle and math.hypot(vx, vy) < c[SETTLE_TOL] * c[K_LIN]):
                r[UNSETTLED_T] = t
            spaced = t - r[UNSETTLED_T] >= c[SETTLE_S]
        # Park when every objective of this UGV holds within tolerance (and the target is at rest: the UAV's
        # reference velocity is zero); a parked UGV whose neighbours drift out of tolerance coordinates again
        # (parking is not a trap for the others).
        ok = r[FLAG] > 0 and on_circle and spaced
        if c[MOVING] > 0:
            ok = ok and r[VLVX] == 0.0 and r[VLVY] == 0.0
            vx += r[VLVX]  # keep up with the target
            vy += r[VLVY]
        if phase == COORD and ok:
            phase = PARK
            r[XG], r[YG], r[PSIG] = px, py, psi
        elif phase == PARK and not ok:
            phase = COORD
            r[XR], r[YR], r[PSIR] = px, py, psi
        if phase == COORD and c[SPACING] == EVEN and c[MOVING] == 0 and math.hypot(vx, vy) < c[K_LIN] * c[
                APPROACH_RADIUS]:
            # Within approach_radius of its slot (the point p + v / k_lin the law steers to): drive straight
            # there, and keep the reference robot on the robot for when tracking resumes.
            u1, u2 = approach_law(vx / c[K_LIN], vy / c[K_LIN], psi, c[K1], c[K2], c[TURN_TOL])
            r[XR], r[YR], r[PSIR] = px, py, psi
        elif phase == COORD:
            vx, vy = avoid(i, px, py, psi, vx, vy, near, m, sensed, sensed_grid, obstacles, c)
            u1r, u2r = reference_inputs(vx, vy, r[PSIR], c[V_MAX], c[W_MAX], c[K_PSI], c[REF_FRACTION])
            e1, e2, e3 = robot_frame_errors(px, py, psi, r[XR], r[YR], r[PSIR])
            u1, u2 = tracking_law(e1, e2, e3, u1r, u2r, c[K1], c[K2])
    else:
        r[UNSETTLED_T] = t
    others_parked = rx_parked - (1 if rx_valid[i] and parked_in_team(rx_status[i], rx_team) else 0)
    if phase == PARK and others_parked >= rx_team - 1:
        phase = ORIENT
    if phase == PARK:
        e1, e2, e3 = robot_frame_errors(px, py, psi, r[XG], r[YG], r[PSIG])
        u1, u2 = parking_law(e1, e2, e3, t, c[K3], c[K4])
    elif phase == ORIENT:
        # Goal: the nearest point of the circle around the known target, facing it. Recomputed from the
        # current position, so the remaining error is radial: longitudinal once the robot faces T.
        d = math.hypot(px - tx, py - ty)
        if d < 1e-9:  # exactly on the target: take the point behind it, so that it already faces T
            ux, uy = -math.cos(psi), -math.sin(psi)
        else:
            ux, uy = (px - tx) / d, (py - ty) / d
        r[XG] = tx + c[D_TARG] * ux
        r[YG] = ty + c[D_TARG] * uy
        r[PSIG] = math.atan2(-uy, -ux)
        e1, e2, e3 = robot_frame_errors(px, py, psi, r[XG], r[YG], r[PSIG])
        if abs(e3) < c[HEADING_TOL] and abs(d - c[D_TARG]) < c[RADIUS_DONE_TOL]:
            phase = DONE
        else:
            u1, u2 = parking_law(e1, e2, e3, t, c[K3], c[K4])
            if abs(e3) > c[TURN_TOL]:
                u1 = 0.0
    if phase != COORD:
        r[XR], r[YR], r[PSIR] = px, py, psi
    r[PHASE] = phase
    u1 = brake(i, px, py, psi, sat(u1, c[V_MAX]), c[UGV_DT], near, m, sensed, sensed_grid, c[SAFE_DISTANCE])
    r[U1] = u1
    r[U2] = sat(u2, c[W_MAX])
    if n_obstacles(obstacles) > 0:
        r[U1] = obstacle_brake(px, py, psi, u1, r[U2], c[UGV_DT], obstacles, obstacle_standoff(c))
        if phase == COORD and u1 != 0.0 and r[U1] == 0.0:
            # Held in front of an obstacle: turn in place towards the avoidance velocity, the reference
            # robot with it, so that tracking resumes from the robot's pose (a reference driving on would
            # pull the robot on against the obstacle).
            r[XR], r[YR], r[PSIR] = px, py, psi
            u2r = reference_inputs(vx, vy, psi, c[V_MAX], c[W_MAX], c[K_PSI], c[REF_FRACTION])[1]
            u1r = 0.0
            r[U2] = u2r
    r[U1R] = u1r
    r[U2R] = u2r
