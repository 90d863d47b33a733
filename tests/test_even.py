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
