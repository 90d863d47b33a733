"""Sweeps: the file's validation, n_ugv placement, the same table on every engine, resume, failing runs."""

import csv
import dataclasses
import io
import json
import math
import os
import re
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from airground import ScenarioError, load_scenario
from airground.sweep import (
    PARTIAL,
    SweepError,
    builtin_sweeps,
    load_sweep,
    place_ugvs,
    read_partial,
    run_one,
    run_sweep,
)
from helpers import alive, repo_module

# 2 team sizes x 2 seeds; even spacing finishes in about 40 s of simulated time (a few ms per run).
SMALL = """
base = "paper-3"
seeds = 2
[set]
"formation.spacing" = "even"
duration = 80.0
[axes]
n_ugv = [3, 4]
"""


def write(tmp_path, text, name="small.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def table(out: Path) -> list[dict]:
    with open(out / "runs.csv", newline="") as f:
        return list(csv.DictReader(f))


def without_wall_time(rows):
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


# --- the sweep file ------------------------------------------------------------------------------

@pytest.mark.parametrize("text, match", [
    ('base = "paper-3"\nseeds = 2\nrepeats = 3\n', "unknown key repeats"),
    ('seeds = 2\n', "missing required key base"),
    ('base = "paper-3"\n', "missing required key seeds"),
    ('base = "paper-9"\nseeds = 2\n', "base = 'paper-9' cannot be used"),
    ('base = "nothere.toml"\nseeds = 2\n', "nothere.toml: no such scenario file"),
    ('base = "paper-3"\nseeds = 0\n', "seeds = 0 is not allowed"),
    ('base = "paper-3"\nseeds = [1, 1]\n', "seeds = \\[1, 1\\] is not allowed"),
    ('base = "paper-3"\nseeds = 2\nname = "a/b"\n', "name = 'a/b' is not allowed"),
    ('base = "paper-3"\nseeds = 2\n[axes]\n"network.nope" = [1.0]\n', "unknown key network.nope"),
    ('base = "paper-3"\nseeds = 2\n[axes]\n"network.uav_delay_s" = [0.5, -1.0]\n',
     "network.uav_delay_s = -1.0 is not allowed; it must be a number >= 0"),
    ('base = "paper-3"\nseeds = 2\n[axes]\n"network.uav_delay_s" = 0.5\n', "must be a non-empty list"),
    ('base = "paper-3"\nseeds = 2\n[axes]\n"network.uav_delay_s" = []\n', "must be a non-empty list"),
    ('base = "paper-3"\nseeds = 2\n[axes]\n"coordination.k_lin" = [0.3, 0.3]\n', "must be distinct"),
    ('base = "paper-3"\nseeds = 2\n[axes]\nn_ugv = [1, 3]\n', "integers from 2 to 100000"),
    ('base = "paper-3"\nseeds = 2\n[axes]\nseed = [1, 2]\n', "cannot sweep seed"),
    ('base = "paper-3"\nseeds = 2\n[axes]\nn_ugv = [3]\n"ugv.poses" = [[[0, 0, 0], [1, 1, 0]]]\n',
     "cannot sweep both n_ugv and ugv.poses"),
    ('base = "paper-3"\nseeds = 2\n[axes]\nn_ugv = [400]\n', "cannot place 400 UGVs 1 m apart"),
    ('base = "paper-3"\nseeds = 2\n[set]\nduration = -1.0\n', "\\[set\\]: duration = -1.0 is not allowed"),
    ('base = "paper-3"\nseeds = 2\n[axes]\n"ugv.radius" = [0.2, 1.0]\n"formation.d_targ" = [2.0, 1.0]\n',
     "ugv.radius = 1.0, formation.d_targ = 1.0: formation.d_targ = 1.0 is not allowed; with 3 UGVs"),
    ('base = "paper-3"\nseeds = [\n', "not valid TOML"),
])
def test_bad_sweep_files_are_one_sentence_naming_file_and_key(tmp_path, text, match):
    path = write(tmp_path, text, "bad.toml")
    with pytest.raises(SweepError, match=match) as e:
        load_sweep(path)
    msg = str(e.value)
    assert isinstance(e.value, ScenarioError) and isinstance(e.value, ValueError)
    assert msg.startswith(str(path)) and msg.endswith(".") and "\n" not in msg


def test_missing_file_and_unknown_builtin():
    with pytest.raises(SweepError, match="no such sweep file"):
        load_sweep("nope/none.toml")
    with pytest.raises(SweepError, match="built-ins: delay-vs-team"):
        load_sweep("no-such-sweep")


def test_builtin_example_loads_with_every_run_built():
    assert "delay-vs-team" in builtin_sweeps()
    sw = load_sweep("delay-vs-team")
    assert sw.base.name == "paper-3" and sw.seeds == tuple(range(10))
    assert sw.axes == {"network.uav_delay_s": (0.0, 0.5, 1.0, 1.5, 2.0), "n_ugv": (3, 4, 5, 6, 7, 8)}
    assert len(sw.tasks) == 300 and len({t.key for t in sw.tasks}) == 300
    t = sw.tasks[-1]
    assert t.params == {"network.uav_delay_s": 2.0, "n_ugv": 8} and t.seed == 9
    assert t.scenario.n_ugv == 8 and t.scenario.network.uav_delay_s == 2.0
    assert t.scenario.formation.spacing == "even"


def test_base_path_is_relative_to_the_sweep_file_and_tables_flatten(tmp_path, monkeypatch):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "mine.toml").write_text(
        '[target]\nposition = [0.0, 0.0]\n[ugv]\nposes = [[-5.0, 0.0, 0.0], [5.0, 0.0, 0.0]]\n'
        '[uav]\nposition = [0.0, -5.0, 3.0]\n')
    path = write(tmp_path / "sub",
                 'base = "mine.toml"\nseeds = [4, 7]\n[axes]\nnetwork.uav_delay_s = [0.0, 1.0]\n')
    monkeypatch.chdir(tmp_path)
    sw = load_sweep(path)
    assert sw.name == "small" and sw.base.name == "mine" and sw.seeds == (4, 7)
    assert [(t.params["network.uav_delay_s"], t.seed) for t in sw.tasks] == [
        (0.0, 4), (0.0, 7), (1.0, 4), (1.0, 7)]


def test_task_keys_change_with_the_base_and_not_otherwise(tmp_path):
    a = load_sweep(write(tmp_path, SMALL, "a.toml"))
    b = load_sweep(write(tmp_path, SMALL, "b.toml"))
    c = load_sweep(write(tmp_path, SMALL.replace("duration = 80.0", "duration = 81.0"), "c.toml"))
    assert [t.key for t in a.tasks] == [t.key for t in b.tasks]
    assert not {t.key for t in a.tasks} & {t.key for t in c.tasks}
    # Values equal as numbers are one value (docs/sweep.md): 0 for 0.0 keeps the saved runs.
    axis = '\n"network.uav_delay_s" = {}\n"target.position" = [[{}, 0.5]]'
    floats = load_sweep(write(tmp_path, SMALL + axis.format("[0.0, 0.5, 1.0]", "1.0"), "f.toml"))
    ints = load_sweep(write(tmp_path, SMALL + axis.format("[0, 0.5, 1]", "1"), "i.toml"))
    assert [t.key for t in floats.tasks] == [t.key for t in ints.tasks] and len(floats.tasks) == 12


# --- n_ugv placement -----------------------------------------------------------------------------

def test_n_ugv_places_reproducibly_inside_the_start_rectangle():
    base = load_scenario("paper-3")
    poses = place_ugvs(base, 8, seed=3, radius=0.2)
    assert poses == place_ugvs(base, 8, seed=3, radius=0.2)
    assert poses != place_ugvs(base, 8, seed=4, radius=0.2)
    assert place_ugvs(base, 7, seed=3, radius=0.2)[0] != poses[0]  # seeded from (seed, n)
    assert len(poses) == 8
    assert all(-10 <= x <= 10 and -8 <= y <= 8 and -math.pi <= psi < math.pi for x, y, psi in poses)
    assert min(math.dist(p[:2], q[:2]) for i, p in enumerate(poses) for q in poses[:i]) >= 1.0
    big = place_ugvs(base, 3, seed=0, radius=0.5)  # min gap 4 radius = 2 m
    assert min(math.dist(p[:2], q[:2]) for i, p in enumerate(big) for q in big[:i]) >= 2.0
    # the paper's published numbers belong to the base's own three UGVs, not to a placed team of any size
    from airground.sweep import sweep_from_dict

    sw = sweep_from_dict({"name": "t", "base": "paper-3", "seeds": 1, "axes": {"n_ugv": [3, 4]}}, "<t>")
    assert base.paper.neighbour_pairs and all(t.scenario.paper == type(base.paper)() for t in sw.tasks)


def test_a_team_no_placement_could_hold_is_refused_before_any_draw():
    """n_ugv = 10000 in paper-3's 20 x 16 m took 37 s and 170 MB to be refused (100 n draws, each against every
    UGV placed); Oler's bound says at most 406 UGVs 1 m apart fit there, and the refusal comes before a draw.
    A team that fits is placed in cells of the gap: every pair at least the gap apart."""
    from airground.swarm import most_apart, random_poses

    assert most_apart(20.0, 16.0, 1.0) == 406
    # A placement the bound must allow: 19 rows of 21 points 1 m apart, the rows 0.866 m apart (15.6 m in all).
    assert 18 * math.sqrt(3) / 2 <= 16.0 and most_apart(20.0, 16.0, 1.0) >= 21 * 19
    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    with pytest.raises(ValueError, match=r"cannot place 10000 UGVs 1 m apart .* \(at most 406 fit there\)"):
        random_poses(rng, 10000, [-10, -8], [10, 8], 1.0)
    assert rng.bit_generator.state == state
    poses = random_poses(np.random.default_rng(1), 3000, [-50, -40], [50, 40], 1.0)
    from scipy.spatial import cKDTree

    assert len(poses) == 3000 and not len(cKDTree(poses[:, :2]).query_pairs(1.0 - 1e-12))


def test_a_degenerate_start_rectangle_is_widened_to_2_m():
    base = load_scenario("paper-3").replace(**{"ugv.poses": [[5.0, -3.0, 0.0], [5.0, 3.0, 0.0]]})
    poses = place_ugvs(base, 4, seed=1, radius=0.2)
    assert all(4.0 <= x <= 6.0 and -3.0 <= y <= 3.0 for x, y, _ in poses)


def test_n_ugv_places_only_where_a_scenario_may_start_a_ugv():
    """Not on the target (paper-3, 20 UGVs, seed 28 drew one 0.2 m from it, and the whole sweep was refused)
    and not in or beside an obstacle (every seed of the obstacles scenario was refused); where nothing is
    refused the poses are those drawn without the target and the obstacles."""
    from airground.sweep import sweep_from_dict

    base = load_scenario("paper-3")
    drawn = place_ugvs(base, 20, seed=28, radius=0.2)
    assert min(math.dist(p[:2], base.target.position[:2]) for p in drawn) < 0.2  # the draw this is about
    placed = place_ugvs(base, 20, seed=28, radius=0.2, target=base.target.position)
    assert min(math.dist(p[:2], base.target.position[:2]) for p in placed) >= 0.2
    assert place_ugvs(base, 8, seed=3, radius=0.2, target=(50.0, 50.0)) == place_ugvs(base, 8, seed=3, radius=0.2)
    [task] = sweep_from_dict({"name": "t", "base": "paper-3", "seeds": [28], "axes": {"n_ugv": [20]}}, "<t>").tasks
    assert task.scenario.ugv.poses == placed

    obstacles = load_scenario("obstacles")
    sw = sweep_from_dict({"name": "t", "base": "obstacles", "seeds": 20, "axes": {"n_ugv": [4, 12]}}, "<t>")
    assert len(sw.tasks) == 40
    for t in sw.tasks:
        xy = np.array(t.scenario.ugv.poses)[:, :2]
        assert all(o.distance(xy).min() >= obstacles.ugv.radius for o in obstacles.obstacles)
    # the draws that fell in an obstacle are the ones refused: some team of these would have started in one
    assert any(min(o.distance(np.array(place_ugvs(obstacles, 12, s, 0.2))[:, :2]).min() for o in obstacles.obstacles)
               < 0.2 for s in range(20))


def test_n_ugv_checks_each_run_with_its_own_team_not_the_bases():
    """d_targ = 0.3 m holds 3 UGVs (neighbours 0.52 m apart, above two radii) but not paper-5's five: a sweep of
    that circle over n_ugv = [2, 3] was refused for the base's team, which none of its runs has, in an axis as
    in [set]. A team the circle does not hold is still refused, naming the combination."""
    from airground.sweep import sweep_from_dict

    for where in ("axes", "set"):
        d = {"name": "t", "base": "paper-5", "seeds": 2, "axes": {"n_ugv": [2, 3]}}
        d[where] = {**d.get(where, {}), "formation.d_targ": [0.3] if where == "axes" else 0.3}
        tasks = sweep_from_dict(d, "<t>").tasks
        assert [(t.params["n_ugv"], t.scenario.n_ugv, t.scenario.formation.d_targ) for t in tasks] == [
            (2, 2, 0.3), (2, 2, 0.3), (3, 3, 0.3), (3, 3, 0.3)]
    with pytest.raises(SweepError, match=r"n_ugv = 5: .*with 5 UGVs the neighbour distance 0.353 m"):
        sweep_from_dict({"name": "t", "base": "paper-5", "seeds": 1, "set": {"formation.d_targ": 0.3},
                         "axes": {"n_ugv": [3, 5]}}, "<t>")


# --- engines, determinism, resume, failures -------------------------------------------------------

@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The small sweep on one local process: its folder and table."""
    d = tmp_path_factory.mktemp("ref")
    out = run_sweep(write(d, SMALL), out_dir=d / "out", workers=1, progress=False)
    return out, table(out)


@pytest.mark.slow
def test_small_sweep_table_and_plot(reference):
    out, rows = reference
    assert (out / "sweep.png").stat().st_size > 10_000
    assert [(r["n_ugv"], r["seed"]) for r in rows] == [("3", "0"), ("3", "1"), ("4", "0"), ("4", "1")]
    cols = list(rows[0])
    assert cols[:3] == ["n_ugv", "seed", "status"] and cols[-2:] == ["wall_time_s", "message"]
    for k in ("t_end", "t_formation", "max_distance_error_pct", "max_neighbour_error_pct", "min_separation",
              "collisions", "uav_final_error", "uav_saturated_time"):
        assert k in cols
    assert all(r["status"] == "done" and r["message"] == "" for r in rows)
    # Floats are written with repr: they read back to the very row the run returned.
    stored = read_partial(out / PARTIAL)
    assert len(stored) == 4
    first = next(r for r in stored.values() if r["n_ugv"] == 3 and r["seed"] == 0)
    assert repr(first["min_separation"]) == rows[0]["min_separation"]


@pytest.mark.slow
def test_two_local_workers_give_the_same_table(reference, tmp_path):
    out = run_sweep(write(tmp_path, SMALL), out_dir=tmp_path / "out", workers=2, progress=False)
    assert without_wall_time(table(out)) == without_wall_time(reference[1])


@pytest.mark.slow
def test_dask_cluster_gives_the_same_table(reference, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        out = run_sweep(write(tmp_path, SMALL), out_dir=tmp_path / "out", scheduler=cluster.scheduler_address,
                        progress=False)
    assert without_wall_time(table(out)) == without_wall_time(reference[1])


def test_dask_missing_is_one_sentence_naming_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "dask.distributed", None)  # makes the import fail
    with pytest.raises(SweepError, match=r"Dask is not installed; install the extra .*airground\[dask\]"):
        run_sweep(write(tmp_path, SMALL), out_dir=tmp_path / "out", scheduler="tcp://127.0.0.1:1",
                  progress=False)


@pytest.mark.slow
def test_resume_runs_only_what_is_missing(reference, tmp_path):
    first = run_sweep(write(tmp_path, SMALL.replace("seeds = 2", "seeds = [0]")), out_dir=tmp_path / "out",
                      workers=1, progress=False)
    before = {(r["n_ugv"], r["seed"]): r["wall_time_s"] for r in table(first)}
    # A marker row pre-written for (n_ugv 4, seed 1), and a line cut short by an interrupt.
    sw = load_sweep(write(tmp_path, SMALL))
    marked = sw.tasks[3]
    fake = {**marked.params, "seed": marked.seed, "status": "done", "t_end": -1.0, "wall_time_s": 0.0,
            "message": ""}
    with open(first / PARTIAL, "a") as f:
        f.write(json.dumps({"key": marked.key, "row": fake}) + "\n" + '{"key": "cut sh')
    out = run_sweep(sw, out_dir=tmp_path / "out", workers=1, progress=False)
    rows = table(out)
    lines = (out / PARTIAL).read_text().splitlines()
    assert len(lines) == 2 + 1 + 1 + 1  # seed 0 runs, the marker, the cut line, the one run left
    assert rows[3]["t_end"] == "-1.0"  # the marker was taken, not re-run
    assert {(r["n_ugv"], r["seed"]): r["wall_time_s"] for r in rows if r["seed"] == "0"} == before
    assert without_wall_time(rows[:3]) == without_wall_time(reference[1][:3])
    again = run_sweep(sw, out_dir=tmp_path / "out", workers=1, progress=False)  # all done: nothing runs
    assert (again / PARTIAL).read_text().splitlines() == lines


@pytest.mark.slow
def test_a_failing_run_is_a_row_not_a_crash(tmp_path):
    sw = load_sweep(write(tmp_path, SMALL.replace("duration = 80.0", "duration = 5.0")))
    t = sw.tasks[1]
    broken = dataclasses.replace(t.scenario, uav=dataclasses.replace(t.scenario.uav, params="nope"))
    tasks = list(sw.tasks)
    tasks[1] = dataclasses.replace(t, scenario=broken)
    out = run_sweep(dataclasses.replace(sw, tasks=tuple(tasks)), out_dir=tmp_path / "out", workers=2,
                    progress=False)
    rows = table(out)
    assert [r["status"] for r in rows] == ["timeout", "error", "timeout", "timeout"]
    assert "unknown quadrotor parameter set 'nope'" in rows[1]["message"]
    assert rows[1]["t_end"] == "" and rows[0]["t_end"] == "5.0"
    assert (out / "sweep.png").exists()
    row = run_one(tasks[1])  # in this process too
    assert row["status"] == "error" and row["message"].startswith("ValueError:")


def test_progress_bar_of_runs_on_a_terminal_and_a_line_when_resuming(tmp_path, monkeypatch):
    from airground.report import progress

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.setattr(progress, "DELAY_S", 0.0)
    term = Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    path = write(tmp_path, SMALL)
    run_sweep(path, out_dir=tmp_path / "out", workers=1, plot=False)
    shown = term.getvalue()
    assert "sweep small: " in shown and "4/4" in shown and "run/s" in shown and "already done" not in shown
    quiet = Terminal()
    monkeypatch.setattr(sys, "stderr", quiet)
    run_sweep(path, out_dir=tmp_path / "out", workers=1, plot=False, progress=False)
    assert quiet.getvalue() == ""
    pipe = io.StringIO()  # not a terminal: no bar, but the line that says what a resume skips
    monkeypatch.setattr(sys, "stderr", pipe)
    run_sweep(path, out_dir=tmp_path / "out", workers=1, plot=False)
    assert pipe.getvalue() == "sweep small: 4 of 4 runs already done\n"


def test_a_sweep_refused_before_it_runs_leaves_no_folder(tmp_path, monkeypatch, capsys):
    """--workers with --scheduler (the command line made the folder before run_sweep refused them), and a Dask
    scheduler that does not answer (the folder made for the sweep, then left empty)."""
    import contextlib

    from airground import sweep as sweep_mod
    from airground.cli import main

    path = write(tmp_path, SMALL)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--scheduler", "tcp://127.0.0.1:1", "--workers", "2"]) == 2
    assert "applies to local processes only" in capsys.readouterr().err and not out.exists()

    @contextlib.contextmanager
    def unanswered(*_):
        raise SweepError("cannot connect to the Dask scheduler at tcp://127.0.0.1:1 (timed out).")
        yield

    monkeypatch.setattr(sweep_mod, "_engine", unanswered)
    with pytest.raises(SweepError, match="cannot connect"):
        run_sweep(path, out_dir=out, progress=False)
    assert sorted(os.listdir(tmp_path)) == ["small.toml"]
    kept = tmp_path / "kept"
    kept.mkdir()
    with pytest.raises(SweepError, match="cannot connect"):
        run_sweep(path, out_dir=kept, progress=False)
    assert kept.is_dir()  # a folder of the user's (here empty) stays


def test_bad_engine_options_are_one_sentence(tmp_path):
    path = write(tmp_path, SMALL)
    with pytest.raises(SweepError, match=r"workers = 0 is not allowed; it must be an integer from 1 to 256\.$"):
        run_sweep(path, out_dir=tmp_path / "out", workers=0)
    with pytest.raises(SweepError, match="applies to local processes only"):
        run_sweep(path, out_dir=tmp_path / "out", workers=2, scheduler="tcp://127.0.0.1:1")
    # (TypeErrors from os.fspath or inside Dask's client before; scheduler=5 also left an empty folder)
    for kwargs, words in (({"out_dir": 5}, "out_dir = 5 is not allowed; it must be None or a folder path"),
                          ({"scheduler": 5}, "scheduler = 5 is not allowed; it must be None or a Dask"),
                          ({"progress": "no"}, "progress = 'no' is not allowed; it must be True or False"),
                          ({"plot": "no"}, "plot = 'no' is not allowed; it must be True or False")):
        with pytest.raises(SweepError, match=re.escape(words)):
            run_sweep(path, **{"out_dir": tmp_path / "out", **kwargs})
    for bad in (None, {"name": "x"}, 3):
        with pytest.raises(SweepError, match="is not a sweep; give a built-in name"):
            run_sweep(bad, out_dir=tmp_path / "out")
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_a_moving_target_gives_its_tracking_errors_as_columns():
    from airground.metrics import summary
    from airground.sim.engine import simulate
    from airground.sweep import Task

    sc = load_scenario("escort").replace(duration=60.0)
    row = run_one(Task({}, 0, sc, "k"))
    want = summary(simulate(sc))["tracking"]
    assert row["tracking_final_max_radius_error"] == want["final"]["max_radius_error"]
    assert row["tracking_max_centroid_error"] == want["max_in_formation"]["centroid_error"]
    assert "tracking" not in row and row["status"] == "done"


def test_sweep_axes_carry_units(tmp_path):
    from airground.sweep import column_label, plot_sweep

    sw = load_sweep(write(tmp_path, SMALL.replace("[axes]", '[axes]\n"network.uav_delay_s" = [0.5, 1.0]')))
    rows = [run_one(t) for t in sw.tasks]
    fig = plot_sweep(rows, sw, tmp_path / "sweep.png")
    xlabels = [ax.get_xlabel() for ax in fig.axes if ax.get_xlabel()]
    assert xlabels == ["network.uav_delay_s (s)", "n_ugv: team size (UGVs)"]
    ylabels = [ax.get_ylabel() for ax in fig.axes]
    assert "t_formation\nformation reached (s)" in ylabels and "min_separation\nclosest two UGVs (m)" in ylabels
    assert all(y.endswith(")") for y in ylabels), ylabels
    title = fig.get_suptitle()
    assert "collisions = 0," in title and title.endswith("uav_saturated_time = 0 s"), title
    assert column_label("formation.d_targ") == "formation.d_targ (m)"


def test_axis_values_over_decades_are_on_a_log_axis_and_beyond_any_axis_by_position(tmp_path):
    """[0.001, 0.1, 3] s on a log axis; [0.5, 1e308] (matplotlib's linear ticks overflowed, with a warning)
    placed by position, labelled with the values; no warning either way."""
    from airground.sweep import plot_sweep

    for values, scale, ticks in (([0.001, 0.1, 3.0], "log", None), ([0.5, 1e308], "linear", ["0.5", "1e+308"])):
        sw = load_sweep(write(tmp_path, f'base = "paper-3"\nseeds = 2\n[axes]\n"coordination.k_lin" = {values}\n'))
        rows = [{"coordination.k_lin": v, "seed": k, "status": "done", "t_formation": 10.0 + k + i}
                for i, v in enumerate(values) for k in (0, 1)]
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            fig = plot_sweep(rows, sw, tmp_path / "sweep.png")
        [bottom] = [ax for ax in fig.axes if ax.get_xlabel()]
        assert bottom.get_xscale() == scale
        if ticks:
            assert [t.get_text() for t in bottom.get_xticklabels()] == ticks


def test_a_diverged_runs_missing_metrics_are_none_in_its_row():
    """As null in summary.json, so that runs.csv has empty cells and the partial file stays JSON (it had nan
    and NaN)."""
    from airground.sweep import Task

    sc = load_scenario("paper-3").replace(**{"coordination.k_lin": 1e308, "duration": 3.0})  # a UGV diverges
    row = run_one(Task({}, 0, sc, "k"))
    assert row["status"] == "diverged"
    assert row["max_neighbour_error_pct"] is None and row["max_heading_error_deg"] is None, row
    assert all(not (isinstance(v, float) and math.isnan(v)) for v in row.values()), row
    json.dumps(row, allow_nan=False)


def test_every_metric_column_has_a_label_with_its_unit():
    from airground.scenario import LISTS, SECTIONS, key_unit
    from airground.sweep import COLUMNS, Task, column_label

    sc = load_scenario("escort").replace(duration=40.0)  # a moving target: the tracking columns too
    row = run_one(Task({}, 0, sc, "k"))
    numeric = {k for k, v in row.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
    assert "tracking_max_centroid_error" in numeric or "tracking_final_centroid_error" in numeric
    assert numeric - set(COLUMNS) == set(), "add the new columns to sweep.COLUMNS with their units"
    # Scenario keys: every number declares its unit at the end of its meaning, but these.
    unitless = {f"{name}.{f.name}" for name, cls in {**SECTIONS, **LISTS}.items()
                for f in dataclasses.fields(cls) if f.type in (float, int, float | None, int | None)
                and not f.metadata["choices"] and not key_unit(f"{name}.{f.name}")}
    assert unitless == {"coordination.eps", "avoidance.max_turns", "tracking.ref_fraction", "parking.neigh_tol",
                        "parking.gap_tol", "network.loss"}
    assert key_unit("network.uav_delay_s") == "s" and key_unit("duration") == "s" and key_unit("nope.x") == ""
    # A unit before a parenthesis, and a list's entries in several units (the last of them was taken for all).
    assert key_unit("network.outages") == "s" and key_unit("log.ugv_rate_hz") == "Hz"
    assert key_unit("ugv.poses") == "m, m, rad" and key_unit("target.waypoints") == "s, m, m"
    assert column_label("ugv.poses") == "ugv.poses (m, m, rad)"


@pytest.mark.slow
def test_the_numbers_of_docs_sweep_md_are_current():
    """docs/sweep.md's measured part is what tools/sweep_doc.py makes from a run of delay-vs-team (300
    deterministic runs, in this process)."""
    sweep_doc = repo_module("tools", "sweep_doc")
    page = sweep_doc.PAGE.read_text()
    assert sweep_doc.render(page, sweep_doc.rows()) == page, "run: python tools/sweep_doc.py"


# --- the workers end with their parent -------------------------------------------------------------

SLOW_SWEEP = """
base = "paper-3"
seeds = 4
[set]
"sim.uav_dt" = 1e-5
"parking.paper_rule" = "neighbours"
"parking.neigh_tol" = 1e-9
"uav.on_target_tol" = 1e-9
"""


def _workers_of(pid: int) -> list[int]:
    """The pool's worker processes of pid (its children started by multiprocessing's spawn)."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            cmd = (entry / "cmdline").read_bytes()
        except (OSError, IndexError, ValueError):
            continue
        if ppid == pid and b"spawn_main" in cmd:
            out.append(int(entry.name))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("how", ["SIGKILL", "SIGTERM"])
def test_the_workers_of_a_sweep_end_with_their_parent(tmp_path, how):
    import signal
    import subprocess
    import time

    from helpers import wait_for_cpu

    path = write(tmp_path, SLOW_SWEEP)
    p = subprocess.Popen([sys.executable, "-m", "airground.cli", "sweep", str(path), "--out", str(tmp_path / "o"),
                          "--workers", "2", "--no-progress", "--no-plot"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 240
        workers = []
        while len(workers) < 2 and time.monotonic() < deadline:
            time.sleep(0.2)
            workers = _workers_of(p.pid)
        assert len(workers) == 2
        for w in workers:
            wait_for_cpu(w, 3.0)  # both are in a run of half a minute
        p.send_signal(getattr(signal, how))
        _, err = p.communicate(timeout=60)
        if how == "SIGTERM":
            assert p.returncode == 130 and "Traceback" not in err, err
        deadline = time.monotonic() + 20
        while any(map(alive, workers)) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(map(alive, workers))
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()


# --- the output folder, damaged resume files, and values that are lists, tables or equal numbers ------

# One run of 2 s (a timeout): the cheapest sweep that runs.
ONE_RUN = """
base = "paper-3"
seeds = 1
[set]
duration = 2.0
"""


def sweep_cli(capsys, *argv) -> tuple[int, str]:
    """airground sweep ARGV... in this process: its exit code and stderr."""
    from airground.cli import main

    code = main(["sweep", *map(str, argv), "--quiet"])
    return code, capsys.readouterr().err


def one_sentence(err: str) -> str:
    assert "Traceback" not in err and err.startswith("airground: ") and err.endswith(".\n"), err
    assert len(err.splitlines()) == 1, err
    return err


def folder_bytes(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes() if p.is_file() else None for p in folder.rglob("*")}


@pytest.mark.parametrize("name, content", [
    ("runs.csv", b"my,own,table\n1,2,3\n"),
    ("sweep.png", b"\x89PNG\r\n\x1a\n" + b"a figure of my own"),
    ("notes.txt", b"my notes\n"),
    ("runs.partial.jsonl", b"my diary, one line a day\n"),
    ("sub", None),
])
def test_an_out_folder_with_files_airground_did_not_write_is_refused_before_anything_runs(tmp_path, capsys, name,
                                                                                         content):
    out = tmp_path / "mine"
    out.mkdir()
    if content is None:
        (out / name).mkdir()
        (out / name / "kept.txt").write_text("kept\n")
    else:
        (out / name).write_bytes(content)
    (out / "runs.csv").exists() or (out / "runs.csv").write_bytes(b"mine too\n")
    before = folder_bytes(out)
    code, err = sweep_cli(capsys, write(tmp_path, ONE_RUN), "--out", out)
    assert code == 2
    assert f"{out} holds files" in one_sentence(err) and name in err, err
    assert folder_bytes(out) == before  # nothing replaced, nothing added


def test_the_folder_of_the_same_sweep_is_used_again_also_without_its_partial_file(tmp_path, capsys):
    path = write(tmp_path, ONE_RUN)
    out = tmp_path / "out"
    assert sweep_cli(capsys, path, "--out", out)[0] == 0
    assert sorted(p.name for p in out.iterdir()) == ["runs.csv", "runs.partial.jsonl", "sweep.png"]
    assert sweep_cli(capsys, path, "--out", out)[0] == 0  # resume: all done, runs.csv and sweep.png rewritten
    (out / PARTIAL).unlink()  # docs/sweep.md: after a change of the simulator, delete runs.partial.jsonl
    assert sweep_cli(capsys, path, "--out", out)[0] == 0
    assert len((out / PARTIAL).read_text().splitlines()) == 1 and len(table(out)) == 1
    (out / "notes.txt").write_text("mine\n")
    code, err = sweep_cli(capsys, path, "--out", out)
    assert code == 2 and "notes.txt" in one_sentence(err)


def test_a_run_into_a_sweeps_folder_is_refused_as_a_sweeps_folder(tmp_path, capsys):
    from airground.cli import main

    path = write(tmp_path, ONE_RUN)
    out = tmp_path / "out"
    assert sweep_cli(capsys, path, "--out", out)[0] == 0
    before = folder_bytes(out)
    assert main(["run", "paper-3", "--out", str(out), "--no-figures", "--force", "--quiet"]) == 2
    err = one_sentence(capsys.readouterr().err)
    assert f"{out} is the folder of a sweep (runs.csv, runs.partial.jsonl, sweep.png), not of a run" in err, err
    assert folder_bytes(out) == before


def test_a_folder_another_sweep_or_run_is_writing_is_refused_and_left_alone(tmp_path, capsys):
    """One writer per folder, as for runs: while another process holds the folder's lock (a sweep into it, or a
    run), a sweep says so in one sentence and writes nothing; once it is free the sweep runs."""
    from airground.sim.io import results_lock

    path = write(tmp_path, ONE_RUN)
    out = tmp_path / "out"
    out.mkdir()
    with results_lock(out):  # (flock: a second lock of the same file is refused also within one process)
        code, err = sweep_cli(capsys, path, "--out", out)
    assert code == 2 and "being written by another airground process" in one_sentence(err), err
    assert list(out.iterdir()) == []
    assert sweep_cli(capsys, path, "--out", out)[0] == 0 and len(table(out)) == 1
    assert not list(tmp_path.glob(".out.lock"))  # released, and its file removed


def test_list_and_table_axis_values_are_plotted_and_labelled(tmp_path):
    from airground.sweep import plot_sweep

    sw = load_sweep(write(tmp_path, ONE_RUN + '[axes]\n"target.position" = [[0.0, 0.0], [1.0, 1.0]]\n'
                                              'network = [{loss = 0.1}, {loss = 0.2}]\n'))
    rows = [run_one(t) for t in sw.tasks]
    assert len(rows) == 4 and all(r["status"] == "timeout" for r in rows)
    for rs in (rows, json.loads(json.dumps(rows))):  # as run, and as read back from runs.partial.jsonl
        fig = plot_sweep(rs, sw, tmp_path / "sweep.png")
        ticks = [[t.get_text() for t in ax.get_xticklabels()] for ax in fig.axes if ax.get_xlabel()]
        assert ticks == [["[0.0, 0.0]", "[1.0, 1.0]"], ['{"loss": 0.1}', '{"loss": 0.2}']]
        legends = [[t.get_text() for t in ax.get_legend().get_texts()] for ax in fig.axes if ax.get_legend()]
        assert legends == [['network = {"loss": 0.1}', 'network = {"loss": 0.2}'],
                           ["target.position = [0.0, 0.0] m", "target.position = [1.0, 1.0] m"]]
    assert (tmp_path / "sweep.png").stat().st_size > 10_000


def test_damaged_lines_of_the_partial_file_are_run_again(tmp_path):
    path = write(tmp_path, ONE_RUN.replace("seeds = 1", "seeds = 8"))
    out = run_sweep(path, out_dir=tmp_path / "out", workers=1, progress=False, plot=False)
    first = table(out)
    sw = load_sweep(path)
    good = {json.loads(line)["key"]: json.loads(line)["row"] for line in (out / PARTIAL).read_text().splitlines()}
    keys = [t.key for t in sw.tasks]
    whole = {**good[keys[1]], "seed": 99}  # a whole row, but not of its task
    damaged = [{"seed": 0, "status": "done", "t_end": "soon"}, {"status": 5}, "x", {}, whole,
               {**good[keys[5]], "status": "finished"},
               {**good[keys[6]], "t_formation": math.nan}]  # (a run's row has null: was copied as nan)
    marker = {**good[keys[7]], "t_end": -1.0}  # a whole row: taken, not run again
    lines = [json.dumps({"key": k, "row": row}).encode() for k, row in zip(keys, damaged + [marker])]
    lines.append(b'{"key": "' + keys[2].encode() + b'", "row": {"seed": 2, "status": "\xff\xfe"}}')
    (out / PARTIAL).write_bytes(b"\n".join(lines) + b"\n")
    rows = table(run_sweep(path, out_dir=out, workers=1, progress=False, plot=False))
    assert without_wall_time(rows[:7]) == without_wall_time(first[:7])
    assert rows[7]["t_end"] == "-1.0" and "soon" not in (out / "runs.csv").read_text()
    assert "nan" not in (out / "runs.csv").read_text().lower()
    kept = (out / PARTIAL).read_bytes().splitlines()
    assert kept[:len(lines)] == lines and len(kept) == len(lines) + 7  # the damaged lines kept, seven runs added


@pytest.mark.parametrize("where, match", [
    ("afile", "{out} is a file, not a folder"),
    ("afile/x", "{out} cannot be made: {tmp}/afile is a file, not a folder"),
    ("/proc/sw", "{out} cannot be"),
])
def test_an_out_that_cannot_be_a_folder_is_one_sentence_before_anything_runs(tmp_path, capsys, where, match):
    (tmp_path / "afile").write_text("mine\n")
    out = where if where.startswith("/") else tmp_path / where
    code, err = sweep_cli(capsys, write(tmp_path, ONE_RUN), "--out", out)
    assert code == 2 and match.format(out=out, tmp=tmp_path) in one_sentence(err), err
    assert (tmp_path / "afile").read_text() == "mine\n"


def test_a_seed_in_set_is_refused_saying_how_a_sweep_sets_seeds(tmp_path, capsys):
    path = write(tmp_path, ONE_RUN + "seed = 5\n")
    code, err = sweep_cli(capsys, path, "--out", tmp_path / "out")
    assert code == 2 and not (tmp_path / "out").exists()
    assert f"{path}: [set] cannot set seed; " in one_sentence(err) and "top-level key seeds" in err


@pytest.mark.parametrize("text", [
    '[axes]\n"network.uav_delay_s" = [0.1]\nnetwork.uav_delay_s = [0.2]\n',
    '[axes]\nnetwork.uav_delay_s = [0.2]\n"network.uav_delay_s" = [0.1]\n',
    '[axes]\n"network.uav_delay_s" = [0.1]\n[axes.network]\nuav_delay_s = [0.2]\n',
    '[set]\n"network.uav_delay_s" = 0.1\nnetwork.uav_delay_s = 0.2\n',
])
def test_a_key_written_twice_in_one_table_is_refused_naming_it(tmp_path, capsys, text):
    path = write(tmp_path, 'base = "paper-3"\nseeds = 1\n' + text)
    code, err = sweep_cli(capsys, path, "--out", tmp_path / "out")
    assert code == 2 and not (tmp_path / "out").exists()
    table_name = "set" if "[set]" in text else "axes"
    assert f"{path}: [{table_name}] network.uav_delay_s is written twice" in one_sentence(err), err


@pytest.mark.parametrize("text", [
    '[axes]\nnetwork = [{loss = 0.1}, {loss = 0.2}]\n"network.loss" = [0.3]\n',
    '[axes]\n"network.loss" = [0.3]\nnetwork = [{loss = 0.1}]\n',
    '[axes]\n"target.position" = [[0.0, 0.0]]\ntarget = [{position = [1.0, 1.0]}]\n',
])
def test_an_axis_inside_another_axis_is_refused_naming_both(tmp_path, capsys, text):
    """A table axis sets every key inside it: sweeping one of those keys as well would let one of the two silently
    override the other in every run."""
    path = write(tmp_path, 'base = "paper-3"\nseeds = 1\n' + text)
    code, err = sweep_cli(capsys, path, "--out", tmp_path / "out")
    assert code == 2 and not (tmp_path / "out").exists()
    outer, inner = ("target", "target.position") if "target" in text else ("network", "network.loss")
    assert f"[axes] sweeps both {outer} and {inner}, which lies inside it" in one_sentence(err), err
    siblings = load_sweep(write(tmp_path, 'base = "paper-3"\nseeds = 1\n[axes]\n"network.loss" = [0.1]\n'
                                '"network.jitter_s" = [0.2]\n', "siblings.toml"))
    assert list(siblings.axes) == ["network.loss", "network.jitter_s"]  # keys side by side are not inside each other


@pytest.mark.parametrize("values", ["[1, 1.0]", "[0.5, 1, 1.0]", "[[0, 0], [0.0, 0.0]]", "[0.0, -0.0]"])
def test_axis_values_equal_as_numbers_are_the_same_value(tmp_path, values):
    key = "target.position" if values.startswith("[[") else "network.uav_delay_s"
    with pytest.raises(SweepError, match=f"axes.{key} = .* is not allowed; its values must be distinct"):
        load_sweep(write(tmp_path, ONE_RUN + f'[axes]\n"{key}" = {values}\n'))
    assert len(load_sweep(write(tmp_path, ONE_RUN + '[axes]\n"network.uav_delay_s" = [1, 1.5]\n')).tasks) == 2


def test_docs_sweep_md_lists_every_column_of_a_row():
    # heading_reference and stall were columns the page did not name
    text = (Path(__file__).resolve().parents[1] / "docs" / "sweep.md").read_text()
    listed = text[text.index("## The table: runs.csv"):text.index("Floats are written with `repr`")]
    sw = load_sweep("delay-vs-team")
    task = dataclasses.replace(sw.tasks[0], scenario=sw.tasks[0].scenario.replace(duration=0.5))
    missing = [c for c in run_one(task) if c not in sw.axes and f"`{c}`" not in listed]
    assert missing == [], missing
