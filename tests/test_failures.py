"""Failures: a failed UGV stops and falls silent; the survivors notice and space for one fewer."""

import math
import re

import numpy as np
import pytest

from airground import load_scenario, simulate
from airground.brain.records import FAILED
from airground.metrics import summary
from airground.scenario import cautions
from helpers import final_formation, repo_module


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


def _slot_points(slots, d):
    meta = slots[3]
    m = int(meta[3])
    return np.array([[meta[0] + d * math.cos(meta[2] + 2 * math.pi * k / m),
                      meta[1] + d * math.sin(meta[2] + 2 * math.pi * k / m)] for k in range(m)])


def _rank0_miss(slots, pos, turn, m):
    """How far, in bearing, the slot of rank 0 turned by turn lies from its robot (slots of build_slots)."""
    rank, _, bearing, meta = slots
    j = int(np.flatnonzero(rank == 0)[0])
    delta = 2 * math.pi / m
    return abs((meta[2] + turn - bearing[j] + 0.5 * delta) % delta - 0.5 * delta)


@pytest.mark.parametrize("seed", [0, 1, 7, 9, 14, 17, 20, 23])
def test_the_even_slots_turn_clear_of_silent_ugvs_to_the_end_nearest_rank_0(seed):
    """The slots turn only when a silent UGV stands within the clearance of one, and then to an end of the
    set of clearing turns: the end that brings the slot of rank 0 nearest to its robot (the ends found here
    by a search over 200,000 turns). In all but the first two the turn of least size is the other end."""
    from airground.coordination.index import build_slots, empty_slots, keep_clear

    rng = np.random.default_rng(seed)
    d, clear, m = 2.0, 0.9, int(rng.integers(3, 7))  # up to 6: around 7 or more no turn clears 0.9 m
    n_silent = 1 + seed % 2
    pos = np.zeros((m + n_silent, 2))
    bearings = np.sort(rng.uniform(-math.pi, math.pi, m))
    pos[:m] = np.c_[10 * np.cos(bearings), 10 * np.sin(bearings)]
    sent = np.full(m + n_silent, 5.0)
    valid = np.r_[np.ones(m, bool), np.zeros(n_silent, bool)]
    slots = empty_slots(m + n_silent)
    build_slots(0.0, 0.0, pos, valid, np.arange(len(pos)), slots)
    phi = slots[3][2]
    # Silent UGVs stopped just inside the circle, beside (the first within 0.1 rad of) a slot.
    for q in range(n_silent):
        a = phi + 2 * math.pi * (q * (m // 2)) / m + rng.uniform(-0.1, 0.1)
        pos[m + q] = (d - 0.4) * math.cos(a), (d - 0.4) * math.sin(a)
    before = _slot_points(slots, d)
    assert min(np.hypot(*(before - pos[m]).T)) < clear  # the slots as built would hold a robot short
    keep_clear(slots, pos, sent, valid, np.arange(len(pos)), d, clear)
    tau = slots[3][2] - phi
    for q in range(n_silent):
        assert min(np.hypot(*(_slot_points(slots, d) - pos[m + q]).T)) >= clear - 1e-9
    delta = 2 * math.pi / m
    turns = np.linspace(-delta / 2, delta / 2, 200_001)
    angles = phi + turns[:, None] + delta * np.arange(m)[None, :]  # (turns, slots)
    ok = np.ones(len(turns), bool)
    for q in range(n_silent):
        gap = np.hypot(d * np.cos(angles) - pos[m + q, 0], d * np.sin(angles) - pos[m + q, 1])
        ok &= gap.min(axis=1) >= clear
    assert not ok[100_000]  # no turn does not clear them
    change = np.flatnonzero(ok[1:] != ok[:-1])
    ends = [turns[k + 1] if ok[k + 1] else turns[k] for k in change]  # the clearing side of every change
    nearest = min(_rank0_miss(slots, pos, phi + e - slots[3][2], m) for e in ends)
    assert _rank0_miss(slots, pos, 0.0, m) <= nearest + 1e-4
    assert min(abs((tau - e + delta / 2) % delta - delta / 2) for e in ends) < 1e-4  # tau is an end
    # Nothing turns without a silent UGV, nor for one far from the circle.
    slots2 = empty_slots(m + n_silent)
    build_slots(0.0, 0.0, pos, valid, np.arange(len(pos)), slots2)
    pos[m:] = 20.0
    keep_clear(slots2, pos, sent, valid, np.arange(len(pos)), d, clear)
    assert slots2[3][2] == phi


def test_the_turned_slots_hold_while_the_other_survivor_closes_in():
    """Faults-soak seed 8939's stand-off, frozen: survivors R1 (bearing -2.0 rad) and R4 (2.7 rad) beside
    R3, failed on the circle at -1.25 rad, and R2, failed outside it. The 2-gon of the mean bearing puts a
    slot on R3, so it turns to one end of R3's arc or the other. As R4 closes in on its slot the mean
    crosses the arc's middle; the slots must not jump to the other end (the turn of least size did, and
    the two chased slots jumping 0.55 rad for ever)."""
    from airground.coordination.index import build_slots, empty_slots, keep_clear

    d, clear = 2.0, 1.0
    silent = [(2.0, -1.25), (2.72, 0.34)]
    sent = np.full(4, 5.0)
    valid = np.array([True, False, False, True])
    turned = []
    for b4 in np.linspace(2.7, 1.8, 37):  # the mean from -1.22 (past the middle of R3's arc) to -1.67
        pos = np.array([[1.9 * math.cos(-2.0), 1.9 * math.sin(-2.0)],
                        [silent[1][0] * math.cos(silent[1][1]), silent[1][0] * math.sin(silent[1][1])],
                        [silent[0][0] * math.cos(silent[0][1]), silent[0][0] * math.sin(silent[0][1])],
                        [1.75 * math.cos(b4), 1.75 * math.sin(b4)]])
        slots = empty_slots(4)
        build_slots(0.0, 0.0, pos, valid, np.arange(len(pos)), slots)
        keep_clear(slots, pos, sent, valid, np.arange(len(pos)), d, clear)
        turned.append(slots[3][2])
        assert min(np.hypot(*(_slot_points(slots, d) - pos[2]).T)) >= clear - 1e-9
    assert np.ptp(turned) < 1e-12  # R4's slot is where it was, whichever way R4 has come


@pytest.mark.parametrize("seed", range(6))
def test_where_no_turn_keeps_clear_the_slots_keep_as_far_as_they_can(seed):
    """Two silent UGVs on the circle a little more than a polygon side apart, or many slots: no turn keeps
    every slot clear by 1.1 m, so the slots turn to where the nearest silent UGV is as far as can be (a
    search over turns finds no farther)."""
    from airground.coordination.index import build_slots, empty_slots, keep_clear

    rng = np.random.default_rng(100 + seed)
    d, clear, m = 2.8, 1.1, int(rng.integers(5, 12))
    pos = np.zeros((m + 2, 2))
    bearings = np.sort(rng.uniform(-math.pi, math.pi, m))
    pos[:m] = np.c_[10 * np.cos(bearings), 10 * np.sin(bearings)]
    a = rng.uniform(-math.pi, math.pi)
    for q, b in enumerate((a, a + (1.0 + rng.uniform(0.1, 0.9)) * 2 * math.pi / m)):
        r = d + rng.uniform(-0.3, 0.3)
        pos[m + q] = r * math.cos(b), r * math.sin(b)
    sent = np.full(m + 2, 5.0)
    valid = np.r_[np.ones(m, bool), np.zeros(2, bool)]
    slots = empty_slots(m + 2)
    build_slots(0.0, 0.0, pos, valid, np.arange(len(pos)), slots)
    phi = slots[3][2]

    def nearest_silent(turn):
        pts = _slot_points((None, None, None, np.array([0.0, 0.0, phi + turn, m, 1.0])), d)
        return min(min(np.hypot(*(pts - pos[m + q]).T)) for q in range(2))

    turns = np.linspace(-math.pi / m, math.pi / m, 4001)
    best = max(nearest_silent(t) for t in turns)
    assert best < clear  # no turn clears them both
    keep_clear(slots, pos, sent, valid, np.arange(len(pos)), d, clear)
    assert nearest_silent(slots[3][2] - phi) >= best - 1e-6


@pytest.mark.parametrize("lossy", [False, True])
def test_a_ugv_that_fails_beside_a_slot_does_not_hold_the_team(lossy):
    """R1 fails at 0.3 s just inside the circle, where the survivors' polygon (they come from bearings
    0, 120 and 240 degrees) puts a slot: the polygon turns clear of it, and the team forms."""
    d = 2.0
    poses = [[d - 0.4, 0.0, math.pi]] + [[10 * math.cos(a), 10 * math.sin(a), a + math.pi]
                                          for a in (0.05, 2 * math.pi / 3, 4 * math.pi / 3)]
    network = {"loss": 0.2, "jitter_s": 0.05} if lossy else {}
    sc = load_scenario("paper-3").replace(**{
        "ugv.poses": poses, "formation.d_targ": d, "formation.spacing": "even", "duration": 200.0,
        "failures": [{"ugv": "R1", "at": 0.3}], "network": network, "paper": None})
    r = simulate(sc)
    assert r.status.label == "done" and r.collisions == 0
    alive = [1, 2, 3]
    neighbour, radius, heading = final_formation(r, alive)
    assert neighbour <= 0.1 and radius <= 1e-3 and heading <= 0.5
    gap = np.hypot(*(r.ugv_pose[-1, alive, :2] - r.ugv_pose[-1, 0, :2]).T)
    assert gap.min() >= 2 * sc.ugv.radius + sc.avoidance.safety_margin + sc.avoidance.base_radius - 1e-3


@pytest.mark.slow
def test_soak_cases_with_faults_end_done():
    """The first cases of `bench/soak.py --faults` (faulty links, two failures, obstacles, every avoidance
    method), one that stalled while no turn kept the slots clear of both failed UGVs (987), and one whose
    way to its slot grazed a failed UGV, so that the brake held it there (2343), and one that rested for ever
    in the pocket between a failed UGV and an obstacle, where the barrier constraints of both met (2689),
    one whose steering round a failed UGV, along its tangent, the region rule took for an approach (184), and
    one held by the brake beside a failed UGV while its reference robot drove on beyond it (5930): each ends
    done, within the limits, without a collision."""
    run_case = repo_module("bench", "soak").run_case
    rows = [run_case(seed, faults=True) for seed in [*range(12), 184, 987, 2343, 2689, 5930]]
    assert [r["seed"] for r in rows if not r["passed"]] == []


def test_soak_cases_at_10_hz_end_done():
    """Faults-soak cases at a control rate of 10 Hz (`bench/soak.py --set`). Seed 1: 20 UGVs, 53 % loss, 0.13 s
    of jitter. With the default 1 s timeout, ten messages at 10 Hz, working UGVs are counted gone several
    times a second and the run times out, as scenario.cautions warns; with the timeout the warning advises
    it ends done. An override the case does not allow (at 10 Hz the safety margin must exceed a step's
    travel, 0.1 m) fails it as refused, and runs nothing. Seed 2084: see below."""
    soak = repo_module("bench", "soak")
    ten_hz = (("sim.ugv_dt", 0.1), ("log.ugv_rate_hz", 10.0), ("log.uav_rate_hz", 10.0))
    assert soak.run_case(1, True, ten_hz)["status"] == soak.REFUSED
    ten_hz += (("avoidance.safety_margin", 0.15),)
    (text,) = cautions(soak.scenario_of(1, True, ten_hz))
    advised = float(re.search(r"; ([0-9.]+) s or more", text).group(1))  # as a user reads it
    assert soak.run_case(1, True, ten_hz)["status"] == "timeout"
    row = soak.run_case(1, True, ten_hz + (("network.ugv_timeout_s", advised),))
    assert row["passed"], row
    # Seed 2084 at 10 Hz: two UGVs converging side by side touched (0.399 m) before the safety brake took the
    # heading towards the other for an approach (test_coordination.py).
    row = soak.run_case(2084, True, ten_hz + (("network.ugv_timeout_s", 3.2),))
    assert row["passed"] and row["min_separation"] > 0.45, row


@pytest.mark.slow
def test_two_survivors_beside_two_failed_ugvs_end_done():
    """Faults-soak seed 8939: 4 UGVs, R3 and R2 fail at 12 and 18 s, region-nearest, 24 % loss. The mean
    2-gon of the survivors puts a slot on R3; the turned slots must hold while the survivors close in
    (test_the_turned_slots_hold_while_the_other_survivor_closes_in). It timed out at 600 s when the turn of
    least size flipped between the two ends of R3's arc."""
    row = repo_module("bench", "soak").run_case(8939, faults=True)
    assert row["passed"], row


def test_a_lone_survivor_docks_facing_the_target_and_ends_done():
    """Two of three UGVs fail: the third has no neighbour, and no polygon side to bound its docking (the
    side of a 1-gon is 0), yet it must dock, face the target and end done."""
    sc = load_scenario("paper-3").replace(**{
        "formation.spacing": "even", "failures": [{"ugv": "R1", "at": 20.0}, {"ugv": "R2", "at": 24.0}],
        "paper": None})
    r = simulate(sc)
    assert r.status.label == "done" and r.collisions == 0
    _, radius, heading = final_formation(r, [2])
    assert radius <= 1e-3 and heading <= 0.5
