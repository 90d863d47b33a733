"""Faults during a run: divergence, interruption; results are never silently overwritten."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from airground import Status, load_scenario, simulate
from airground.sim import engine
from airground.sim.io import load_result, save_result
from helpers import slow_scenario, wait_for_cpu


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


def _slow_run(tmp_path, extra=(), **changes):
    """The CLI on helpers.slow_scenario, started once the kernels are cached; returns the process, its out
    folder and scenario."""
    out = tmp_path / "run"
    slow = tmp_path / "slow.toml"
    sc = slow_scenario(changes.pop("base", "paper-3"), **changes)
    slow.write_text(tomli_w.dumps(sc.to_dict()))
    simulate(sc.replace(duration=0.01))  # compiled kernels in the cache before the clock starts
    p = subprocess.Popen([sys.executable, "-m", "airground", "run", str(slow), "--out", str(out), *extra],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return p, out, sc


def _assert_interrupted_run(out, sc, stderr):
    assert "Traceback" not in stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted" and 0 < s["t_end"] < sc.duration
    r = load_result(out)
    assert r.status == Status.INTERRUPTED and r.ugv_t[-1] == pytest.approx(s["t_end"])
    assert not [f for f in os.listdir(out) if f.startswith(".")]
    assert not [f for f in os.listdir(out.parent) if f.startswith(".")]  # no lock, no fresh or old folder


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_or_sigterm_leaves_a_valid_partial_result(tmp_path, signum):
    p, out, sc = _slow_run(tmp_path, extra=["--no-figures"] if signum == signal.SIGTERM else [])
    wait_for_cpu(p.pid, 6.0)  # in the run's loop, past the imports and the kernels
    p.send_signal(signum)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 130, stderr
    _assert_interrupted_run(out, sc, stderr)
    assert "interrupted at t = " in stderr and "saved, the files are whole" in stderr  # the save shows progress


@pytest.mark.slow
def test_a_second_signal_while_saving_is_ignored_until_the_files_are_whole(tmp_path):
    # 50 UGVs logged at 100 Hz: a save of a few seconds.
    p, out, sc = _slow_run(tmp_path, base="even-50", **{"log.ugv_rate_hz": 100.0, "log.uav_rate_hz": 100.0})
    wait_for_cpu(p.pid, 6.0)
    p.send_signal(signal.SIGINT)
    for line in p.stderr:
        if "interrupted at t = " in line:
            break
    p.send_signal(signal.SIGTERM)
    p.send_signal(signal.SIGINT)
    stdout, rest = p.communicate(timeout=300)
    assert p.returncode == 130
    assert "stopped by a signal while saving" in rest and "saved, the files are whole" in rest
    _assert_interrupted_run(out, sc, rest)
    assert not list(out.glob("*.png"))  # the figures were skipped, the run is whole
    n = sc.n_ugv
    with open(out / "ugv.csv") as f:
        assert (sum(1 for _ in f) - 1) % n == 0


def test_ctrl_c_before_the_run_starts_writes_nothing(tmp_path):
    p, out, sc = _slow_run(tmp_path)
    deadline = time.monotonic() + 120
    while not (tmp_path / ".run.lock").exists() and time.monotonic() < deadline:
        time.sleep(0.005)
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 130 and "Traceback" not in stderr, stderr
    assert stderr.strip().count("\n") == 0 or "interrupted at t = " in stderr, stderr
    if not out.exists():
        assert "interrupted" in stderr
    else:  # the kernels loaded faster than the signal came: a valid interrupted run
        _assert_interrupted_run(out, sc, stderr)
    assert not [f for f in os.listdir(tmp_path) if f.startswith(".")]


def test_a_signal_while_the_run_is_set_up_waits_for_the_kernels_then_stops_it(monkeypatch):
    """Ctrl-C while engine.init loads the kernels does not cut into the loading (a KeyboardInterrupt raised
    there can land in a finalizer of llvmlite's, which swallows it: a CI run of the test above once went on
    that way and ended in exit 1): init runs to its end, then simulate() raises KeyboardInterrupt, the run
    not started, and the caller's handlers are back."""
    real_init = engine.init
    done = []

    def init_hit_by_a_signal(*args):
        os.kill(os.getpid(), signal.SIGINT)  # (SIGTERM takes the same handler; by default it kills pytest)
        state = real_init(*args)
        done.append(state)
        return state

    monkeypatch.setattr(engine, "init", init_hit_by_a_signal)
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    with pytest.raises(KeyboardInterrupt):
        simulate(load_scenario("paper-3").replace(duration=1.0))
    assert len(done) == 1 and int(done[0].st[0]["k"]) == 0
    assert {s: signal.getsignal(s) for s in before} == before


def test_existing_results_are_kept_unless_forced(paper3, tmp_path):
    out = save_result(paper3, tmp_path / "run")
    (out / "distances.png").write_bytes(b"an old figure")
    with pytest.raises(FileExistsError, match="--force"):
        save_result(paper3, out)
    assert (out / "distances.png").read_bytes() == b"an old figure"
    save_result(paper3, out, force=True)
    assert not (out / "distances.png").exists()  # --force replaces the whole folder


def _catches(pid: int, signum: int) -> bool:
    """Whether process pid has a handler of its own for signum (Linux: SigCgt in /proc/<pid>/status)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = next((int(line.split()[1], 16) for line in status.splitlines() if line.startswith("SigCgt:")), 0)
    return bool(caught >> (signum - 1) & 1)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_while_the_command_starts_is_one_line_and_exit_130(tmp_path, signum):
    """Within its first second the command imports numpy, scipy and numba: a signal then ends it as later on,
    not with Python's traceback (nor, for SIGTERM, in silence), and it writes nothing."""
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "airground", "run", "paper-3", "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # Once airground's handlers are set (its first lines; SIGTERM's tells, as Python sets SIGINT's itself at its
    # start), while it imports (airground.cli alone takes about a second): a fixed 0.15 s was, on a loaded
    # machine, before Python had set any handler of airground's.
    deadline = time.monotonic() + 30.0
    while not _catches(p.pid, signal.SIGTERM) and time.monotonic() < deadline and p.poll() is None:
        time.sleep(0.005)
    p.send_signal(signum)
    stdout, stderr = p.communicate(timeout=120)
    assert (p.returncode, stderr, stdout) == (130, "airground: interrupted.\n", "")
    assert os.listdir(tmp_path) == []
