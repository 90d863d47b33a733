"""The verdict of a run is the world's: done only with the true formation and after every scheduled event;
a team that stopped short of it is stalled, said as soon as it is clear."""

import pytest

from airground import Status, load_scenario, simulate
from airground.metrics import summary
from airground.sim.build import STALL_S, events_until
from helpers import final_formation, paper_sweep_team


def test_a_failure_scheduled_after_the_formation_still_happens_and_the_team_re_forms():
    sc = load_scenario("failure").replace(failures=[{"ugv": "R4", "at": 60.0}])
    assert simulate(load_scenario("failure").replace(failures=[])).t_end < 60.0  # formed before it
    r = simulate(sc)
    s = summary(r)
    assert r.status == Status.DONE and r.t_end > events_until(sc) > 60.0
    assert s["failures"][0]["failed"] and "R4" not in s["survivors"]
    alive = [i for i in range(sc.n_ugv) if i != 3]
    neighbour, radius, heading = final_formation(r, alive)
    assert neighbour <= 0.1 and radius <= 1e-3 and heading <= 0.5


def test_the_run_does_not_end_before_an_outage_is_over():
    sc = load_scenario("paper-3").replace(**{"formation.spacing": "even", "network.outages": [[50.0, 70.0]]})
    r = simulate(sc)
    assert r.status == Status.DONE and r.t_end >= 70.0 + 1.0 + 0.5


def test_a_team_at_an_equilibrium_of_the_papers_law_is_stalled_long_before_the_timeout():
    sc = paper_sweep_team(7, 7000).replace(**{"parking.paper_rule": "neighbours"})
    r = simulate(sc)
    assert r.status == Status.STALLED and r.t_end < sc.duration / 2
    assert "equilibria" in r.stall and '"even" has none' in r.stall and "in COORD" in r.stall
    assert summary(r)["stall"] == r.stall and "\n" not in r.stall


def test_ugvs_that_hear_nobody_believe_they_are_done_but_the_world_says_stalled():
    # paper-3: its UGVs reach the circle far apart. (In paper-5 two of them, each spacing as if alone, meet
    # there and the brake holds one: stalled too, motionless in COORD.)
    sc = load_scenario("paper-3").replace(**{"formation.spacing": "even", "network.ugv_range": 1e-9, "paper": None})
    r = simulate(sc)
    assert r.status == Status.STALLED
    assert r.stall.startswith("every working UGV believes it is DONE, but a neighbour distance is")
    assert final_formation(r)[0] > 10  # indeed far from even


# Runs that last longer than the stall window. failure with R2 failing at 25 s instead of 20: the built-in
# ends DONE at 27.5 s, inside the window, and this one at 32.5 s. even-50 with UGVs at 0.8 m/s: the built-in
# ends at 29.8 s, this one at 35.4 s.
@pytest.mark.parametrize("name,changes", [("paper-3", {}), ("even-50", {"ugv.v_max": 0.8}),
                                          ("failure", {"failures": [{"ugv": "R2", "at": 25.0}]}),
                                          ("moving-target", {})])
def test_built_in_runs_are_done_by_the_worlds_verdict_too(name, changes, request):
    r = request.getfixturevalue("paper3") if name == "paper-3" else simulate(load_scenario(name).replace(**changes))
    assert r.status == Status.DONE and r.stall is None
    assert STALL_S < r.t_end
