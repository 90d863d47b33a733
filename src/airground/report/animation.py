"""Top-view animation of a run (MP4 through imageio-ffmpeg's bundled ffmpeg, or GIF through Pillow).

Frames are drawn by blitting: the static scene (target, circle, axes, legend) is rendered once and only the
moving artists are redrawn on top of it, so a few hundred frames take seconds."""

from pathlib import Path

import imageio_ffmpeg
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from PIL import Image

from ..brain.records import PHASE_NAMES
from ..metrics import target_position
from ..sim.io import final_name
from ..sim.result import SimResult
from .common import whole_or_absent
from .figures import index_at, received_broadcast
from .progress import progress_bar
from .style import (
    BROADCAST_COLOR,
    TARGET_COLOR,
    UAV_COLOR,
    circle_xy,
    draw_obstacles,
    draw_target,
    many,
    marker_area,
    obstacle_points,
    set_square_limits,
    ugv_colorbar,
    ugv_colors,
)

FIGSIZE = (9.6, 8.0)  # inches; at 100 dpi 960 x 800 px, both multiples of 16 as H.264 encoders like
TRAIL_S = 10.0  # length of the trails, s of simulated time
DEFAULTS = {"mp4": {"fps": 20, "dpi": 100}, "gif": {"fps": 10, "dpi": 60}}


def frame_times(result: SimResult, fps: float, speed: float | None = None, max_frames: int = 600) -> np.ndarray:
    """Simulated times (K,) s of the frames: speed s of simulation per s of video (default: a ~30 s video),
    at most max_frames of them, first and last sample included."""
    t0, t1 = float(result.ugv_t[0]), float(result.ugv_t[-1])
    if speed is None:
        speed = max(1.0, (t1 - t0) / 30.0)
    n = int(np.floor((t1 - t0) / speed * fps)) + 1
    return np.linspace(t0, t1, int(np.clip(n, 2, max(2, max_frames))))


class _Scene:
    """The figure of the animation and its moving artists; draw(t) renders the frame at time t (s)."""

    def __init__(self, result: SimResult, dpi: float):
        self.r = result
        sc = result.scenario
        self.fig = Figure(figsize=FIGSIZE, dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        ax = self.fig.add_axes((0.085, 0.07, 0.605, 0.86))
        self.ax = ax
        draw_target(ax, sc, mark=not sc.target.moves)  # (a moving one is drawn in each frame)
        draw_obstacles(ax, sc)
        pts = np.vstack([result.ugv_pose[:, :, :2].reshape(-1, 2), result.uav_x[:, :2], obstacle_points(sc)])
        half = set_square_limits(ax, pts.min(axis=0) - 1.0, pts.max(axis=0) + 1.0)
        ax.set_xlabel("X (m)")
        ax.set_ylabel("Y (m)")
        ax.grid(True, alpha=0.3)
        ax.set_title(f"{sc.name}: top view")
        n = result.n_ugv
        # A big team: one artist for all trails, no names, phases counted, colours along a colour bar.
        self.big = many(n)
        self.arrow = 0.05 * 2 * half
        if self.big:  # about the spacing on the circle, so that neighbours' arrows do not cover each other
            self.arrow = min(self.arrow, max(0.8 * sc.d_neigh, 0.01 * 2 * half))
        colors = ugv_colors(n)
        moving = dict(animated=True)
        if self.big:
            self.trails = [ax.add_collection(LineCollection([], colors=colors, lw=0.8, alpha=0.5, **moving))]
        else:
            self.trails = [ax.plot([], [], color=c, lw=1.2, alpha=0.6, **moving)[0] for c in colors]
        self.bodies = ax.scatter(result.ugv_pose[0, :, 0], result.ugv_pose[0, :, 1], s=marker_area(n, 70.0),
                                 color=colors, zorder=4, lw=0, **moving)
        self.headings = ax.quiver(result.ugv_pose[0, :, 0], result.ugv_pose[0, :, 1], np.zeros(n), np.zeros(n),
                                  color=colors, angles="xy", scale_units="xy", scale=1.0,
                                  width=0.006 if not self.big else 0.002, zorder=4, **moving)
        self.names = [] if self.big else [ax.text(0, 0, name, color=c, fontsize=9, fontweight="bold", **moving)
                                          for name, c in zip(sc.ugv_names, colors)]
        self.uav_trail = ax.plot([], [], color=UAV_COLOR, lw=0.8, alpha=0.5, **moving)[0]
        self.uav = ax.plot([], [], color=UAV_COLOR, marker="X", ms=11, ls="none", zorder=5, **moving)[0]
        self.leader = ax.plot([], [], color=UAV_COLOR, marker="o", mfc="none", ms=18, ls="none", zorder=5,
                              **moving)[0]
        self.heard = ax.plot([], [], color=BROADCAST_COLOR, marker="D", mfc="none", mew=2, ms=11, ls="none",
                             zorder=5, **moving)[0]
        self.lag = ax.plot([], [], color=BROADCAST_COLOR, ls="--", lw=1.2, **moving)[0]
        # A moving target: where it is now, with its circle (the static scene shows its start and path).
        self.target = ax.plot([], [], color=TARGET_COLOR, marker="x", ms=9, mew=2, ls="none", **moving)[0]
        self.circle = ax.plot([], [], color=TARGET_COLOR, ls="--", lw=1.0, **moving)[0]
        legend = [] if self.big else [Line2D([], [], color=c, marker="o", ls="none", label=name)
                                      for name, c in zip(sc.ugv_names, colors)]
        if self.big:
            legend.append(Line2D([], [], color="0.3", marker="o", ls="none", label=f"{n} UGVs (colour bar)"))
        legend += [Line2D([], [], color=UAV_COLOR, marker="X", ms=9, ls="none", label="UAV (top view)"),
                   Line2D([], [], color=UAV_COLOR, marker="o", mfc="none", ms=12, ls="none",
                          label="virtual leader\n(UAV projection)"),
                   Line2D([], [], color=BROADCAST_COLOR, marker="D", mfc="none", mew=2, ls="none",
                          label="virtual leader the\nUGVs last received"),
                   *ax.get_legend_handles_labels()[0]]
        self.fig.legend(handles=legend, loc="lower left", bbox_to_anchor=(0.71, 0.05), fontsize=9, frameon=False)
        x = 0.72
        self.clock = self.fig.text(x, 0.93, "", fontsize=13, fontweight="bold", va="top", **moving)
        self.altitude = self.fig.text(x, 0.885, "", fontsize=9, va="top", family="monospace", **moving)
        self.info = self.fig.text(x, 0.85, "", fontsize=9, va="top", family="monospace", **moving)
        if self.big:  # how many UGVs are in each phase, and the colour bar of their numbers
            self.phases = [self.fig.text(x, 0.70, "", fontsize=10, family="monospace", va="top", **moving)]
            self.fig.text(x, 0.735, "UGVs in each phase", fontsize=10, va="top")
            ugv_colorbar(self.fig, None, n, nbins=2, cax=self.fig.add_axes((x, 0.50, 0.22, 0.02)),
                         orientation="horizontal")
        else:
            self.phases = [self.fig.text(x, 0.70 - 0.035 * i, "", color=c, fontsize=10, family="monospace",
                                         va="top", **moving) for i, c in enumerate(colors)]
            self.fig.text(x, 0.735, "phases", fontsize=10, va="top")
        self.canvas.draw()
        self.static = self.canvas.copy_from_bbox(self.fig.bbox)
        # Two layers: texts that change now and then (phases, last broadcast) are drawn onto a copy of the
        # static scene only when they change; the moving artists are drawn on that every frame.
        self.slow = [self.info, *self.phases]
        self.slow_state = None
        self.background = self.static
        self.fast = [*self.trails, self.uav_trail, self.lag, self.bodies, self.headings, *self.names, self.uav,
                     self.leader, self.heard, self.clock, self.altitude]
        if sc.target.moves:
            self.fast += [self.target, self.circle]

    @property
    def size(self) -> tuple[int, int]:
        w, h = self.canvas.get_width_height()
        return int(w), int(h)

    def draw(self, t: float, broadcast_row: int, speed: float) -> memoryview:
        """RGBA pixels (H, W, 4) of the frame at time t (s), with broadcasts row broadcast_row held; valid
        until the next call."""
        r = self.r
        k = index_at(r.ugv_t, t)
        k0 = index_at(r.ugv_t, t - TRAIL_S)
        pose = r.ugv_pose
        if self.big:
            self.trails[0].set_segments(np.swapaxes(pose[k0:k + 1, :, :2], 0, 1))
        else:
            for i, line in enumerate(self.trails):
                line.set_data(pose[k0:k + 1, i, 0], pose[k0:k + 1, i, 1])
        xy = pose[k, :, :2]
        psi = pose[k, :, 2]
        self.bodies.set_offsets(xy)
        self.headings.set_offsets(xy)
        self.headings.set_UVC(self.arrow * np.cos(psi), self.arrow * np.sin(psi))
        for text, p in zip(self.names, xy):
            text.set_position((p[0] + 0.3, p[1] + 0.3))
        m = index_at(r.uav_t, t)
        m0 = index_at(r.uav_t, t - TRAIL_S)
        uav = r.uav_x[m]
        self.uav_trail.set_data(r.uav_x[m0:m + 1, 0], r.uav_x[m0:m + 1, 1])
        self.uav.set_data([uav[0]], [uav[1]])
        self.leader.set_data([uav[0]], [uav[1]])
        if broadcast_row >= 0:
            b = r.broadcasts[broadcast_row]
            self.heard.set_data([b[2]], [b[3]])
            self.lag.set_data([b[2], uav[0]], [b[3], uav[1]])
            heard = (f"last broadcast received:\n  sent {b[0]:6.2f} s\n  arrived {b[1]:6.2f} s\n"
                     f"  park flag {int(b[4])}")
        else:
            self.heard.set_data([], [])
            self.lag.set_data([], [])
            heard = "last broadcast received:\n  none yet\n\n"
        if r.scenario.target.moves:
            target = target_position(r, t)
            self.target.set_data([target[0]], [target[1]])
            circle = circle_xy(target, r.scenario.formation.d_targ)
            self.circle.set_data(circle[:, 0], circle[:, 1])
        self.clock.set_text(f"t = {t:6.1f} s  (x{speed:.1f})")
        self.altitude.set_text(f"UAV altitude {uav[2]:5.2f} m")
        state = (heard, tuple(r.ugv_phase[k]))
        if state != self.slow_state:
            self.info.set_text(heard)
            if self.big:
                counts = np.bincount(r.ugv_phase[k].astype(np.int64), minlength=len(PHASE_NAMES))
                self.phases[0].set_text("\n".join(f"{p:<7}{c:>6}" for p, c in zip(PHASE_NAMES, counts)))
            else:
                for text, name, code in zip(self.phases, r.scenario.ugv_names, r.ugv_phase[k]):
                    text.set_text(f"{name}: {PHASE_NAMES[code]}")
            self.canvas.restore_region(self.static)
            for a in self.slow:
                self.fig.draw_artist(a)
            self.background = self.canvas.copy_from_bbox(self.fig.bbox)
            self.slow_state = state
        self.canvas.restore_region(self.background)
        for a in self.fast:
            self.fig.draw_artist(a)
        return self.canvas.buffer_rgba()


@whole_or_absent
def write_animation(result: SimResult, out_path, fps: float | None = None, fmt: str | None = None,
                    speed: float | None = None, max_frames: int = 600, dpi: float | None = None,
                    progress: bool = False) -> Path:
    """Write the top-view animation to out_path as "mp4" or "gif" (default: from the suffix, else mp4).

    fps: frames per second of video (default 20 for mp4, 10 for gif); speed: simulated s per video s
    (default: a ~30 s video); at most max_frames frames; dpi: pixels per inch of the 9.6 x 8 in frame;
    progress: a bar of frames on stderr when it is a terminal (report.progress)."""
    out = Path(out_path)
    fmt = (fmt or out.suffix.lstrip(".") or "mp4").lower()
    if fmt not in DEFAULTS:
        raise ValueError(f"animation format {fmt!r} is not supported; use 'mp4' or 'gif'")
    fps = fps or DEFAULTS[fmt]["fps"]
    dpi = dpi or DEFAULTS[fmt]["dpi"]
    times = frame_times(result, fps, speed, max_frames)
    shown_speed = (times[-1] - times[0]) / max(len(times) - 1, 1) * fps
    rows = received_broadcast(result, times)
    scene = _Scene(result, dpi)
    w, h = scene.size
    out.parent.mkdir(parents=True, exist_ok=True)
    bar = progress_bar(len(times), final_name(out), "frame", quiet=not progress, leave=False)
    if fmt == "mp4":
        # superfast: encoding keeps pace with drawing on two cores; faststart: playable while loading.
        writer = imageio_ffmpeg.write_frames(str(out), (w, h), fps=fps, codec="libx264", pix_fmt_in="rgba",
                                             pix_fmt_out="yuv420p", quality=6, macro_block_size=2,
                                             output_params=["-preset", "superfast", "-movflags", "+faststart"],
                                             ffmpeg_log_level="error")
        writer.send(None)
        try:
            for t, row in zip(times, rows):
                writer.send(scene.draw(t, row, shown_speed))
                bar.update()
        finally:
            writer.close()
            bar.close()
    else:
        frames = []
        with bar:
            for t, row in zip(times, rows):
                img = Image.frombuffer("RGBA", (w, h), scene.draw(t, row, shown_speed)).convert("RGB")
                # One palette for all frames (the first frame's legend holds every colour): fast, no flicker.
                frames.append(img.quantize(colors=255) if not frames else
                              img.quantize(palette=frames[0], dither=Image.Dither.NONE))
                bar.update()
        frames[0].save(out, save_all=True, append_images=frames[1:], duration=round(1000 / fps), loop=0,
                       optimize=False)
    return out
