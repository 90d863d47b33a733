"""Property-based tests: mutated scenario files give a clean error or a clean run, and random teams keep
the invariants (limits, no NaN, no contact, formation reached)."""

import math

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from airground import ScenarioError, Status, load_scenario, simulate
from airground.cli import main
from airground.metrics import summary
from airground.scenario import scenario_from_dict
from airground.swarm import random_poses

# paper-3 with every kind of key set: lossy links, an outage, a failure, a moving target.
BASE = load_scenario("paper-3").replace(**{
    "duration": 3.0, "network.loss": 0.1, "network.jitter_s": 0.05, "network.outages": [[1.0, 2.0]],
    "failures": [{"ugv": "R2", "at": 2.0}], "target.waypoints": [[2.0, 1.0, 1.0]]}).to_dict()

BAD_VALUES = [-1.0, 0.0, math.nan, math.inf, -math.inf, 1e300, "text", True, [], [1.0], {"x": 1}, 7, -7]


def _leaves(d, prefix=()):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _leaves(v, prefix + (k,))
        else:
            yield prefix + (k,)


LEAVES = sorted(_leaves(BASE))


@st.composite
def mutated(draw):
    d = scenario_copy()
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(LEAVES))
        node = d
        for k in path[:-1]:
            node = node.setdefault(k, {})
        kind = draw(st.sampled_from(["bad", "scale", "delete", "unknown", "pose"]))
        if kind == "bad":
            node[path[-1]] = draw(st.sampled_from(BAD_VALUES))
        elif kind == "scale" and isinstance(node.get(path[-1]), float):
            node[path[-1]] = node[path[-1]] * draw(st.sampled_from([0.001, 0.5, 2.0, 10.0, -1.0]))
        elif kind == "delete":
            node.pop(path[-1], None)
        elif kind == "unknown":
            node[draw(st.sampled_from(["extra", "d_targ2", "Seed"]))] = 1.0
        else:
            poses = d["ugv"]["poses"]
            poses[draw(st.integers(0, len(poses) - 1))] = draw(st.sampled_from(
                [[0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [math.nan, 0.0, 0.0], [-10.0, -8.0, 1.0], "pose"]))
    return d


def scenario_copy():
    return {k: ({kk: (list(map(list, vv)) if kk == "poses" else vv) for kk, vv in v.items()}
                if isinstance(v, dict) else v) for k, v in BASE.items()}


@settings(max_examples=200, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(mutated())
def test_mutated_scenarios_give_a_clean_error_or_a_clean_run(d):
    try:
        sc = scenario_from_dict(d, "mutated.toml")
    except ScenarioError as e:
        msg = str(e)
        assert msg.startswith("mutated.toml") and "\n" not in msg and msg.endswith(".")
        return
    r = simulate(sc.replace(duration=min(sc.duration, 3.0)))
    assert r.status in (Status.DONE, Status.TIMEOUT, Status.DIVERGED, Status.COLLISION)
    assert summary(r)["n_ugv"] == sc.n_ugv


@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@pytest.mark.slow
@given(mutated())
def test_mutated_scenario_files_through_the_cli(tmp_path_factory, capsys, d):
    path = tmp_path_factory.mktemp("m") / "mutated.toml"
    duration = d.get("duration")
    if isinstance(duration, (int, float)) and not isinstance(duration, bool) and duration > 3.0:
        d = dict(d, duration=3.0)  # keep valid runs short; bad durations stay bad
    path.write_text(tomli_w.dumps(d))
    code = main(["run", str(path), "--out", str(path.parent / "out")])
    err = capsys.readouterr().err
    assert code in (0, 1, 2)
    if code == 2:
        assert len(err.strip().splitlines()) == 1 and str(path) in err
    assert "Traceback" not in err


@st.composite
def random_team(draw):
    n = draw(st.integers(3, 12))
    seed = draw(st.integers(0, 2**31 - 1))
    poses = random_poses(np.random.default_rng(seed), n, [-12, -10], [12, 10], 0.8, keep_out=([0, 0], 4.5))
    return n, poses.tolist()


@pytest.mark.slow
@settings(max_examples=200, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(random_team())
def test_random_teams_keep_the_invariants_and_reach_formation(team):
    n, poses = team
    sc = scenario_from_dict({
        "duration": 300.0,
        "target": {"position": [0.0, 0.0]},
        "formation": {"d_targ": max(2.0, 0.35 * n)},
        "ugv": {"poses": poses},
        "uav": {"position": [-12.0, -9.0, 3.0]},
        "log": {"ugv_rate_hz": 100.0},  # every control step
    }, f"random team of {n}")
    r = simulate(sc)
    assert np.all(np.isfinite(r.ugv_pose)) and np.all(np.isfinite(r.uav_x))
    assert np.max(np.abs(r.ugv_u[:, :, 0])) <= sc.ugv.v_max + 1e-12
    assert np.max(np.abs(r.ugv_u[:, :, 1])) <= sc.ugv.w_max + 1e-12
    assert r.min_separation > 2 * sc.ugv.radius and r.collisions == 0
    assert r.status == Status.DONE and r.t_end <= sc.duration
