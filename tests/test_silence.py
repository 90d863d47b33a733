"""Lost messages that make UGVs count working ones gone (network.silence, scenario.cautions): the rate the
model predicts is the rate the engine shows, a scenario where it is high is warned about, and the timeout the
warning advises lets the formation finish."""

import html
import json
import math

import numpy as np
import pytest

from airground import simulate
from airground.cli import main
from airground.network.silence import false_gone_rate, timeout_for
from airground.scenario import builtin_names, cautions, load_scenario
from airground.sim.engine import init, step
from helpers import random_scenario


def _onsets(sc, seeds):
    """How many times, over the run after the first timeout, a UGV's team count fell (mem.team: one UGV
    counted gone at that step per unit of the fall), and over how many receiver steps."""
    n = sc.n_ugv
    onsets = steps = 0
    for seed in seeds:
        state = init(sc, seed=seed)
        before = None
        while step(state, 1).label == "running":
            if state.t > sc.network.ugv_timeout_s + 0.5:
                missing = n - state.mem["team"]
                if before is not None:
                    onsets += int(np.maximum(missing - before, 0).sum())
                    steps += n
                before = missing
    return onsets, steps


@pytest.mark.parametrize("dt, timeout, loss, jitter", [(0.1, 1.0, 0.5, 0.1), (0.05, 0.5, 0.4, 0.15)])
def test_the_engine_counts_working_ugvs_gone_at_the_rate_the_model_predicts(dt, timeout, loss, jitter):
    # Five UGVs that never reach the target (it is 60 m away), so that every one sends all along.
    sc = load_scenario("paper-5").replace(**{
        "sim.ugv_dt": dt, "log.ugv_rate_hz": 1.0, "log.uav_rate_hz": 1.0, "duration": 150.0,
        "avoidance.safety_margin": 0.15,
        "network.loss": loss, "network.jitter_s": jitter, "network.ugv_timeout_s": timeout,
        "target.position": [60.0, 0.0]})
    onsets, receiver_steps = _onsets(sc, seeds=(0, 1))
    rate = false_gone_rate(dt, timeout, sc.network.ugv_delay_s, jitter, loss)
    expected = rate * dt * (sc.n_ugv - 1) * receiver_steps
    assert expected > 50  # enough events for the comparison to mean something
    # Poisson counts: within 4 standard deviations. One step more or less in the window doubles or halves it.
    assert abs(onsets - expected) < 4 * math.sqrt(expected), (onsets, expected)


def test_the_rate_follows_the_window_of_messages():
    # 1 s at 10 Hz, delay 0.1 s and no jitter: the message of age 0 is on its way, 1 .. 10 must all be lost
    # (and the one of age 10 a step before had arrived).
    assert false_gone_rate(0.1, 1.0, 0.1, 0.0, 0.5) == pytest.approx(0.5 * 0.5**10 / 0.1)
    # A jitter of 0.1 s holds back the message of age 1 as well: one message fewer to lose.
    assert false_gone_rate(0.1, 1.0, 0.1, 0.1, 0.5) == pytest.approx(0.5 * 0.5**9 / 0.1)
    # Without loss or jitter a working UGV is always heard in time.
    assert false_gone_rate(0.1, 1.0, 0.1, 0.0, 0.0) == 0.0
    # A hundred messages in the window at 100 Hz: nothing at a loss of 0.6.
    assert false_gone_rate(0.01, 1.0, 0.1, 0.2, 0.6) * 40 * 39 * 600 < 1e-9


def _lossy_at_10_hz(timeout=1.0):
    return random_scenario(20, 1).replace(**{
        "sim.ugv_dt": 0.1, "log.ugv_rate_hz": 1.0, "log.uav_rate_hz": 1.0, "duration": 120.0,
        "avoidance.safety_margin": 0.15,
        "network.loss": 0.55, "network.jitter_s": 0.13, "network.ugv_timeout_s": timeout})


def test_a_timeout_too_short_for_the_loss_is_warned_about_and_the_advised_one_finishes():
    sc = _lossy_at_10_hz()
    (text,) = cautions(sc)
    assert "network.ugv_timeout_s = 1 s" in text and "network.loss = 0.55" in text
    advised = timeout_for(0.1, sc.network.ugv_delay_s, 0.13, 0.55, 20 * 19, 120.0)
    assert f"{advised:g} s or more" in text
    assert simulate(sc).status.label == "timeout"  # the team counts never agree for long enough
    fixed = sc.replace(**{"network.ugv_timeout_s": advised})
    assert cautions(fixed) == []
    assert cautions(sc.replace(**{"network.ugv_timeout_s": round(advised - 0.1, 9)}))  # the least that is enough
    r = simulate(fixed)
    assert r.status.label == "done" and r.t_formation < 40.0


def test_no_built_in_scenario_is_warned_about():
    assert [name for name in builtin_names() if cautions(load_scenario(name))] == []


def test_the_command_line_prints_the_warning_before_the_run(tmp_path, capsys):
    import tomli_w

    path = tmp_path / "lossy.toml"
    path.write_text(tomli_w.dumps(_lossy_at_10_hz().replace(**{"duration": 5.0}).to_dict()))
    main(["run", str(path), "--out", str(tmp_path / "out"), "--no-figures", "--quiet"])
    err = capsys.readouterr().err
    assert err.startswith(f"airground: warning: {path}: network.ugv_timeout_s = 1 s")
    # summary.json keeps the warning (without the file's name, which another checkout may not share)
    (kept,) = json.loads((tmp_path / "out" / "summary.json").read_text())["cautions"]
    assert err.splitlines()[0] == f"airground: warning: {path}: {kept}"
    main(["report", str(tmp_path / "out")])
    assert f"Warning: {html.escape(kept)}" in (tmp_path / "out" / "index.html").read_text()


def test_a_sweep_warns_once_for_its_runs_with_the_first_one(tmp_path, capsys, monkeypatch):
    import airground.sweep

    def stop(*args, **kwargs):  # the warning comes before any run: none is needed here
        raise KeyboardInterrupt

    monkeypatch.setattr(airground.sweep, "run_sweep", stop)
    path = tmp_path / "lossy.toml"
    path.write_text('base = "paper-3"\nseeds = 1\n[set]\n"sim.ugv_dt" = 0.1\n"log.uav_rate_hz" = 10.0\n'
                    '"log.ugv_rate_hz" = 10.0\n"avoidance.safety_margin" = 0.15\n'
                    '"network.loss" = 0.8\n[axes]\n"network.ugv_timeout_s" = [1.0, 5.0]\n')
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 130
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("airground: warning: 1 of the sweep's 2 runs, the first with "
                           "{'network.ugv_timeout_s': 1.0}: ") and "network.loss = 0.8" in line


@pytest.mark.parametrize("command", [["launch"], ["node", "world"]])
def test_a_deployed_run_warns_before_anything_starts(tmp_path, command):
    """airground launch and the world node print the warning first (before the results folder is checked and
    any node starts); the world node in a process of its own, as it ends with os._exit."""
    import subprocess
    import sys

    import tomli_w

    path = tmp_path / "lossy.toml"
    path.write_text(tomli_w.dumps(_lossy_at_10_hz().to_dict()))
    taken = tmp_path / "taken"
    taken.write_text("a file of the user's\n")  # not a results folder: refused, so nothing runs
    proc = subprocess.run([sys.executable, "-m", "airground.cli", *command, str(path), "--out", str(taken)],
                          capture_output=True, text=True, timeout=120)
    first, *rest = proc.stderr.splitlines()
    assert first.startswith(f"airground: warning: {path}: network.ugv_timeout_s = 1 s")
    assert proc.returncode != 0 and rest and str(taken) in rest[-1]
    assert taken.read_text() == "a file of the user's\n"
