"""SimResult: everything a run produced. It owns the data; metrics, figures and logs only read it."""

import enum
from dataclasses import dataclass

import numpy as np

from ..scenario import Scenario
from .logstore import release


class Status(enum.IntEnum):
    """Why a run stopped."""

    RUNNING = 0
    DONE = 1
    TIMEOUT = 2
    COLLISION = 3
    DIVERGED = 4
    INTERRUPTED = 5
    STALLED = 6  # every UGV stopped short of the formation: it would idle until the timeout

    @property
    def label(self) -> str:
        return self.name.lower()


@dataclass
class SimResult:
    """Trajectories and outcome of one mission.

    UGV logs: ugv_t (T,), ugv_pose (T, N, 3) [x, y, psi], ugv_u (T, N, 2) [u1, u2] applied from that
    time on, ugv_phase (T, N) phase codes. UAV logs: uav_t (M,), uav_x (M, 12), uav_w (M, 4) rotor speeds
    applied from that time on, uav_ref (M, 6) [x_ref, y_ref, z_ref, phi_ref, theta_ref, psi_ref].
    broadcasts (B, 9): [send time, arrival time, VL x, VL y, park flag, VL vx, VL vy, target x, target y]
    (what each broadcast carries: brain.records.BROADCAST; NaN in the last four for a results folder written
    before they were logged, sim.io.load_result). min_obstacle_clearance: the
    smallest distance of a UGV's centre to an obstacle's boundary less its radius over every step, m
    (None without obstacles). The log arrays of a long run are read-only memory maps of files on disk
    (sim.logstore), with the same shapes, dtypes and values.
    """

    scenario: Scenario
    seed: int
    status: Status
    t_end: float
    t_formation: float | None
    t_on_target: float | None
    ugv_t: np.ndarray
    ugv_pose: np.ndarray
    ugv_u: np.ndarray
    ugv_phase: np.ndarray
    uav_t: np.ndarray
    uav_x: np.ndarray
    uav_w: np.ndarray
    uav_ref: np.ndarray
    broadcasts: np.ndarray
    min_separation: float
    collisions: int
    saturated_time: float
    diverged_vehicle: str | None
    uav_goal: np.ndarray  # (3,): the point at flight altitude above the target at the start (metrics.summary
    # measures the UAV against where the target is at t_end)
    min_obstacle_clearance: float | None = None
    stall: str | None = None  # with STALLED: which UGVs stopped in which phase, and why

    @property
    def n_ugv(self) -> int:
        return self.ugv_pose.shape[1]

    @property
    def final_poses(self) -> np.ndarray:
        return self.ugv_pose[-1]

    def release(self) -> None:
        """Let go of the pages of the logs read so far (a long run's logs are memory maps of files on disk,
        sim.logstore): readers that go through a run in chunks call it after each, so that their memory does
        not grow with the run's duration. Nothing changes in the values; a short run's logs are in memory
        and stay there."""
        release(self.ugv_t, self.ugv_phase, self.uav_t)
