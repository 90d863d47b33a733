"""The simulated network (SPEC 2): rates, delays, sample and hold, the latched park flag."""

import numpy as np
import pytest

from airground import load_scenario, simulate
from airground.mission import PARK
from airground.network.links import deliverable, received_slot
from airground.sim.layout import delay_steps


def test_broadcast_with_zero_delay_is_delivered_at_once():
    b = np.array([[0.0, 1, 2, 0], [1.0, 3, 4, 0]])
    assert deliverable(b, 2, 0, 0.0, 0.0) == 1
    assert deliverable(b, 2, 0, 1.0, 0.0) == 2


def test_broadcast_with_delay_is_delivered_exactly_that_late():
    b = np.array([[0.0, 1, 2, 0], [1.0, 3, 4, 0]])
    assert deliverable(b, 2, 0, 0.49, 0.5) == 0
    assert deliverable(b, 2, 0, 0.5, 0.5) == 1
    assert deliverable(b, 2, 1, 1.49, 0.5) == 1
    assert deliverable(b, 2, 1, 1.5, 0.5) == 2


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
    for t_send, _, x, y, _ in b[::10]:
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
