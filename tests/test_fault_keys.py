"""The scenario keys of faults, failures and a moving target: bad values are one sentence; they round-trip."""

import subprocess
import sys

import pytest

from airground import load_scenario
from airground.scenario import ScenarioError, scenario_from_dict


@pytest.mark.parametrize("change,words", [
    ({"target.velocity": [1.0, 0.0], "target.waypoints": [[1.0, 1.0, 1.0]]}, ["target.waypoints", "not both"]),
    ({"target.waypoints": [[5.0, 1.0, 1.0], [4.0, 2.0, 2.0]]}, ["target.waypoints[1]", "increase"]),
    ({"network.outages": [[3.0, 1.0]]}, ["network.outages[0]", "t0 < t1"]),
    ({"network.loss": 1.0}, ["network.loss", "< 1"]),
    ({"network.ugv_timeout_s": 0.2, "network.jitter_s": 0.2}, ["network.ugv_timeout_s", "exceed"]),
    ({"failures": [{"ugv": "R9", "at": 1.0}]}, ["failures[0].ugv", "R1 .. R3"]),
    ({"failures": [{"ugv": "R1", "at": 1.0}, {"ugv": "R1", "at": 2.0}]}, ["failures[1].ugv", "once"]),
    ({"failures": [{"ugv": "R1", "at": 1.0}, {"ugv": "R2", "at": 1.0}, {"ugv": "R3", "at": 1.0}]},
     ["failures", "survive"]),
    ({"failures": [{"ugv": "R1"}]}, ["failures[0].at", "missing"]),
    ({"failures": [{"ugv": "R1", "at": 1.0, "why": "x"}]}, ["failures[0].why"]),
    ({"sim.ugv_dt": 0.05, "sim.uav_dt": 0.005, "log.uav_rate_hz": 20.0, "network.ugv_delay_s": 0.11,
      "network.ugv_timeout_s": 0.14},
     ["network.ugv_timeout_s", "rounded up", "0.15"]),
    ({"tracking.dock_gain": 0.0}, ["tracking.dock_gain"]),
    ({"seed": 2**63}, ["seed", "2^63 - 1"]),
    ({"target.waypoints": [[10.0, 5.0, 5.0]], "obstacles": [{"center": [5.0, 7.0], "radius": 0.5}]},
     ["obstacles[0].center", "last way-point"]),
])
def test_bad_fault_keys_are_one_sentence(change, words):
    with pytest.raises(ScenarioError) as e:
        load_scenario("paper-3").replace(**change)
    msg = str(e.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


@pytest.mark.slow
def test_a_seed_beyond_64_bits_is_one_sentence_from_the_cli(tmp_path):
    p = subprocess.run([sys.executable, "-m", "airground.cli", "run", "paper-3", "--seed", str(2**63),
                        "--out", str(tmp_path / "o"), "--no-figures"], capture_output=True, text=True)
    assert p.returncode == 2 and "Traceback" not in p.stderr and "--seed" in p.stderr
    assert p.stderr.strip().count("\n") == 0


def test_fault_keys_round_trip():
    sc = load_scenario("failure").replace(**{"network.outages": [[1.0, 2.0]], "network.ugv_range": 9.0,
                                              "target.waypoints": [[3.0, 1.0, 1.0]]})
    assert scenario_from_dict(sc.to_dict(), sc.source) == sc
