"""Scenario files: validation with one clear sentence per error, defaults, round trips, documentation."""

import math
import re
import subprocess
import sys
from dataclasses import fields
from pathlib import Path

import pytest

from airground import ScenarioError, load_scenario
from airground.scenario import SECTIONS, TOP_LEVEL, builtin_names, scenario_from_dict
from helpers import repo_module

DOCS = Path(__file__).resolve().parents[1] / "docs" / "scenario.md"

MINIMAL = """
[target]
position = [1.0, 2.0]
[ugv]
poses = [[-10.0, -8.0, 0.0], [10.0, -8.0, 1.5708], [10.0, 8.0, 3.1416]]
[uav]
position = [-12.0, -9.0, 3.0]
"""


def write(tmp_path, text, name="mine.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_builtins_load_and_match_the_paper():
    assert {"paper-3", "paper-5"} <= set(builtin_names())
    p3 = load_scenario("paper-3")
    assert p3.n_ugv == 3 and p3.d_neigh == pytest.approx(3.464, abs=1e-3)
    p5 = load_scenario("paper-5")
    assert p5.n_ugv == 5 and p5.formation.d_targ == 2.5 and p5.d_neigh == pytest.approx(2.939, abs=1e-3)
    assert (0.0, -8.0) in [pose[:2] for pose in p5.ugv.poses]
    for sc in (p3, p5):
        assert sc.formation.spacing == "paper" and sc.avoidance.method == "region"
        assert sc.network.uav_rate_hz == 1.0 and sc.network.uav_delay_s == 0.5
        assert sc.network.ugv_delay_s == 0.1 and sc.coordination.k_lin == 0.5


def test_minimal_file_gets_documented_defaults(tmp_path):
    sc = load_scenario(write(tmp_path, MINIMAL))
    assert sc.name == "mine" and sc.seed == 0 and sc.duration == 300.0
    assert sc.formation.d_targ == 2.0 and sc.formation.d_relax == 3.0
    assert sc.ugv.v_max == 1.0 and sc.ugv.w_max == pytest.approx(math.pi / 3)
    assert sc.uav.altitude == 3.0 and sc.uav.params == "bresciani"
    assert sc.formation.spacing == "even"


@pytest.mark.parametrize("edit,words", [
    ("[formation]\nd_targ = -1.0\n", ["mine.toml", "formation.d_targ", "-1.0", "> 0"]),
    ("[formation]\nbogus = 1\n", ["mine.toml", "unknown key formation.bogus", "d_targ"]),
    ("surprise = 1\n", ["unknown key surprise"]),
    ("[network]\nuav_rate_hz = 0.0\n", ["network.uav_rate_hz", "> 0"]),
    ("[network]\nuav_delay_s = nan\n", ["network.uav_delay_s", "finite"]),
    ("[uav]\nparams = 'dji'\n", ["uav.params", "'bresciani', 'os4'"]),
    ("[coordination]\nk_lin = 'fast'\n", ["coordination.k_lin", "a number"]),
    ("seed = 1.5\n", ["seed", "an integer"]),
    ("[sim]\nugv_dt = 0.0105\n", ["sim.ugv_dt", "whole multiple"]),
    ("[log]\nugv_rate_hz = 1e-20\n", ["log.ugv_rate_hz", ">= 1e-06"]),
    ("[paper]\nneighbour_pairs = ['R1-R2', 'R2-R3']\nneighbour_actual = [3.0]\n",
     ["paper.neighbour_actual", "one number per pair", "(2)"]),
    ("[paper]\nneighbour_pairs = ['R1-R2']\nneighbour_error_pct = [1.0, 2.0, 3.0]\n", ["paper.neighbour_error_pct"]),
    ("[paper]\nneighbour_pairs = ['R1-R2', 'foo']\n", ["paper.neighbour_pairs[1]", "'foo'", "R1-R2"]),
    ("[log]\nuav_rate_hz = 1e-20\n", ["log.uav_rate_hz", ">= 1e-06"]),
])
def test_bad_values_name_file_key_and_what_is_allowed(tmp_path, edit, words):
    text = MINIMAL
    if edit.startswith("["):
        section = edit.split("]")[0] + "]"
        text = text.replace(section + "\n", edit) if section in text else text + edit
    else:
        text = edit + text
    with pytest.raises(ScenarioError) as e:
        load_scenario(write(tmp_path, text))
    msg = str(e.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg


def test_replace_and_load_refuse_what_is_no_key_or_no_scenario():
    sc = load_scenario("paper-3")
    for dotted in ("network.uav_delay_s.x", "seed.x", "duration.x"):
        with pytest.raises(ScenarioError, match=f"{dotted} is not a scenario key: .* is a value, not a section"):
            sc.replace(**{dotted: 1})
    for bad in (b"paper-3", None, 3, sc.to_dict()):
        with pytest.raises(ScenarioError, match="is not a scenario; give a built-in name") as e:
            load_scenario(bad)
        assert len(str(e.value)) < 200  # a dict is named, not printed whole


def test_an_empty_name_or_a_folder_is_not_a_scenario_file(tmp_path):
    with pytest.raises(ScenarioError, match="the scenario is an empty name; .*paper-3"):
        load_scenario("")
    with pytest.raises(ScenarioError, match=f"{tmp_path} is a folder; give a scenario file"):
        load_scenario(tmp_path)


def test_the_uav_starts_on_or_above_the_ground(tmp_path):
    with pytest.raises(ScenarioError, match=r"uav.position = \[-12.0, -9.0, -3.0\].*z >= 0"):
        load_scenario(write(tmp_path, MINIMAL.replace("[-12.0, -9.0, 3.0]", "[-12.0, -9.0, -3.0]")))
    ground = MINIMAL.replace("[-12.0, -9.0, 3.0]", "[-12.0, -9.0, 0.0]")
    assert load_scenario(write(tmp_path, ground)).uav.position[2] == 0.0


def test_structural_errors(tmp_path):
    with pytest.raises(ScenarioError, match="missing required table \\[ugv\\]"):
        load_scenario(write(tmp_path, "[target]\nposition = [0.0, 0.0]\n[uav]\nposition = [0.0, 0.0, 1.0]\n"))
    one = MINIMAL.replace("poses = [[-10.0, -8.0, 0.0], [10.0, -8.0, 1.5708], [10.0, 8.0, 3.1416]]",
                          "poses = [[0.0, 0.0, 0.0]]")
    with pytest.raises(ScenarioError, match="at least 2 poses"):
        load_scenario(write(tmp_path, one))
    close = MINIMAL.replace("[10.0, -8.0, 1.5708]", "[-10.1, -8.0, 1.5708]")
    with pytest.raises(ScenarioError, match="UGVs 1 and 2 start"):
        load_scenario(write(tmp_path, close))
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(write(tmp_path, "[target\n"))
    with pytest.raises(ScenarioError, match="no such scenario file or built-in"):
        load_scenario("no-such-thing")
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "missing.toml")


def test_values_and_files_are_told_as_the_user_wrote_them(tmp_path):
    # TOML's own spelling, not Python's repr (True, datetime.date(1979, 5, 27)); a byte order mark named as
    # such; a path that exists but is no regular file not called missing.
    with pytest.raises(ScenarioError, match=r"mine.toml: duration = true is not allowed; it must be a number"):
        load_scenario(write(tmp_path, "duration = true\n" + MINIMAL))
    with pytest.raises(ScenarioError, match=r"duration = 1979-05-27 is not allowed"):
        load_scenario(write(tmp_path, "duration = 1979-05-27\n" + MINIMAL))
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + MINIMAL.encode())
    with pytest.raises(ScenarioError, match=r"bom.toml: not valid TOML: it starts with a byte order mark \(BOM\)"):
        load_scenario(bom)
    with pytest.raises(ScenarioError, match=r"^/dev/null: not a regular scenario file\.$"):
        load_scenario("/dev/null")


def test_a_ugv_that_starts_on_the_target_is_refused(tmp_path):
    # It stood still for ever under the even law (no bearing from the target to take): the target is under it.
    on = MINIMAL.replace("[-10.0, -8.0, 0.0]", "[1.1, 2.0, 0.0]")  # 0.1 m from the target at (1, 2)
    with pytest.raises(ScenarioError, match=r"ugv.poses\[0\] = \[1.1, 2.0, 0.0\] is not allowed; UGV 1 starts "
                                            r"0.1 m from the target, within ugv.radius = 0.2 m"):
        load_scenario(write(tmp_path, on))
    beside = MINIMAL.replace("[-10.0, -8.0, 0.0]", "[1.25, 2.0, 0.0]")
    assert load_scenario(write(tmp_path, beside)).ugv.poses[0][0] == 1.25


def test_a_neighbour_distance_no_formation_on_the_circle_meets():
    """Three UGVs on a 2 m circle are 3.464 m apart when evenly spaced, and no other distance holds between each
    and both its neighbours. The even law, which spaces them so whatever d_neigh says, refuses d_neigh = 3.0
    (it ran "done" with a 15.5 % neighbour error against it); the paper's law, whose eq 2 takes it, is warned.
    The paper's rounded 3.46 m (within 1 %) is taken as it is."""
    from airground.scenario import cautions

    p3 = load_scenario("paper-3")
    even = p3.replace(**{"formation.spacing": "even"})
    with pytest.raises(ScenarioError, match=r"formation.d_neigh = 3.0 is not allowed; the even law spaces 3 UGVs on "
                                            r"the circle of formation.d_targ = 2 m 3.464 m apart .* within 1 % of "
                                            r"3.464 m\.$"):
        even.replace(**{"formation.d_neigh": 3.0})
    assert even.replace(**{"formation.d_neigh": 3.46}).d_neigh == 3.46 and cautions(even) == []
    (warning,) = cautions(p3.replace(**{"formation.d_neigh": 3.0}))
    assert warning.startswith("formation.d_neigh = 3 m is not the 3.464 m between neighbours of 3 UGVs")
    assert cautions(p3.replace(**{"formation.d_neigh": 3.46})) == []


def test_a_table_for_a_section_changes_its_keys_and_keeps_the_others():
    # replace(network={"loss": 0.1}) gave a [network] of defaults but loss: lossy-links lost its jitter,
    # outage and range without a word (a sweep axis network = [{loss = 0.1}] too).
    sc = load_scenario("lossy-links")
    changed = sc.replace(network={"loss": 0.1})
    assert changed.network == sc.replace(**{"network.loss": 0.1}).network
    assert (changed.network.loss, changed.network.jitter_s, changed.network.ugv_range) == (0.1, 0.2, 10.0)
    assert changed.network.outages == sc.network.outages
    with pytest.raises(ScenarioError, match="unknown key network.bogus"):
        sc.replace(network={"bogus": 1})


def test_round_trip_and_replace():
    sc = load_scenario("paper-5")
    again = scenario_from_dict(sc.to_dict(), sc.source)
    assert again == sc
    changed = sc.replace(**{"network.uav_delay_s": 1.0})
    assert changed.network.uav_delay_s == 1.0 and changed.formation == sc.formation
    with pytest.raises(ScenarioError, match="network.uav_delay_s"):
        sc.replace(**{"network.uav_delay_s": -1.0})


def test_replace_takes_numpy_numbers_as_python_ones_and_refuses_bools():
    """A value computed with numpy is a number (as values.is_number says everywhere else) and is stored as a
    Python one, so that the scenario still writes as TOML; True is neither a speed nor a coordinate."""
    import numpy as np
    import tomli_w

    sc = load_scenario("paper-3").replace(**{"ugv.v_max": np.float32(0.5), "seed": np.int64(4),
                                             "target.position": [np.float64(1.0), np.int32(2)]})
    assert (sc.ugv.v_max, sc.seed, sc.target.position) == (0.5, 4, (1.0, 2.0))
    assert type(sc.ugv.v_max) is float and type(sc.seed) is int
    assert "v_max = 0.5" in tomli_w.dumps(sc.to_dict())
    for bad, words in (({"ugv.v_max": True}, "ugv.v_max = true is not allowed; it must be a number"),
                       ({"seed": 2.0}, "seed = 2.0 is not allowed; it must be an integer"),
                       ({"target.position": [True, 0.0]}, "it must be a list of 2 finite numbers")):
        with pytest.raises(ScenarioError, match=re.escape(words)):
            sc.replace(**bad)


def test_every_key_is_documented_and_the_page_is_current():
    scenario_doc = repo_module("tools", "scenario_doc")
    text = DOCS.read_text()
    assert scenario_doc.render(text) == text, "run: python tools/scenario_doc.py"
    for k in TOP_LEVEL:
        assert f"`{k}`" in text, k
    for name, cls in SECTIONS.items():
        assert f"[{name}]" in text, name
        for f in fields(cls):
            assert f"`{f.name}`" in text, f"{name}.{f.name}"


@pytest.mark.slow
def test_cli_bad_scenario_is_one_sentence_and_exit_2(tmp_path):
    bad = write(tmp_path, MINIMAL + "[formation]\nd_targ = -2.0\n")
    p = subprocess.run([sys.executable, "-m", "airground.cli", "run", str(bad), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "formation.d_targ" in lines[0] and str(bad) in lines[0]
    assert not (tmp_path / "o").exists()
    p = subprocess.run([sys.executable, "-m", "airground.cli", "run"], capture_output=True, text=True)
    assert p.returncode == 2 and "Traceback" not in p.stderr


def test_an_override_is_a_dotted_key_and_a_toml_value():
    from airground.scenario import override_of

    assert override_of("sim.ugv_dt=0.1") == ("sim.ugv_dt", 0.1)
    assert override_of(' formation.spacing = "paper"') == ("formation.spacing", "paper")
    assert override_of("network.outages=[[1, 2]]") == ("network.outages", [[1, 2]])
    for bad in ("sim.ugv_dt", "=0.1", "formation.spacing=paper"):
        with pytest.raises(ScenarioError, match=rf"^--set {re.escape(bad)} is not allowed; give KEY=VALUE"):
            override_of(bad)
