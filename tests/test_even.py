"""Exact even spacing (formation.spacing = "even"): every team size from 3 to 50, and against the paper's law."""


from pathlib import Path

import numpy as np
import pytest

from airground import load_scenario, simulate
from airground.metrics import summary
from helpers import final_formation, random_scenario, repo_module

QUICK = (3, 5, 12, 50)  # the other sizes run with the slow tests


@pytest.mark.parametrize("n", [n if n in QUICK else pytest.param(n, marks=pytest.mark.slow) for n in range(3, 51)])
def test_even_spacing_is_exact_for_every_team_size_from_3_to_50(n):
    sc = random_scenario(n, 100 + n).replace(**{"log.ugv_rate_hz": 1.0, "log.uav_rate_hz": 1.0})
    r = simulate(sc)
    assert r.status.label == "done" and r.collisions == 0 and r.min_separation > 2 * sc.ugv.radius
    neighbour, radius, heading = final_formation(r)
    assert neighbour <= 0.1 and radius <= 1e-3 and heading <= 0.5, (neighbour, radius, heading)


@pytest.mark.parametrize("name", ["paper-3", "paper-5"])
def test_even_spacing_reaches_formation_no_later_than_the_papers_law(name, paper3, paper5):
    paper = {"paper-3": paper3, "paper-5": paper5}[name]
    even = simulate(load_scenario(name).replace(**{"formation.spacing": "even"}))
    assert even.status.label == "done" and even.t_formation <= paper.t_formation
    assert summary(even)["max_neighbour_error_pct"] <= 0.1


def _independent_t_bound(sc, r):
    """t_bound of issue 16 computed here from the scenario and the UAV's on-target time."""
    import math

    tx, ty = sc.target.position
    reach = max(math.hypot(p[0] - tx, p[1] - ty) for p in sc.ugv.poses) - sc.formation.d_targ
    failures = [f.at + sc.network.ugv_timeout_s for f in sc.failures]
    return max([r.t_on_target + sc.network.uav_delay_s, reach / sc.ugv.v_max] + failures)


@pytest.mark.parametrize("name", ["paper-5", "failure"])
def test_summary_reports_t_bound_and_the_ratio(name):
    sc = load_scenario(name).replace(**{"formation.spacing": "even"})
    r = simulate(sc)
    s = summary(r)
    assert s["t_bound"] == pytest.approx(_independent_t_bound(sc, r), abs=1e-12)
    assert s["t_done_over_t_bound"] == pytest.approx(r.t_formation / s["t_bound"])
    if sc.failures:
        assert s["t_bound"] == pytest.approx(20.0 + sc.network.ugv_timeout_s)  # the failure is the last news


def test_sweeps_label_the_t_bound_columns():
    from airground.sweep import COLUMNS

    assert "t_bound" in COLUMNS and "t_done_over_t_bound" in COLUMNS


# Time to DONE over t_bound (metrics.t_bound), as measured since the broadcast carries the target (issue 16),
# with a margin: 1.17, 1.34, 1.19 and 1.62 (1.86, 1.79, 2.32 and 1.75 while the UGVs spaced around the UAV's
# ground projection during its flight; 2.6 on paper-3 and paper-5 before the docking law).
DOCKED_RATIO = {"paper-3": 1.25, "paper-5": 1.45, "lossy-links": 1.3, "failure": 1.75}


def test_even_law_spaces_on_the_final_circle_while_the_uav_flies():
    """paper-5's UGVs start 7.1 to 12.8 m from the target and the UAV comes on target at 13.4 s: by then they
    stand on the circle around the target (the broadcast reports it), not around the UAV's ground projection,
    which was 7.3 m short of it for the farthest UGV when they followed that."""
    r = simulate(load_scenario("paper-5").replace(**{"formation.spacing": "even"}))
    k = int(np.searchsorted(r.ugv_t, r.t_on_target))
    p = r.ugv_pose[k, :, :2]
    off = np.abs(np.hypot(p[:, 0], p[:, 1]) - r.scenario.formation.d_targ)
    assert r.t_on_target > 13.0 and off.max() < 0.2, off


@pytest.mark.parametrize("name", sorted(DOCKED_RATIO))
def test_even_law_docks_soon_after_the_information_arrives(name):
    r = simulate(load_scenario(name).replace(**{"formation.spacing": "even"}))
    s = summary(r)
    assert s["status"] == "done" and r.collisions == 0
    assert s["t_done_over_t_bound"] <= DOCKED_RATIO[name], s["t_done_over_t_bound"]
    assert s["max_neighbour_error_pct"] <= 0.1 and s["max_heading_error_deg"] <= 0.5
    assert max(abs(d["actual"] - d["desired"]) for d in s["distance_to_target"]) <= 1e-3


@pytest.mark.parametrize("name", ["paper-3", "paper-5"])
def test_even_law_docks_at_a_control_rate_of_10_hz(name):
    """sim.ugv_dt = 0.1 s, the slowest step a scenario may set (a real robot's rate): done, as exact as at
    100 Hz, as soon. Before the slot's line law was held to 0.3 of the step's inverse (ugv.control
    .LINE_STEP_FRACTION) it corrected three times its error per step, and the robots turned to and fro beside
    their slots until the run stalled, 2.9 and 3.9 degrees off. The safety margin must exceed the step's
    travel, 0.1 m at 10 Hz (scenario)."""
    sc = load_scenario(name).replace(**{"formation.spacing": "even", "sim.ugv_dt": 0.1, "log.ugv_rate_hz": 5.0,
                                        "log.uav_rate_hz": 5.0, "avoidance.safety_margin": 0.15})
    s = summary(simulate(sc))
    assert s["status"] == "done" and s["collisions"] == 0
    assert s["t_done_over_t_bound"] <= DOCKED_RATIO[name], s["t_done_over_t_bound"]
    assert s["max_neighbour_error_pct"] <= 0.1 and s["max_heading_error_deg"] <= 0.5
    assert max(abs(d["actual"] - d["desired"]) for d in s["distance_to_target"]) <= 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("k", range(0, 48, 6))
def test_random_teams_dock_within_the_measured_ratio(k):
    """Random teams of 3 to 50 (tools/even_speed.py's teams): done, exact, and within 4.0 t_bound (the worst of
    the first 100 teams is 3.46 since the broadcast carries the target, 4.04 when the docking law came in, 5.16
    before; the issue's goal, 1.5, is not reached)."""
    r = simulate(repo_module("tools", "even_speed").team(k))
    s = summary(r)
    assert s["status"] == "done" and r.collisions == 0
    assert s["t_done_over_t_bound"] <= 4.0, s["t_done_over_t_bound"]
    neighbour, radius, heading = final_formation(r)
    assert neighbour <= 0.1 and radius <= 1e-3 and heading <= 0.5


def test_the_random_teams_tool_gives_the_same_rows_on_any_workers_and_applies_its_overrides(tmp_path, capsys,
                                                                                            monkeypatch):
    """tools/even_speed.py, the measure of the even law's speed on random teams: the rows do not depend on how
    many processes ran them, and --set's overrides reach every team's scenario."""
    tool = repo_module("tools", "even_speed")
    monkeypatch.syspath_prepend(str(Path(tool.__file__).parent))  # (its spawned workers import it)
    tool.run(2, tmp_path / "one.csv", workers=1)
    tool.run(2, tmp_path / "two.csv", workers=2)
    assert (tmp_path / "one.csv").read_bytes() == (tmp_path / "two.csv").read_bytes()
    assert "2/2 done" in capsys.readouterr().out
    assert tool.team(1, (("tracking.k_psi", 5.0),)).tracking.k_psi == 5.0 != tool.team(1).tracking.k_psi


def _team_at(starts, d_targ=2.0):
    """paper-3 with its UGVs starting at starts (x, y) around a target at the origin, on a circle of d_targ."""
    poses = [[float(x), float(y), 0.0] for x, y in starts]
    return load_scenario("paper-3").replace(**{"ugv.poses": poses, "formation.d_targ": d_targ,
                                               "formation.d_relax": d_targ + 1.0, "target.position": [0.0, 0.0],
                                               "paper": None})


def test_t_reach_is_zero_on_the_slots_and_the_longest_best_way_elsewhere():
    """metrics.t_reach_of against a search here over every assignment of 4 UGVs and 20,000 turns: the longest
    straight way to its slot of the best polygon, at v_max."""
    import itertools
    import math

    from airground.metrics import t_reach_of

    d = 2.0
    on_slots = [(d * math.cos(0.3 + k * math.pi / 2), d * math.sin(0.3 + k * math.pi / 2)) for k in range(4)]
    sc = _team_at(on_slots)
    assert t_reach_of(sc) <= 1e-4 / sc.ugv.v_max
    rng = np.random.default_rng(7)
    for _ in range(3):
        # Crowded on one side of the circle: some UGV must go round to the far side.
        a = np.linspace(-0.6, 0.6, 4) + rng.uniform(-0.05, 0.05, 4)
        r = rng.uniform(3.0, 5.0, 4)
        starts = np.c_[r * np.cos(a), r * np.sin(a)]
        sc = _team_at(starts)
        theta = np.linspace(0, math.pi / 2, 20_000, endpoint=False)[:, None] + np.arange(4) * math.pi / 2
        # dist[t, i, k]: UGV i to slot k of the polygon turned by theta[t].
        dist = np.hypot(starts[None, :, None, 0] - d * np.cos(theta)[:, None, :],
                        starts[None, :, None, 1] - d * np.sin(theta)[:, None, :])
        best = min(dist[:, range(4), list(perm)].max(axis=1).min() for perm in itertools.permutations(range(4)))
        radial = (max(r) - d) / sc.ugv.v_max
        t = t_reach_of(sc)
        assert t == pytest.approx(best / sc.ugv.v_max, abs=2e-4 / sc.ugv.v_max)
        assert t > 1.5 * radial  # t_bound's reach term does not see the way round


def test_t_reach_is_none_where_the_circle_or_the_polygon_changes():
    from airground.metrics import t_reach_of

    assert t_reach_of(load_scenario("failure")) is None
    assert t_reach_of(load_scenario("moving-target")) is None
