"""The command line as a newcomer meets it: progress on stderr, the compile notice, --quiet."""

import argparse
import ast
import io
import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from airground import load_scenario, simulate
from airground.cli import COMPILING, _compile_notice, main
from airground.report import progress as progress_mod
from airground.report.progress import RunProgress, progress_bar
from helpers import repo_module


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


@pytest.mark.slow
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
    # (the compile notice, if this process is the first to need the kernels: no progress bar off a terminal)
    assert capsys.readouterr().err in ("", COMPILING + "\n")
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


@pytest.mark.slow
def test_no_compile_notice_from_a_warm_cache(tmp_path):
    """A fresh process that loads every kernel from the cache says nothing about compiling."""
    for k in range(2):  # the first may compile (a cold cache), the second must not
        p = subprocess.run([sys.executable, "-m", "airground.cli", "run", "paper-3", "--no-figures", "--out",
                            str(tmp_path / str(k))], capture_output=True, text=True)
        assert p.returncode == 0, p.stderr
    assert COMPILING not in p.stderr


def test_the_benchmarks_see_the_cache_folder_a_fresh_process_uses():
    """bench/run.py warns that its numbers may include a compile when the source changed during the run, by
    the cache folder a fresh process would use; with the package's names loading lazily, that process named
    no folder at all, and every run warned."""
    import numba

    import airground.jit  # noqa: F401  (configures the folder of this process)

    assert numba.config.CACHE_DIR and repo_module("bench", "run").kernel_cache_dir_now() == numba.config.CACHE_DIR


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
    simulate(load_scenario("paper-3").replace(duration=0.1))  # (not left to the tests this process ran before)
    assert cache_is_warm()  # the engine's kernels, compiled or loaded by this process


# ---- a newcomer's first hour ------------------------------------------------------------------------------

README = Path(__file__).resolve().parents[1] / "README.md"


def _using_it() -> list[list[str]]:
    """The commands of the README's "Using it" block, as argument lists ("[--gif]" taken as given)."""
    text = README.read_text()
    block = text[text.index("## Using it"):].split("```sh\n", 1)[1].split("```", 1)[0]
    lines = [line.split("#", 1)[0].replace("[", "").replace("]", "") for line in block.splitlines()]
    return [shlex.split(line) for line in lines if line.strip()]


def test_readme_commands_parse_and_say_how_to_reach_them():
    from airground.cli import build_parser

    commands = _using_it()
    assert len(commands) >= 10 and all(c[0] == "airground" for c in commands)
    for argv in commands:
        build_parser().parse_args(argv[1:])  # exits 2 on an unknown command or option
    names = [c[1] for c in commands]
    assert names.index("new") < [k for k, c in enumerate(commands) if "my-team.toml" in c and c[1] == "run"][0]
    text = README.read_text()
    assert ". .venv/bin/activate" in text and ".venv/bin/airground" in text


@pytest.mark.slow
def test_readme_first_steps_in_a_fresh_shell(tmp_path):
    """In a fresh shell with a bare PATH, activating the venv gives 'airground'; the README's own scenario
    file comes from 'airground new' and runs."""
    activate = Path(sys.executable).parent / "activate"
    if not activate.exists():
        pytest.skip("the tests do not run in a venv")
    env = {"PATH": "/usr/bin:/bin", "HOME": os.environ.get("HOME", str(tmp_path))}
    for k in ("AIRGROUND_CACHE_DIR", "NUMBA_CACHE_DIR", "XDG_CACHE_HOME"):
        if k in os.environ:
            env[k] = os.environ[k]
    new, run = [c for c in _using_it() if "my-team.toml" in c]
    script = (f". {shlex.quote(str(activate))} && airground --version && {shlex.join(new)} && "
              f"{shlex.join([a for a in run if a != '--animate'])} --no-figures --quiet")
    p = subprocess.run(["bash", "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr
    assert p.stdout.startswith("airground ") and "my-team: done" in p.stdout
    assert (tmp_path / "runs" / "a" / "summary.json").is_file()


def test_version(capsys):
    from importlib.metadata import version

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out == f"airground {version('airground')}\n"


def test_new_writes_a_commented_starter_that_runs_and_never_replaces_a_file(tmp_path, capsys):
    path = tmp_path / "teams" / "my-team.toml"
    assert main(["new", str(path)]) == 0
    text = path.read_text()
    assert text.startswith("#:schema ./scenario.schema.json\n")
    assert sum(line.lstrip().startswith("#") for line in text.splitlines()) >= 10
    assert (tmp_path / "teams" / "scenario.schema.json").is_file()
    sc = load_scenario(path)
    assert sc.name == "my-team" and sc.n_ugv >= 3
    assert simulate(sc).status.label == "done"
    capsys.readouterr()
    spaced = tmp_path / "my teams" / "été.toml"  # the next command, quoted so that it pastes into a shell
    assert main(["new", str(spaced)]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == f"next: edit it, then: airground run {shlex.quote(str(spaced))}"
    assert main(["schema", "--out", "-"]) == 0 and not Path("-").exists()
    assert json.loads(capsys.readouterr().out)["title"] == "airground scenario"
    path.write_text("# mine\n")
    assert main(["new", str(path)]) == 2
    assert "already exists" in capsys.readouterr().err and path.read_text() == "# mine\n"
    assert main(["new", str(tmp_path / "x.txt")]) == 2
    other = tmp_path / "b"
    other.mkdir()
    (other / "scenario.schema.json").write_text("not ours")
    assert main(["new", str(other / "t.toml")]) == 0
    assert (other / "scenario.schema.json").read_text() == "not ours" and "kept" in capsys.readouterr().err


def test_a_run_says_which_scheduled_events_it_did_not_reach(tmp_path, capsys):
    """A failure or an outage at or after the end of the run (a shorter duration tried) is said on the outcome,
    not left to a failed: false in summary.json."""
    import tomli_w

    sc = load_scenario("lossy-links").replace(**{"duration": 2.0, "failures": [{"ugv": "R2", "at": 1.0},
                                                                               {"ugv": "R3", "at": 5.0}]})
    path = tmp_path / "short.toml"
    path.write_text(tomli_w.dumps(sc.to_dict()))
    assert main(["run", str(path), "--out", str(tmp_path / "x"), "--no-figures", "--quiet"]) == 1
    lines = [x for x in capsys.readouterr().out.splitlines() if x.startswith("not reached: ")]
    assert lines == ["not reached: R3's failure at 5 s (the run ended at 2.00 s)",
                     "not reached: the UAV link's outage from 6 s (the run ended at 2.00 s)"]


def test_run_gif_without_animate_is_refused_not_ignored(tmp_path, capsys):
    assert main(["run", "paper-3", "--gif", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("airground: --gif") and "--animate" in err and err.count("\n") == 1
    assert not (tmp_path / "x").exists()


def test_every_option_says_its_meaning_unit_and_default():
    from airground.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, p in sub.choices.items():
        for action in p._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            assert action.help and len(action.help) > 15, (name, action.dest)
            takes_value = action.nargs != 0
            if takes_value and action.option_strings:
                assert "default" in action.help, (name, action.dest, action.help)
    fly = {a.dest: a.help for a in sub.choices["fly"]._actions}
    assert ", m (default: -12 -9 3)" in fly["start"] and ", s (default: 25)" in fly["duration"]
    assert "(default: bresciani)" in fly["params"]


def test_list_is_aligned(capsys):
    from airground.scenario import builtin_names

    assert main(["list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == builtin_names()
    starts = {len(line) - len(line[len(line.split()[0]):].lstrip()) for line in lines}
    assert len(starts) == 1


def test_a_big_team_prints_the_largest_errors_not_every_row(capsys):
    from airground.cli import format_table
    from airground.metrics import summary

    sc = load_scenario("even-50")
    text = format_table(summary(simulate(sc)), sc.paper)
    assert len(text.splitlines()) < 20 and text.count("more with smaller errors") == 2


# ---- the JSON Schema of scenario files --------------------------------------------------------------------

@pytest.fixture(scope="module")
def validator():
    from jsonschema import Draft7Validator

    from airground.scenario import json_schema

    schema = json_schema()
    Draft7Validator.check_schema(schema)
    return Draft7Validator(schema)


def test_every_builtin_scenario_and_the_starter_fit_the_schema(validator, tmp_path):
    import tomllib
    from importlib import resources

    from airground.scenario import builtin_names

    for name in builtin_names():
        data = tomllib.loads(resources.files("airground.scenarios").joinpath(f"{name}.toml").read_text())
        assert not list(validator.iter_errors(data)), name
    assert main(["new", str(tmp_path / "s.toml")]) == 0
    assert not list(validator.iter_errors(tomllib.loads((tmp_path / "s.toml").read_text())))


@pytest.mark.parametrize("edit, where", [
    (lambda d: d["formation"].update(d_tar=2.0), "d_tar"),  # a misspelt key
    (lambda d: d.update(formations={}), "formations"),
    (lambda d: d["formation"].update(d_targ=-2.0), "d_targ"),  # out of range
    (lambda d: d["formation"].update(spacing="odd"), "spacing"),  # not a choice
    (lambda d: d["ugv"].update(poses=[[0.0, 0.0]]), "poses"),  # the wrong shape
    (lambda d: d["network"].update(uav_delay_s="half a second"), "uav_delay_s"),  # the wrong type
    (lambda d: d.pop("uav"), "uav"),  # a required table
    (lambda d: d.update(obstacles=[{"center": [1.0, 1.0]}]), "obstacles"),  # half a circle
    (lambda d: d.update(obstacles=[{"center": [1.0, 1.0], "radius": 1.0, "vertices": [[0, 0], [1, 0], [0, 1]]}]),
     "obstacles"),
    (lambda d: d.update(name="a/b"), "name"),
])
def test_a_bad_key_or_value_fails_the_schema(validator, edit, where):
    import copy

    data = copy.deepcopy(load_scenario("paper-3").to_dict())
    assert not list(validator.iter_errors(data))
    edit(data)
    errors = list(validator.iter_errors(data))
    assert errors and any(where in (e.message + str(list(e.absolute_path))) or where in str(e.schema_path)
                          for e in errors), [e.message for e in errors]


def test_schema_command_and_the_key_table(tmp_path, capsys, validator):
    from dataclasses import fields

    from airground.scenario import SECTIONS, json_schema

    assert main(["schema"]) == 0
    assert json.loads(capsys.readouterr().out) == json_schema()
    assert main(["schema", "--out", str(tmp_path / "s.json")]) == 0
    assert json.loads((tmp_path / "s.json").read_text()) == json_schema()
    props = json_schema()["properties"]
    for name, cls in SECTIONS.items():  # the same keys as docs/scenario.md, with their meanings and defaults
        assert set(props[name]["properties"]) == {f.name for f in fields(cls)}
        for f in fields(cls):
            assert props[name]["properties"][f.name]["description"].startswith(f.metadata["doc"])
    assert props["formation"]["properties"]["d_targ"] == {
        "description": "radius of the circle around the target, m", "type": "number", "exclusiveMinimum": 0,
        "maximum": 1e6, "default": 2.0}


def test_schema_and_new_replace_nothing_of_the_users_and_say_where_they_cannot_write(tmp_path, capsys):
    """schema --out replaces only a schema airground wrote; schema and new name the path in one sentence where
    they cannot write it (a folder, a path under a file, a dangling link, a place nobody can write)."""
    def refused(argv, *words):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith("airground: ") and err.count("\n") == 1 and "Traceback" not in err, err
        for w in words:
            assert w in err, err

    mine = tmp_path / "keep.toml"
    mine.write_text("# my scenario\n")
    refused(["schema", "--out", str(mine)], str(mine), "not airground's schema")
    assert mine.read_text() == "# my scenario\n"
    ours = tmp_path / "s.json"
    assert main(["schema", "--out", str(ours)]) == 0 and main(["schema", "--out", str(ours)]) == 0  # ours: replaced
    afile = tmp_path / "afile"
    afile.write_text("x")
    refused(["schema", "--out", str(tmp_path)], "is a folder")
    refused(["schema", "--out", str(afile / "x.json")], str(afile / "x.json"), "cannot be made")
    refused(["new", str(afile / "x.toml")], str(afile / "x.toml"), "cannot be made")
    link = tmp_path / "dangling.toml"
    link.symlink_to(tmp_path / "nowhere" / "t.toml")
    refused(["new", str(link)], "already exists")
    assert not (tmp_path / "nowhere").exists()
    if Path("/proc/self").is_dir():  # Linux: nobody creates files in /proc
        refused(["schema", "--out", "/proc/x.json"], "/proc/x.json")
        refused(["new", "/proc/x.toml"], "/proc/x.toml")
    assert afile.read_text() == "x"


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="Linux's /proc")
def test_a_run_into_a_file_system_of_no_size_says_so(capsys):
    """/proc lets root pass os.access, and has 0 bytes free: the sentence named its 0 MB free, as if it were full."""
    assert main(["run", "paper-3", "--out", "/proc/x", "--no-figures", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "/proc/x cannot be written: /proc is on a file system of no size" in err, err


# The numpy functions and methods that make an array, or a view of one (airground.jit.kernel's allocates).
_MAKERS = {"empty", "zeros", "ones", "full", "array", "arange", "empty_like", "zeros_like", "ones_like", "full_like",
           "concatenate", "stack", "copy", "linspace", "where", "unique", "cumsum", "asarray", "reshape", "ravel"}


_INLINED_STATEMENTS = 6  # past these, an inlined kernel costs compile time at every call (below)


def _kernel_rule_breaks(package: Path) -> list[str]:
    """Where the kernels (functions decorated with airground.jit.kernel) under package break jit's rules that
    the source can show: a call of sort or argsort, an array assigned into a slice (a[:] = b; a constant
    filled into one is allowed), an array made (np.empty, ..., a.copy()) in a kernel not marked allocates,
    and a kernel inlined into its callers (inline="always") of more than a few statements that one of them
    calls from more than one place. A row assigned from a row (a[i] = b[j]), or arithmetic on whole arrays,
    needs the types to be seen."""
    def is_kernel(d):
        return isinstance(d, ast.Name) and d.id == "kernel" or isinstance(d, ast.Call) and is_kernel(d.func)

    def allocates(fn):
        return any(isinstance(d, ast.Call) and is_kernel(d) and any(
            k.arg == "allocates" and isinstance(k.value, ast.Constant) and k.value.value is True for k in d.keywords)
            for d in fn.decorator_list)

    def sliced(index):
        return isinstance(index, ast.Slice) or isinstance(index, ast.Tuple) and any(map(sliced, index.elts))

    def constant(v):
        return isinstance(v, ast.Constant) or isinstance(v, ast.UnaryOp) and constant(v.operand)

    def inlined(fn):
        return any(isinstance(d, ast.Call) and is_kernel(d) and any(
            k.arg == "inline" and isinstance(k.value, ast.Constant) and k.value.value == "always" for k in d.keywords)
            for d in fn.decorator_list)

    trees = {path: ast.parse(path.read_text()) for path in sorted(package.rglob("*.py"))}
    # Kernels inlined into their callers, and of more than a few statements: numba compiles the body again at
    # every call, so each caller calls one from one place.
    big = {fn.name for tree in trees.values() for fn in ast.walk(tree) if isinstance(fn, ast.FunctionDef)
           and inlined(fn) and sum(isinstance(n, ast.stmt) for n in ast.walk(fn)) > _INLINED_STATEMENTS}
    found = []
    for path, tree in trees.items():
        for fn in ast.walk(tree):
            if not (isinstance(fn, ast.FunctionDef) and any(map(is_kernel, fn.decorator_list))):
                continue
            calls = [n.func.id for n in ast.walk(fn) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)]
            for name in sorted({c for c in calls if c in big and calls.count(c) > 1}):
                found.append(f"{path.relative_to(package)}:{fn.lineno} ({fn.name}): {name}, inlined, called from "
                             f"{calls.count(name)} places")
            for node in ast.walk(fn):
                where = f"{path.relative_to(package)}:{getattr(node, 'lineno', 0)} ({fn.name})"
                if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr in (
                        "sort", "argsort"):
                    found.append(f"{where}: {node.func.attr}")
                if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and (
                        node.func.attr in _MAKERS) and not allocates(fn):
                    found.append(f"{where}: {node.func.attr} in a kernel not marked allocates")
                if isinstance(node, (ast.Assign, ast.AugAssign)):
                    targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                    if any(isinstance(t, ast.Subscript) and sliced(t.slice) for t in targets) and not constant(
                            node.value):
                        found.append(f"{where}: an array assigned into a slice")
    return found


def test_the_kernels_neither_sort_with_numpy_nor_assign_arrays_into_slices(tmp_path):
    """airground.jit's rules, read from the source: sorting with numpy, assigning arrays into slices and
    inlining a big kernel at more than one call each cost seconds of every first run (docs/design.md,
    "Engine"), and a kernel that makes an array says
    allocates, so that it compiles whichever kernel calls it first (an uncounted caller would compile it
    uncounted, where making an array fails). The check itself finds each in kernels written to break them."""
    import airground

    assert _kernel_rule_breaks(Path(airground.__file__).parent) == []
    (tmp_path / "bad.py").write_text("@kernel\ndef f(a, b):\n    a[:] = np.sort(b)\n    a[1:, 0] = 0.0\n"
                                     "\n\n@kernel(parallel=True)\ndef g(a, b):\n    a[0, :] += b[0]\n"
                                     "\n\n@kernel(uncounted=True)\ndef h(a):\n    return a.copy()\n"
                                     "\n\n@kernel(allocates=True)\ndef ok(n):\n    return np.empty(n)\n"
                                     "\n\n@kernel(inline=\"always\")\ndef big(a):\n" + "    a += 1\n" * 7 +
                                     "    return a\n\n\n@kernel\ndef twice(a):\n    return big(a) + big(a)\n")
    assert _kernel_rule_breaks(tmp_path) == ["bad.py:3 (f): an array assigned into a slice", "bad.py:3 (f): sort",
                                             "bad.py:9 (g): an array assigned into a slice",
                                             "bad.py:14 (h): copy in a kernel not marked allocates",
                                             "bad.py:35 (twice): big, inlined, called from 2 places"]
    from airground.jit import kernel
    from airground.sim import engine

    with pytest.raises(ValueError, match="cannot be uncounted"):
        kernel(allocates=True, uncounted=True)
    # The engine's loop and the per-UGV loops (docs/design.md, "Engine") are the uncounted ones, and the UGV
    # brain's decision, which they call (compiled on its own: inlined, it made them slow to compile).
    from airground.brain import ugv

    assert [engine.run_steps.targetoptions["_nrt"], engine._decide_range.targetoptions["_nrt"],
            engine._hear_and_decide.targetoptions["_nrt"], ugv.ugv_decide.targetoptions["_nrt"]] == [False] * 4
    assert ugv.ugv_decide.targetoptions.get("inline", "never") == "never"
    # So are the quadrotor's RK4 step (ten per control step) and the batch's per-team step and observations.
    from airground.env import kernels as env_kernels
    from airground.uav import dynamics

    assert [dynamics.rk4.targetoptions["_nrt"], env_kernels._step_one.targetoptions["_nrt"],
            env_kernels.observe_team.targetoptions["_nrt"]] == [False, False, False]


def test_the_uncounted_kernels_neither_leak_nor_free_what_is_in_use():
    """Runs of every way to decide (one shared inbox, per-link inboxes, serial and parallel, with obstacles)
    and the learning environment's steps (one team, and a batch whose teams are read in place: env.kernels._item),
    counted by numba's allocation statistics: after the first round,
    every further round frees what it made, and nothing is freed twice (which would also crash the process).
    An uncounted kernel given an array by a counted one, or handing one back, breaks this
    (airground.jit.kernel)."""
    code = """
import gc, json
from numba.core.runtime import rtsys
from airground import load_scenario, simulate
from airground.env import FormationVectorEnv, parallel_env
from airground.swarm import swarm_scenario
def outstanding():
    gc.collect()
    s = rtsys.get_allocation_stats()
    return [s.alloc - s.free, s.mi_alloc - s.mi_free]
env = parallel_env("lossy-links")
envs = FormationVectorEnv(3, "lossy-links")
seen = []
for r in range(3):
    for name in ("paper-3", "lossy-links", "obstacles", "failure"):
        simulate(load_scenario(name).replace(duration=3.0))
    simulate(swarm_scenario(300).replace(duration=1.0))
    simulate(swarm_scenario(300).replace(duration=1.0, **{"network.loss": 0.1}))
    env.reset(seed=r)
    for _ in range(20):
        env.step({a: env.action_space(a).sample() for a in env.agents})
    envs.reset(seed=r)
    for _ in range(20):
        envs.step(envs.action_space.sample())
    seen.append(outstanding())
print(json.dumps(seen))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "NUMBA_NRT_STATS": "1"})
    seen = json.loads(out.stdout.strip().splitlines()[-1])
    assert seen[1] == seen[0] and seen[2] == seen[0], seen


def test_a_first_run_compiles_only_its_own_way_to_decide():
    """A run of three UGVs on clean links needs the engine's serial shared-inbox path alone: neither the
    parallel loops nor the per-link inboxes (engine.decide_path), which are half of a first run's compile
    time. What a run needs is what it compiles in a fresh cache and what it loads from a warm one: engine.run_steps
    is compiled here whatever the cache holds (its cache turned off), so every kernel it calls is compiled or
    loaded for this run, and holds a signature afterwards; the others hold none. (A fresh cache would make the
    test a minute's compile; the shared one makes it seconds once another test has filled it.)"""
    code = """
import json
from numba.core import event
from numba.core.caching import NullCache
from airground import simulate
from airground.scenario import load_scenario
from airground.sim import engine
compiled = []
class Seen(event.Listener):
    def on_start(self, ev):
        compiled.append(ev.data["dispatcher"].py_func.__name__)
    def on_end(self, ev):
        pass
event.register("numba:compile", Seen())
engine.run_steps._cache = NullCache()
simulate(load_scenario("paper-3").replace(duration=0.1))
needed = {name: len(getattr(engine, name).signatures) for name in ("_decide_range", *engine.DECIDE_PATH_KERNELS)}
print(json.dumps([compiled, needed]))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    compiled, needed = json.loads(out.stdout.strip().splitlines()[-1])
    from airground.sim.engine import DECIDE_PATH_KERNELS

    assert "run_steps" in compiled and compiled.count("_decide_range") <= 1
    assert needed == {"_decide_range": 1, **{name: 0 for name in DECIDE_PATH_KERNELS}}


def test_every_docs_section_a_docstring_points_to_exists():
    """A docstring names a page and a section of docs/ ('docs/design.md, "Inbox"'): both must be there (three
    named sections that design.md does not have: "UGV brain", "UAV brain", "Medium")."""
    root = Path(__file__).resolve().parents[1]
    titles = {md.name: {re.sub(r"^#+\s*", "", line).strip() for line in md.read_text().splitlines()
                        if line.startswith("#")}
              for md in (root / "docs").glob("*.md")}
    missing = []
    for py in sorted((root / "src" / "airground").rglob("*.py")):
        text = re.sub(r"\s+", " ", py.read_text())
        for page, title in re.findall(r'docs/([\w-]+\.md), "([^"]+)"', text):
            if title not in titles.get(page, ()):
                missing.append(f"{py.relative_to(root)}: docs/{page}, {title!r}")
    assert not missing, missing


def test_the_readmes_python_examples_print_what_their_comments_say(capsys):
    """README's Python blocks, run in order in one namespace: a print whose line ends in a comment prints that
    (numbers to the comment's decimals). The host example's comment said done 108.98; it printed 132.76."""
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    checked = 0
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, "README.md", "exec"), namespace)
        printed = capsys.readouterr().out.splitlines()
        said = [line.split("#", 1)[1].split() for line in block.splitlines()
                if line.startswith("print(") and "#" in line]
        for words, line in zip(said, printed[-len(said):] if said else []):
            got = line.split()
            assert len(got) == len(words), (words, line)
            for want, value in zip(words, got):
                if re.fullmatch(r"-?\d+\.\d+", want):
                    assert round(float(value), len(want.split(".")[1])) == float(want), (words, line)
                else:
                    assert value == want, (words, line)
            checked += 1
    assert checked >= 1
