"""Faulty links: delivery delays, jitter, loss, range, outages of the UAV link; seeded and repeatable."""

import math

import numpy as np
import pytest

from airground import load_scenario, simulate
from airground.brain.records import new_record
from airground.metrics import summary, tracking
from airground.network.links import LINK_PARAMS, deliver, new_inboxes, new_ring, publish
from airground.scenario import delay_steps
from helpers import final_formation, random_scenario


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
    assert r.status.label == "done" and final_formation(r)[0] <= 0.1
