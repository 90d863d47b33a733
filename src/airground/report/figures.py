"""PNG figures of one run (the paper's Figs 4-11 and a distance/phase plot). Every plot takes a SimResult and
optional Axes and returns the matplotlib Figure; nothing here touches pyplot's global state."""

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.legend_handler import HandlerTuple
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from ..metrics import angular_neighbours, survivor_d_neigh, survivors, target_position, tracking
from ..mission import COORD, ORIENT, PARK, PHASE_NAMES
from ..sim.io import atomic_path
from ..sim.result import SimResult
from .style import (
    PHASE_COLORS,
    REFERENCE_COLOR,
    UAV_COLOR,
    draw_obstacles,
    draw_target,
    obstacle_points,
    set_square_limits,
    ugv_colors,
)

DPI = 110


# ---- what to show, from the data ------------------------------------------------------------------------

def index_at(times: np.ndarray, t: float) -> int:
    """Index of the last sample of times (K,) at or before t (s), clipped to [0, K-1]."""
    return int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 1))


def received_broadcast(result: SimResult, times) -> np.ndarray:
    """Row of result.broadcasts the UGVs hold at each of times (K,) s: the latest arrived; -1 before any."""
    b = result.broadcasts
    times = np.atleast_1d(np.asarray(times, dtype=float))
    if len(b) == 0:
        return np.full(times.shape, -1)
    order = np.argsort(b[:, 1], kind="stable")
    k = np.searchsorted(b[order, 1], times, side="right") - 1
    return np.where(k >= 0, order[np.maximum(k, 0)], -1)


def surround_time(result: SimResult) -> float:
    """First time (s) any UGV leaves COORD or comes within 1.5 d_targ of the target (else t_end)."""
    d = np.linalg.norm(result.ugv_pose[:, :, :2] - target_position(result, result.ugv_t)[:, None, :], axis=2)
    hit = np.any((result.ugv_phase != COORD) | (d < 1.5 * result.scenario.formation.d_targ), axis=1)
    return float(result.ugv_t[np.argmax(hit)]) if hit.any() else float(result.t_end)


def snapshot_times(result: SimResult) -> list[tuple[str, float]]:
    """The four formation snapshots (label, time in s): initial, coordinated motion, surrounding, final."""
    t_s = surround_time(result)
    return [("initial configuration", float(result.ugv_t[0])), ("coordinated motion", 0.5 * t_s),
            ("start of surrounding", t_s), ("final formation", float(result.ugv_t[-1]))]


def neighbour_pairs(result: SimResult) -> list[tuple[int, int]]:
    """UGV index pairs adjacent in angular order around the target in the final formation of the survivors
    (as summary.json)."""
    alive = survivors(result)
    pairs = angular_neighbours(result.final_poses[alive], target_position(result, result.t_end))
    return [(alive[i], alive[j]) for i, j in pairs]


def milestones(result: SimResult) -> list[tuple[str, float]]:
    """Team events (label, time in s): park flag arrives, first PARK, first ORIENT, all DONE; those that happened."""
    out = []
    b = result.broadcasts
    flagged = b[b[:, 4] > 0] if len(b) else b
    if len(flagged):
        out.append(("park flag arrives", float(flagged[:, 1].min())))
    for code, label in ((PARK, "first PARK"), (ORIENT, "first ORIENT")):
        hit = np.any(result.ugv_phase == code, axis=1)
        if hit.any():
            out.append((label, float(result.ugv_t[np.argmax(hit)])))
    if result.t_formation is not None:
        out.append(("all DONE", float(result.t_formation)))
    return out


# ---- plots ----------------------------------------------------------------------------------------------

def _figure_axes(ax, figsize, projection=None):
    if ax is None:
        fig = Figure(figsize=figsize, layout="constrained")
        return fig, fig.add_subplot(projection=projection)
    if projection == "3d" and ax.name != "3d":
        raise ValueError("plot_trajectories_3d needs a 3D Axes (projection='3d')")
    return ax.figure, ax


def _figure_panels(axes, n, figsize, **kw):
    if axes is None:
        fig = Figure(figsize=figsize, layout="constrained")
        return fig, np.asarray(fig.subplots(**kw)).ravel()
    axes = np.asarray(axes).ravel()
    if len(axes) != n:
        raise ValueError(f"axes must hold {n} Axes, got {len(axes)}")
    return axes[0].figure, axes


def _title(result: SimResult, what: str) -> str:
    return f"{result.scenario.name}: {what}"


def _start_end_legend_handles():
    return [Line2D([], [], color="0.3", marker="o", mfc="white", ls="none", label="start"),
            Line2D([], [], color="0.3", marker="s", ls="none", label="end")]


def plot_trajectories_3d(result: SimResult, ax=None) -> Figure:
    """UAV and UGV paths in 3D (m); the UGVs drive on z = 0."""
    fig, ax = _figure_axes(ax, (8.5, 7.5), "3d")
    pose = result.ugv_pose
    for i, (name, c) in enumerate(zip(result.scenario.ugv_names, ugv_colors(result.n_ugv))):
        ax.plot(pose[:, i, 0], pose[:, i, 1], 0.0, color=c, lw=1.5, label=name)
        ax.scatter(*pose[0, i, :2], 0.0, color=c, marker="o", facecolor="white", s=30)
        ax.scatter(*pose[-1, i, :2], 0.0, color=c, marker="s", s=30)
    x = result.uav_x
    ax.plot(result.uav_ref[:, 0], result.uav_ref[:, 1], result.uav_ref[:, 2], color=REFERENCE_COLOR, ls="--",
            lw=1.0, label="UAV reference")
    ax.plot(x[:, 0], x[:, 1], x[:, 2], color=UAV_COLOR, lw=1.8, label="UAV")
    ax.scatter(*x[0, :3], color=UAV_COLOR, marker="o", facecolor="white", s=30)
    ax.scatter(*x[-1, :3], color=UAV_COLOR, marker="s", s=30)
    draw_target(ax, result.scenario)
    draw_obstacles(ax, result.scenario)
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.set_zlabel("Z (m)")
    ax.set_zlim(0.0, 1.2 * max(float(x[:, 2].max()), result.scenario.uav.altitude))
    ax.set_box_aspect((1.0, 1.0, 0.45))
    ax.view_init(elev=28, azim=-60)
    ax.legend(handles=ax.get_legend_handles_labels()[0] + _start_end_legend_handles(), loc="upper left",
              fontsize="small", ncol=2)
    ax.set_title(_title(result, "trajectories of the UAV and the UGVs in 3D"))
    return fig


def plot_trajectories_xy(result: SimResult, ax=None) -> Figure:
    """UAV and UGV paths on the X-Y plane (m), with start and end markers."""
    fig, ax = _figure_axes(ax, (8.5, 7.5))
    pose = result.ugv_pose
    draw_target(ax, result.scenario)
    draw_obstacles(ax, result.scenario)
    x = result.uav_x
    ax.plot(x[:, 0], x[:, 1], color=UAV_COLOR, lw=1.8, label="UAV (its projection is the virtual leader)")
    ax.plot(x[0, 0], x[0, 1], color=UAV_COLOR, marker="o", mfc="white", ls="none")
    ax.plot(x[-1, 0], x[-1, 1], color=UAV_COLOR, marker="s", ls="none")
    for i, (name, c) in enumerate(zip(result.scenario.ugv_names, ugv_colors(result.n_ugv))):
        ax.plot(pose[:, i, 0], pose[:, i, 1], color=c, lw=1.5, label=name)
        ax.plot(pose[0, i, 0], pose[0, i, 1], color=c, marker="o", mfc="white", ms=7, ls="none")
        ax.plot(pose[-1, i, 0], pose[-1, i, 1], color=c, marker="s", ms=6, ls="none")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.grid(True, alpha=0.3)
    ax.legend(handles=ax.get_legend_handles_labels()[0] + _start_end_legend_handles(), loc="best",
              fontsize="small")
    ax.set_title(_title(result, "trajectories on the X-Y plane"))
    return fig


def _snapshot(ax, result: SimResult, t: float, full_extent: bool):
    """One top-view snapshot at time t (s): trails so far, robots with heading arrows, UAV, target, circle."""
    k = index_at(result.ugv_t, t)
    pose = result.ugv_pose
    colors = ugv_colors(result.n_ugv)
    draw_target(ax, result.scenario)
    draw_obstacles(ax, result.scenario, label=False)
    for i, (name, c) in enumerate(zip(result.scenario.ugv_names, colors)):
        ax.plot(pose[:k + 1, i, 0], pose[:k + 1, i, 1], color=c, lw=1.0, alpha=0.45)
        ax.plot(pose[k, i, 0], pose[k, i, 1], color=c, marker="o", ms=7, ls="none", label=name)
    m = index_at(result.uav_t, t)
    uav = result.uav_x[:m + 1, :2]
    ax.plot(uav[:, 0], uav[:, 1], color=UAV_COLOR, lw=0.8, alpha=0.45)
    ax.plot(uav[-1, 0], uav[-1, 1], color=UAV_COLOR, marker="X", ms=9, ls="none", label="UAV")
    # Zoom: the first panel shows the whole run, the others the robots now, the circle and the UAV.
    pts = [pose[:, :, :2].reshape(-1, 2), result.uav_x[:, :2], obstacle_points(result.scenario)] if full_extent else [
        pose[k, :, :2], uav[-1:], np.asarray(result.scenario.target.position)[None]]
    pts = np.vstack(pts)
    r = result.scenario.formation.d_targ
    lo = np.minimum(pts.min(axis=0), np.asarray(result.scenario.target.position) - r) - 0.8
    hi = np.maximum(pts.max(axis=0), np.asarray(result.scenario.target.position) + r) + 0.8
    # Square limits, so that every panel keeps the same size at equal aspect.
    arrow = 0.14 * set_square_limits(ax, lo, hi)
    psi = pose[k, :, 2]
    ax.quiver(pose[k, :, 0], pose[k, :, 1], arrow * np.cos(psi), arrow * np.sin(psi), color=colors,
              angles="xy", scale_units="xy", scale=1.0, width=0.008, zorder=3)
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.grid(True, alpha=0.3)


def plot_formation_snapshots(result: SimResult, axes=None) -> Figure:
    """Four top views (m): initial, coordinated motion, start of surrounding, final; headings as arrows."""
    fig, axes = _figure_panels(axes, 4, (11, 10.5), nrows=2, ncols=2)
    for n, (ax, (label, t)) in enumerate(zip(axes, snapshot_times(result))):
        _snapshot(ax, result, t, full_extent=n == 0)
        ax.set_title(f"({'abcd'[n]}) {label}, t = {t:.1f} s")
    handles, _ = axes[0].get_legend_handles_labels()
    handles.append(Line2D([], [], color="0.3", marker=r"$\rightarrow$", ms=14, ls="none", label="heading"))
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 6))
    fig.suptitle(_title(result, "formation snapshots (trails: path so far)"))
    return fig


def _mark_events(axes, events):
    """Dotted vertical lines at events [(label, time in s)] on axes, labelled on top of the first one."""
    for ax in axes:
        for _, tm in events:
            ax.axvline(tm, color="0.35", ls=":", lw=1.0)
    top = axes[0].secondary_xaxis("top")
    top.set_xticks([tm for _, tm in events], [f"{label} {tm:.1f} s" for label, tm in events], fontsize="small")
    top.tick_params(labelrotation=25)
    for label in top.get_xticklabels():
        label.set_horizontalalignment("left")


def _vs_reference(result: SimResult, axes, cols, labels, scale, unit, min_span, what):
    fig, axes = _figure_panels(axes, 3, (9, 7.5), nrows=3, sharex=True)
    for ax, col, label in zip(axes, cols, labels):
        ref = scale * result.uav_ref[:, col]
        val = scale * result.uav_x[:, col]
        ax.plot(result.uav_t, ref, color=REFERENCE_COLOR, ls="--", lw=1.5, label=f"{label} reference")
        ax.plot(result.uav_t, val, color=UAV_COLOR, lw=1.0, label=label)
        # A constant signal would otherwise be scaled up to show rounding noise.
        lo, hi = min(ref.min(), val.min()), max(ref.max(), val.max())
        if hi - lo < min_span:
            mid = 0.5 * (lo + hi)
            ax.set_ylim(mid - 0.5 * min_span, mid + 0.5 * min_span)
        ax.set_ylabel(f"{label} ({unit})")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    if result.t_on_target is not None:
        _mark_events(axes, [("UAV on target", result.t_on_target)])
    axes[-1].set_xlabel("time (s)")
    axes[-1].set_xlim(result.uav_t[0], result.uav_t[-1])
    fig.suptitle(_title(result, what))
    return fig


def plot_uav_attitude(result: SimResult, axes=None) -> Figure:
    """UAV roll, pitch, yaw (deg) against their references over time (s).

    axes: three stacked Axes, or None for a new figure."""
    return _vs_reference(result, axes, (3, 4, 5), (r"$\phi$", r"$\theta$", r"$\psi$"), 180.0 / np.pi, "deg",
                         2.0, "UAV attitude and its references")


def plot_uav_position(result: SimResult, axes=None) -> Figure:
    """UAV X, Y, Z (m) against their references over time (s).

    axes: three stacked Axes, or None for a new figure."""
    return _vs_reference(result, axes, (0, 1, 2), ("X", "Y", "Z"), 1.0, "m", 1.0,
                         "UAV position and its references")


def _phase_runs(phase: np.ndarray):
    """(start index, stop index, code) of each run of equal codes in phase (T,)."""
    edges = np.flatnonzero(np.diff(phase)) + 1
    starts = np.concatenate([[0], edges])
    stops = np.concatenate([edges, [len(phase)]])
    return zip(starts, stops, phase[starts])


def plot_distances(result: SimResult, axes=None) -> Figure:
    """Distances (m) to the target and between final angular neighbours over time (s), and each UGV's phase."""
    fig, axes = _figure_panels(axes, 3, (10, 9), nrows=3, sharex=True,
                               gridspec_kw={"height_ratios": [3, 3, 0.4 + 0.25 * result.n_ugv]})
    sc = result.scenario
    t = result.ugv_t
    xy = result.ugv_pose[:, :, :2]
    names = sc.ugv_names
    colors = ugv_colors(result.n_ugv)
    d = np.linalg.norm(xy - target_position(result, t)[:, None, :], axis=2)
    ax = axes[0]
    for i in range(result.n_ugv):
        ax.plot(t, d[:, i], color=colors[i], lw=1.3, label=names[i])
    ax.axhline(sc.formation.d_targ, color="0.2", ls="--", lw=1.0, label=f"d_targ = {sc.formation.d_targ:g} m")
    ax.set_ylabel("distance to target (m)")
    ax.legend(loc="upper right", fontsize="small", ncol=2)
    ax = axes[1]
    handles = []
    for i, j in neighbour_pairs(result):
        dij = np.linalg.norm(xy[:, i] - xy[:, j], axis=1)
        # A pair is drawn in both robots' colours: solid in one, dashed in the other on top.
        a, = ax.plot(t, dij, color=colors[i], lw=1.6)
        b, = ax.plot(t, dij, color=colors[j], lw=1.6, ls=(0, (3, 3)))
        handles.append(((a, b), f"{names[i]}-{names[j]}"))
    d_neigh = survivor_d_neigh(sc, len(survivors(result)))
    ref = ax.axhline(d_neigh, color="0.2", ls="--", lw=1.0)
    handles.append((ref, f"d_neigh = {d_neigh:.3f} m"))
    ax.legend([h for h, _ in handles], [s for _, s in handles], handler_map={tuple: HandlerTuple(ndivide=1)},
              loc="upper right", fontsize="small", ncol=2, title="final angular neighbours",
              title_fontsize="small")
    ax.set_ylabel("neighbour distance (m)")
    for ax in axes[:2]:
        ax.grid(True, alpha=0.3)
    _mark_events(axes[:2], milestones(result))
    ax = axes[2]
    dt = np.diff(t, append=t[-1] + (t[-1] - t[-2] if len(t) > 1 else 0.0))
    for i in range(result.n_ugv):
        for a, b, code in _phase_runs(result.ugv_phase[:, i]):
            ax.broken_barh([(t[a], t[b - 1] + dt[b - 1] - t[a])], (i - 0.4, 0.8), color=PHASE_COLORS[code],
                           lw=0)
    ax.set_yticks(range(result.n_ugv), names)
    for label, c in zip(ax.get_yticklabels(), colors):
        label.set_color(c)
    ax.set_ylim(result.n_ugv - 0.5, -0.5)
    ax.set_ylabel("phase")
    ax.set_xlabel("time (s)")
    fig.legend(handles=[Patch(facecolor=c, edgecolor="0.5", label=n) for n, c in zip(PHASE_NAMES, PHASE_COLORS)],
               loc="outside lower center", ncol=5, fontsize="small", title="phase", title_fontsize="small")
    ax.set_xlim(t[0], t[-1])
    fig.suptitle(_title(result, "distances to the target and between neighbours; phases"))
    return fig


def plot_tracking(result: SimResult, axes=None) -> Figure:
    """The formation's errors over time (metrics.tracking, tracking.csv): distances of the UAV and of the
    UGVs' centroid from the target, the largest radius error, and the largest neighbour error."""
    fig, axes = _figure_panels(axes, 2, (10, 6), nrows=2, sharex=True)
    track = tracking(result)
    t = track[:, 0]
    ax = axes[0]
    ax.plot(t, track[:, 3], color=UAV_COLOR, lw=1.3, label="UAV to target")
    ax.plot(t, track[:, 6], color="tab:green", lw=1.3, label="UGV centroid to target")
    ax.plot(t, track[:, 4], color="0.3", lw=1.3, label="largest |distance to target - d_targ|")
    ax.set_ylabel("error (m)")
    ax.set_yscale("symlog", linthresh=1e-3)
    ax.legend(loc="upper right", fontsize="small")
    ax = axes[1]
    ax.plot(t, track[:, 5], color="0.3", lw=1.3)
    ax.set_ylabel("largest neighbour error (%)")
    ax.set_yscale("symlog", linthresh=0.1)
    ax.set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    _mark_events(axes, milestones(result))
    ax.set_xlim(t[0], t[-1])
    fig.suptitle(_title(result, "tracking errors over time"))
    return fig


FIGURES = {
    "trajectories_3d": plot_trajectories_3d,
    "trajectories_xy": plot_trajectories_xy,
    "formation_snapshots": plot_formation_snapshots,
    "uav_attitude": plot_uav_attitude,
    "uav_position": plot_uav_position,
    "distances": plot_distances,
    "tracking": plot_tracking,
}


def write_figures(result: SimResult, out_dir, names=None) -> list[Path]:
    """Write the figures (all, or those named) as out_dir/<name>.png; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    unknown = set(names or ()) - set(FIGURES)
    if unknown:
        raise ValueError(f"unknown figure(s) {', '.join(sorted(unknown))}; known: {', '.join(FIGURES)}")
    paths = []
    for name in names or FIGURES:
        fig = FIGURES[name](result)
        path = out / f"{name}.png"
        atomic_path(path, lambda tmp: fig.savefig(tmp, dpi=DPI))  # whole or absent
        fig.clear()
        paths.append(path)
    return paths
