"""A moving target: way-points, an escort, the formation that follows and faces it."""

import csv
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from airground import load_scenario, simulate
from airground.metrics import TRACKING_COLUMNS, tracking
from airground.uav.path import target_at
from helpers import final_formation


def test_target_path_is_piecewise_linear_and_stops_at_the_last_way_point():
    wp = np.array([[0.0, 0.0, 0.0], [10.0, 5.0, 0.0], [20.0, 5.0, 10.0]])
    assert target_at(-1.0, wp) == (0.0, 0.0, 0.0, 0.0)
    assert target_at(5.0, wp) == pytest.approx((2.5, 0.0, 0.5, 0.0))
    assert target_at(15.0, wp) == pytest.approx((5.0, 5.0, 0.0, 1.0))
    assert target_at(30.0, wp) == (5.0, 10.0, 0.0, 0.0)


def test_escort_moves_the_formation_with_the_target():
    r = simulate(load_scenario("escort"))
    sc = r.scenario
    track = tracking(r)
    assert r.status.label == "done" and r.t_end == pytest.approx(sc.duration) and r.collisions == 0
    held = track[track[:, 0] >= r.t_formation]
    assert held[:, 6].max() < 0.05 and held[:, 3].max() < 0.05  # centroid and UAV on the moving target
    # Independently of tracking(): the final formation around where the target is at the end.
    neighbour, radius, _ = final_formation(r)
    assert neighbour < 0.1 and radius < 1e-3
    # The formation travelled with the target.
    centroid = r.final_poses[:, :2].mean(axis=0)
    assert np.hypot(*(centroid - np.array(sc.target.position))) > 0.8 * math.hypot(*sc.target.velocity) * sc.duration


def test_a_slow_escort_never_parks():
    """A target slower than uav.on_target_speed still moves: the UGVs never park on it (the UAV's reference
    velocity is not zero) and keep the formation around it."""
    r = simulate(load_scenario("escort").replace(**{"target.velocity": [0.03, 0.0], "duration": 90.0}))
    assert r.status.label == "done" and not np.any((r.ugv_phase >= 1) & (r.ugv_phase <= 3))
    assert final_formation(r)[0] < 0.1


@pytest.mark.slow
def test_moving_target_formation_follows_and_faces_it_once_it_stops(tmp_path):
    p = subprocess.run([sys.executable, "-m", "airground.cli", "run", "moving-target", "--out", str(tmp_path / "m"),
                        "--no-figures"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    s = json.loads((tmp_path / "m" / "summary.json").read_text())
    assert s["status"] == "done" and s["target"] == [0.0, 6.0]
    assert s["max_neighbour_error_pct"] <= 0.2 and s["max_heading_error_deg"] <= 0.5
    with open(tmp_path / "m" / "tracking.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == TRACKING_COLUMNS
    t = np.array([float(r["t"]) for r in rows])
    tx = np.array([float(r["target_x"]) for r in rows])
    assert tx[np.searchsorted(t, 10.0)] == pytest.approx(2.0)  # halfway to the first way-point
    assert s["tracking"]["final"]["max_radius_error"] <= 2e-3
