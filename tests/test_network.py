"""The simulated network (docs/design.md, "Communication"): rates, delays, sample and hold, the latched park flag."""

import numpy as np
import pytest

from airground import load_scenario, simulate
from airground.brain.records import BROADCAST, PARK, new_record
from airground.network.links import LINK_PARAMS, link_delay, newest_broadcasts, received_slot
from airground.scenario import delay_steps


def _newest(bcast, t, delay, last=-1, n=1, loss=0.0, jitter=0.0, outages=np.zeros((0, 2)), seed=0):
    c = new_record(LINK_PARAMS, uav_delay=delay, loss=loss, jitter=jitter)
    got = np.zeros(n, dtype=np.int64)
    log = np.zeros(len(bcast), BROADCAST)
    log["t"] = [b[0] for b in bcast]
    newest_broadcasts(log, len(bcast), t, np.full(n, last), got, seed, outages, c)
    return got


B = [[0.0, 1, 2, 0, 0, 0], [1.0, 3, 4, 0, 0, 0]]


def test_broadcast_with_zero_delay_is_delivered_at_once():
    assert _newest(B, 0.0, 0.0)[0] == 0
    assert _newest(B, 1.0, 0.0)[0] == 1


def test_broadcast_with_delay_is_delivered_exactly_that_late():
    assert _newest(B, 0.49, 0.5)[0] == -1
    assert _newest(B, 0.5, 0.5)[0] == 0
    assert _newest(B, 1.49, 0.5, last=0)[0] == -1  # nothing newer than what it holds
    assert _newest(B, 1.5, 0.5, last=0)[0] == 1


def test_broadcasts_in_an_outage_are_lost_for_everybody():
    bc = [[float(t), t, 0, 0, 0, 0] for t in range(10)]
    got = _newest(bc, 9.0, 0.0, n=3, outages=np.array([[6.5, 9.5]]))
    assert list(got) == [6, 6, 6]


def test_loss_is_per_link_seeded_and_at_the_rate_asked():
    bc = [[0.001 * t, 0, 0, 0, 0, 0] for t in range(2000)]
    lost = np.array([[_newest(bc[:b + 1], 10.0, 0.0, last=b - 1, n=4, loss=0.3, seed=s)
                      for b in range(0, 2000, 7)] for s in (1, 2)]) < 0
    assert abs(lost.mean() - 0.3) < 0.03
    assert (lost[0] != lost[1]).any() and (lost[0, :, 0] != lost[0, :, 1]).any()  # seeds and links differ
    again = np.array([[_newest(bc[:b + 1], 10.0, 0.0, last=b - 1, n=4, loss=0.3, seed=1)
                       for b in range(0, 2000, 7)]]) < 0
    assert (again[0] == lost[0]).all()


def test_jitter_delays_within_its_interval():
    for b in range(200):
        d = link_delay(7, 3, 1, b, 0.1, 0.2)
        assert 0.1 <= d < 0.3
    assert len({link_delay(7, 3, 1, b, 0.1, 0.2) for b in range(200)}) == 200


def test_ugv_messages_arrive_delay_steps_later():
    assert delay_steps(0.0, 0.01) == 0 and received_slot(0, 0, 1) == 0
    assert delay_steps(0.1, 0.01) == 10
    assert received_slot(9, 10, 11) == -1
    assert received_slot(10, 10, 11) == 0
    assert received_slot(25, 10, 11) == 15 % 11
    assert delay_steps(0.105, 0.01) == 11  # delivered at the first step at or after the arrival


def _first_motion_time(result):
    moving = np.any(np.abs(result.ugv_u[:, :, 0]) > 0, axis=1)
    return result.ugv_t[np.argmax(moving)]


@pytest.mark.parametrize("delay", [0.0, 0.5, 1.2])
def test_ugvs_wait_for_the_first_broadcast(delay):
    sc = load_scenario("paper-3").replace(**{"network.uav_delay_s": delay, "duration": 3.0,
                                             "log.ugv_rate_hz": 100.0})
    r = simulate(sc)
    assert _first_motion_time(r) == pytest.approx(delay)
    np.testing.assert_allclose(r.broadcasts[:, 1] - r.broadcasts[:, 0], delay)


def test_broadcast_rate_and_contents(paper3):
    b = paper3.broadcasts
    np.testing.assert_allclose(np.diff(b[:, 0]), 1.0)  # 1 Hz
    # Each broadcast carries the UAV's ground projection at its send time.
    for t_send, _, x, y, *_ in b[::10]:
        k = np.argmin(np.abs(paper3.uav_t - t_send))
        if abs(paper3.uav_t[k] - t_send) < 1e-9:
            assert (x, y) == pytest.approx(tuple(paper3.uav_x[k, :2]))


def test_park_flag_latches_and_nobody_parks_before_it_arrives(paper3):
    b = paper3.broadcasts
    flags = b[:, 4]
    first = np.argmax(flags > 0)
    assert flags[first] == 1 and np.all(flags[first:] == 1)  # latched
    assert b[first, 0] >= paper3.t_on_target  # sent only once the UAV is on target
    parked = np.any(paper3.ugv_phase >= PARK, axis=1)
    assert paper3.ugv_t[np.argmax(parked)] >= b[first, 1]
