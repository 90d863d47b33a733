"""Failures: a failed UGV stops and falls silent; the survivors notice and space for one fewer."""

import math

import numpy as np
import pytest

from airground import load_scenario, simulate
from airground.brain.records import FAILED
from airground.metrics import summary
from helpers import final_formation


@pytest.fixture(scope="module")
def failure_run():
    return simulate(load_scenario("failure"))


def test_a_failed_ugv_stops_and_the_survivors_space_evenly_for_n_minus_1(failure_run):
    r = failure_run
    sc = r.scenario
    i = sc.ugv_names.index(sc.failures[0].ugv)
    after = r.ugv_t >= sc.failures[0].at + sc.sim.ugv_dt
    assert np.all(r.ugv_phase[after, i] == FAILED)
    assert np.ptp(r.ugv_pose[after, i, :2], axis=0).max() == 0.0  # stands exactly where it failed
    alive = [k for k in range(sc.n_ugv) if k != i]
    assert r.status.label == "done" and r.collisions == 0
    neighbour, radius, heading = final_formation(r, alive)
    assert neighbour <= 0.1 and radius <= 1e-3 and heading <= 0.5
    # Spaced for n - 1, which they can only be after noticing the silence.
    assert final_formation(r)[0] > 10


@pytest.mark.parametrize("at,lossy", [(33.0, False), (35.0, False), (35.0, True)])
def test_a_failure_after_parking_or_orient_still_respaces(at, lossy):
    """R2 fails once the team has parked or begun ORIENT: its last message still says PARK, but with the
    old team count, so nobody counts it parked with the new team; those in ORIENT or DONE go back and space
    for n - 1."""
    changes = {"failures": [{"ugv": "R2", "at": at}]}
    if lossy:
        changes.update({"network.loss": 0.3, "network.jitter_s": 0.2})
    r = simulate(load_scenario("failure").replace(**changes))
    i = r.scenario.ugv_names.index("R2")
    k = np.searchsorted(r.ugv_t, at)
    assert np.any(r.ugv_phase[k - 1] >= 1)  # some UGV had parked before the failure
    alive = [j for j in range(r.scenario.n_ugv) if j != i]
    assert r.status.label == "done" and final_formation(r, alive)[0] <= 0.1


def test_a_ugv_that_comes_within_range_late_joins_the_formation():
    """R5 starts 35 m out, beyond a 12 m range: the others space for four, then R5 is heard again and
    everybody spaces for five."""
    poses = [[-10.0, -8.0, 0.0], [0.0, -8.0, 1.5708], [10.0, -8.0, 1.5708], [10.0, 8.0, 3.1416], [-45.0, 8.0, 0.0]]
    sc = load_scenario("paper-5").replace(**{"formation.spacing": "even", "avoidance.method": "region-nearest",
                                             "network.ugv_range": 12.0, "ugv.poses": poses, "duration": 400.0})
    r = simulate(sc)
    assert r.status.label == "done" and final_formation(r)[0] <= 0.1


def test_summary_reports_the_failures_and_the_survivors(failure_run):
    s = summary(failure_run)
    sc = failure_run.scenario
    assert s["failures"][0]["ugv"] == "R2" and s["failures"][0]["failed"] and s["failures"][0]["at"] == 20.0
    assert s["survivors"] == [n for n in sc.ugv_names if n != "R2"]
    assert len(s["distance_to_target"]) == sc.n_ugv - 1
    assert s["d_neigh"] == pytest.approx(2 * sc.formation.d_targ * math.sin(math.pi / (sc.n_ugv - 1)))
    assert s["max_neighbour_error_pct"] <= 0.1
