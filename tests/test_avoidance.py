"""Avoidance beyond the paper (docs/avoidance.md): ORCA against RVO2 (pyrvo), the barrier QP against a convex
solver (cvxpy), obstacle geometry, steering and brake against independent copies, missions around
obstacles, and the scenario keys."""

import math
import subprocess
import sys

import cvxpy as cp
import numpy as np
import pyrvo
import pytest
import tomli_w
from matplotlib.path import Path as PolygonPath
from scipy.spatial import cKDTree

from airground import Status, load_scenario, simulate
from airground.check import check_run
from airground.coordination.avoidance import avoid, barrier_rows, barrier_velocity, orca_line
from airground.coordination.index import gather, no_grid
from airground.coordination.obstacles import (
    max_pieces,
    near_pieces,
    no_obstacles,
    obstacle_brake,
    obstacle_nearest,
    steer_around,
)
from airground.metrics import summary
from airground.scenario import ScenarioError, scenario_from_dict
from airground.sim.build import pack_obstacles, ugv_params
from airground.sim.io import load_result, save_result
from airground.ugv.kinematics import unicycle_step
from helpers import repo_module

BASE = load_scenario("paper-3")
L_SHAPE = [[3.0, 3.0], [7.0, 3.0], [7.0, 4.0], [4.0, 4.0], [4.0, 7.0], [3.0, 7.0]]  # concave corner at (4, 4)


# ---- independent geometry -----------------------------------------------------------------------------------

def distance_to_boundary(points, obstacle: dict) -> np.ndarray:
    """Signed distance (m) from points (K, 2) to an obstacle given as in a scenario file (negative inside):
    the boundary sampled every 0.2 mm, and matplotlib's point-in-polygon test."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if "radius" in obstacle:
        return np.hypot(*(p - obstacle["center"]).T) - obstacle["radius"]
    v = np.asarray(obstacle["vertices"], dtype=float)
    ring = np.vstack([v, v[:1]])
    samples = np.vstack([np.linspace(a, b, int(np.hypot(*(b - a)) / 2e-4) + 2) for a, b in zip(ring[:-1], ring[1:])])
    d = cKDTree(samples).query(p)[0]
    return np.where(PolygonPath(ring).contains_points(p), -d, d)


def packed(obstacles):
    """The kernels' obstacle tuple for a list of obstacles as in a scenario file."""
    return pack_obstacles(BASE.replace(obstacles=obstacles, **{"ugv.poses": [[-30.0, 0.0, 0.0], [-30.0, 5.0, 0.0]]}))


# ---- ORCA against RVO2 -------------------------------------------------------------------------------------

def test_orca_half_planes_and_velocity_are_rvo2s():
    """For the same neighbours (positions, velocities), combined radius, time horizon and step, our ORCA
    lines and chosen velocity equal RVO2's (pyrvo, single precision), in feasible cases (2-D linear
    program) and in crowded ones where the half-planes have no common point (3-D linear program)."""
    c = ugv_params(BASE.replace(**{"avoidance.method": "orca", "avoidance.time_horizon_s": 1.5}))
    tau, dt, v_max, reach = c["time_horizon"], c["dt"], c["v_max"], c["sense_radius"]
    combined = c["safe_distance"] + v_max * dt
    rng = np.random.default_rng(5)
    worst_line = worst_v = 0.0
    relaxed = 0
    for _ in range(300):
        n = int(rng.integers(2, 9))
        sensed = np.column_stack([rng.uniform(-1.4, 1.4, (n, 2)), rng.uniform(-0.8, 0.8, (n, 2))])
        sensed[0, :2] = 0.0
        pref = rng.uniform(-1.3, 1.3, 2)
        sim = pyrvo.RVOSimulator(dt, reach, 64, tau, tau, combined / 2, v_max)
        for j, (x, y, vx, vy) in enumerate(sensed):
            sim.add_agent((float(x), float(y)))
            sim.set_agent_velocity(j, (float(vx), float(vy)))
            sim.set_agent_pref_velocity(j, (float(vx), float(vy)))
        sim.set_agent_pref_velocity(0, (float(pref[0]), float(pref[1])))
        sim.do_step()
        # Its lines, nearest neighbour first, against ours.
        d = np.hypot(*sensed[1:, :2].T)
        order = 1 + np.argsort(d)
        order = order[d[order - 1] < reach]
        assert sim.get_agent_num_orca_lines(0) == len(order)
        theirs = []
        for k, j in enumerate(order):
            (dx, dy), (px, py) = sim.get_agent_orca_line(0, k)
            theirs.append((px, py, dx, dy))
            ours = orca_line(*sensed[j, :2], *(sensed[0, 2:] - sensed[j, 2:]), *sensed[0, 2:], combined, 1 / tau,
                             1 / dt)
            worst_line = max(worst_line, np.abs(np.subtract(ours, theirs[-1])).max())
        near = np.empty((64, 6))
        m, _ = gather(0, 0.0, 0.0, reach, sensed, no_grid(n), near)
        v = avoid(0.0, 0.0, 0.0, *sensed[0, 2:], *pref, near, m, np.zeros(n), np.ones(n, bool), no_obstacles(),
                  c)
        v_rvo = sim.get_agent_velocity(0).to_tuple()
        worst_v = max(worst_v, math.hypot(v[0] - v_rvo[0], v[1] - v_rvo[1]))
        # A velocity on the forbidden side of one of the lines: the 3-D program chose it.
        relaxed += any(dx * (v_rvo[1] - py) - dy * (v_rvo[0] - px) < -1e-4 for px, py, dx, dy in theirs)
    assert worst_line < 1e-4
    assert worst_v < 2e-3
    assert relaxed >= 20, "the cases should include infeasible ones"


# ---- control barrier functions -----------------------------------------------------------------------------

@pytest.mark.slow
def test_barrier_qp_is_the_convex_solvers_optimum():
    """min |v - v_des|^2 subject to n_k . v >= b_k and |v| <= v_max, against cvxpy (Clarabel) on random
    QPs; when they are infeasible, against the problem with every b_k > 0 dropped to 0."""
    rng = np.random.default_rng(3)
    checked = {True: 0, False: 0}
    for _ in range(200):
        k = int(rng.integers(1, 7))
        angle = rng.uniform(-math.pi, math.pi, k)
        normals = np.column_stack([np.cos(angle), np.sin(angle)])
        b = rng.uniform(-1.0, 0.6, k)
        v_des = rng.uniform(-1.5, 1.5, 2)
        v_max = float(rng.uniform(0.5, 1.5))
        lines = np.column_stack([b[:, None] * normals, normals[:, 1], -normals[:, 0]])
        ours = barrier_velocity(lines.copy(), k, v_max, *v_des)

        v = cp.Variable(2)

        def solve(bounds):
            prob = cp.Problem(cp.Minimize(cp.sum_squares(v - v_des)), [normals @ v >= bounds, cp.norm(v) <= v_max])
            prob.solve(solver=cp.CLARABEL)
            return prob.status, v.value

        status, best = solve(b)
        feasible = status == cp.OPTIMAL
        if not feasible:
            assert status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE)
            status, best = solve(np.minimum(b, 0.0))
            assert status == cp.OPTIMAL
        assert np.allclose(ours, best, atol=2e-5), (ours, best)
        checked[feasible] += 1
    assert checked[True] >= 50 and checked[False] >= 20


def test_barrier_split_adds_up_to_the_pair_condition():
    """Each robot of a pair takes half: its constraint bound plus the other's is exactly the pair's barrier
    condition 2 (p_i - p_j) . (v_i - v_j) >= -gamma h, whatever velocities they sense."""
    c = ugv_params(BASE.replace(**{"avoidance.method": "cbf", "avoidance.cbf_gamma": 1.7}))
    gamma, guard = c["cbf_gamma"], 0.55
    rng = np.random.default_rng(11)
    for _ in range(50):
        sensed = np.column_stack([rng.uniform(-1, 1, (2, 2)), rng.uniform(-1, 1, (2, 2))])
        rows = []
        for i in (0, 1):
            near = np.empty((4, 6))
            m, _ = gather(i, *sensed[i, :2], 5.0, sensed, no_grid(2), near)
            lines = np.empty((1, 4))
            assert barrier_rows(*sensed[i, 2:], near, m, np.empty((0, 3)), 0, guard, 0.3, gamma, lines) == 1
            nx, ny = -lines[0, 3], lines[0, 2]
            rows.append((np.array([nx, ny]), lines[0, 1] * lines[0, 2] - lines[0, 0] * lines[0, 3]))
        (n0, b0), (n1, b1) = rows
        rel = sensed[0, :2] - sensed[1, :2]
        d = np.hypot(*rel)
        assert np.allclose(n0, rel / d) and np.allclose(n1, -rel / d)
        # n0 . v0 >= b0 and n1 . v1 >= b1 add up to (rel / d) . (v0 - v1) >= b0 + b1.
        assert (b0 + b1) * 2 * d == pytest.approx(-gamma * (d * d - guard * guard))


# ---- obstacle geometry, steering, brake --------------------------------------------------------------------

OBSTACLES = [{"center": [0.0, 0.0], "radius": 1.0}, {"vertices": L_SHAPE},
             {"vertices": [[-6.0, -1.0], [-4.0, -1.0], [-4.0, 1.0], [-6.0, 1.0]][::-1]}]


def test_signed_distances_match_an_independent_computation():
    obstacles = packed(OBSTACLES)
    kernel_order = [OBSTACLES[0], OBSTACLES[1], OBSTACLES[2]]  # circles first, then polygons
    rng = np.random.default_rng(2)
    points = rng.uniform(-8, 9, (300, 2))
    for k, o in enumerate(kernel_order):
        ours = np.array([obstacle_nearest(k, x, y, obstacles)[2] for x, y in points])
        assert np.allclose(ours, distance_to_boundary(points, o), atol=1e-6)


@pytest.mark.slow
def test_pieces_are_the_local_minima_of_the_distance():
    obstacles = packed([{"vertices": L_SHAPE}])
    out = np.empty((max_pieces(obstacles), 3))

    def pieces(x, y):
        p = near_pieces(x, y, 10.0, obstacles, out)
        return sorted((round(a, 9), round(b, 9), round(d, 9)) for a, b, d in out[:p])

    # In the concave corner: both walls. In front of a side: that side. Off a convex corner: the corner once.
    assert pieces(5.0, 4.5) == [(0.0, 1.0, 0.5), (1.0, 0.0, 1.0)]
    assert pieces(5.0, 2.0) == [(0.0, -1.0, 1.0)]
    assert pieces(8.0, 2.0) == [(round(1 / math.sqrt(2), 9), round(-1 / math.sqrt(2), 9), round(math.sqrt(2), 9))]
    # The nearest piece is the nearest point of the boundary.
    rng = np.random.default_rng(4)
    for x, y in rng.uniform(-2, 12, (100, 2)):
        d = distance_to_boundary([[x, y]], {"vertices": L_SHAPE})[0]
        if d > 0:
            assert min(t[2] for t in pieces(x, y)) == pytest.approx(d, abs=1e-6)


def test_steering_slides_along_the_boundary_to_the_right_when_head_on():
    wall = np.array([[0.0, 1.0, 1.0]])  # the boundary 1 m below the UGV, normal +y
    standoff, horizon = 0.3, 1.0
    assert steer_around(0.0, -1.0, 0.0, 0.0, horizon, standoff, wall, 1) == pytest.approx((-1.0, 0.0))  # right
    assert steer_around(0.0, -1.0, 0.5, 0.0, horizon, standoff, wall, 1) == pytest.approx((1.0, 0.0))  # moving +x
    assert steer_around(-0.6, -0.8, 0.0, 0.0, horizon, standoff, wall, 1) == pytest.approx((-1.0, 0.0))  # leans -x
    assert steer_around(0.3, 0.4, 0.0, 0.0, horizon, standoff, wall, 1) == (0.3, 0.4)  # leaving
    assert steer_around(0.0, -0.5, 0.0, 0.0, horizon, standoff, wall, 1) == (0.0, -0.5)  # stops short in time
    # A concave corner, walls below and to the left: only the tangents leading out are candidates.
    corner = np.array([[0.0, 1.0, 0.6], [1.0, 0.0, 0.6]])
    vx, vy = steer_around(-0.6, -0.8, 0.0, 0.0, horizon, standoff, corner, 2)
    assert (vx, vy) in [pytest.approx((1.0, 0.0)), pytest.approx((0.0, 1.0))]


@pytest.mark.parametrize("method", ["region", "region-nearest", "orca", "cbf"])
def test_a_ugv_squeezed_between_a_failed_ugv_and_an_obstacle_steers_out(method):
    """The pocket of a faults-soak case (seed 2689): a UGV at rest, 0.51 m from a failed UGV 33 degrees off
    its way and at the standoff of an obstacle behind it on its right, whose gap is too narrow to pass. While
    the failed UGV is only a neighbour, the constraints of both meet and ORCA, the barrier QP and the paper's
    region rule stop it there for ever. Once it fell silent it counts as an obstacle too (avoid): every method
    drives round it along its tangent, at the speed asked, approaching neither."""
    c = ugv_params(BASE.replace(**{"avoidance.method": method}))
    failed, centre = np.array([-0.18, 0.477]), np.array([0.95, -0.69])
    obstacles = np.array([[*centre, 0.865]]), np.zeros((0, 4)), np.zeros((0, 2), dtype=np.int64)
    near = np.empty((8, 6))
    m, _ = gather(0, 0.0, 0.0, c["sense_radius"], np.array([[0.0, 0, 0, 0], [*failed, 0, 0]]), no_grid(2), near)
    way = 0.5 * np.array([math.cos(math.radians(77.8)), math.sin(math.radians(77.8))])
    sent = np.zeros(2)  # both heard once
    v_heard = np.array(avoid(0.0, 0.0, 0.63, 0.0, 0.0, *way, near, m, sent, np.ones(2, bool), obstacles, c))
    v = np.array(avoid(0.0, 0.0, 0.63, 0.0, 0.0, *way, near, m, sent, np.array([True, False]), obstacles, c))
    if method != "region-nearest":
        assert np.hypot(*v_heard) < 0.02
    assert np.hypot(*v) == pytest.approx(0.5, rel=0.1)
    assert v @ failed < 1e-9 and v @ centre < 0.0


def test_obstacle_brake_keeps_every_step_out_of_the_standoff():
    """Random poses near the obstacles and random commands: after the brake, the exact unicycle step ends no
    closer to any obstacle than min(now, standoff); and it only brakes such steps."""
    obstacles = packed(OBSTACLES)
    standoff, dt = 0.3, 0.01
    rng = np.random.default_rng(8)
    boxes = [((-1.5, -1.5), (1.5, 1.5)), ((2.5, 2.5), (7.5, 7.5)), ((-6.5, -1.5), (-3.5, 1.5))]  # kernel order
    braked = 0
    for _ in range(3000):
        k = int(rng.integers(3))
        x, y = rng.uniform(*boxes[k])
        d0 = obstacle_nearest(k, x, y, obstacles)[2]
        if not 0.0 < d0 < standoff + 0.05:
            continue
        psi, u1, u2 = rng.uniform(-math.pi, math.pi), rng.uniform(-1, 1), rng.uniform(-1.05, 1.05)
        u = obstacle_brake(x, y, psi, u1, u2, dt, obstacles, standoff)
        nx, ny, _ = unicycle_step(x, y, psi, u, u2, dt)
        free = min(obstacle_nearest(j, nx, ny, obstacles)[2] - min(obstacle_nearest(j, x, y, obstacles)[2], standoff)
                   for j in range(3))
        assert free >= -1e-12
        if u == 0.0:
            braked += 1
            tx, ty, _ = unicycle_step(x, y, psi, u1, u2, dt)
            assert any(obstacle_nearest(j, tx, ty, obstacles)[2] < min(obstacle_nearest(j, x, y, obstacles)[2],
                                                                        standoff) for j in range(3))
    assert braked > 50


# ---- missions around obstacles ---------------------------------------------------------------------------

BLOCKED = {
    "name": "blocked", "duration": 90.0,
    "target": {"position": [0.0, 0.0]},
    "formation": {"d_targ": 2.5},
    "ugv": {"poses": [[-12.0, 0.0, 0.0], [0.0, -12.0, math.pi / 2], [9.0, 9.0, -3 * math.pi / 4]]},
    "uav": {"position": [-12.0, -9.0, 3.0]},
    "log": {"ugv_rate_hz": 100.0, "uav_rate_hz": 10.0},
    # Each straight path to the target runs head-on into one: a circle, a square, an L's concave corner.
    "obstacles": [{"center": [-6.0, 0.0], "radius": 1.5},
                  {"vertices": [[-1.5, -8.5], [1.5, -8.5], [1.5, -5.5], [-1.5, -5.5]]},
                  {"vertices": L_SHAPE}],
}


@pytest.mark.parametrize("method", ["region", "region-nearest", "orca", "cbf"])
def test_ugvs_drive_around_obstacles_into_formation_and_never_touch_one(method):
    d = dict(BLOCKED, avoidance={"method": method})
    sc = scenario_from_dict(d)
    for pose, o in zip(sc.ugv.poses, d["obstacles"]):
        line = np.linspace(pose[:2], [0.0, 0.0], 400)
        assert distance_to_boundary(line, o).min() < 0, "the straight path must cross the obstacle"
    r = simulate(sc)
    s = summary(r)
    assert r.status == Status.DONE, (method, s["status"])
    assert s["collisions"] == 0 and s["max_distance_error_pct"] <= 0.5 and s["max_neighbour_error_pct"] <= 1.0
    # Every step is logged: the clearance over the whole trajectory, computed independently.
    assert np.allclose(np.diff(r.ugv_t[:-1]), sc.sim.ugv_dt)
    xy = r.ugv_pose[:, :, :2].reshape(-1, 2)
    clearance = min(distance_to_boundary(xy, o).min() for o in d["obstacles"]) - sc.ugv.radius
    start = min(distance_to_boundary(np.array(sc.ugv.poses)[:, :2], o).min() for o in d["obstacles"])
    assert clearance >= min(start - sc.ugv.radius, sc.avoidance.safety_margin) - 1e-6
    assert clearance > 0.0
    assert r.min_obstacle_clearance == pytest.approx(clearance, abs=1e-6)


def test_without_avoidance_only_the_brake_acts_and_holds_the_ugv_out():
    d = dict(BLOCKED, avoidance={"method": "none"}, duration=30.0)
    r = simulate(scenario_from_dict(d))
    assert r.status == Status.TIMEOUT
    # Head-on, each UGV stops within one step of travel outside the safety margin.
    assert 0.1 - 1e-9 <= r.min_obstacle_clearance < 0.1 + r.scenario.ugv.v_max * r.scenario.sim.ugv_dt


@pytest.mark.slow
@pytest.mark.parametrize("method", ["orca", "cbf"])
def test_velocity_strategies_give_the_same_answers_on_any_threads_and_index(method):
    from airground.swarm import swarm_scenario

    sc = swarm_scenario(70, seed=4).replace(duration=25.0, **{"log.ugv_rate_hz": 10.0, "avoidance.method": method})
    runs = [simulate(sc.replace(**{"sim.neighbour_search": search, "sim.parallel": par}))
            for search, par in (("grid", "on"), ("scan", "off"))]
    for name in ("ugv_pose", "ugv_u", "ugv_phase"):
        assert np.array_equal(getattr(runs[0], name), getattr(runs[1], name)), name
    assert runs[0].min_separation == runs[1].min_separation > 2 * sc.ugv.radius


@pytest.mark.slow
def test_builtin_obstacle_scenario_ends_in_formation_and_saves_its_clearance(tmp_path, paper3):
    sc = load_scenario("obstacles")
    assert len(sc.obstacles) == 3 and sc.formation.spacing == "even"
    assert any(len(o.vertices) == 6 for o in sc.obstacles)  # the non-convex one
    r = simulate(sc)
    s = summary(r)
    assert s["status"] == "done" and s["collisions"] == 0
    assert 0.0 < s["min_obstacle_clearance"] <= np.min(
        [o.distance(r.ugv_pose[:, :, :2].reshape(-1, 2)).min() for o in sc.obstacles]) - sc.ugv.radius + 1e-9
    out = save_result(r, tmp_path / "run")
    assert summary(load_result(out)) == s
    assert load_result(out).scenario.obstacles == sc.obstacles
    rule = {x.name: x for x in check_run(out).rules}["obstacles"]
    assert rule.passed and f"{s['min_obstacle_clearance']:.3f} m" in rule.detail
    # The trajectory plot and the animation draw every obstacle.
    from airground.report.animation import _Scene
    from airground.report.figures import plot_trajectories_xy

    assert len(plot_trajectories_xy(r).axes[0].patches) == len(sc.obstacles)
    assert len(_Scene(r, dpi=30).ax.patches) == len(sc.obstacles)
    assert paper3.min_obstacle_clearance is None and summary(paper3)["min_obstacle_clearance"] is None


# ---- scenario keys ------------------------------------------------------------------------------------------

def _with(**changes):
    d = load_scenario("obstacles").to_dict()
    d.update(changes)
    return d


def test_obstacles_round_trip_through_dict_and_toml():
    sc = load_scenario("obstacles")
    assert scenario_from_dict(sc.to_dict(), sc.source) == sc
    import tomllib

    assert scenario_from_dict(tomllib.loads(tomli_w.dumps(sc.to_dict())), sc.source) == sc
    assert "obstacles" not in BASE.to_dict()


@pytest.mark.parametrize("obstacles,words", [
    ([{"center": [5.0, 5.0], "radius": -1.0}], ["obstacles[0].radius", "-1.0", "> 0"]),
    ([{"center": [5.0, 5.0]}], ["missing key obstacles[0].radius"]),
    ([{"center": [5.0, 5.0], "radius": 1.0, "vertices": L_SHAPE}], ["obstacles[0]", "not both"]),
    ([{"vertices": [[5.0, 5.0], [6.0, 5.0]]}], ["obstacles[0].vertices", "at least 3"]),
    ([{"vertices": [[5.0, 5.0], [9.0, 8.0], [9.0, 5.0], [5.0, 6.0]]}], ["obstacles[0].vertices", "sides 0 and 2"]),
    ([{"vertices": [[5.0, 5.0], [6.0, 5.0], [7.0, 5.0]]}], ["obstacles[0].vertices", "enclose an area"]),
    ([{"centre": [5.0, 5.0], "radius": 1.0}], ["unknown key obstacles[0].centre", "center, radius, vertices"]),
    ([{"center": [5.0, 5.0], "radius": 1.0}, 3], ["obstacles[1] = 3", "table"]),
    ({"center": [5.0, 5.0]}, ["obstacles", "a list"]),
    ([{"center": [-10.0, -7.5], "radius": 0.4}], ["ugv.poses[0]", "UGV 1 starts 0.1 m from", "obstacles[0]"]),
    ([{"center": [-10.0, -7.5], "radius": 1.0}], ["ugv.poses[0]", "UGV 1 starts inside", "obstacles[0]"]),
    ([{"center": [2.0, 2.0], "radius": 0.5}], ["obstacles[0].center", "formation circle", "2.5 +- 0.3"]),
    ([{"vertices": [[-1.0, -1.0], [1.0, -1.0], [0.0, 2.9]]}], ["obstacles[0].vertices", "formation circle"]),
])
def test_bad_obstacles_are_one_sentence_naming_the_key(obstacles, words):
    with pytest.raises(ScenarioError) as e:
        scenario_from_dict(_with(obstacles=obstacles), "obstacles.toml")
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("obstacles.toml: ") and msg.endswith(".")
    for w in words:
        assert w in msg, (w, msg)


def test_a_small_obstacle_at_the_target_inside_the_circle_is_allowed():
    sc = scenario_from_dict(_with(obstacles=[{"center": [0.0, 0.0], "radius": 1.5}]))
    assert sc.obstacles[0].radius == 1.5


@pytest.mark.slow
def test_safety_margin_must_exceed_a_step_with_obstacles(tmp_path):
    d = _with(avoidance={"safety_margin": 0.005})
    with pytest.raises(ScenarioError, match="avoidance.safety_margin = 0.005 .* one step of travel"):
        scenario_from_dict(d, "x.toml")
    path = tmp_path / "bad.toml"
    path.write_text(tomli_w.dumps(d))
    p = subprocess.run([sys.executable, "-m", "airground.cli", "run", str(path), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert p.stderr.strip().count("\n") == 0 and "avoidance.safety_margin" in p.stderr


@pytest.mark.parametrize("margin, allowed", [(0.1, False), (0.15, True)])
def test_safety_margin_must_exceed_a_step_without_obstacles_too(margin, allowed):
    """Two UGVs closing in on each other may each take one step past where the other stood as the step began
    (the brake acts on that): at 10 Hz and 1 m/s, 0.1 m, the default margin's whole width."""
    sc = load_scenario("paper-3")
    assert not sc.obstacles and sc.ugv.v_max * 0.1 == pytest.approx(0.1)
    keys = {"sim.ugv_dt": 0.1, "log.ugv_rate_hz": 10.0, "log.uav_rate_hz": 10.0, "avoidance.safety_margin": margin}
    if allowed:
        assert sc.replace(**keys).avoidance.safety_margin == margin
    else:
        with pytest.raises(ScenarioError, match=r"avoidance.safety_margin = 0.1 is not allowed; it must exceed one "
                                                r"step of travel, ugv.v_max sim.ugv_dt = 0.1 m, so that"):
            sc.replace(**keys)


def test_the_comparison_table_of_docs_avoidance_md_is_current():
    """docs/avoidance.md's comparison is what tools/compare_avoidance.py makes now (every method on the same
    scenarios, deterministic), so that a change of a law that moves its numbers shows here."""
    compare_avoidance = repo_module("tools", "compare_avoidance")
    page = compare_avoidance.PAGE.read_text()
    assert compare_avoidance.render(page, compare_avoidance.table()) == page, "run: python tools/compare_avoidance.py"
