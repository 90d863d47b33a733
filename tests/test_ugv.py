"""UGV laws against their math: eq 4 integration, eq 5 Lyapunov decrease, eq 6 parking."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from airground.geometry import robot_frame_errors, sinc, wrap
from airground.ugv import (
    UnicycleLimits,
    parking_law,
    reference_inputs,
    tracking_law,
    unicycle_rhs,
    unicycle_step,
)


def test_wrap_and_sinc():
    assert wrap(math.pi) == pytest.approx(math.pi)
    assert wrap(-math.pi) == pytest.approx(math.pi)
    assert wrap(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert sinc(0.0) == 1.0
    assert sinc(0.3) == pytest.approx(math.sin(0.3) / 0.3)


@pytest.mark.parametrize("u1,u2", [(0.8, 0.0), (0.8, 0.7), (-0.5, -1.0), (0.0, 1.0)])
def test_unicycle_step_is_exact_arc(u1, u2):
    sol = solve_ivp(lambda t, s: [u1 * math.cos(s[2]), u1 * math.sin(s[2]), u2], (0, 2.0), [1.0, -2.0, 0.4],
                    rtol=1e-12, atol=1e-12)
    assert unicycle_step(1.0, -2.0, 0.4, u1, u2, 2.0) == pytest.approx(tuple(sol.y[:, -1]), abs=1e-9)


def test_unicycle_rhs_saturates_and_checks_shapes():
    lim = UnicycleLimits(v_max=1.0, w_max=math.pi / 3)
    d = unicycle_rhs(0, np.zeros((2, 3)), np.array([[5.0, 5.0], [-5.0, -5.0]]), lim)
    np.testing.assert_allclose(d, [[1.0, 0, math.pi / 3], [-1.0, 0, -math.pi / 3]])
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        unicycle_rhs(0, np.zeros(3), np.zeros((1, 2)))
    with pytest.raises(ValueError, match=r"\(2, 2\)"):
        unicycle_rhs(0, np.zeros((2, 3)), np.zeros((2, 3)))


def _error_rates(robot, ref, u, ur):
    """(e1', e2', e3') from eq 4 for both unicycles, by differentiating the error transform numerically."""
    h = 1e-7
    r1 = np.array(robot) + h * unicycle_rhs(0, np.array([robot]), np.array([u]), UnicycleLimits(1e9, 1e9))[0]
    f1 = np.array(ref) + h * unicycle_rhs(0, np.array([ref]), np.array([ur]), UnicycleLimits(1e9, 1e9))[0]
    e0 = np.array(robot_frame_errors(*robot, *ref))
    e1 = np.array(robot_frame_errors(*r1, *f1))
    return (e1 - e0) / h, e0


def test_tracking_law_lyapunov_derivative_matches_eq5():
    rng = np.random.default_rng(3)
    k1, k2 = 1.0, 2.0
    for _ in range(50):
        robot = [*rng.uniform(-1, 1, 2), rng.uniform(-3, 3)]
        ref = [*rng.uniform(-1, 1, 2), rng.uniform(-3, 3)]
        ur = [rng.uniform(0, 1), rng.uniform(-1, 1)]
        e = robot_frame_errors(*robot, *ref)
        u = tracking_law(*e, ur[0], ur[1], k1, k2)
        de, e0 = _error_rates(robot, ref, u, ur)
        v_dot = float(e0 @ de)
        assert v_dot == pytest.approx(-k1 * e0[0] ** 2 - k2 * e0[2] ** 2, abs=1e-5)


def test_lyapunov_function_decreases_along_a_tracking_run():
    dt = 1e-3
    robot = [0.5, -0.4, 0.8]
    ref = [0.0, 0.0, 0.0]
    V = []
    for k in range(8000):
        t = k * dt
        u1r, u2r = 0.5 + 0.2 * math.sin(0.5 * t), 0.3 * math.cos(0.3 * t)
        e = robot_frame_errors(*robot, *ref)
        V.append(0.5 * (e[0] ** 2 + e[1] ** 2 + e[2] ** 2))
        u1, u2 = tracking_law(*e, u1r, u2r, 1.0, 2.0)
        robot = list(unicycle_step(*robot, u1, u2, dt))
        ref = list(unicycle_step(*ref, u1r, u2r, dt))
    V = np.array(V)
    assert np.all(np.diff(V) <= 1e-9)
    assert V[-1] < 1e-2 * V[0]  # and the moving reference lets the lateral error converge too


def test_parking_law_drives_longitudinal_error_to_zero():
    dt = 1e-3
    robot = [1.5, 0.0, 0.0]  # 1.5 m ahead of the goal along its heading: a purely longitudinal error
    goal = (0.0, 0.0, 0.0)
    e0 = robot_frame_errors(*robot, *goal)[0]
    for k in range(5000):
        e = robot_frame_errors(*robot, *goal)
        u1, u2 = parking_law(*e, k * dt, 1.0, 1.0)
        robot = list(unicycle_step(*robot, u1, u2, dt))
    e = robot_frame_errors(*robot, *goal)
    assert e[0] == pytest.approx(e0 * math.exp(-5.0), rel=1e-2)  # e1' = -k3 e1
    assert abs(e[1]) < 1e-12 and abs(e[2]) < 1e-12


def test_parking_law_turns_to_goal_heading():
    dt = 1e-3
    robot = [0.0, 0.0, 1.0]
    for k in range(10000):
        e = robot_frame_errors(*robot, 0.0, 0.0, 0.0)
        robot = list(unicycle_step(*robot, *parking_law(*e, k * dt, 1.0, 1.0), dt))
    assert abs(robot[2]) < 1e-4


def test_reference_inputs_follow_the_coordination_velocity():
    u1r, u2r = reference_inputs(3.0, 0.0, 0.0, 1.0, math.pi / 3, 3.0, 0.9)
    assert (u1r, u2r) == pytest.approx((0.9, 0.0))
    u1r, u2r = reference_inputs(0.0, 0.2, 0.0, 1.0, math.pi / 3, 3.0, 0.9)
    assert u1r == pytest.approx(0.2) and u2r == pytest.approx(0.9 * math.pi / 3)  # turns left, saturated
    assert reference_inputs(0.0, 0.0, 1.0, 1.0, 1.0, 3.0, 0.9) == (0.0, 0.0)


def _dock(offset, psi, psig):
    """Dock a unicycle from the origin with heading psi onto the pose offset, psig at the limits v_max 1 m/s
    and w_max 1.047 rad/s, the dock's rate 2 /s and near 0.24 mm: the time to within 0.24 mm and 0.5 mrad of
    it, s."""
    from airground.ugv.control import POLAR, dock_law

    goal = np.array(offset, dtype=float)
    x, y, th, way = 0.0, 0.0, psi, POLAR
    for step in range(2000):
        if np.hypot(goal[0] - x, goal[1] - y) < 2.4e-4 and abs(math.remainder(th - psig, 2 * math.pi)) < 5e-4:
            break
        u1, u2, way = dock_law(goal[0] - x, goal[1] - y, th, psig, 2.0, 2.4e-4, way, 1.0, 1.047, 0.01)
        assert abs(u1) <= 1.0 + 1e-12 and abs(u2) <= 1.047 + 1e-12
        x, y, th = unicycle_step(x, y, th, u1, u2, 0.01)
    return step * 0.01


@pytest.mark.parametrize("offset,psi,psig,within_s", [((0.0, 0.002), 0.0, 0.0, 1.0), ((-0.03, 0.01), 0.3, 1.0, 2.5),
                                                      ((0.02, -0.04), 2.5, -2.0, 4.3), ((0.5, 0.3), 0.0, math.pi, 4.5),
                                                      ((-0.8, 0.0), 0.0, 0.0, 2.5), ((0.001, 0.0), 0.4, 0.0, 0.9),
                                                      ((0.009, 0.026), 1.845, 0.0, 2.5),
                                                      ((0.023, -0.017), -1.012, 0.0, 1.6)])
def test_dock_law_reaches_a_nearby_pose_forwards_or_backwards(offset, psi, psig, within_s):
    """A pose 2 mm straight to the side, behind, ahead, 0.8 m behind facing away, 1 mm ahead with the heading
    0.4 rad off, and two poses a robot of a random team reached 3 cm from its slot across the slot's line
    (teams k = 176 and 83 of tools/even_speed.py): within 0.24 mm and 0.5 mrad at the unicycle's limits, in
    the time given (measured 0.57, 1.81, 3.75, 3.73, 1.92, 0.55, 1.98 and 1.16 s). With the shuttle's way
    chosen by how long |a| is rather than by the turn (until 2026-12-22), the second took 3.60 s, the fourth
    5.31 s and the last two 4.20 and 3.05 s (those two turned 3.05 and 2.05 rad to back away first).
    Before the slot's line, with the polar law down to 0.24 mm, the first took 4.96 s, the second 4.23 s and
    the sixth 1.81 s; with the turn clipped alone instead of both inputs scaled, the first took 7.0 s and
    the fourth 10.7 s."""
    assert _dock(offset, psi, psig) <= within_s


def test_the_shuttle_takes_the_way_of_the_shorter_turn_and_towards_the_slot_on_a_tie():
    """Across the slot's line, 2.6 cm to its side and heading 1.85 rad off it (0.64 rad from the forward
    pursuit heading, 3.05 rad from the backward one), the shuttle goes forwards although the slot is too
    near ahead to close the side error on the way (the rule before 2026-12-22 backed away first); with the
    turns alike, the distance left along the line decides: towards the slot, forwards or backwards."""
    from airground.ugv.control import LINE_LOOKAHEAD, _shuttle_way

    def way(ahead, side, off):
        return _shuttle_way(ahead, side, math.atan(side / LINE_LOOKAHEAD), off, 3.3e-4, 0.15, 1.047)

    assert way(0.009, 0.026, -1.845) == 1.0
    assert way(0.009, -0.026, 1.845) == 1.0  # mirrored
    assert way(-0.009, 0.026, -1.845 + math.pi) == -1.0  # the same, backwards
    assert way(0.03, 0.002, 0.0) == 1.0
    assert way(-0.03, 0.002, 0.0) == -1.0


def test_on_the_line_it_turns_before_a_drive_that_would_take_it_off_the_line():
    """On the slot's line (ON_LINE) 4 cm short of the slot, 0.4 mm to its side (near 1 mm): with its heading
    0.05 rad off, driving the 4 cm would drift it 2 mm sideways, off the line, so it turns in place first;
    0.005 rad off (0.2 mm of drift) it drives."""
    from airground.ugv.control import ON_LINE, dock_law

    u1, u2, way = dock_law(0.04, 0.0004, 0.05, 0.0, 3.0, 1e-3, ON_LINE, 1.0, 1.047, 0.01)
    assert way == ON_LINE and u1 == 0.0 and u2 < 0.0
    u1, u2, way = dock_law(0.04, 0.0004, 0.005, 0.0, 3.0, 1e-3, ON_LINE, 1.0, 1.047, 0.01)
    assert way == ON_LINE and u1 > 0.0


def test_dock_law_follows_a_slot_that_moves_sideways_by_millimetres():
    """The polygon turns while the last robots arrive, so a docked robot's slot moves sideways: 1 mm/s for 2 s
    then still, 2 mm along the circle. It shuttles along the slot's line and is there 0.6 s after the slot
    stops (measured 0.19 s; with the polar law alone down to 0.24 mm it turned about at w_max and took 3.02 s)."""
    from airground.ugv.control import POLAR, dock_law

    x, y, th, way = 0.0, 0.0, 0.0, POLAR
    goal = np.array([0.0, 0.0])
    for step in range(200):
        goal[1] += 0.001 * 0.01
        u1, u2, way = dock_law(goal[0] - x, goal[1] - y, th, 0.0, 2.0, 2.4e-4, way, 1.0, 1.047, 0.01)
        x, y, th = unicycle_step(x, y, th, u1, u2, 0.01)
    t = 0.0
    while not (np.hypot(goal[0] - x, goal[1] - y) < 2.4e-4 and abs(th) < 5e-4):
        u1, u2, way = dock_law(goal[0] - x, goal[1] - y, th, 0.0, 2.0, 2.4e-4, way, 1.0, 1.047, 0.01)
        x, y, th = unicycle_step(x, y, th, u1, u2, 0.01)
        t += 0.01
        assert t < 0.6
    assert abs(goal[1] - 0.002) < 1e-12


def test_dock_law_scales_both_inputs_together_within_the_limits():
    """Scaling (u1, u2) by one factor keeps the curvature u2 / u1 of the unlimited law (the unicycle has no
    drift, so the path is the same, only slower); within the limits nothing changes."""
    from airground.ugv.control import ON_LINE, POLAR, dock_law

    for dx, dy, psi, psig in [(0.0, 0.002, 0.0, 0.0), (0.5, 0.3, 0.0, math.pi), (0.3, -0.2, 1.0, 0.5),
                              (1e-4, 0.0, 0.5, 0.0)]:
        free = dock_law(dx, dy, psi, psig, 2.0, 2.4e-4, POLAR, math.inf, math.inf, 0.01)
        held = dock_law(dx, dy, psi, psig, 2.0, 2.4e-4, POLAR, 0.3, 0.5, 0.01)
        assert held[2] == free[2]
        assert abs(held[0]) <= 0.3 + 1e-12 and abs(held[1]) <= 0.5 + 1e-12
        assert max(abs(held[0]) / 0.3, abs(held[1]) / 0.5) == pytest.approx(1.0) or held == free
        assert held[0] * free[1] == pytest.approx(held[1] * free[0], abs=1e-15)
        assert held[0] * free[0] >= 0.0 and held[1] * free[1] >= 0.0
    assert dock_law(0.01, 0.0, 0.0, 0.0, 2.0, 2.4e-4, POLAR, 1.0, 1.0, 0.01) == (0.2, 0.0, ON_LINE)  # within: as it is
