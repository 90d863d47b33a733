"""Coordination laws against independent copies of SPEC 3 and 4."""

import math

import numpy as np
import pytest

from airground import load_scenario
from airground.coordination.avoidance import avoid, brake
from airground.coordination.velocity import angular_gaps, even_velocity, nearest_two, paper_velocity
from airground.sim.layout import pack_config

SC = load_scenario("paper-5")
C = pack_config(SC)


def reference_eqs_1_to_3(p, vl, others, d_targ, d_neigh, d_relax, k_lin, eps, v_max):
    """SPEC 3 written out directly with numpy."""
    p = np.asarray(p)
    vl = np.asarray(vl)
    d_vl = np.linalg.norm(vl - p)
    v_vl = k_lin * (d_vl - d_targ) * (vl - p) / d_vl
    d = np.linalg.norm(others - p, axis=1)
    order = np.argsort(d)
    q1, q2 = others[order[0]], others[order[1]]
    d1, d2 = d[order[0]], d[order[1]]
    v_cl1 = k_lin * (d1 - d_neigh) * (q1 - p) / d1
    v_cl2 = k_lin * (d2 - d_neigh) * (q2 - p) / d2 if d_vl >= d_relax else 0 * v_cl1
    a = abs(d_vl - d_targ) / d_targ
    b = abs(d1 - d_neigh) / d_neigh
    k_vl = (a + eps) / (a + b + 2 * eps)
    v = k_vl * v_vl + (1 - k_vl) * (v_cl1 + v_cl2)
    s = np.linalg.norm(v)
    return v * min(1.0, v_max / s)


def test_paper_velocity_matches_spec_equations():
    rng = np.random.default_rng(0)
    hits_relaxed = hits_saturated = 0
    for _ in range(300):
        pos = rng.uniform(-6, 6, size=(5, 2))
        vl = rng.uniform(-3, 3, size=2)
        i = 2
        vx, vy, d_vl, spaced = paper_velocity(i, pos[i, 0], pos[i, 1], vl[0], vl[1], pos, np.ones(5, bool),
                                              True, 1.0, C)
        want = reference_eqs_1_to_3(pos[i], vl, np.delete(pos, i, axis=0), SC.formation.d_targ, SC.d_neigh,
                                    SC.formation.d_relax, SC.coordination.k_lin, SC.coordination.eps,
                                    SC.ugv.v_max)
        np.testing.assert_allclose([vx, vy], want, rtol=1e-12, atol=1e-12)
        assert d_vl == pytest.approx(np.linalg.norm(vl - pos[i]))
        hits_relaxed += d_vl < SC.formation.d_relax
        hits_saturated += math.hypot(vx, vy) > SC.ugv.v_max - 1e-12
    assert hits_relaxed > 5 and hits_saturated > 5  # both branches were exercised


def test_eq1_pushes_outward_inside_the_circle_and_inward_outside():
    far = np.array([[50.0, 50.0], [-50.0, 50.0]])  # neighbours far away and at d_neigh from nothing
    for r, sign in ((1.0, -1), (6.0, +1)):
        vx, vy, *_ = paper_velocity(0, r, 0.0, 0.0, 0.0, np.vstack([[r, 0.0], far]), np.ones(3, bool), True,
                                    1.0, C)
        assert np.sign(-vx) == sign  # velocity towards VL (at the origin) is negative x


def test_nearest_two_matches_sorting():
    rng = np.random.default_rng(1)
    pos = rng.uniform(-5, 5, size=(9, 2))
    valid = np.ones(9, bool)
    valid[4] = False
    j1, d1, j2, d2 = nearest_two(0, pos[0, 0], pos[0, 1], pos, valid)
    d = np.linalg.norm(pos - pos[0], axis=1)
    d[[0, 4]] = np.inf
    order = np.argsort(d)
    assert (j1, j2) == (order[0], order[1])
    assert (d1, d2) == pytest.approx((d[order[0]], d[order[1]]))


def _circle(n, r, offsets=None):
    th = 2 * np.pi * np.arange(n) / n + (0 if offsets is None else offsets)
    return np.column_stack([r * np.cos(th), r * np.sin(th)])


@pytest.mark.parametrize("n", [3, 5, 12])
def test_even_law_rests_only_on_the_even_polygon(n):
    c = pack_config(SC.replace(**{"ugv.poses": [[10.0 * k, 20.0, 0.0] for k in range(n)]}))
    d_targ = SC.formation.d_targ
    pos = _circle(n, d_targ)
    valid = np.ones(n, bool)
    for i in range(n):
        vx, vy, d_vl, spaced = even_velocity(i, pos[i, 0], pos[i, 1], 0.0, 0.0, pos, valid, 1.0, c)
        assert math.hypot(vx, vy) < 1e-12 and spaced
    # Move one robot along the circle: it is driven back, along the circle, and is no longer "spaced".
    pos = _circle(n, d_targ, offsets=np.r_[0.2, np.zeros(n - 1)])
    vx, vy, _, spaced = even_velocity(0, pos[0, 0], pos[0, 1], 0.0, 0.0, pos, valid, 1.0, c)
    tangent = np.array([-pos[0, 1], pos[0, 0]]) / d_targ
    assert np.dot([vx, vy], tangent) < 0 and not spaced
    assert abs(np.dot([vx, vy], pos[0] / d_targ)) < 1e-12  # no radial part on the circle


def test_angular_gaps():
    pos = _circle(4, 2.0, offsets=np.array([0.0, 0.1, 0.0, 0.0]))
    ahead, behind = angular_gaps(0, pos[0, 0], pos[0, 1], 0.0, 0.0, pos, np.ones(4, bool))
    assert ahead == pytest.approx(np.pi / 2 + 0.1)
    assert behind == pytest.approx(np.pi / 2)


def test_region_avoidance_rotates_clockwise_then_stops():
    sensed = np.array([[0.0, 0.0], [1.0, 0.0]])
    vx, vy = avoid(0, 0.0, 0.0, 0.5, 0.0, sensed, C)  # robot 1 dead ahead inside 0.6 + 0.5 m
    assert (vx, vy) == pytest.approx((0.0, -0.5))
    ring = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, -1.0], [-1.0, 0.0], [0.0, 1.0]])
    assert avoid(0, 0.0, 0.0, 0.5, 0.0, ring, C) == (0.0, 0.0)
    far = np.array([[0.0, 0.0], [5.0, 0.0]])
    assert avoid(0, 0.0, 0.0, 0.5, 0.0, far, C) == (0.5, 0.0)


def test_brake_stops_only_motion_into_the_safety_distance():
    sensed = np.array([[0.0, 0.0], [0.505, 0.0]])
    d_safe = 0.5
    assert brake(0, 0.0, 0.0, 0.0, 1.0, 0.01, sensed, d_safe) == 0.0  # towards it
    assert brake(0, 0.0, 0.0, 0.0, -1.0, 0.01, sensed, d_safe) == -1.0  # away from it
    assert brake(0, 0.0, 0.0, math.pi / 2, 1.0, 0.01, sensed, d_safe) == 1.0  # sideways: distance grows
