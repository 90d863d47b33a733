"""Long runs: the logs stream to disk in chunks (sim.logstore), so memory does not grow with the duration, and
the files are the same bytes as when the logs stay in memory."""

import copy
import filecmp
import mmap
import os
import subprocess
import sys

import numpy as np
import pytest
import tomli_w

from airground import load_scenario, simulate
from airground.cli import estimate_run
from airground.metrics import summary, tracking
from airground.sim import engine, logstore
from airground.sim.io import save_result
from airground.sim.result import Status

LOGS = ("ugv_t", "ugv_pose", "ugv_u", "ugv_phase", "uav_t", "uav_x", "uav_w", "uav_ref")


@pytest.mark.parametrize("name", ["paper-3", "escort", "failure"])
def test_logs_on_disk_are_the_logs_in_memory(monkeypatch, tmp_path, name):
    sc = load_scenario(name).replace(duration=min(load_scenario(name).duration, 60.0))
    kept = simulate(sc)
    monkeypatch.setattr(logstore, "SPILL_BYTES", 0)  # every chunk to disk
    spill = tmp_path / "spill"
    spill.mkdir()
    streamed = simulate(sc, logs_dir=spill)
    assert not list(spill.iterdir())  # anonymous files: nothing to clean up, nothing left by a killed run
    for f in LOGS:
        a, b = getattr(kept, f), getattr(streamed, f)
        base = b
        while isinstance(base, (np.ndarray, memoryview)):
            base = base.base if isinstance(base, np.ndarray) else base.obj
        assert isinstance(base, mmap.mmap) and not b.flags.writeable  # a read-only map of a file
        assert (a.shape, a.dtype, a.strides) == (b.shape, b.dtype, b.strides)
        assert np.array_equal(a, b, equal_nan=True), f
    assert summary(kept) == summary(streamed)
    assert np.array_equal(tracking(kept), tracking(streamed), equal_nan=True)
    save_result(kept, tmp_path / "a")
    save_result(streamed, tmp_path / "b")
    names = sorted(os.listdir(tmp_path / "a"))
    assert names == sorted(os.listdir(tmp_path / "b"))
    for f in names:
        assert filecmp.cmp(tmp_path / "a" / f, tmp_path / "b" / f, shallow=False), f


def test_tracking_in_chunks_is_tracking_at_once():
    r = simulate(load_scenario("moving-target").replace(duration=40.0))
    whole = tracking(r)
    for per in (1, 7, 100):
        parts = [tracking(r, slice(k, k + per)) for k in range(0, len(r.ugv_t), per)]
        assert np.array_equal(np.concatenate(parts), whole, equal_nan=True)


def test_the_result_of_a_run_still_going_has_its_logs_up_to_now_and_the_run_goes_on_the_same():
    """Read after 150 control steps (before the log buffers are full), the result has every row logged so far,
    not only those of the buffers' last flush; the run then ends as simulate's, bit for bit."""
    sc = load_scenario("paper-3")
    state = engine.init(sc)
    engine.step(state, 150)
    early = engine.result(state)
    assert early.status == Status.RUNNING
    assert len(early.ugv_t) > 0 and abs(early.ugv_t[-1] - state.t) <= 1.0 / sc.log.ugv_rate_hz + 1e-9
    assert len(early.uav_t) > 0 and abs(early.uav_t[-1] - state.t) <= 1.0 / sc.log.uav_rate_hz + 1e-9
    engine.step(state, 10**9)
    whole, alone = engine.result(state), simulate(sc)
    for name in ("ugv_t", "ugv_pose", "ugv_u", "ugv_phase", "uav_t", "uav_x"):
        assert np.array_equal(getattr(whole, name), getattr(alone, name)), name
    assert np.array_equal(whole.ugv_pose[:len(early.ugv_t)], early.ugv_pose)


def test_a_host_can_read_the_result_and_go_on(monkeypatch):
    monkeypatch.setattr(logstore, "SPILL_BYTES", 0)
    state = engine.init(load_scenario("paper-3"))
    engine.step(state, 3000)
    first = engine.result(state)
    engine.step(state, 3000)
    second = engine.result(state)
    assert len(second.ugv_t) > len(first.ugv_t)
    assert np.array_equal(second.ugv_pose[:len(first.ugv_t)], first.ugv_pose)
    assert [len(part[0]) for part in state.parts] == [len(second.ugv_t)]
    shadow = copy.deepcopy(state)  # what env.core.Lookahead does
    assert np.array_equal(engine.result(shadow).uav_x, second.uav_x) and shadow.parts.files is not state.parts.files
    state.parts.clear()  # what env.copy_state does for a run started again
    ugv, phase, uav = state.parts.arrays()
    assert state.parts.rows == [0, 0] and ugv.shape == (0, 3, 6) and phase.shape == (0, 3) and uav.shape == (0, 23)


def _escort(tmp_path, duration: float):
    """A 3-UGV escort (the target never stops, so the run lasts its whole duration), logged at 100 Hz so that
    its logs are large for the CPU it takes."""
    sc = load_scenario("escort").replace(**{
        "ugv.poses": load_scenario("paper-3").ugv.poses, "duration": duration, "name": f"escort-{duration:g}",
        "log.ugv_rate_hz": 100.0, "log.uav_rate_hz": 100.0})
    path = tmp_path / f"{sc.name}.toml"
    path.write_text(tomli_w.dumps(sc.to_dict()))
    return sc, path


def _peak_rss(argv) -> int:
    """Peak resident memory of a command in a process of its own, bytes (a wrapper process reports it)."""
    wrapper = ("import resource, subprocess, sys; p = subprocess.run(sys.argv[1:]); "
               "print(p.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
    p = subprocess.run([sys.executable, "-c", wrapper, *argv], capture_output=True, text=True)
    code, peak_kb = map(int, p.stdout.split()[-2:])
    assert code in (0, 1), p.stderr
    return peak_kb * 1024


@pytest.mark.slow
def test_memory_does_not_grow_with_the_duration(tmp_path):
    """airground run of the same escort for D and 4 D: the logs grow by 60 MB, the peak memory by much less.
    Measured 2026-12-15: 238 MB for D = 600 s and 236 MB for 4 D (logs 19.9 and 79.4 MB); before the logs
    streamed to disk, 313 and 452 MB (+139 MB, 2.3x the logs' growth)."""
    simulate(_escort(tmp_path, 1.0)[0])  # compiled kernels in the cache
    peaks, read_peaks, logs = [], [], []
    for duration in (600.0, 2400.0):
        sc, path = _escort(tmp_path, duration)
        out = tmp_path / sc.name
        peaks.append(_peak_rss([sys.executable, "-m", "airground.cli", "run", str(path), "--out", str(out),
                                "--no-figures", "--quiet"]))
        read_peaks.append(_peak_rss([sys.executable, "-m", "airground.cli", "check", str(out)]))
        rows = sum(1 for _ in open(out / "ugv.csv")) - 1
        uav_rows = sum(1 for _ in open(out / "uav.csv")) - 1
        logs.append(rows * (6 * 8 + 1) + uav_rows * 23 * 8)
        assert not [f for f in os.listdir(out) if f.startswith(".")]
        assert not [f for f in os.listdir(tmp_path) if f.startswith(".")]
    grown = peaks[1] - peaks[0]
    assert logs[1] - logs[0] > 50e6
    assert grown < 0.25 * (logs[1] - logs[0]), (peaks, logs)
    # Reading the run back (check, report, animate, figures) needs a few times its numbers, not its text as
    # Python strings: airground check peaked at 417 and 574 MB (+157 MB, 2.6x the logs' growth); reading the
    # whole text at once took 7.3 GB for a 10-hour escort whose numbers are 0.5 GB (14x).
    assert read_peaks[1] - read_peaks[0] < 3.0 * (logs[1] - logs[0]), (read_peaks, logs)
    # The estimate before the run bounds the peak, and no longer grows with the duration.
    est = [estimate_run(_escort(tmp_path, d)[0], figures=False)["memory"] for d in (600.0, 2400.0)]
    assert peaks[1] <= est[1] and est[1] - est[0] < 0.25 * (logs[1] - logs[0])
