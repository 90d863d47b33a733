"""Fuzz of the readers (beside the scenario fuzz of test_properties.py): check, report, animate, export and
figures on results folders mutated by truncations, edits, deletions and garbage bytes never end in a
traceback: exit 0 or 1 with their output, or exit 2 with one sentence."""

import re
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from airground import load_scenario, simulate
from airground.cli import main
from airground.report import animation, figures
from airground.sim.io import save_result

FILES = ["summary.json", "ugv.csv", "uav.csv", "broadcasts.csv", "tracking.csv", "scenario.toml"]
NUMBERS = ["nan", "inf", "-inf", "-1", "0", "1e308", "-1e308", "1e-320", "1e999", "0.5", "-0.0", "3", "1e6", "1e12"]
VALUES = ["nan", "inf", "-inf", "-1", "0", "1e308", "-1e308", "1e-320", "", "x", "null", "true", "[]", "{}",
          "\"R9\"", "1e999", "123456789012345678901234567890", "0.5", "-0.0", "DONE", "R1"]
NUMBER = re.compile(rb"-?\d+(\.\d+)?([eE][-+]?\d+)?")


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """A short run with everything the readers read: a failure, an obstacle, a moving target, broadcasts."""
    sc = load_scenario("paper-3").replace(**{
        "duration": 2.0, "failures": [{"ugv": "R3", "at": 1.0}], "target.waypoints": [[1.5, 0.5, 0.5]],
        "obstacles": [{"center": [0.0, -7.0], "radius": 0.5}], "network.uav_rate_hz": 5.0})
    return save_result(simulate(sc), tmp_path_factory.mktemp("fuzz") / "run")


@st.composite
def mutation(draw):
    """One to three changes to the files of a run."""
    changes = []
    for _ in range(draw(st.integers(1, 3))):
        name = draw(st.sampled_from(FILES))
        kind = draw(st.sampled_from(["truncate", "delete", "garbage", "bytes", "value", "line", "swap", "insert",
                                     "empty", "folder", "number", "number", "number", "number"]))
        values = NUMBERS if kind == "number" else VALUES
        changes.append((name, kind, draw(st.integers(0, 2**31 - 1)), draw(st.sampled_from(values)),
                        draw(st.binary(min_size=1, max_size=16))))
    return changes


def apply(folder: Path, changes):
    for name, kind, n, value, junk in changes:
        path = folder / name
        if not path.is_file():
            continue
        data = path.read_bytes()
        lines = data.splitlines(keepends=True)
        if kind == "truncate":
            data = data[:n % (len(data) + 1)]
        elif kind == "delete":
            path.unlink()
            continue
        elif kind == "folder":
            path.unlink()
            path.mkdir()
            continue
        elif kind == "garbage":
            data = junk * (1 + n % 50)
        elif kind == "bytes":
            data = bytearray(data)
            for k, b in enumerate(junk):
                if data:
                    data[(n + 7919 * k) % len(data)] = b
            data = bytes(data)
        elif kind in ("value", "number"):
            numbers = list(NUMBER.finditer(data))
            if numbers:
                m = numbers[n % len(numbers)]
                data = data[:m.start()] + value.encode() + data[m.end():]
        elif kind == "line" and lines:
            k = n % len(lines)
            lines[k:k + 1] = [] if n % 2 else [lines[k], lines[k]]  # a line deleted or doubled
            data = b"".join(lines)
        elif kind == "swap" and len(lines) > 2:
            i, j = n % len(lines), (n // 7) % len(lines)
            lines[i], lines[j] = lines[j], lines[i]
            data = b"".join(lines)
        elif kind == "insert":
            k = n % (len(data) + 1)
            data = data[:k] + junk + data[k:]
        elif kind == "empty":
            data = b""
        path.write_bytes(data)


COMMANDS = [["report"], ["animate", "--gif"], ["export", "--mcap"], ["figures"]]


@pytest.mark.slow
@settings(max_examples=240, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(changes=mutation(), view=st.sampled_from(COMMANDS))
def test_mutated_results_folders_never_give_a_traceback(base, capsys, monkeypatch, changes, view):
    monkeypatch.setattr(figures, "DPI", 20)  # the same drawing, fewer pixels: the fuzz is about reading
    monkeypatch.setitem(animation.DEFAULTS["gif"], "dpi", 15)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "run"
        shutil.copytree(base, folder)
        apply(folder, changes)
        for argv in (["check", str(folder)], [view[0], str(folder), *view[1:]]):
            code = main(argv)
            err = capsys.readouterr().err
            assert code in (0, 1, 2), (argv, changes, code)
            assert "Traceback" not in err
            if code == 2:  # one sentence naming the file
                assert err.count("\n") == 1 and err.startswith("airground: ") and str(folder) in err, (argv, err)
