"""Exact even spacing (formation.spacing = "even"): every team size from 3 to 50, and against the paper's law."""


import pytest

from airground import load_scenario, simulate
from airground.metrics import summary
from helpers import final_formation, random_scenario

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


# Time to DONE over t_bound (metrics.t_bound) as measured when the docking law came in (issue 16), with a
# margin: the exponential approach, PARK and ORIENT turning in place took 2.6 t_bound on paper-3 and paper-5.
DOCKED_RATIO = {"paper-3": 1.95, "paper-5": 1.9, "lossy-links": 2.45, "failure": 1.85}


@pytest.mark.parametrize("name", sorted(DOCKED_RATIO))
def test_even_law_docks_soon_after_the_information_arrives(name):
    r = simulate(load_scenario(name).replace(**{"formation.spacing": "even"}))
    s = summary(r)
    assert s["status"] == "done" and r.collisions == 0
    assert s["t_done_over_t_bound"] <= DOCKED_RATIO[name], s["t_done_over_t_bound"]
    assert s["max_neighbour_error_pct"] <= 0.1 and s["max_heading_error_deg"] <= 0.5
    assert max(abs(d["actual"] - d["desired"]) for d in s["distance_to_target"]) <= 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("k", range(0, 48, 6))
def test_random_teams_dock_within_the_measured_ratio(k):
    """Random teams of 3 to 50 (tools/even_speed.py's teams): done, exact, and within 4.5 t_bound (the worst of
    100 teams was 4.04 when the docking law came in, 5.16 before; the issue's goal, 1.5, is not reached)."""
    sys_path_tools = __import__("pathlib").Path(__file__).resolve().parents[1] / "tools"
    import sys

    sys.path.insert(0, str(sys_path_tools))
    from even_speed import team

    r = simulate(team(k))
    s = summary(r)
    assert s["status"] == "done" and r.collisions == 0
    assert s["t_done_over_t_bound"] <= 4.5, s["t_done_over_t_bound"]
    neighbour, radius, heading = final_formation(r)
    assert neighbour <= 0.1 and radius <= 1e-3 and heading <= 0.5
