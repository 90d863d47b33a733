"""The command line as a newcomer meets it: progress on stderr, the compile notice, --quiet."""

import io
import subprocess
import sys

import numpy as np
import pytest

from airground import load_scenario, simulate
from airground.cli import COMPILING, _compile_notice, main
from airground.report import progress as progress_mod
from airground.report.progress import RunProgress, progress_bar


class Terminal(io.StringIO):
    """A stream that says it is a terminal, as stderr is in a shell."""

    def isatty(self):
        return True


@pytest.fixture
def no_delay(monkeypatch):
    monkeypatch.setattr(progress_mod, "DELAY_S", 0.0)


# ---- progress ---------------------------------------------------------------------------------------------

def test_simulate_reports_simulated_time_after_each_chunk_and_the_same_numbers():
    sc = load_scenario("paper-3").replace(duration=50.0)
    calls = []
    with_progress = simulate(sc, progress=lambda t, d: calls.append((t, d)), chunk_steps=500)
    plain = simulate(sc, chunk_steps=500)
    times = [t for t, _ in calls]
    assert len(calls) == 10 and times == sorted(times) and {d for _, d in calls} == {50.0}
    assert times[0] == pytest.approx(5.0) and times[-1] == pytest.approx(with_progress.t_end)
    np.testing.assert_array_equal(with_progress.ugv_pose, plain.ugv_pose)
    np.testing.assert_array_equal(with_progress.uav_x, plain.uav_x)


def test_run_bar_shows_simulated_time_speed_and_time_left(no_delay):
    term = Terminal()
    sc = load_scenario("paper-3").replace(duration=50.0)
    with RunProgress(sc.duration, "paper-3", file=term, mininterval=0) as p:
        simulate(sc, progress=p, chunk_steps=500)
        shown = term.getvalue()
    assert "paper-3: " in shown and "of 50 s simulated" in shown
    assert "real time" in shown and "left" in shown
    assert "50.0 of 50 s simulated" in shown and "x real time" in shown


@pytest.mark.parametrize("stream, quiet", [(io.StringIO(), False), (Terminal(), True)])
def test_no_bar_off_a_terminal_or_when_quiet(no_delay, stream, quiet):
    with RunProgress(10.0, "x", quiet=quiet, file=stream) as p:
        for t in range(1, 11):
            p(float(t), 10.0)
    with progress_bar(3, "figures", "figure", quiet=quiet, file=stream) as bar:
        bar.update(3)
    assert stream.getvalue() == ""


def test_a_quick_job_shows_no_bar(monkeypatch):
    monkeypatch.setattr(progress_mod, "DELAY_S", 60.0)
    term = Terminal()
    with progress_bar(3, "figures", "figure", file=term) as bar:
        bar.update(3)
    assert term.getvalue() == ""


def test_figures_and_animation_bars(no_delay, paper3, tmp_path, monkeypatch):
    from airground.report import write_animation, write_figures

    term = Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    write_figures(paper3, tmp_path, names=["tracking", "uav_position"], progress=True)
    assert "figures:" in term.getvalue() and "/2 [" in term.getvalue() and "tracking" in term.getvalue()
    write_animation(paper3, tmp_path / "a.gif", max_frames=3, progress=True)
    assert "a.gif:" in term.getvalue() and "/3 [" in term.getvalue() and "frame/s" in term.getvalue()
    term.seek(0)
    term.truncate()
    write_figures(paper3, tmp_path, names=["tracking"])  # the library is silent unless asked
    assert term.getvalue() == ""


def test_cli_run_quiet_and_off_a_terminal_prints_nothing_on_stderr(tmp_path, capsys):
    assert main(["run", "paper-3", "--out", str(tmp_path / "a"), "--no-figures"]) == 0
    assert main(["run", "paper-3", "--out", str(tmp_path / "b"), "--no-figures", "--quiet"]) == 0
    captured = capsys.readouterr()
    assert captured.err == "" and "paper-3: done" in captured.out


# ---- the compile notice -----------------------------------------------------------------------------------

def test_compile_notice_whenever_numba_compiles(capsys):
    import numba

    with _compile_notice(quiet=False):
        numba.njit(lambda x: x + 1)(1)
        numba.njit(lambda x: x + 2)(1)
    with _compile_notice(quiet=True):
        numba.njit(lambda x: x + 3)(1)
    numba.njit(lambda x: x + 4)(1)  # the listener is gone after the command
    assert capsys.readouterr().err.splitlines() == [COMPILING]


def test_no_compile_notice_from_a_warm_cache(tmp_path):
    """A fresh process that loads every kernel from the cache says nothing about compiling."""
    for k in range(2):  # the first may compile (a cold cache), the second must not
        p = subprocess.run([sys.executable, "-m", "airground.cli", "run", "paper-3", "--no-figures", "--out",
                            str(tmp_path / str(k))], capture_output=True, text=True)
        assert p.returncode == 0, p.stderr
    assert COMPILING not in p.stderr


def test_cache_is_warm_sees_another_checkout_and_an_edit(tmp_path, monkeypatch):
    """A kernel compiled into the cache is warm. The same source in another folder (a second checkout) or
    an edited source would be compiled again by numba: cache_is_warm says so, although index files exist."""
    import importlib

    import numba

    from airground.jit import cache_is_warm

    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path / "cache"))
    code = "import numba\n\n@numba.njit(cache=True)\ndef f(x):\n    return x + {}\n"

    def load(folder, k=1):
        (tmp_path / folder).mkdir(exist_ok=True)
        (tmp_path / folder / "kernels_for_the_test.py").write_text(code.format(k))
        sys.modules.pop("kernels_for_the_test", None)
        monkeypatch.syspath_prepend(str(tmp_path / folder))
        return importlib.import_module("kernels_for_the_test").f

    f = load("a")
    assert not cache_is_warm([f])
    assert f(1) == 2 and cache_is_warm([f])
    assert cache_is_warm([load("a")])  # a new process, the same source: loaded, not compiled
    assert not cache_is_warm([load("b")])  # another checkout
    assert list((tmp_path / "cache").rglob("*.nbi"))  # (which the old test took for warm)
    assert not cache_is_warm([load("a", 2)])  # an edit
    sys.modules.pop("kernels_for_the_test", None)
    assert cache_is_warm()  # the engine's kernels, compiled in this session
