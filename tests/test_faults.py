"""Faults during a run: divergence, interruption; results are never silently overwritten."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import tomli_w

from airground import Status, load_scenario, simulate
from airground.sim import engine
from airground.sim.io import load_result, save_result


def test_nan_in_a_state_stops_the_run_as_diverged_naming_the_vehicle(monkeypatch, tmp_path):
    state = engine.init(load_scenario("paper-3"))
    state.world.pose[1, 2] = np.nan
    while engine.step(state, 100) == Status.RUNNING:
        pass
    r = engine.result(state)
    assert r.status == Status.DIVERGED and r.diverged_vehicle == "R2"
    assert r.t_end == pytest.approx(0.01)
    out = save_result(r, tmp_path / "run")
    s = json.loads((out / "summary.json").read_text())  # strict JSON: NaN became null
    assert s["status"] == "diverged" and s["diverged_vehicle"] == "R2" and s["t_end"] == pytest.approx(0.01)
    assert load_result(out).ugv_t[-1] == pytest.approx(0.01)


@pytest.mark.slow
def test_ctrl_c_leaves_a_valid_partial_result(tmp_path):
    out = tmp_path / "run"
    slow = tmp_path / "slow.toml"
    # A run of about half a minute: the UAV at 10 us, and a parking test nobody can pass.
    sc = load_scenario("paper-3").replace(**{"sim.uav_dt": 1e-5, "parking.paper_rule": "neighbours",
                                             "parking.neigh_tol": 1e-9, "name": "slow"})
    slow.write_text(tomli_w.dumps(sc.to_dict()))
    simulate(sc.replace(duration=0.01))  # compiled kernels in the cache before the clock starts
    p = subprocess.Popen([sys.executable, "-m", "airground.cli", "run", str(slow), "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(5.0)
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=120)
    assert "Traceback" not in stderr
    assert p.returncode == 130
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted" and 0 < s["t_end"] < sc.duration
    r = load_result(out)
    assert r.status == Status.INTERRUPTED and r.ugv_t[-1] == pytest.approx(s["t_end"])
    assert not [f for f in os.listdir(out) if f.endswith(".tmp")]


def test_existing_results_are_kept_unless_forced(paper3, tmp_path):
    out = save_result(paper3, tmp_path / "run")
    (out / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="--force"):
        save_result(paper3, out)
    save_result(paper3, out, force=True)
    assert (out / "notes.txt").read_text() == "mine"
