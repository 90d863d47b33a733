"""Figures, animation, HTML report, MCAP and Rerun logs of one paper-3 run, each read back and checked."""

import json
import math
import shutil
from html.parser import HTMLParser

import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

from airground import load_scenario, simulate
from airground.geometry import wrap
from airground.report import FIGURES, write_animation, write_figures, write_mcap, write_report, write_rerun
from airground.report.animation import frame_times
from airground.report.figures import (
    plot_distances,
    plot_trajectories_3d,
    plot_trajectories_xy,
    plot_uav_position,
    received_broadcast,
    snapshot_times,
)
from airground.sim.io import save_result

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """paper-3 simulated once, saved, with figures, an mp4 animation and the report written into its folder."""
    result = simulate(load_scenario("paper-3"))
    out = save_result(result, tmp_path_factory.mktemp("paper-3"))
    figures = write_figures(result, out)
    mp4 = write_animation(result, out / "mission.mp4")
    report = write_report(out)
    return dict(result=result, dir=out, figures=figures, mp4=mp4, report=report)


# ---- figures ----------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_every_figure_is_a_readable_nonblank_png(run):
    assert [p.name for p in run["figures"]] == [f"{name}.png" for name in FIGURES]
    for path in run["figures"]:
        assert path.read_bytes()[:8] == PNG_MAGIC, path.name
        with Image.open(path) as img:
            assert img.width >= 600 and img.height >= 400, (path.name, img.size)
            rgb = np.asarray(img.convert("RGB"))
        assert rgb.std() > 10, path.name
        packed = rgb.reshape(-1, 3).astype(np.int64) @ np.array([1 << 16, 1 << 8, 1])
        assert len(np.unique(packed)) > 20, path.name


def test_a_robot_has_one_colour_in_every_figure(run):
    r = run["result"]

    def colour_of(fig, label):
        return {line.get_color() for ax in fig.axes for line in ax.get_lines() if line.get_label() == label}

    for name in r.scenario.ugv_names:
        seen = colour_of(plot_trajectories_xy(r), name) | colour_of(plot_distances(r), name)
        assert len(seen) == 1, (name, seen)
    assert len({next(iter(colour_of(plot_trajectories_xy(r), n))) for n in r.scenario.ugv_names}) == r.n_ugv


def test_plots_draw_into_given_axes_and_refuse_wrong_ones(run):
    r = run["result"]
    fig = Figure()
    ax = fig.add_subplot()
    assert plot_trajectories_xy(r, ax) is fig
    assert len(ax.get_lines()) > r.n_ugv
    with pytest.raises(ValueError, match="3D Axes"):
        plot_trajectories_3d(r, ax)
    with pytest.raises(ValueError, match="3 Axes"):
        plot_uav_position(r, [ax])


def test_snapshot_times_run_from_start_to_end(run):
    r = run["result"]
    times = [t for _, t in snapshot_times(r)]
    assert times[0] == r.ugv_t[0] and times[-1] == r.ugv_t[-1]
    assert times == sorted(times) and 0 < times[1] < times[2] < times[3]


def test_the_ugvs_hold_the_latest_arrived_broadcast(run):
    r = run["result"]
    b = r.broadcasts
    times = np.linspace(0.0, r.t_end, 97)
    for t, row in zip(times, received_broadcast(r, times)):
        arrived = np.flatnonzero(b[:, 1] <= t)
        if len(arrived) == 0:
            assert row == -1
        else:
            assert b[row, 1] == b[arrived, 1].max()
            assert b[row, 0] < t or math.isclose(b[row, 0], t)


# ---- animation --------------------------------------------------------------------------------------------

def test_mp4_is_an_mp4_with_every_frame(run):
    import imageio_ffmpeg

    data = run["mp4"].read_bytes()
    assert len(data) > 50_000
    assert data[4:8] == b"ftyp"
    n_frames, _ = imageio_ffmpeg.count_frames_and_secs(str(run["mp4"]))
    assert n_frames == len(frame_times(run["result"], 20))


def test_gif_animation(run, tmp_path):
    path = write_animation(run["result"], tmp_path / "a.gif", max_frames=4)
    with Image.open(path) as img:
        assert img.format == "GIF" and img.n_frames == 4 and img.width >= 400


def test_unknown_animation_format_is_refused(run, tmp_path):
    with pytest.raises(ValueError, match="mp4"):
        write_animation(run["result"], tmp_path / "a.avi")


# ---- HTML report ------------------------------------------------------------------------------------------

class _Cells(HTMLParser):
    """Collects the text of cells with a data-key attribute, and the src of images and videos."""

    def __init__(self):
        super().__init__()
        self.cells, self.sources, self._key = {}, [], None

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if "data-key" in attrs:
            self._key = attrs["data-key"]
        if tag in ("img", "video") and "src" in attrs:
            self.sources.append((tag, attrs["src"]))

    def handle_data(self, data):
        if self._key is not None:
            self.cells[self._key] = data.strip()
            self._key = None


def _lookup(summary, dotted):
    node = summary
    for part in dotted.split("."):
        node = node[int(part)] if isinstance(node, list) else node[part]
    return node


def test_report_numbers_equal_summary_json(run):
    summary = json.loads((run["dir"] / "summary.json").read_text())
    page = _Cells()
    page.feed(run["report"].read_text())
    for k in range(summary["n_ugv"]):
        for field, digits in (("desired", 3), ("actual", 3), ("error_pct", 2)):
            for table in ("distance_to_target", "neighbour_distance"):
                assert len(page.cells[f"{table}.{k}.{field}"].split(".")[1]) >= digits
    assert len(page.cells) > 3 * 2 * summary["n_ugv"]
    assert {"t_formation", "t_bound", "t_done_over_t_bound"} <= set(page.cells)
    for key, text in page.cells.items():
        value = _lookup(summary, key)
        if isinstance(value, float):
            digits = len(text.split(".")[1])
            assert float(text) == round(value, digits), key
        else:
            assert text == str(value), key


def test_report_is_self_contained_with_figures_and_video(run):
    page = _Cells()
    page.feed(run["report"].read_text())
    assert all(src.startswith("data:") for _, src in page.sources)
    assert sum(tag == "img" for tag, _ in page.sources) == len(FIGURES)
    assert [src[:20] for tag, src in page.sources if tag == "video"] == ["data:video/mp4;base6"]
    assert "Ulun and Unel, Table I" in run["report"].read_text()


def test_report_makes_missing_figures(run, tmp_path):
    d = tmp_path / "run"
    shutil.copytree(run["dir"], d)
    for name in ("distances.png", "uav_attitude.png", "mission.mp4", "index.html"):
        (d / name).unlink()
    write_report(d)
    assert (d / "distances.png").read_bytes()[:8] == PNG_MAGIC
    assert (d / "uav_attitude.png").is_file()
    assert "<video" not in (d / "index.html").read_text()


# ---- MCAP and Rerun logs (the `logs` extra) ---------------------------------------------------------------

def _yaw(q):
    x, y, z, w = (q[k] for k in "xyzw")
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


@pytest.mark.slow
def test_mcap_holds_every_robot_the_run_times_and_final_poses(run, tmp_path):
    reader_mod = pytest.importorskip("mcap.reader")
    r = run["result"]
    path = write_mcap(r, tmp_path / "run.mcap")
    with open(path, "rb") as f:
        reader = reader_mod.make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic: c for c in summary.channels.values()}
        ugv_topics = sorted(t for t in topics if t.startswith("/ugv/") and t.endswith("/pose"))
        assert ugv_topics == [f"/ugv/{n}/pose" for n in r.scenario.ugv_names]
        for t in ("/uav/pose", "/virtual_leader", "/network/uav_broadcast", "/ugv/phase", "/tf"):
            assert t in topics
        schemas = {s.id: s for s in summary.schemas.values()}
        assert schemas[topics["/ugv/R1/pose"].schema_id].name == "foxglove.PoseInFrame"
        assert schemas[topics["/tf"].schema_id].name == "foxglove.FrameTransforms"
        assert all(schemas[c.schema_id].encoding == "jsonschema" and c.message_encoding == "json"
                   for c in topics.values())
        assert summary.statistics.message_start_time == 0
        assert summary.statistics.message_end_time == round(r.t_end * 1e9)
        last, broadcasts = {}, []
        for _, channel, message in reader.iter_messages():
            msg = json.loads(message.data)
            last[channel.topic] = (message.log_time, msg)
            if channel.topic == "/network/uav_broadcast":
                broadcasts.append((message.publish_time, message.log_time, msg))
    for i, name in enumerate(r.scenario.ugv_names):
        log_time, msg = last[f"/ugv/{name}/pose"]
        assert log_time == round(r.ugv_t[-1] * 1e9)
        p = msg["pose"]["position"]
        x, y, psi = r.final_poses[i]
        assert abs(p["x"] - x) < 1e-6 and abs(p["y"] - y) < 1e-6 and p["z"] == 0.0
        assert abs(wrap(_yaw(msg["pose"]["orientation"]) - psi)) < 1e-6
    held = r.broadcasts[r.broadcasts[:, 1] <= r.t_end]
    assert len(broadcasts) == len(held)
    for (t_pub, t_log, msg), row in zip(broadcasts, held):
        assert (t_pub, t_log) == (round(row[0] * 1e9), round(row[1] * 1e9))
        assert msg["virtual_leader"]["x"] == row[2] and msg["park_flag"] == bool(row[4])
        assert (msg["velocity"]["x"], msg["velocity"]["y"], msg["target"]["x"], msg["target"]["y"]) == tuple(row[5:9])
    assert [p["code"] for p in last["/ugv/phase"][1]["phases"]] == r.ugv_phase[-1].tolist()


def test_rrd_holds_every_robot_the_run_times_and_final_poses(run, tmp_path):
    chunk_mod = pytest.importorskip("rerun.chunk")
    r = run["result"]
    path = write_rerun(r, tmp_path / "run.rrd")
    chunks = chunk_mod.RrdReader(path).stream().to_chunks()
    entities = {c.entity_path for c in chunks}
    assert sorted(e for e in entities if e.count("/") == 3 and e.startswith("/world/ugv/")) == [
        f"/world/ugv/{n}" for n in r.scenario.ugv_names]
    assert {"/world/uav", "/world/virtual_leader", "/world/received_broadcast", "/world/circle"} <= entities
    times = np.concatenate([c.to_record_batch().column("sim_time").cast("int64").to_numpy()
                            for c in chunks if "sim_time" in c.timeline_names])
    assert times.min() == 0 and times.max() == round(r.t_end * 1e9)

    def last_row(entity, column):
        rows = [c.to_record_batch() for c in chunks if c.entity_path == entity and not c.is_static]
        batch = max(rows, key=lambda b: b.column("sim_time").cast("int64").to_numpy().max())
        k = int(np.argmax(batch.column("sim_time").cast("int64").to_numpy()))
        return np.asarray(batch.column(column)[k].as_py(), dtype=float)

    for i, name in enumerate(r.scenario.ugv_names):
        np.testing.assert_allclose(last_row(f"/state/ugv/{name}/pose", "Scalars:scalars"), r.final_poses[i],
                                   rtol=0, atol=1e-9)
        position = last_row(f"/world/ugv/{name}", "Points3D:positions")[0]
        np.testing.assert_allclose(position, [*r.final_poses[i, :2], 0.0], rtol=0, atol=1e-6)


def test_rrd_of_the_same_run_holds_the_same_data(run, tmp_path):
    """The one file of a run that is not the same bytes twice: Rerun stamps every row with a unique id and the
    recording with its start time and its own id. Everything else, entity by entity and column by column, is."""
    chunk_mod = pytest.importorskip("rerun.chunk")

    def data(path):
        out = []
        for c in chunk_mod.RrdReader(path).stream().to_chunks():
            b = c.to_record_batch()
            out.append((c.entity_path, [(n, b.column(n)) for n in b.schema.names
                                        if n not in ("rerun.controls.RowId", "RecordingInfo:start_time")]))
        return out

    a, b = (data(write_rerun(run["result"], tmp_path / f"{k}.rrd")) for k in "ab")
    assert [e for e, _ in a] == [e for e, _ in b] and len(a) > 20
    for (entity, x), (_, y) in zip(a, b):
        assert [n for n, _ in x] == [n for n, _ in y], entity
        assert all(u.equals(v) for (_, u), (_, v) in zip(x, y)), entity


def test_rrd_draws_the_obstacles_and_a_moving_targets_path(tmp_path):
    chunk_mod = pytest.importorskip("rerun.chunk")
    from airground import load_scenario, simulate

    sc = load_scenario("obstacles").replace(**{"duration": 1.0, "target.waypoints": [[5.0, 0.5, 0.5]]})
    path = write_rerun(simulate(sc), tmp_path / "obstacles.rrd")
    chunks = chunk_mod.RrdReader(path).stream().to_chunks()
    strips = [c.to_record_batch().column("LineStrips3D:strips")[0].as_py() for c in chunks
              if c.entity_path == "/world/obstacles"]
    assert len(strips) == 1 and len(strips[0]) == len(sc.obstacles)
    assert "/world/target/path" in {c.entity_path for c in chunks}


@pytest.mark.parametrize("writer, module", [(write_mcap, "mcap.writer"), (write_rerun, "rerun")])
def test_log_writers_name_the_extra_when_it_is_missing(run, tmp_path, monkeypatch, writer, module):
    monkeypatch.setitem(__import__("sys").modules, module, None)
    with pytest.raises(ImportError, match=r"pip install 'airground\[logs\]'"):
        writer(run["result"], tmp_path / "log")


@pytest.mark.slow
def test_cli_run_writes_every_file_and_the_report(tmp_path, capsys):
    from airground.cli import main

    out = tmp_path / "paper-3"
    assert main(["run", "paper-3", "--out", str(out), "--animate", "--mcap", "--rerun"]) == 0
    assert main(["report", str(out)]) == 0
    for name in (*[f"{f}.png" for f in FIGURES], "mission.mp4", "mission.mcap", "mission.rrd", "index.html",
                 "summary.json", "ugv.csv", "uav.csv"):
        assert (out / name).stat().st_size > 1000, name
    bare = tmp_path / "bare"
    assert main(["run", "paper-3", "--out", str(bare), "--no-figures"]) == 0
    assert not list(bare.glob("*.png"))
    assert main(["figures", str(bare)]) == 0 and len(list(bare.glob("*.png"))) == len(FIGURES)
    assert main(["animate", str(tmp_path / "nowhere")]) == 2
    assert "no saved run" in capsys.readouterr().err


# ---- figures at every team size ---------------------------------------------------------------------------

def _drawn(fig):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig).draw()
    return fig


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper-5", "even-50"])
def test_figures_and_animation_draw_without_a_matplotlib_warning(name, tmp_path, request):
    import warnings

    result = request.getfixturevalue(name.replace("-", ""))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        write_figures(result, tmp_path)
        write_animation(result, tmp_path / "a.gif", max_frames=3)


@pytest.mark.slow
def test_a_big_team_has_a_colour_bar_and_no_legend_entry_per_ugv(even50):
    from matplotlib.collections import LineCollection

    from airground.report.style import LEGEND_MAX

    assert even50.n_ugv > LEGEND_MAX
    for name, plot in FIGURES.items():
        fig = _drawn(plot(even50))
        texts = [t.get_text() for leg in [*fig.legends, *(ax.get_legend() for ax in fig.axes)] if leg
                 for t in leg.get_texts()]
        assert not {f"R{k}" for k in range(1, even50.n_ugv + 1)} & set(texts), name
        assert len(texts) <= 12, (name, texts)
        # One artist for the whole team: the artists do not grow with the team.
        assert sum(len(ax.get_lines()) for ax in fig.axes) < even50.n_ugv, name
        if name.startswith(("trajectories", "formation", "distances")):
            assert any(ax.get_ylabel().startswith("UGV, by number") or ax.get_xlabel().startswith("UGV, by number")
                       for ax in fig.axes), name
            assert any(isinstance(c, LineCollection) for ax in fig.axes for c in ax.collections), name


def test_a_small_team_keeps_a_legend_entry_per_ugv(run):
    r = run["result"]
    for plot in (plot_trajectories_xy, plot_distances):
        labels = [t.get_text() for ax in plot(r).axes if ax.get_legend() for t in ax.get_legend().get_texts()]
        assert set(r.scenario.ugv_names) <= set(labels)


def _overlap(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def test_event_labels_neither_overlap_nor_leave_the_figure(paper5):
    from airground.report.figures import milestones, plot_tracking

    r = paper5  # first ORIENT 79.3 s and all DONE 85.5 s, at the end of the axis
    assert [label for label, _ in milestones(r)][-2:] == ["first ORIENT", "all DONE"]
    for plot in (plot_distances, plot_tracking):
        fig = _drawn(plot(r))
        renderer = fig.canvas.get_renderer()
        tops = [child for ax in fig.axes for child in ax.child_axes]  # the secondary axes of the events
        labels = [t for top in tops for t in top.get_xticklabels()]
        assert len(tops) == 1 and [t.get_text()[:8] for t in labels][-2:] == ["first OR", "all DONE"]
        boxes = [t.get_window_extent(renderer) for t in labels]
        page = fig.bbox
        for k, b in enumerate(boxes):
            assert page.x0 <= b.x0 and b.x1 <= page.x1 and page.y0 <= b.y0 and b.y1 <= page.y1, plot.__name__
            assert not any(_overlap(b, c) for c in boxes[k + 1:]), plot.__name__


def test_events_close_in_time_share_one_label():
    from airground.report.figures import _mark_events

    fig = Figure()
    ax = fig.add_subplot()
    ax.set_xlim(0, 100)
    _mark_events([ax], [("a", 10.0), ("b", 11.0), ("c", 99.9)], 0.0, 100.0)
    top = [c for c in ax.child_axes][0]
    assert [t.get_text() for t in top.get_xticklabels()] == ["a 10.0 s\nb 11.0 s", "c 99.9 s"]


def test_tracking_axis_is_logarithmic_with_an_honest_floor(paper5):
    from airground.report.figures import FLOOR_M, FLOOR_PCT, plot_tracking

    r = paper5
    fig = _drawn(plot_tracking(r))
    errors, percent = fig.axes[:2]

    def series(ax):  # the data, not the event lines
        return [np.asarray(line.get_ydata()) for line in ax.get_lines() if len(line.get_ydata()) > 2]

    for ax, floor in ((errors, FLOOR_M), (percent, FLOOR_PCT)):
        assert ax.get_yscale() == "log"
        lowest = min(y.min() for y in series(ax))
        assert lowest >= floor and ax.get_ylim()[0] <= lowest
    # The UAV passes the target at about 20.5 s: that value is under the floor and drawn on it, in a band
    # that says so.
    assert series(errors)[0].min() == FLOOR_M
    assert any("drawn at 1 µm" in t.get_text() for t in errors.texts)
    assert not percent.texts  # nothing there is under its floor


def test_snapshots_of_a_team_that_starts_near_the_target_are_spread_in_time(even50):
    times = [t for _, t in snapshot_times(even50)]
    assert 0 == times[0] < times[1] < times[2] < times[3] == even50.ugv_t[-1]
    # Not the first sample (some UGVs start within 1.5 d_targ), nor the first UGV that comes in: the first time
    # a quarter of those that started farther out are within 1.5 d_targ (all still in COORD then).
    d = np.hypot(even50.ugv_pose[:, :, 0], even50.ugv_pose[:, :, 1])  # the target is at the origin
    near = d < 1.5 * even50.scenario.formation.d_targ
    came = np.count_nonzero(near & ~near[0], axis=1)
    assert times[2] == even50.ugv_t[np.argmax(came >= 50 // 4)] > even50.ugv_t[np.argmax(came >= 1)] > 0
    assert np.all(even50.ugv_phase[even50.ugv_t < times[2]] == 0)


@pytest.mark.slow
def test_report_of_a_big_team_folds_the_rows_per_ugv(even50, tmp_path):
    out = save_result(even50, tmp_path / "even-50")
    page = write_report(out).read_text()
    assert page.count("<details>") == 3 and "50 UGVs, largest error" in page
    cells = _Cells()
    cells.feed(page)
    assert "distance_to_target.49.actual" in cells.cells


def test_the_surround_time_in_chunks_of_rows_is_the_time_at_once(monkeypatch):
    """figures.surround_time reads the logs a chunk of rows at a time (so that a long run's temporaries stay
    small): chunks of a few rows give the same time as one chunk, on a run that surrounds and one that ends
    first."""
    from airground import metrics
    from airground.report import figures

    times = []
    for sc in (load_scenario("paper-3"), load_scenario("paper-3").replace(duration=5.0)):
        result = simulate(sc)
        whole = figures.surround_time(result)
        monkeypatch.setattr(metrics, "TRACKING_ROWS", 7)
        assert figures.surround_time(result) == whole
        monkeypatch.undo()
        times.append((whole, result.t_end))
    assert times[0][0] < times[0][1] and times[1][0] == times[1][1]  # the short run ends before any is near


def test_a_moving_target_is_drawn_where_it_is_and_a_failed_ugv_is_marked(tmp_path):
    """moving-target's last snapshot and trajectories drew the target and its circle where it started, (0, 0),
    while the team stood round (0, 6); failure's figures drew the failed R2 as any other UGV, with no event at
    20 s, and the report gave the six's d_neigh, 2.5 m, above tables measured against the five's."""
    from airground.metrics import target_position
    from airground.report.figures import milestones, plot_formation_snapshots

    def target_marks(fig):
        return [tuple(np.round(line.get_xydata()[0], 9)) for ax in fig.axes for line in ax.get_lines()
                if (line.get_label() or "").startswith("target T")]

    mt = simulate(load_scenario("moving-target"))
    end = tuple(np.round(target_position(mt, mt.t_end), 9))
    assert end != (0.0, 0.0) and target_marks(plot_trajectories_xy(mt)) == [end]
    assert target_marks(plot_formation_snapshots(mt))[-1] == end

    fail = simulate(load_scenario("failure"))
    assert ("R2 fails", 20.0) in milestones(fail)
    [cross] = [line for ax in plot_trajectories_xy(fail).axes for line in ax.get_lines()
               if line.get_label() == "failed UGV"]
    assert np.array_equal(cross.get_xydata()[0], fail.final_poses[1, :2])
    save_result(fail, tmp_path / "fail")
    write_report(tmp_path / "fail")
    page = (tmp_path / "fail" / "index.html").read_text()
    assert "d_neigh (m)</td><td>2.939</td>" in page and "failures</td><td>R2 at 20 s</td>" in page


def test_the_phase_strip_shows_the_phase_the_run_ends_on(run):
    """The team reaches DONE at the last logged row, so the strip drew DONE with no width and ended in PARK."""
    from airground.report.figures import plot_distances

    r = run["result"]
    strip = plot_distances(r).axes[2]
    right_edges = [path.vertices[:, 0].max() for bars in strip.collections for path in bars.get_paths()]
    assert strip.get_xlim()[1] > r.t_end and max(right_edges) > r.t_end
