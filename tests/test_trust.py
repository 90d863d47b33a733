"""Trust at the edges (issue 15): the headline numbers are measured against the right thing, and huge or
odd values are refused before anything runs."""

import math
import time

import numpy as np
import pytest

from airground import load_scenario, simulate
from airground.cli import format_table
from airground.metrics import angular_neighbours, summary
from airground.sim.result import SimResult, Status
from airground.uav.path import target_at


def synthetic(sc, final, status=Status.DONE, t_end=10.0, uav=None) -> SimResult:
    """A SimResult with the UGVs at their start poses at t = 0 and at `final` (N, 3) at t_end, the UAV at `uav`
    (x, y, z) at the end: for the metrics, without a simulation."""
    n = sc.n_ugv
    start = np.array(sc.ugv.poses)
    pose = np.stack([start, np.asarray(final, dtype=float)])
    uav_x = np.zeros((2, 12))
    uav_x[0, :3] = sc.uav.position
    uav_x[1, :3] = uav if uav is not None else (*sc.target.position, sc.uav.altitude)
    return SimResult(
        scenario=sc, seed=0, status=status, t_end=t_end, t_formation=t_end if status == Status.DONE else None,
        t_on_target=None, ugv_t=np.array([0.0, t_end]), ugv_pose=pose, ugv_u=np.zeros((2, n, 2)),
        ugv_phase=np.zeros((2, n), dtype=np.int8), uav_t=np.array([0.0, t_end]), uav_x=uav_x,
        uav_w=np.zeros((2, 4)), uav_ref=np.zeros((2, 6)), broadcasts=np.zeros((0, 5)), min_separation=1.0,
        collisions=0, saturated_time=0.0, diverged_vehicle=None,
        uav_goal=np.array([*sc.target.position, sc.uav.altitude]))


def circle(n, d_targ, centre=(0.0, 0.0), facing="target"):
    a = 2 * np.pi * np.arange(n) / n
    x, y = centre[0] + d_targ * np.cos(a), centre[1] + d_targ * np.sin(a)
    psi = a + np.pi if facing == "target" else np.full(n, facing)
    return np.column_stack([x, y, psi])


# ---- the headline numbers ---------------------------------------------------------------------------------

def test_an_escort_is_measured_against_the_target_where_it_is_at_the_end():
    sc = load_scenario("escort").replace(duration=60.0)
    r = simulate(sc)
    s = summary(r)
    x, y, vx, vy = target_at(r.t_end, sc.target.path(sc.duration))
    assert s["target"] == pytest.approx([x, y])
    goal = np.array([x, y, sc.uav.altitude])
    assert s["uav_final_error"] == pytest.approx(float(np.linalg.norm(r.uav_x[-1, :3] - goal)), abs=1e-12)
    assert s["uav_final_error"] < 0.01  # not the 14 m to where the target started
    # The UGVs follow the target's motion: their headings are measured against it.
    assert s["heading_reference"] == "motion"
    motion = math.atan2(vy, vx)
    for h, p in zip(s["heading_error_deg"], r.final_poses):
        assert h["value"] == pytest.approx(math.degrees(abs(math.remainder(motion - p[2], 2 * math.pi))), abs=1e-9)
    assert s["max_heading_error_deg"] < 1.0
    assert "against the target's motion" in format_table(s, sc.paper)


def test_a_target_that_stopped_is_faced():
    sc = load_scenario("paper-3").replace(**{"target.waypoints": [[5.0, 3.0, 4.0]], "duration": 20.0})
    final = circle(3, sc.formation.d_targ, centre=(3.0, 4.0))
    s = summary(synthetic(sc, final, t_end=20.0, uav=(3.0, 4.0, sc.uav.altitude)))
    assert s["target"] == [3.0, 4.0] and s["heading_reference"] == "target"
    assert s["uav_final_error"] == 0.0 and s["max_heading_error_deg"] < 1e-9
    assert s["max_distance_error_pct"] < 1e-9


def test_one_survivor_has_no_neighbour_rows():
    sc = load_scenario("paper-3").replace(**{"formation.spacing": "even", "failures": [
        {"ugv": "R1", "at": 1.0}, {"ugv": "R2", "at": 2.0}]})
    final = circle(3, sc.formation.d_targ)
    s = summary(synthetic(sc, final))
    assert s["survivors"] == ["R3"] and s["neighbour_distance"] == []
    assert s["max_neighbour_error_pct"] is None and s["mean_neighbour_error_pct"] is None and s["d_neigh"] is None
    assert [f["failed"] for f in s["failures"]] == [True, True]
    table = format_table(s, sc.paper)
    assert "R3 to R3" not in table and "R3 to T" in table and "no neighbour pairs" in table
    assert angular_neighbours(final[:1], (0.0, 0.0)) == []


def test_the_cli_table_sets_the_papers_pairs_beside_ours_by_label():
    sc = load_scenario("paper-5")
    s = summary(synthetic(sc, circle(5, sc.formation.d_targ)))
    lines = format_table(s, sc.paper).splitlines()
    published = dict(zip(sc.paper.neighbour_pairs, zip(sc.paper.neighbour_actual, sc.paper.neighbour_error_pct)))
    ours = [r["pair"] for r in s["neighbour_distance"]]
    seen = set()
    for line in lines:
        if " to " in line and " to T" not in line:
            a, _, b = line.split()[:3]
            label = next((p for p in published if set(p.split("-")) == {a, b}), None)
            if label is None:
                assert len(line.split()) == 6, line  # no paper numbers beside a pair the paper does not list
            else:
                assert line.split()[6:9] == [label, f"{published[label][0]:.2f}", f"{published[label][1]:.2f}"]
                seen.add(label)
    only = [line.split()[2] for line in lines if line.startswith("(paper only)")]
    assert seen | set(only) == set(published) and not seen & set(only)
    assert ["R1", "R3"] not in ours and "R1-R3" in only  # the paper lists R1-R3; they are not our neighbours


@pytest.mark.slow
def test_summary_is_linear_in_the_team_size():
    from airground.scenario import scenario_from_dict

    n = 100_000
    d_targ = 0.3 * n / math.pi  # neighbours 0.6 m apart
    final = circle(n, d_targ)
    sc = scenario_from_dict({"ugv": {"poses": final.tolist(), "radius": 0.2}, "target": {"position": [0.0, 0.0]},
                             "formation": {"d_targ": d_targ, "spacing": "even"},
                             "uav": {"position": [0.0, 0.0, 3.0]},
                             "failures": [{"ugv": f"R{k}", "at": 1.0} for k in range(1, n, 1000)]}, "big")
    start = time.perf_counter()
    s = summary(synthetic(sc, final))
    assert time.perf_counter() - start < 30.0  # the name list rebuilt per UGV took hours
    assert len(s["distance_to_target"]) == n - 100 and len(s["neighbour_distance"]) == n - 100


# ---- huge values ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("change, words", [
    ({"ugv.poses": [[1e308, 0.0, 0.0], [5.0, 5.0, 0.0], [9.0, 1.0, 0.0]]}, ["ugv.poses[0]", "|x|", "1e+06 m"]),
    ({"ugv.poses": [[0.0, 0.0, 1e300], [5.0, 5.0, 0.0], [9.0, 1.0, 0.0]]}, ["ugv.poses[0]", "|psi|", "1000 rad"]),
    ({"target.position": [0.0, -2e6]}, ["target.position", "|y|", "1e+06 m"]),
    ({"target.velocity": [1e9, 0.0]}, ["target.velocity", "|x|", "1000 m/s"]),
    ({"target.waypoints": [[1e300, 1.0, 1.0]]}, ["target.waypoints[0]", "|t|", "1e+06 s"]),
    ({"uav.position": [0.0, 0.0, 1e7]}, ["uav.position", "|z|"]),
    ({"network.jitter_s": 1e9}, ["network.jitter_s", "<= 3600"]),
    ({"network.ugv_delay_s": 1e5}, ["network.ugv_delay_s", "<= 3600"]),
    ({"network.uav_delay_s": 1e5}, ["network.uav_delay_s", "<= 3600"]),
    ({"network.outages": [[0.0, 1e300]]}, ["network.outages[0]", "|t1|"]),
    ({"formation.d_targ": 1e300}, ["formation.d_targ", "<= 1e+06"]),
    ({"ugv.v_max": 1e300}, ["ugv.v_max", "<= 1000"]),
    ({"sim.uav_dt": 1e-9}, ["sim.uav_dt", ">= 1e-05"]),
    ({"sim.ugv_dt": 1e-6, "sim.uav_dt": 1e-6}, ["sim.uav_dt", ">= 1e-05"]),
    ({"duration": 1e6}, ["duration", "<= 36000"]),
    ({"obstacles": [{"vertices": [[float(k), float(k % 2)] for k in range(1001)]}]},
     ["obstacles[0].vertices", "at most 1000 points"]),
    ({"name": "."}, ["name = '.'", "not . or .."]),
    ({"name": ".."}, ["name = '..'"]),
    ({"name": "x" * 300}, ["name = 'xxxxxxxxxxxxxxxxxxxx...(300 characters)'", "1 to 128 characters"]),
    ({"name": "a\x00b"}, ["name = 'a\\x00b'", "control characters"]),
    ({"name": "a/b"}, ["name = 'a/b'", "slashes"]),
])
def test_huge_and_odd_values_are_one_sentence_naming_the_key_and_range(change, words):
    from airground import ScenarioError

    with pytest.raises(ScenarioError) as e:
        load_scenario("paper-3").replace(**change)
    msg = str(e.value)
    assert "\n" not in msg and msg.endswith(".") and all(w in msg for w in words), msg


def test_a_team_beyond_the_bound_is_refused_without_reading_every_pose():
    from airground import ScenarioError
    from airground.scenario import MAX_UGV, scenario_from_dict

    poses = [[float(k), 0.0, 0.0] for k in range(MAX_UGV + 1)]
    with pytest.raises(ScenarioError, match=r"ugv.poses = '<a list of 100001>' is not allowed; it may hold at "
                                            r"most 100000 poses"):
        scenario_from_dict({"ugv": {"poses": poses}, "target": {"position": [0.0, 0.0]},
                            "uav": {"position": [0.0, 0.0, 3.0]}}, "big.toml")


@pytest.mark.parametrize("text, match", [
    ('base = "paper-3"\nseeds = 100000000000\n', "seeds = 100000000000 is not allowed; it must be a count from 1 "
                                                 "to 100000"),
    ('base = "paper-3"\nseeds = 50000\n[axes]\n"network.uav_delay_s" = [0.5, 1.0, 1.5]\n',
     "the sweep has 150000 runs .50000 seeds x 3 combinations.; at most 100000"),
    ('base = "paper-3"\nseeds = 2\n[axes]\nn_ugv = [3, 1000000000]\n', "integers from 2 to 100000"),
])
def test_huge_sweeps_are_one_sentence(tmp_path, text, match):
    from airground.sweep import SweepError, load_sweep

    p = tmp_path / "big.toml"
    p.write_text(text)
    start = time.perf_counter()
    with pytest.raises(SweepError, match=match):
        load_sweep(p)
    assert time.perf_counter() - start < 5.0  # refused before building the runs


@pytest.mark.parametrize("argv, words", [
    (["fly", "--duration", "1e6"], ["--duration 1e+06", "600 s"]),
    (["fly", "--duration", "nan"], ["--duration nan"]),
    (["fly", "--start", "1e308", "0", "3"], ["--start 1e+308", "1e+06 m"]),
    (["fly", "--goal", "0", "inf", "3"], ["--goal inf"]),
    (["fly", "--start", "0", "0", "-5"], ["--start 0 0 -5 is below the ground", "z must be >= 0"]),
    (["fly", "--goal", "0", "0", "-50"], ["--goal 0 0 -50 is below the ground"]),
    (["sweep", "delay-vs-team", "--workers", "100000"], ["workers = 100000", "1 to 256"]),
    (["check", "nowhere", "--near-miss", "1e300"], ["--near-miss 1e+300", "100 m"]),
    (["check", "nowhere", "--near-miss", "-1"], ["--near-miss -1"]),
    (["check", "nowhere", "--max-saturation", "nan"], ["--max-saturation nan"]),
    (["check", "nowhere", "--bounds", "5", "1", "0", "1"], ["--bounds 5 1 0 1", "XMIN < XMAX"]),
    (["check", "nowhere", "--bounds", "0", "1", "0", "1e300"], ["--bounds 1e+300"]),
])
def test_huge_options_are_one_sentence(capsys, argv, words):
    from airground.cli import main

    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and all(w in err for w in words), err


# ---- memory and output size, before the run -----------------------------------------------------------------

@pytest.mark.slow
def test_the_estimate_bounds_what_a_run_takes(tmp_path):
    import subprocess
    import sys

    from airground.cli import estimate_run

    sc = load_scenario("escort").replace(duration=600.0, name="escort-600")
    path = tmp_path / "escort-600.toml"
    import tomli_w

    path.write_text(tomli_w.dumps(sc.to_dict()))
    # The run in a process of its own, whose peak memory a wrapper reports.
    wrapper = ("import resource, subprocess, sys; p = subprocess.run(sys.argv[1:]); "
               "print(p.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
    p = subprocess.run([sys.executable, "-c", wrapper, sys.executable, "-m", "airground.cli", "run", str(path),
                        "--out", str(tmp_path / "o"), "--no-figures"], capture_output=True, text=True)
    code, peak_kb = map(int, p.stdout.split()[-2:])
    assert code == 0, p.stderr
    peak = peak_kb * 1024
    written = sum(f.stat().st_size for f in (tmp_path / "o").iterdir())
    est = estimate_run(sc, figures=False)
    assert peak <= est["memory"] <= 3 * peak
    assert written <= est["output"] <= 1.5 * written


@pytest.mark.parametrize("ugv_range", [None, 5.0])
def test_the_estimate_bounds_the_rings_of_messages(ugv_range):
    """The ring of sent messages, and under a range limit the ring by sender (network.links.track_moves), are
    the arrays of a per-link run that grow with team x ugv_timeout_s: the estimate holds them (within 1.5
    times), and without a range limit the ring by sender holds nothing."""
    from airground.cli import estimate_run
    from airground.sim import engine

    sc = load_scenario("paper-5").replace(**{"ugv.poses": circle(200, 40.0).tolist(), "formation.d_targ": 40.0,
                                             "network.loss": 0.1, "network.ugv_timeout_s": 20.0,
                                             "network.ugv_range": ugv_range})
    medium = engine.init(sc).medium
    held = sum(a.nbytes for a in medium.ring) + sum(a.nbytes for a in medium.links.hist)
    assert (medium.links.hist[0].size == 0) == (ugv_range is None)
    parts = estimate_run(sc, figures=False)["parts"]
    rings = sum(v for k, v in parts.items() if "ring" in k)
    assert held <= rings <= 1.5 * held


@pytest.mark.parametrize("change, words", [
    ({"ugv.poses": circle(100_000, 0.35 * 100_000 / math.pi).tolist(), "formation.d_targ": 0.35 * 100_000 / math.pi,
      "formation.spacing": "even"}, ["the figures (duration x log.ugv_rate_hz x team size)"]),
    ({"ugv.poses": circle(2000, 0.35 * 2000 / math.pi).tolist(), "formation.d_targ": 0.35 * 2000 / math.pi,
      "network.jitter_s": 3000.0, "network.ugv_timeout_s": 3001.0}, ["the ring of UGV messages"]),
])
@pytest.mark.slow
def test_a_run_too_big_for_the_machine_is_refused_before_it_starts(capsys, monkeypatch, tmp_path, change, words):
    import tomli_w

    from airground.cli import main
    from airground.sim import engine

    monkeypatch.setattr(engine, "simulate", lambda *a, **k: pytest.fail("simulated"))
    path = tmp_path / "big.toml"
    path.write_text(tomli_w.dumps(load_scenario("paper-3").replace(**change).to_dict()))
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(path) in err and "of memory" in err and "--max-memory" in err, err
    assert all(w in err for w in words), err
    assert not (tmp_path / "o").exists()


def test_max_memory_lowers_or_raises_the_limit(capsys, monkeypatch, tmp_path):
    from airground import cli

    assert cli.main(["run", "paper-3", "--out", str(tmp_path / "a"), "--max-memory", "100M"]) == 2
    err = capsys.readouterr().err
    assert "built-in scenario paper-3: the run would need about" in err and "--max-memory 100 MB is allowed" in err
    monkeypatch.setattr(cli, "machine_memory", lambda: 400e6)  # a small machine: half of it is too little
    assert cli.main(["run", "paper-3", "--out", str(tmp_path / "b"), "--no-figures"]) == 2
    assert "half of this machine's 400 MB" in capsys.readouterr().err
    assert cli.main(["run", "paper-3", "--out", str(tmp_path / "b"), "--no-figures", "--max-memory", "2G"]) == 0
    from airground.cli import _size

    # With its unit (a bare number read as GB: 300000000, bytes meant, was 300 PB; 64B was 64 GB).
    assert (_size("300000000B"), _size("64B"), _size("1.5G"), _size("800MB"), _size("2t")) == (3e8, 64.0, 1.5e9, 8e8,
                                                                                            2e12)
    for bad in ("lots", "-3G", "0", "0G", "64", "300000000"):
        with pytest.raises(SystemExit) as e:
            cli.main(["run", "paper-3", f"--max-memory={bad}"])
        assert e.value.code == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "--max-memory" in err and "16G" in err


def test_a_run_larger_than_the_free_space_is_refused(capsys, monkeypatch, tmp_path):
    import shutil
    from collections import namedtuple

    from airground import cli

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(10**6, 10**6 - 1000, 1000))
    assert cli.main(["run", "paper-3", "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "the run would write about" in err and "free" in err and err.count("\n") == 1
