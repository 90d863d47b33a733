"""Beyond the paper: exact even spacing, faulty links, failures and a moving target (issue "Beyond the
paper"). Each property is checked on the built-in scenario that shows it and on made-up teams."""

import csv
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from airground import load_scenario, simulate
from airground.brain.records import FAILED, new_record
from airground.metrics import TRACKING_COLUMNS, summary, tracking
from airground.network.links import LINK_PARAMS, deliver, new_inboxes, new_ring, publish
from airground.scenario import ScenarioError, delay_steps, scenario_from_dict
from airground.uav.path import target_at
from helpers import random_scenario


def _final_formation(result, alive=None):
    """Largest neighbour error (%) against the even polygon of the UGVs in alive, radius error (m) and
    heading error (deg), computed here from the final poses and the true target."""
    sc = result.scenario
    p = result.final_poses if alive is None else result.final_poses[alive]
    target = np.array(target_at(result.t_end, sc.target.path(sc.duration))[:2])
    rel = p[:, :2] - target
    th = np.sort(np.arctan2(rel[:, 1], rel[:, 0]))
    m = len(p)
    gaps = np.diff(np.r_[th, th[0] + 2 * np.pi])
    chord = 2 * sc.formation.d_targ * np.sin(gaps / 2)
    even = 2 * sc.formation.d_targ * math.sin(math.pi / m)
    radius = np.abs(np.hypot(rel[:, 0], rel[:, 1]) - sc.formation.d_targ)
    facing = np.arctan2(-rel[:, 1], -rel[:, 0])
    heading = np.degrees(np.abs(np.angle(np.exp(1j * (facing - p[:, 2])))))
    return 100 * np.abs(chord - even).max() / even, radius.max(), heading.max()


@pytest.mark.parametrize("n", range(3, 51))
def test_even_spacing_is_exact_for_every_team_size_from_3_to_50(n):
    sc = random_scenario(n, 100 + n).replace(**{"log.ugv_rate_hz": 1.0, "log.uav_rate_hz": 1.0})
    r = simulate(sc)
    assert r.status.label == "done" and r.collisions == 0 and r.min_separation > 2 * sc.ugv.radius
    neighbour, radius, heading = _final_formation(r)
    assert neighbour <= 0.1 and radius <= 1e-3 and heading <= 0.5, (neighbour, radius, heading)


@pytest.mark.parametrize("name", ["paper-3", "paper-5"])
def test_even_spacing_reaches_formation_no_later_than_the_papers_law(name, paper3, paper5):
    paper = {"paper-3": paper3, "paper-5": paper5}[name]
    even = simulate(load_scenario(name).replace(**{"formation.spacing": "even"}))
    assert even.status.label == "done" and even.t_formation <= paper.t_formation
    assert summary(even)["max_neighbour_error_pct"] <= 0.1


def _deliver_run(n, steps, loss=0.0, jitter=0.0, reach=math.inf, delay=0.1, seed=0):
    """Drive links.deliver for steps, UGVs 10 m apart in a row sending every step; return the step each
    receiver's newest message from each sender was sent at, after every step (steps, n, n)."""
    c = new_record(LINK_PARAMS, dt=0.01, ugv_delay=delay, loss=loss, jitter=jitter, ugv_range=reach,
                   ugv_delay_steps=delay_steps(delay, 0.01))
    n_slots = int(math.ceil((delay + jitter) / 0.01 - 1e-9)) + 1
    ring, inboxes = new_ring(n_slots, n), new_inboxes(n)
    out = np.empty((steps, n, n), dtype=np.int64)
    for k in range(steps):
        for j in range(n):
            publish(ring, k, k * 0.01, j, j * 10.0, 0.0, 0, n)
        deliver(k, ring, inboxes, seed, c)
        out[k] = inboxes.step
    return out


def test_fault_free_links_deliver_exactly_the_delay_late():
    got = _deliver_run(3, 50)
    for k in range(50):
        assert np.all(got[k] == (k - 10 if k >= 10 else -1))


def test_jitter_keeps_the_newest_arrival_and_never_goes_back():
    got = _deliver_run(4, 400, jitter=0.2)
    age = np.arange(400)[:, None, None] - got
    off = ~np.eye(4, dtype=bool)
    later = age[40:][:, off]
    assert later.min() >= 10 and later.max() <= 30  # delay .. delay + jitter
    assert np.all(np.diff(got, axis=0) >= 0)  # a receiver never swaps a newer message for an older one
    assert np.all(age[40:][:, ~off] == 10)  # itself: no jitter


def test_loss_rate_and_range():
    got = _deliver_run(3, 2000, loss=0.3)
    fresh = np.diff(got, axis=0)[100:][:, ~np.eye(3, dtype=bool)]
    # Each step one new message per link; with 30 % loss about 70 % of steps bring a new one.
    assert abs((fresh > 0).mean() - 0.7) < 0.03
    far = _deliver_run(3, 50, reach=15.0)  # UGVs 10 m apart: neighbours hear each other, the ends do not
    assert far[-1, 0, 1] >= 0 and far[-1, 0, 2] == -1 and far[-1, 2, 0] == -1 and far[-1, 1, 2] >= 0


def test_seeded_links_repeat_bit_for_bit_and_other_seeds_differ():
    sc = load_scenario("lossy-links").replace(duration=30.0)
    a, b = simulate(sc), simulate(sc)
    other = simulate(sc, seed=1)
    assert np.array_equal(a.ugv_pose, b.ugv_pose) and np.array_equal(a.ugv_phase, b.ugv_phase)
    assert not np.array_equal(a.ugv_pose, other.ugv_pose)


def test_bad_links_still_end_done_within_one_percent():
    """30 % loss, 0.2 s jitter and a 5 s UAV outage (the built-in lossy-links, with a 10 m range too, and a
    random team of 8)."""
    sc = load_scenario("lossy-links")
    nw = sc.network
    assert nw.loss == 0.3 and nw.jitter_s == 0.2 and nw.outages[0][1] - nw.outages[0][0] == 5.0
    assert nw.ugv_range == 10.0
    for s in (sc, random_scenario(8, 3).replace(**{"network.loss": 0.3, "network.jitter_s": 0.2,
                                                   "network.outages": [[5.0, 10.0]]})):
        r = simulate(s)
        m = summary(r)
        assert m["status"] == "done" and m["collisions"] == 0
        assert m["max_neighbour_error_pct"] <= 1.0 and m["max_distance_error_pct"] <= 1.0


def test_outage_holds_the_last_broadcast():
    sc = load_scenario("lossy-links").replace(**{"network.loss": 0.0, "network.jitter_s": 0.0,
                                                  "network.ugv_range": None, "network.outages": [[0.0, 4.0]],
                                                  "duration": 6.0,
                                                  "log.ugv_rate_hz": 100.0})
    r = simulate(sc)
    moving = np.any(np.abs(r.ugv_u[:, :, 0]) > 0, axis=1)
    # Nothing sent before 4 s gets through; the first broadcast after it is sent at 4 s, arriving at 4.5 s.
    assert r.ugv_t[np.argmax(moving)] == pytest.approx(4.5)


def test_during_an_outage_the_ugvs_carry_the_last_broadcast_on():
    """An escort with a 10 s outage once in formation: nothing gets through (the run differs from the one
    without), yet the UGVs keep the formation on the moving target by carrying the last virtual leader on
    with its velocity."""
    sc = load_scenario("escort").replace(duration=70.0)
    cut = simulate(sc.replace(**{"network.outages": [[45.0, 55.0]]}))
    clear = simulate(sc)
    gap = (clear.ugv_t >= 45.0) & (clear.ugv_t <= 56.0)
    assert not np.array_equal(cut.ugv_pose[gap], clear.ugv_pose[gap])
    track = tracking(cut)
    during = track[(track[:, 0] >= 45.0) & (track[:, 0] <= 56.0)]
    assert during[:, 6].max() < 0.05 and during[:, 4].max() < sc.parking.radius_tol
    assert cut.status.label == "done"


def test_a_range_limited_team_still_ends_done():
    r = simulate(load_scenario("paper-5").replace(**{"formation.spacing": "even", "network.ugv_range": 12.0,
                                                     "avoidance.method": "region-nearest"}))
    assert r.status.label == "done" and _final_formation(r)[0] <= 0.1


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
    neighbour, radius, heading = _final_formation(r, alive)
    assert neighbour <= 0.1 and radius <= 1e-3 and heading <= 0.5
    # Spaced for n - 1, which they can only be after noticing the silence.
    assert _final_formation(r)[0] > 10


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
    assert r.status.label == "done" and _final_formation(r, alive)[0] <= 0.1


def test_a_ugv_that_comes_within_range_late_joins_the_formation():
    """R5 starts 35 m out, beyond a 12 m range: the others space for four, then R5 is heard again and
    everybody spaces for five."""
    poses = [[-10.0, -8.0, 0.0], [0.0, -8.0, 1.5708], [10.0, -8.0, 1.5708], [10.0, 8.0, 3.1416], [-45.0, 8.0, 0.0]]
    sc = load_scenario("paper-5").replace(**{"formation.spacing": "even", "avoidance.method": "region-nearest",
                                             "network.ugv_range": 12.0, "ugv.poses": poses, "duration": 400.0})
    r = simulate(sc)
    assert r.status.label == "done" and _final_formation(r)[0] <= 0.1


def test_summary_reports_the_failures_and_the_survivors(failure_run):
    s = summary(failure_run)
    sc = failure_run.scenario
    assert s["failures"][0]["ugv"] == "R2" and s["failures"][0]["failed"] and s["failures"][0]["at"] == 20.0
    assert s["survivors"] == [n for n in sc.ugv_names if n != "R2"]
    assert len(s["distance_to_target"]) == sc.n_ugv - 1
    assert s["d_neigh"] == pytest.approx(2 * sc.formation.d_targ * math.sin(math.pi / (sc.n_ugv - 1)))
    assert s["max_neighbour_error_pct"] <= 0.1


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
    neighbour, radius, _ = _final_formation(r)
    assert neighbour < 0.1 and radius < 1e-3
    # The formation travelled with the target.
    centroid = r.final_poses[:, :2].mean(axis=0)
    assert np.hypot(*(centroid - np.array(sc.target.position))) > 0.8 * math.hypot(*sc.target.velocity) * sc.duration


def test_a_slow_escort_never_parks():
    """A target slower than uav.on_target_speed still moves: the UGVs never park on it (the UAV's reference
    velocity is not zero) and keep the formation around it."""
    r = simulate(load_scenario("escort").replace(**{"target.velocity": [0.03, 0.0], "duration": 90.0}))
    assert r.status.label == "done" and not np.any((r.ugv_phase >= 1) & (r.ugv_phase <= 3))
    assert _final_formation(r)[0] < 0.1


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


@pytest.mark.parametrize("change,words", [
    ({"target.velocity": [1.0, 0.0], "target.waypoints": [[1.0, 1.0, 1.0]]}, ["target.waypoints", "not both"]),
    ({"target.waypoints": [[5.0, 1.0, 1.0], [4.0, 2.0, 2.0]]}, ["target.waypoints[1]", "increase"]),
    ({"network.outages": [[3.0, 1.0]]}, ["network.outages[0]", "t0 < t1"]),
    ({"network.loss": 1.0}, ["network.loss", "< 1"]),
    ({"network.ugv_timeout_s": 0.2, "network.jitter_s": 0.2}, ["network.ugv_timeout_s", "exceed"]),
    ({"failures": [{"ugv": "R9", "at": 1.0}]}, ["failures[0].ugv", "R1 .. R3"]),
    ({"failures": [{"ugv": "R1", "at": 1.0}, {"ugv": "R1", "at": 2.0}]}, ["failures[1].ugv", "once"]),
    ({"failures": [{"ugv": "R1", "at": 1.0}, {"ugv": "R2", "at": 1.0}, {"ugv": "R3", "at": 1.0}]},
     ["failures", "survive"]),
    ({"failures": [{"ugv": "R1"}]}, ["failures[0].at", "missing"]),
    ({"failures": [{"ugv": "R1", "at": 1.0, "why": "x"}]}, ["failures[0].why"]),
    ({"sim.ugv_dt": 0.05, "sim.uav_dt": 0.005, "log.uav_rate_hz": 20.0, "network.ugv_delay_s": 0.11,
      "network.ugv_timeout_s": 0.14},
     ["network.ugv_timeout_s", "rounded up", "0.15"]),
    ({"tracking.approach_radius": 3.0}, ["tracking.approach_radius", "v_max / coordination.k_lin"]),
    ({"seed": 2**63}, ["seed", "2^63 - 1"]),
    ({"target.waypoints": [[10.0, 5.0, 5.0]], "obstacles": [{"center": [5.0, 7.0], "radius": 0.5}]},
     ["obstacles[0].center", "last way-point"]),
])
def test_bad_fault_keys_are_one_sentence(change, words):
    with pytest.raises(ScenarioError) as e:
        load_scenario("paper-3").replace(**change)
    msg = str(e.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


def test_a_seed_beyond_64_bits_is_one_sentence_from_the_cli(tmp_path):
    p = subprocess.run([sys.executable, "-m", "airground.cli", "run", "paper-3", "--seed", str(2**63),
                        "--out", str(tmp_path / "o"), "--no-figures"], capture_output=True, text=True)
    assert p.returncode == 2 and "Traceback" not in p.stderr and "--seed" in p.stderr
    assert p.stderr.strip().count("\n") == 0


def test_fault_keys_round_trip():
    sc = load_scenario("failure").replace(**{"network.outages": [[1.0, 2.0]], "network.ugv_range": 9.0,
                                              "target.waypoints": [[3.0, 1.0, 1.0]]})
    assert scenario_from_dict(sc.to_dict(), sc.source) == sc
