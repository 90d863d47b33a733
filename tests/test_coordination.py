"""Coordination laws against independent copies of eqs 1-3 and the collision region."""

import math

import numpy as np
import pytest

from airground import load_scenario
from airground.coordination.avoidance import avoid, brake
from airground.coordination.index import (
    build_grid,
    build_slots,
    closest_pair,
    empty_grid,
    empty_slots,
    gather,
    merge_sort,
    nearest_two,
    no_grid,
    sort_rows,
)
from airground.coordination.obstacles import no_obstacles
from airground.coordination.velocity import approach, even_velocity, paper_velocity
from airground.sim.build import ugv_params

SC = load_scenario("paper-5")
C = ugv_params(SC)


def reference_eqs_1_to_3(p, vl, others, d_targ, d_neigh, d_relax, k_lin, eps, v_max):
    """Eqs 1-3 with the adaptive coefficients written out directly with numpy."""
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
                                              no_grid(5), True, 1.0, 5, C)
        want = reference_eqs_1_to_3(pos[i], vl, np.delete(pos, i, axis=0), SC.formation.d_targ, SC.d_neigh,
                                    SC.formation.d_relax, SC.coordination.k_lin, SC.coordination.eps,
                                    SC.ugv.v_max)
        np.testing.assert_allclose([vx, vy], want, rtol=1e-12, atol=1e-12)
        assert d_vl == pytest.approx(np.linalg.norm(vl - pos[i]))
        hits_relaxed += d_vl < SC.formation.d_relax
        hits_saturated += math.hypot(vx, vy) > SC.ugv.v_max - 1e-12
    assert hits_relaxed > 5 and hits_saturated > 5  # both branches were exercised


def test_paper_law_spaces_for_the_team_it_still_counts():
    """After a failure (4 of 5 UGVs counted) the desired neighbour distance is the chord of the square,
    unless the file sets formation.d_neigh."""
    rng = np.random.default_rng(4)
    pos = rng.uniform(-6, 6, size=(5, 2))
    valid = np.array([True, True, True, False, True])
    others = np.delete(pos, [2, 3], axis=0)
    args = (2, pos[2, 0], pos[2, 1], 0.5, -0.5, pos, valid, no_grid(5), True, 1.0, 4)
    fo = SC.formation
    chord = 2 * fo.d_targ * math.sin(math.pi / 4)
    for c, d_neigh in ((C, chord), (ugv_params(SC.replace(**{"formation.d_neigh": 2.2})), 2.2)):
        vx, vy, *_ = paper_velocity(*args, c)
        want = reference_eqs_1_to_3(pos[2], np.array([0.5, -0.5]), others, fo.d_targ, d_neigh, fo.d_relax,
                                    SC.coordination.k_lin, SC.coordination.eps, SC.ugv.v_max)
        np.testing.assert_allclose([vx, vy], want, rtol=1e-12, atol=1e-12)


def test_eq1_pushes_outward_inside_the_circle_and_inward_outside():
    far = np.array([[50.0, 50.0], [-50.0, 50.0]])  # neighbours far away and at d_neigh from nothing
    for r, sign in ((1.0, -1), (6.0, +1)):
        vx, vy, *_ = paper_velocity(0, r, 0.0, 0.0, 0.0, np.vstack([[r, 0.0], far]), np.ones(3, bool),
                                    no_grid(3), True, 1.0, 3, C)
        assert np.sign(-vx) == sign  # velocity towards VL (at the origin) is negative x


def test_nearest_two_matches_sorting():
    rng = np.random.default_rng(1)
    pos = rng.uniform(-5, 5, size=(9, 2))
    valid = np.ones(9, bool)
    valid[4] = False
    j1, d1, j2, d2 = nearest_two(0, pos[0, 0], pos[0, 1], pos, valid, no_grid(9))
    d = np.linalg.norm(pos - pos[0], axis=1)
    d[[0, 4]] = np.inf
    order = np.argsort(d)
    assert (j1, j2) == (order[0], order[1])
    assert (d1, d2) == pytest.approx((d[order[0]], d[order[1]]))


def _circle(n, r, offsets=None):
    th = 2 * np.pi * np.arange(n) / n + (0 if offsets is None else offsets)
    return np.column_stack([r * np.cos(th), r * np.sin(th)])


def _slots(pos, centre=(0.0, 0.0), valid=None):
    slots = empty_slots(len(pos))
    build_slots(centre[0], centre[1], pos, np.ones(len(pos), bool) if valid is None else valid, np.arange(len(pos)),
                slots)
    return slots


@pytest.mark.parametrize("n", [3, 5, 12, 50])
def test_even_law_rests_only_on_the_even_polygon(n):
    sc = SC.replace(**{"ugv.poses": [[10.0 * k, 20.0, 0.0] for k in range(n)], "formation.d_targ": 0.2 * n})
    c = ugv_params(sc)
    d_targ = sc.formation.d_targ
    pos = _circle(n, d_targ, offsets=0.3)  # any rotation of the even polygon
    for i in range(n):
        vx, vy, d_vl, spaced = even_velocity(i, pos[i, 0], pos[i, 1], 0.0, 0.0, _slots(pos), 1.0, c)
        assert math.hypot(vx, vy) < 1e-12 and spaced
    # Move one robot along the circle: it is driven back, along the circle, and is no longer "spaced".
    pos = _circle(n, d_targ, offsets=np.r_[0.2 * np.pi / n, np.zeros(n - 1)])
    vx, vy, _, spaced = even_velocity(0, pos[0, 0], pos[0, 1], 0.0, 0.0, _slots(pos), 1.0, c)
    tangent = np.array([-pos[0, 1], pos[0, 0]]) / d_targ
    assert np.dot([vx, vy], tangent) < 0 and not spaced
    assert abs(np.dot([vx, vy], pos[0] / d_targ)) < 1e-12  # no radial part on the circle


@pytest.mark.parametrize("e", [0.1, 0.3, 2.0])
@pytest.mark.parametrize("off_deg", [0.0, 10.0, 30.0, 60.0, 89.0, 120.0, 180.0])
def test_even_approach_is_as_fast_as_the_reference_robot_can_turn_onto_the_slot(off_deg, e):
    """A slot e away steered at k_lin e (even_velocity) is approached at g e, g up to approach_gain as far as a
    reference robot heading off_deg off that way, turning at ref_fraction w_max, still passes through the
    slot: its turning circle g e / (ref_fraction w_max) within the circle tangent to its heading through the
    slot, e / (2 sin off). Never below k_lin, k_lin when the slot lies behind, the same way, at most v_max."""
    c = ugv_params(SC)
    k_lin, top, turn = c["k_lin"], c["approach_gain"], c["ref_fraction"] * c["w_max"]
    assert top > k_lin
    way = 0.7
    vx0, vy0 = k_lin * e * math.cos(way), k_lin * e * math.sin(way)
    vx, vy = approach(vx0, vy0, way + math.radians(off_deg), c)
    assert vx * vy0 - vy * vx0 == pytest.approx(0.0, abs=1e-12) and vx * vx0 + vy * vy0 > 0  # the same way
    s = math.sin(math.radians(off_deg))
    g = k_lin if off_deg > 90.0 else max(k_lin, min(top, turn / (2 * s) if s > 0 else math.inf))
    assert math.hypot(vx, vy) == pytest.approx(min(g * e, c["v_max"]))
    assert off_deg > 90.0 or g == k_lin or 2 * s * g <= turn * (1 + 1e-12)  # g e / turn <= e / (2 sin off)
    # At approach_gain = k_lin, the law is the one at k_lin.
    same = ugv_params(SC.replace(**{"coordination.approach_gain": float(k_lin)}))
    assert approach(vx0, vy0, way + math.radians(off_deg), same) == (vx0, vy0)


def reference_slots(pos, centre, valid):
    """The even slots written out directly: ranks counter-clockwise from the lowest valid index, the
    reference angle the circular mean of bearing - 2 pi rank / m."""
    idx = np.flatnonzero(valid)
    bearing = np.arctan2(pos[idx, 1] - centre[1], pos[idx, 0] - centre[0])
    order = idx[np.lexsort((idx, bearing))]
    m = len(idx)
    start = int(np.flatnonzero(order == idx[0])[0])
    rank = {int(j): (k - start) % m for k, j in enumerate(order)}
    offsets = [bearing[list(idx).index(j)] - 2 * np.pi * r / m for j, r in rank.items()]
    phi = math.atan2(np.mean(np.sin(offsets)), np.mean(np.cos(offsets)))
    return rank, phi


@pytest.mark.parametrize("seed", range(5))
def test_slots_against_an_independent_copy(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 60))
    pos = rng.uniform(-10, 10, size=(n, 2))
    valid = rng.uniform(size=n) > 0.2
    valid[rng.integers(n)] = True
    centre = rng.normal(0, 1, 2)
    rank, phi, _, meta = _slots(pos, centre, valid)
    want_rank, want_phi = reference_slots(pos, centre, valid)
    assert {j: int(rank[j]) for j in np.flatnonzero(valid)} == want_rank
    assert np.all(rank[~valid] == -1) and meta[3] == valid.sum()
    assert math.isclose(meta[2], want_phi, abs_tol=1e-12)


def test_slots_sit_where_the_robots_are_on_average():
    """The sines of the angles from the robots to their slots sum to zero (the circular mean): steering to
    the slots turns the team neither way, to first order."""
    rng = np.random.default_rng(3)
    n = 9
    th = 2 * np.pi * np.arange(n) / n + rng.normal(0, 0.1, n)
    pos = np.column_stack([np.cos(th), np.sin(th)])
    rank, _, _, meta = _slots(pos)
    slot = meta[2] + 2 * np.pi * rank / n
    assert abs(np.sin(slot - th).sum()) < 1e-12


def _avoid(sensed, vx, vy, c=C, gathered=True):
    """avoid() for robot 0 at the origin, heading +x, from the neighbours it senses, gathered by a scan or
    through a grid; every robot at rest, no obstacles."""
    sensed = np.hstack([sensed, np.zeros((len(sensed), 2))])
    near = np.empty((8, 6))
    grid = _grid(sensed, np.ones(len(sensed), bool), 0.7) if gathered else no_grid(len(sensed))
    m, _ = gather(0, 0.0, 0.0, c["sense_radius"], sensed, grid, near)
    heard = np.zeros(len(sensed)), np.ones(len(sensed), bool)  # every one heard, none silent
    return avoid(0.0, 0.0, 0.0, 0.0, 0.0, vx, vy, near, m, *heard, no_obstacles(), c)


@pytest.mark.parametrize("gathered", [True, False])
def test_region_avoidance_rotates_clockwise_then_stops(gathered):
    sensed = np.array([[0.0, 0.0], [1.0, 0.0]])
    vx, vy = _avoid(sensed, 0.5, 0.0, gathered=gathered)  # robot 1 dead ahead inside 0.6 + 0.5 m
    assert (vx, vy) == pytest.approx((0.0, -0.5))
    ring = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, -1.0], [-1.0, 0.0], [0.0, 1.0]])
    assert _avoid(ring, 0.5, 0.0, gathered=gathered) == (0.0, 0.0)
    far = np.array([[0.0, 0.0], [5.0, 0.0]])
    assert _avoid(far, 0.5, 0.0, gathered=gathered) == (0.5, 0.0)
    sensed_not_in_region = np.array([[0.0, 0.0], [1.3, 0.0]])  # within sensing (1.6 m), beyond 0.6 + 0.5 m
    assert _avoid(sensed_not_in_region, 0.5, 0.0, gathered=gathered) == (0.5, 0.0)
    # Inside the safety distance, a robot off the sector still blocks a velocity that approaches it (the
    # brake would stop that), but not one that leaves it.
    beside = np.array([[0.0, 0.0], [0.1, 0.45]])  # 77 degrees off +x, 0.46 m away
    assert _avoid(beside, 0.5, 0.0, gathered=gathered) != (0.5, 0.0)
    assert _avoid(beside, -0.5, 0.0, gathered=gathered) == (-0.5, 0.0)


@pytest.mark.parametrize("gathered", [True, False])
def test_region_nearest_takes_the_smallest_turn_away_from_the_blocker(gathered):
    c = ugv_params(SC.replace(**{"avoidance.method": "region-nearest"}))
    sensed = np.array([[0.0, 0.0], [1.0, -0.2]])  # ahead, a little to the right
    vx, vy = _avoid(sensed, 0.5, 0.0, c, gathered)
    assert (vx, vy) == pytest.approx((0.5 * math.cos(math.pi / 4), 0.5 * math.sin(math.pi / 4)))  # 45 deg left


def test_brake_stops_only_motion_into_the_safety_distance():
    sensed = np.array([[0.0, 0.0], [0.505, 0.0]])
    d_safe = 0.5
    g = no_grid(2)
    near = np.empty((4, 6))
    m, nearest = gather(0, 0.0, 0.0, 1.6, sensed, g, near)
    assert (m, nearest) == (1, pytest.approx(0.505))
    assert brake(0.0, 0.0, 0.0, 1.0, 0.01, near, m, d_safe) == 0.0  # towards it
    assert brake(0.0, 0.0, 0.0, -1.0, 0.01, near, m, d_safe) == -1.0  # away from it
    assert brake(0.0, 0.0, math.pi / 2, 1.0, 0.01, near, m, d_safe) == 1.0  # sideways
    assert gather(0, 0.0, 0.0, 1.6, np.array([[0.0, 0.0], [0.3, 0.0], [0.0, 0.3]]), no_grid(3), near[:1])[0] == 2


@pytest.mark.parametrize("dt", [0.01, 0.1])
def test_brake_stops_a_ugv_converging_side_by_side_with_another(dt):
    """Faults-soak seed 2084 at 10 Hz: two UGVs 0.463 m apart drive side by side, each heading 86 degrees off
    the line to the other. A step alone ends farther from where the other stands (0.1 m sideways, 7 mm
    inwards), but the two steps together bring them 14 mm closer: they touched at 0.399 m. Heading towards
    the other within the safety distance is braked; along the tangent, or away, is not."""
    d_safe, d = 0.55, 0.463
    sensed = np.array([[0.0, 0.0], [d, 0.0]])
    near = np.empty((4, 6))
    m, _ = gather(0, 0.0, 0.0, 1.6, sensed, no_grid(2), near)
    off = math.radians(86.0)
    assert math.hypot(d - dt * math.cos(off), dt * math.sin(off)) > d or dt < 0.1  # the old rule's blind spot
    assert brake(0.0, 0.0, off, 1.0, dt, near, m, d_safe) == 0.0
    assert brake(0.0, 0.0, -off, 1.0, dt, near, m, d_safe) == 0.0
    assert brake(0.0, 0.0, math.pi / 2, 1.0, dt, near, m, d_safe) == 1.0
    assert brake(0.0, 0.0, math.radians(94.0), 1.0, dt, near, m, d_safe) == 1.0
    assert brake(0.0, 0.0, off, -1.0, dt, near, m, d_safe) == -1.0  # backing away from it


def _grid(pos, valid, h):
    grid = empty_grid(len(pos))
    build_grid(pos, valid, h, *grid)
    return grid


@pytest.mark.parametrize("layout", ["uniform", "clustered", "circle", "outlier"])
def test_grid_queries_give_the_same_answers_as_a_full_scan(layout):
    rng = np.random.default_rng(7)
    n = 400
    if layout == "uniform":
        pos = rng.uniform(-30, 30, size=(n, 2))
    elif layout == "clustered":
        pos = np.round(rng.normal(0, 2, size=(n, 2)), 1)  # many exact ties and shared cells
    elif layout == "circle":
        th = 2 * np.pi * np.arange(n) / n + rng.normal(0, 0.1, n)
        pos = 40 * np.column_stack([np.cos(th), np.sin(th)])
    else:
        pos = rng.uniform(-5, 5, size=(n, 2))
        pos[3] = [1e5, -1e5]
    valid = rng.uniform(size=n) > 0.1
    scan = no_grid(n)
    for h in (0.5, 1.6, 7.0):
        grid = _grid(pos, valid, h)
        for i in rng.choice(n, 60, replace=False):
            q = pos[i] + rng.normal(0, 0.3, 2)  # the querying robot has moved since it sent its position
            assert nearest_two(i, q[0], q[1], pos, valid, grid) == nearest_two(i, q[0], q[1], pos, valid, scan)
            everyone = _grid(pos, np.ones(n, bool), h)
            for radius in (0.4, 1.6, 9.0):
                found = []
                for g in (everyone, no_grid(n)):
                    near = np.empty((n, 6))
                    m, nearest = gather(i, q[0], q[1], radius, pos, g, near)
                    found.append((m, nearest, sorted(map(tuple, near[:m]))))
                assert found[0] == found[1]


@pytest.mark.parametrize("start", ["sorted", "near", "shuffled", "shuffled subset"])
def test_sort_rows_gives_the_stable_sort_from_any_starting_order(start):
    """Every row, or the rows an inbox lists (a subset, in any order): sorted by (raw, row). The shuffled
    starts take the full sort that replaces insertion sort past its budget, of every row or of the subset."""
    rng = np.random.default_rng(9)
    raw = np.round(rng.normal(size=500), 1)  # many ties
    stable = np.argsort(raw, kind="stable")
    order = {"sorted": stable.copy(), "shuffled": rng.permutation(500),
             "near": stable.copy(), "shuffled subset": rng.permutation(500)[:300]}[start]
    if start == "near":
        raw = raw + rng.normal(0, 0.01, 500)  # last step's order, after a small move
        stable = np.argsort(raw, kind="stable")
    if start == "shuffled subset":
        stable = np.array(sorted(order, key=lambda j: (raw[j], j)))
    sort_rows(raw, order)
    assert np.array_equal(order, stable)


def test_merge_sort_orders_by_key_then_row_or_by_row():
    """Every length up to past two powers of two, keys with many ties (and infinities, as invalid rows
    have), the rows in any order: by (key, row); without the key, the rows themselves (network.links'
    sort_ints beyond its insertion sort)."""
    from airground.network.links import sort_ints

    rng = np.random.default_rng(11)
    for n in list(range(0, 70)) + [257]:
        keys = np.round(rng.normal(size=n + 5), 1)
        keys[rng.integers(0, n + 5, size=3)] = np.inf
        order = rng.permutation(n + 5)[:n]
        by_key = order.copy()
        merge_sort(by_key, keys, True)
        assert by_key.tolist() == sorted(order.tolist(), key=lambda j: (keys[j], j))
        by_row = order.copy()
        merge_sort(by_row, by_row, False)
        assert by_row.tolist() == sorted(order.tolist())
        ints = order.copy()
        sort_ints(ints)
        assert ints.tolist() == sorted(order.tolist())


@pytest.mark.parametrize("h", [0.0, 0.7, 1.6])
def test_closest_pair_is_the_smallest_pairwise_distance(h):
    rng = np.random.default_rng(10)
    pos = rng.uniform(-20, 20, size=(300, 2))
    pos[17] = pos[203] + [0.01, -0.02]
    d = np.hypot(*(pos[:, None, :] - pos[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    assert closest_pair(pos, h, empty_grid(300)) == pytest.approx(d.min(), rel=0, abs=0)


def test_a_velocity_along_the_tangent_of_the_safety_disc_does_not_approach():
    """The half of the safety disc that a velocity approaches counts in the region (where the brake would
    stop the robot), but a velocity along the disc's tangent runs past: rounding of a tangent, a cosine of
    1e-17 (a faults-soak case, seed 184), must not block it, and so hold the robot for ever, while the
    smallest real lean into the disc does."""
    from airground.coordination.index import in_region

    dx, dy = 0.388, -0.316
    d = math.hypot(dx, dy)
    nx, ny = -dx / d, -dy / d  # the piece's normal and one of its tangents, as the steering computes them
    tx, ty = ny, -nx
    assert 0.0 < tx * dx + ty * dy < 1e-16  # rounding leans it into the disc
    assert not in_region(dx, dy, d, tx, ty, 1.0, 0.9, math.cos(math.pi / 4), 0.51)
    lean = 1e-6
    vx, vy = tx * math.cos(lean) + dx / d * math.sin(lean), ty * math.cos(lean) + dy / d * math.sin(lean)
    assert in_region(dx, dy, d, vx, vy, 1.0, 0.9, math.cos(math.pi / 4), 0.51)


def test_the_distance_tests_by_squares_answer_as_hypot_does():
    """index.surely_farther and surely_within never claim what math.hypot denies, and farther gives
    hypot(dx, dy) > r itself, to the bit: on random offsets, on radii at the distance and one unit in the
    last place either side of it, at zero, and for NaN, inf, and the tiny and huge values where the squares
    under- or overflow (docs/design.md, "Engine")."""
    import numba

    from airground.coordination.index import farther, surely_farther, surely_within

    # The hypot the kernels call (libm's, which may differ from Python's math.hypot in the last bit).
    hypot = numba.njit(lambda dx, dy: math.hypot(dx, dy))
    rng = np.random.default_rng(7)
    cases = []
    for dx, dy in rng.normal(0.0, 10.0, (3000, 2)):
        d = hypot(dx, dy)
        for r in (d, math.nextafter(d, 0.0), math.nextafter(d, math.inf), 0.5 * d, 2.0 * d, 0.0):
            cases.append((dx, dy, r))
    for v in (math.nan, math.inf, -math.inf, 1e-200, 1e200, 0.0):
        for r in (1.0, 1e-160, 1e160, math.inf, 0.0):
            cases += [(v, 1.0, r), (1.0, v, r), (v, v, r)]
    for dx, dy, r in cases:
        beyond = hypot(dx, dy) > r
        assert farther(dx, dy, r) == beyond, (dx, dy, r)
        assert not (surely_farther(dx, dy, r) and not beyond), (dx, dy, r)
        assert not (surely_within(dx, dy, r) and beyond), (dx, dy, r)
    # Away from the boundary they decide by themselves (else they would save nothing): every radius of half
    # or twice the distance.
    away = [(dx, dy, r) for k, (dx, dy, r) in enumerate(cases[:18000]) if k % 6 in (3, 4)]
    assert len(away) == 6000 and all(surely_farther(dx, dy, r) or surely_within(dx, dy, r) for dx, dy, r in away)
