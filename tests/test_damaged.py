"""Damaged or foreign results folders: check, report, animate, export and figures give one sentence naming the
file and what is wrong, exit 2, never a traceback; exit 1 stays "a rule is broken", and check recomputes
from the logs what summary.json says."""

import json
import math
import shutil

import numpy as np
import pytest

from airground import load_scenario, simulate
from airground.cli import main
from airground.report import animation, figures
from airground.sim import engine
from airground.sim.io import save_result

READERS = [["check"], ["report"], ["animate", "--gif"], ["export", "--mcap"], ["figures"]]


@pytest.fixture(autouse=True)
def few_pixels(monkeypatch):
    """The same figures and animation with fewer pixels: these tests are about reading damaged folders."""
    monkeypatch.setattr(figures, "DPI", 20)
    monkeypatch.setitem(animation.DEFAULTS["gif"], "dpi", 15)


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """A short paper-3 run (it times out at 6 s) with an obstacle and a failure, saved once."""
    sc = load_scenario("paper-3").replace(**{
        "duration": 6.0, "failures": [{"ugv": "R3", "at": 3.0}],
        "obstacles": [{"center": [0.0, -7.0], "radius": 0.5}], "avoidance.safety_margin": 0.1})
    return save_result(simulate(sc), tmp_path_factory.mktemp("base") / "run")


@pytest.fixture
def run(base, tmp_path):
    d = tmp_path / "run"
    shutil.copytree(base, d)
    return d


def run_cli(argv, capsys):
    code = main(argv)
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    return code, captured


def refused(capsys, argv, *words):
    code, captured = run_cli(argv, capsys)
    err = captured.err
    assert code == 2, (argv, code, err, captured.out)
    assert err.count("\n") == 1 and err.startswith("airground: ") and err.rstrip().endswith("."), err
    for w in words:
        assert w in err, err


def cut(path, fraction=0.5, lines=None):
    data = path.read_bytes()
    if lines is not None:
        data = b"".join(data.splitlines(keepends=True)[:lines])
    else:
        data = data[:int(len(data) * fraction)]
    path.write_bytes(data)


def edit_line(path, k, change):
    lines = path.read_text().splitlines(keepends=True)
    lines[k] = change(lines[k])
    path.write_text("".join(lines))


def edit_summary(path, **changes):
    s = json.loads(path.read_text())
    for k, v in changes.items():
        if v is KeyError:
            del s[k]
        else:
            s[k] = v
    path.write_text(json.dumps(s))


def edit_scenario(path):
    import tomllib

    import tomli_w

    d = tomllib.loads(path.read_text())
    d["ugv"]["poses"] = d["ugv"]["poses"][:2]
    d["failures"] = []
    path.write_text(tomli_w.dumps(d))


DAMAGES = {
    "ugv.csv cut in the middle of a line": (lambda d: cut(d / "ugv.csv", 0.5), ["ugv.csv"]),
    "ugv.csv cut between two logged times' rows": (lambda d: cut(d / "ugv.csv", lines=6),
                                                    ["ugv.csv", "whole number of logged times of the 3 UGVs"]),
    "ugv.csv with a word for a number": (
        lambda d: edit_line(d / "ugv.csv", 5, lambda s: s.replace(",", ",x", 3).replace(",x", ",", 2)),
        ["ugv.csv", "line 6", "not a number"]),
    "ugv.csv with a line deleted": (lambda d: edit_line(d / "ugv.csv", 4, lambda s: ""), ["ugv.csv"]),
    "ugv.csv with an unknown phase": (lambda d: edit_line(d / "ugv.csv", 2, lambda s: s.replace("COORD", "FLY")),
                                      ["ugv.csv", "line 3", "phase = 'FLY'"]),
    "ugv.csv with times that go back": (
        lambda d: edit_line(d / "ugv.csv", 4, lambda s: "9" + s), ["ugv.csv", "different times"]),
    "ugv.csv with a wrong header": (lambda d: edit_line(d / "ugv.csv", 0, lambda s: "time" + s[1:]),
                                    ["ugv.csv", "header"]),
    "ugv.csv of garbage bytes": (lambda d: (d / "ugv.csv").write_bytes(b"\xff\xfe\x00garbage" * 100),
                                 ["ugv.csv", "not UTF-8"]),
    "ugv.csv empty": (lambda d: (d / "ugv.csv").write_bytes(b""), ["ugv.csv", "header"]),
    "ugv.csv with a bare carriage return": (lambda d: edit_line(d / "ugv.csv", 5, lambda s: s.replace(",", "\r", 1)),
                                            ["ugv.csv"]),
    "ugv.csv with rows split by bare carriage returns": (
        lambda d: (d / "ugv.csv").write_bytes((d / "ugv.csv").read_bytes().replace(b"\n", b"\r", 9)),
        ["ugv.csv", "carriage return"]),
    "ugv.csv with a field too long for CSV": (lambda d: edit_line(d / "ugv.csv", 7, lambda s: "9" * 200_000 + "\n"),
                                              ["ugv.csv", "line 8 is not CSV"]),
    "ugv.csv a folder": (lambda d: ((d / "ugv.csv").unlink(), (d / "ugv.csv").mkdir()), ["ugv.csv", "not a file"]),
    "ugv.csv missing": (lambda d: (d / "ugv.csv").unlink(), ["ugv.csv", "missing"]),
    "uav.csv missing": (lambda d: (d / "uav.csv").unlink(), ["uav.csv", "missing"]),
    "uav.csv cut at a line end": (lambda d: cut(d / "uav.csv", lines=40), ["uav.csv", "ends at t"]),
    # the file cut short is named, not the other (whichever ends where summary.json does is whole)
    "ugv.csv cut at a line end": (lambda d: cut(d / "ugv.csv", lines=3 * 40 + 1), ["ugv.csv: it ends at t",
                                                                               "and uav.csv at t"]),
    "broadcasts.csv missing": (lambda d: (d / "broadcasts.csv").unlink(), ["broadcasts.csv", "missing"]),
    "broadcasts.csv with two rows swapped": (
        lambda d: (d / "broadcasts.csv").write_text("".join((lambda x: x[:1] + [x[2], x[1]] + x[3:])(
            (d / "broadcasts.csv").read_text().splitlines(keepends=True)))),
        ["broadcasts.csv", "line 3", "not later than the row before's", "out of order"]),
    "broadcasts.csv arriving before it is sent": (
        lambda d: edit_line(d / "broadcasts.csv", 2, lambda s: ",".join([s.split(",")[0], "-1.0", *s.split(",")[2:]])),
        ["broadcasts.csv", "line 3", "t_arrival is before t_send"]),
    "broadcasts.csv with a park flag 7": (
        lambda d: edit_line(d / "broadcasts.csv", 1, lambda s: ",".join([*s.split(",")[:4], "7", *s.split(",")[5:]])),
        ["broadcasts.csv", "line 2", "park_flag is neither 0 nor 1"]),
    "ugv.csv with a digit group": (lambda d: edit_line(d / "ugv.csv", 6, lambda s: s.replace(".", "_", 1)),
                                   ["ugv.csv", "line 7", "underscore"]),
    "scenario.toml missing": (lambda d: (d / "scenario.toml").unlink(), ["scenario.toml", "missing"]),
    "scenario.toml not TOML": (lambda d: cut(d / "scenario.toml", 0.37), ["scenario.toml"]),
    "scenario.toml with a bad value": (
        lambda d: (d / "scenario.toml").write_text((d / "scenario.toml").read_text().replace(
            "d_targ = 2.0", "d_targ = -2.0")), ["scenario.toml", "formation.d_targ = -2.0"]),
    "scenario.toml with a UGV fewer": (lambda d: edit_scenario(d / "scenario.toml"),
                                       ["ugv.csv", "2 UGVs of scenario.toml"]),
    "summary.json not JSON": (lambda d: cut(d / "summary.json", 0.5), ["summary.json", "not valid JSON"]),
    "summary.json a list": (lambda d: (d / "summary.json").write_text("[1, 2]"), ["summary.json", "JSON object"]),
    "summary.json with an unknown status": (lambda d: edit_summary(d / "summary.json", status="finished"),
                                            ["summary.json", "status = 'finished'"]),
    "summary.json without t_end": (lambda d: edit_summary(d / "summary.json", t_end=KeyError),
                                   ["summary.json", "t_end is missing"]),
    "summary.json with a text seed": (lambda d: edit_summary(d / "summary.json", seed="0"), ["summary.json", "seed"]),
    "summary.json missing": (lambda d: (d / "summary.json").unlink(), ["no saved run here"]),
}


@pytest.mark.parametrize("damage", list(DAMAGES))
def test_a_damaged_folder_is_one_sentence_naming_the_file(run, capsys, damage):
    change, words = DAMAGES[damage]
    change(run)
    for argv in READERS:
        refused(capsys, [argv[0], str(run), *argv[1:]], *words)


def test_an_empty_folder_name_is_not_the_current_folder(capsys):
    for argv in READERS:
        refused(capsys, [argv[0], "", *argv[1:]], "the results folder is an empty name")


@pytest.mark.parametrize("what", ["empty", "foreign", "file", "nowhere"])
def test_a_folder_that_is_not_a_run(tmp_path, capsys, what):
    d = tmp_path / "x"
    if what == "empty":
        d.mkdir()
    elif what == "foreign":
        d.mkdir()
        (d / "holiday.jpg").write_bytes(b"\xff\xd8")
    elif what == "file":
        d.write_text("x")
    words = {"file": ["is a file"], "nowhere": ["no such folder"]}.get(what, ["no saved run here"])
    for argv in READERS:
        refused(capsys, [argv[0], str(d), *argv[1:]], str(d), *words)


@pytest.mark.parametrize("damage", ["missing", "empty", "garbage", "edited", "a row fewer"])
def test_check_fails_a_tracking_csv_that_the_logs_do_not_give(run, capsys, damage):
    """tracking.csv is the one file no reader reads back (they recompute it): check compares it with the logs,
    and fails its rule, exit 1, when it is missing, damaged or edited; the views still draw."""
    def tracking_rule():
        code, captured = run_cli(["check", str(run)], capsys)
        assert code == 1  # (the run timed out: the rule completed fails too)
        return next(x for x in captured.out.splitlines() if x[4:].strip().startswith("tracking"))

    assert tracking_rule().startswith("PASS")
    path = run / "tracking.csv"
    lines = path.read_text().splitlines(keepends=True)
    if damage == "missing":
        path.unlink()
    elif damage == "empty":
        path.write_text("")
    elif damage == "garbage":
        path.write_bytes(b"\x00garbage" * 10)
    elif damage == "edited":
        fields = lines[9].split(",")
        fields[3] = repr(float(fields[3]) + 1e-9)
        lines[9] = ",".join(fields)
        path.write_text("".join(lines))
    else:
        path.write_text("".join(lines[:-1]))
    rule = tracking_rule()
    assert rule.startswith("FAIL") and "tracking.csv" in rule, rule
    if damage == "edited":
        assert "line 10" in rule
    assert run_cli(["figures", str(run)], capsys)[0] == 0


def test_a_timeout_edited_to_done_fails_the_check(run, capsys):
    edit_summary(run / "summary.json", status="done", t_formation=5.0)
    code, captured = run_cli(["check", str(run)], capsys)
    assert code == 1
    line = next(s for s in captured.out.splitlines() if "summary" in s.split()[1])
    assert line.startswith("FAIL") and "status done but R1, R2 did not end DONE" in line


@pytest.mark.parametrize("changes, words", [
    ({"t_end": 99.0}, ["t_end 99 s but the logs end at t = 6 s"]),
    ({"min_separation": 50.0}, ["min_separation 50 m but the logs come as close as"]),
    ({"max_neighbour_error_pct": 0.01}, ["max_neighbour_error_pct 0.01 but the final logged poses give"]),
    ({"uav_final_error": 0.0}, ["uav_final_error 0.0 but"]),
    ({"survivors": ["R1", "R2", "R3"]}, ["survivors"]),
    ({"status": "collision"}, ["status collision but no two UGVs"]),
    ({"status": "diverged"}, ["status diverged but the final logged state is finite"]),
    ({"status": "interrupted"}, ["status interrupted but the logs reach duration"]),
])
@pytest.mark.slow
def test_check_recomputes_the_summary_from_the_logs(run, capsys, changes, words):
    assert run_cli(["check", str(run)], capsys)[1].out.count("PASS  summary") == 1  # the honest run agrees
    edit_summary(run / "summary.json", **changes)
    code, captured = run_cli(["check", str(run)], capsys)
    assert code == 1
    line = next(s for s in captured.out.splitlines() if s.split()[1] == "summary")
    assert line.startswith("FAIL") and all(w in line for w in words), line
    # The report shows the logs' numbers and says that summary.json disagrees.
    assert run_cli(["report", str(run)], capsys)[0] == 0
    assert "summary.json disagrees with the logs" in (run / "index.html").read_text()


@pytest.mark.parametrize("changes, words", [
    ({"t_formation": -5.0}, ["t_formation -5.0 is negative"]),
    ({"target": [1e300, 0.0]}, ["target [1e+300, 0.0] but the scenario's target is at [0.0, 0.0]"]),
    ({"distance_to_target": None}, ["distance_to_target has no rows (null) but the final logged poses give 2 rows"]),
    ({"neighbour_distance": []}, ["neighbour_distance has 0 rows"]),
    ({"scenario": 5}, ["scenario 5 but scenario.toml is 'paper-3'"]),
    ({"stall": 5}, ["stall 5 but a stall is said only of a stalled run"]),
])
def test_check_fails_what_summary_json_says_of_the_run_that_is_not_so(run, capsys, changes, words):
    """The keys that name the run and its formation, beside the numbers test_check_recomputes_... edits."""
    edit_summary(run / "summary.json", **changes)
    code, captured = run_cli(["check", str(run)], capsys)
    line = next(s for s in captured.out.splitlines() if s.split()[1] == "summary")
    assert code == 1 and line.startswith("FAIL") and all(w in line for w in words), line


def test_contact_in_the_logs_fails_the_check(run, capsys):
    # R2's last logged position moved onto R1's.
    lines = (run / "ugv.csv").read_text().splitlines(keepends=True)
    r1 = lines[-3].split(",")
    r2 = lines[-2].split(",")
    r2[2:4] = r1[2:4]
    lines[-2] = ",".join(r2)
    (run / "ugv.csv").write_text("".join(lines))
    code, captured = run_cli(["check", str(run)], capsys)
    assert code == 1
    assert "FAIL  collisions" in captured.out and "collisions 0 but two UGVs are 0.000 m apart" in captured.out


@pytest.mark.parametrize("n", [1, 2, 5, 65, 90])  # many rows at a time up to 64 UGVs, a k-d tree per row beyond
def test_check_measures_every_pair_in_every_row(n):
    """check's closest approach and near misses (check.separations) are the distances of every pair of UGVs
    in every row listed, by brute force; the rows not listed (not finite) are skipped."""
    from airground.check import separations

    rng = np.random.default_rng(n)
    poses = rng.uniform(-3.0, 3.0, (40, n, 3)) * np.sqrt(n)
    poses[7, 0, 0] = np.nan
    rows = np.array([k for k in range(40) if k != 7])
    threshold = 0.8
    closest, n_near, pairs = separations(poses, rows, threshold)
    want_closest, want_near, want_pairs = [], 0, set()
    for k in rows:
        d = [(math.dist(poses[k, i, :2], poses[k, j, :2]), i, j) for i in range(n) for j in range(i + 1, n)]
        want_closest.append(min((x for x, _, _ in d), default=math.inf))
        want_near += sum(x <= threshold for x, _, _ in d)
        want_pairs |= {(i, j) for x, i, j in d if x <= threshold}
    assert np.allclose(closest, want_closest, rtol=1e-12, atol=0.0) and n_near == want_near and pairs == want_pairs
    assert (n < 5 or want_near > 0) and np.array_equal(separations(poses, rows)[0], closest)


def _poison_r2(monkeypatch):
    """Every run starts with R2's x NaN (so that airground itself ends it diverged)."""
    real = engine.init

    def poisoned(*args, **kwargs):
        state = real(*args, **kwargs)
        state.world.pose[1, 0] = np.nan
        return state

    monkeypatch.setattr(engine, "init", poisoned)


@pytest.fixture
def diverged(tmp_path, monkeypatch):
    """A run that airground itself ended diverged: R2's x is NaN from the start."""
    _poison_r2(monkeypatch)
    r = simulate(load_scenario("paper-3"))
    monkeypatch.undo()
    assert r.status.label == "diverged"
    return save_result(r, tmp_path / "diverged")


def test_a_diverged_run_breaks_a_rule_and_has_nothing_to_draw(diverged, capsys):
    code, captured = run_cli(["check", str(diverged)], capsys)
    assert code == 1
    assert "FAIL  completed" in captured.out and "FAIL  finite states" in captured.out
    assert "R2 not finite from t = 0 s" in captured.out and "PASS  summary" in captured.out
    for argv in READERS[1:]:
        refused(capsys, [argv[0], str(diverged), *argv[1:]], "ugv.csv", "diverged", "nothing to draw")


@pytest.mark.slow
def test_a_run_that_diverged_late_is_drawn_up_to_its_last_finite_state(run, capsys):
    # The last logged time of R1 (and the UAV) become NaN, as a run that diverged there ends.
    edit_summary(run / "summary.json", status="diverged", diverged_vehicle="R1")
    edit_line(run / "ugv.csv", -3, lambda s: ",".join(v if k not in (2, 3) else "nan"
                                                      for k, v in enumerate(s.split(","))))
    code, captured = run_cli(["check", str(run)], capsys)
    assert code == 1 and "FAIL  finite states" in captured.out and "PASS  summary" in captured.out
    for argv in READERS[1:]:
        code, captured = run_cli([argv[0], str(run), *argv[1:]], capsys)
        assert code == 0, captured.err
        assert "diverged at t = 6 s; drawn up to t = 5.95 s" in captured.err
    assert "the figures show it up to t = 5.95 s" in (run / "index.html").read_text()


@pytest.mark.slow
def test_a_state_that_is_not_finite_mid_run_is_told_at_its_own_time(run, capsys):
    # A NaN written into R1's x at one logged time of a run that ended otherwise: the readers say when (that
    # time, not the run's end) and draw up to the time before.
    lines = (run / "ugv.csv").read_text().splitlines()
    k = 3 * 50 + 1  # R1's row of the 51st logged time
    t_bad = float(lines[k].split(",")[0])
    edit_line(run / "ugv.csv", k, lambda s: ",".join(v if j != 2 else "nan" for j, v in enumerate(s.split(","))))
    code, captured = run_cli(["figures", str(run)], capsys)
    assert code == 0, captured.err
    assert f"has states that are not finite at t = {t_bad:g} s; drawn up to t = " in captured.err, captured.err


def test_a_run_that_diverges_at_once_is_saved_without_figures(tmp_path, monkeypatch, capsys):
    _poison_r2(monkeypatch)
    out = tmp_path / "run"
    code, captured = run_cli(["run", "paper-3", "--out", str(out), "--animate", "--gif"], capsys)
    assert code == 1 and "diverged: R2" in captured.out and "nothing to draw" in captured.err
    assert json.loads((out / "summary.json").read_text())["status"] == "diverged"
    assert not list(out.glob("*.png")) and not list(out.glob("mission.*"))


@pytest.mark.slow
def test_a_view_that_cannot_be_written_is_one_sentence(run, capsys):
    (run / "distances.png").mkdir()  # a folder where a figure goes
    (run / "mission.gif").mkdir()
    for argv in (["figures", str(run)], ["report", str(run)], ["animate", str(run), "--gif"]):
        refused(capsys, argv, "cannot be written")


def test_a_folder_written_before_broadcasts_csv_logged_velocity_and_target_still_reads(run, capsys, tmp_path):
    """broadcasts.csv of older folders has the first five columns only: it reads with the four others unknown
    (NaN, null in the MCAP log), and every reader still works on it."""
    import json as json_mod

    from airground.sim import io

    whole = io.load_result(run).broadcasts
    lines = (run / "broadcasts.csv").read_text().splitlines()
    (run / "broadcasts.csv").write_text("".join(",".join(line.split(",")[:5]) + "\n" for line in lines))
    b = io.load_result(run).broadcasts
    assert np.array_equal(b[:, :5], whole[:, :5]) and np.isnan(b[:, 5:]).all() and len(b) > 1
    for argv in READERS:
        code, captured = run_cli([argv[0], str(run), *argv[1:]], capsys)
        assert code in (0, 1), (argv, captured.err)
    reader_mod = pytest.importorskip("mcap.reader")
    with open(next(run.glob("*.mcap")), "rb") as f:
        msgs = [json_mod.loads(m.data) for _, c, m in reader_mod.make_reader(f).iter_messages()
                if c.topic == "/network/uav_broadcast"]
    assert msgs and all(m["velocity"] == {"x": None, "y": None} for m in msgs)
    # a header that is neither is still one sentence
    (run / "broadcasts.csv").write_text("t_send,t_arrival,x,y\n")
    refused(capsys, ["check", str(run)], "broadcasts.csv", "header t_send,t_arrival,x,y,park_flag,vx,vy,tx,ty")


def test_logs_are_read_a_chunk_at_a_time_with_the_same_numbers_and_line_numbers(run, monkeypatch, capsys):
    """The logs are read in chunks of text (so that reading a long run needs about its numbers, not its text
    as Python strings): chunks of a few lines give the very arrays of one chunk, and a damaged line far into
    the file is named by its own line number."""
    from airground.sim import io

    whole = io.load_result(run)
    monkeypatch.setattr(io, "CSV_CHUNK_BYTES", 300)
    chunked = io.load_result(run)
    for name in ("ugv_t", "ugv_pose", "ugv_u", "ugv_phase", "uav_t", "uav_x", "uav_w", "uav_ref", "broadcasts"):
        assert np.array_equal(getattr(whole, name), getattr(chunked, name)), name
    lines = (run / "ugv.csv").read_text().splitlines(keepends=True)
    k = len(lines) - 7
    fields = lines[k].split(",")
    fields[2] = "x?"
    lines[k] = ",".join(fields)
    (run / "ugv.csv").write_text("".join(lines))
    refused(capsys, ["check", str(run)], "ugv.csv", f"line {k + 1}: x = 'x?' is not a number")


def test_a_users_file_under_a_views_name_is_never_written_over(run, capsys):
    # A file of the user's in a run's folder that bears a view's name (mission.mcap with their notes) was
    # written over by `export`; each view is now written only over a file of its own format.
    for name, argv in (("mission.mcap", ["export", str(run), "--mcap"]),
                       ("mission.rrd", ["export", str(run), "--rerun"]),
                       ("index.html", ["report", str(run)]), ("distances.png", ["figures", str(run)]),
                       ("mission.gif", ["animate", str(run), "--gif"])):
        (run / name).write_text("MY NOTES")
        refused(capsys, argv, name, "does not read as a view airground wrote", "never replaced")
        assert (run / name).read_text() == "MY NOTES"
        (run / name).unlink()
    code, _ = run_cli(["export", str(run), "--mcap"], capsys)
    assert code == 0
    first = (run / "mission.mcap").read_bytes()
    code, _ = run_cli(["export", str(run), "--mcap"], capsys)  # its own view it writes again
    assert code == 0 and (run / "mission.mcap").read_bytes() == first


def test_check_says_which_limit_a_run_went_over(run, capsys):
    """A limit lowered in the run's scenario.toml below what it drove: the line said '0.900 <= 0.5 m/s'."""
    lines = run_cli(["check", str(run)], capsys)[1].out.splitlines()
    [honest] = [s for s in lines if "actuator limits" in s]
    assert honest.startswith("PASS") and " <= 1 m/s" in honest and " > " not in honest, honest
    toml = run / "scenario.toml"
    toml.write_text(toml.read_text().replace("v_max = 1.0", "v_max = 0.5"))
    code, captured = run_cli(["check", str(run)], capsys)
    [line] = [s for s in captured.out.splitlines() if "actuator limits" in s]
    assert code == 1 and line.startswith("FAIL") and " > 0.5 m/s" in line and "rad/s" in line, line
