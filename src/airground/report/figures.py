"""PNG figures of one run (the paper's Figs 4-11 and a distance/phase plot). Every plot takes a SimResult and
optional Axes and returns the matplotlib Figure; nothing here touches pyplot's global state."""

from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.legend_handler import HandlerTuple
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from mpl_toolkits.mplot3d.art3d import Line3DCollection

from ..brain.records import COORD, FAILED, ORIENT, PARK, PHASE_NAMES
from ..metrics import angular_neighbours, row_chunks, survivor_d_neigh, survivors, target_position, tracking
from ..sim.io import atomic_path
from ..sim.result import SimResult
from .style import (
    PHASE_COLORS,
    REFERENCE_COLOR,
    UAV_COLOR,
    draw_obstacles,
    draw_target,
    many,
    marker_area,
    obstacle_points,
    set_square_limits,
    thinned,
    ugv_colorbar,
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
    """First time (s) any UGV leaves COORD, or a quarter of the team (at least one UGV) has come within
    1.5 d_targ of the target from farther out (UGVs that start that close do not count); else t_end. Read in
    chunks of rows (metrics.row_chunks), so that a long run's temporaries stay small."""
    start = None
    for rows in row_chunks(result):
        d = np.linalg.norm(result.ugv_pose[rows, :, :2] - target_position(result, result.ugv_t[rows])[:, None, :],
                           axis=2)
        near = d < 1.5 * result.scenario.formation.d_targ
        start = near[0] if start is None else start
        arrived = np.count_nonzero(near & ~start, axis=1) >= max(1, result.n_ugv // 4)
        hit = np.any(result.ugv_phase[rows] != COORD, axis=1) | arrived
        if hit.any():
            return float(result.ugv_t[rows.start + np.argmax(hit)])
    return float(result.t_end)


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
    """Team events (label, time in s), in time order: park flag arrives, first PARK, first ORIENT, a UGV fails, all
    DONE; those that happened."""
    out = []
    b = result.broadcasts
    flagged = b[b[:, 4] > 0] if len(b) else b
    if len(flagged):
        out.append(("park flag arrives", float(flagged[:, 1].min())))
    for code, label in ((PARK, "first PARK"), (ORIENT, "first ORIENT")):
        hit = np.any(result.ugv_phase == code, axis=1)
        if hit.any():
            out.append((label, float(result.ugv_t[np.argmax(hit)])))
    for f in result.scenario.failures:
        if f.at < result.t_end:
            out.append((f"{f.ugv} fails", float(f.at)))
    if result.t_formation is not None:
        out.append(("all DONE", float(result.t_formation)))
    return sorted(out, key=lambda e: e[1])


# ---- plots ----------------------------------------------------------------------------------------------
#
# Up to LEGEND_MAX UGVs every robot is one artist with its own legend entry. Past that a team is drawn with
# one artist for all (LineCollection, scatter), coloured by number along a colour bar: the figure reads
# and draws as fast at 1,000 UGVs as at 50. Long series are thinned to MAX_POINTS samples.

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


def _team_legend_handle(n: int):
    return Line2D([], [], color="0.3", lw=1.5, label=f"{n} UGVs (colour bar)")


def _ugv_paths(result: SimResult, upto: int | None = None) -> np.ndarray:
    """UGV paths (n, K, 2), m, thinned, from the start to log row upto (default: the end)."""
    k = len(result.ugv_t) if upto is None else upto + 1
    return np.swapaxes(result.ugv_pose[thinned(k), :, :2], 0, 1)


def plot_trajectories_3d(result: SimResult, ax=None) -> Figure:
    """UAV and UGV paths in 3D (m); the UGVs drive on z = 0."""
    fig, ax = _figure_axes(ax, (8.5, 7.5), "3d")
    n = result.n_ugv
    pose = result.ugv_pose
    colors = ugv_colors(n)
    if many(n):
        paths = _ugv_paths(result)
        ax.add_collection3d(Line3DCollection(np.concatenate([paths, np.zeros(paths.shape[:2] + (1,))], axis=2),
                                             colors=colors, linewidths=0.8))
        size = marker_area(n, 30.0)
        ax.scatter(pose[0, :, 0], pose[0, :, 1], 0.0, edgecolors=colors, marker="o", facecolor="white", s=size,
                   linewidths=0.6)
        ax.scatter(pose[-1, :, 0], pose[-1, :, 1], 0.0, color=colors, marker="s", s=size)
    else:
        for i, (name, c) in enumerate(zip(result.scenario.ugv_names, colors)):
            idx = thinned(len(result.ugv_t))
            ax.plot(pose[idx, i, 0], pose[idx, i, 1], 0.0, color=c, lw=1.5, label=name)
            ax.scatter(*pose[0, i, :2], 0.0, color=c, marker="o", facecolor="white", s=30)
            ax.scatter(*pose[-1, i, :2], 0.0, color=c, marker="s", s=30)
    m = thinned(len(result.uav_t))
    x = result.uav_x
    ax.plot(result.uav_ref[m, 0], result.uav_ref[m, 1], result.uav_ref[m, 2], color=REFERENCE_COLOR, ls="--",
            lw=1.0, label="UAV reference")
    ax.plot(x[m, 0], x[m, 1], x[m, 2], color=UAV_COLOR, lw=1.8, label="UAV")
    ax.scatter(*x[0, :3], color=UAV_COLOR, marker="o", facecolor="white", s=30)
    ax.scatter(*x[-1, :3], color=UAV_COLOR, marker="s", s=30)
    _draw_target_at(ax, result, result.t_end)
    draw_obstacles(ax, result.scenario)
    # The box of everything drawn (a collection does not move the limits by itself): the samples drawn, not
    # every row of a long run's logs.
    pts = np.vstack([pose[thinned(len(result.ugv_t)), :, :2].reshape(-1, 2), x[m, :2], obstacle_points(result.scenario),
                     np.asarray(result.scenario.target.position)[None]])
    pad = 0.03 * max(float(np.ptp(pts[:, 0])), float(np.ptp(pts[:, 1])), 1.0)
    ax.set_xlim(pts[:, 0].min() - pad, pts[:, 0].max() + pad)
    ax.set_ylim(pts[:, 1].min() - pad, pts[:, 1].max() + pad)
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.set_zlabel("Z (m)")
    ax.set_zlim(0.0, 1.2 * max(float(x[m, 2].max()), result.scenario.uav.altitude))
    ax.set_box_aspect((1.0, 1.0, 0.45))
    ax.view_init(elev=28, azim=-60)
    handles = ax.get_legend_handles_labels()[0] + ([_team_legend_handle(n)] if many(n) else [])
    ax.legend(handles=handles + _start_end_legend_handles(), loc="upper left", fontsize="small", ncol=2)
    if many(n):
        ugv_colorbar(fig, ax, n, shrink=0.6, pad=0.08)
    ax.set_title(_title(result, "trajectories of the UAV and the UGVs in 3D"))
    return fig


def _mark_failed(ax, result: SimResult, k: int):
    """A black cross on each UGV failed by log row k, where it stands."""
    failed = np.flatnonzero(result.ugv_phase[k] == FAILED)
    if len(failed):
        xy = result.ugv_pose[k, failed, :2]
        ax.plot(xy[:, 0], xy[:, 1], color="black", marker="x", ms=11, mew=2.2, ls="none", zorder=4,
                label="failed UGV")


def _draw_target_at(ax, result: SimResult, t: float, when: str | None = None):
    """The target and its circle where the target is at time t (a moving one; a fixed one where it stands)."""
    draw_target(ax, result.scenario, at=target_position(result, t), when=when or f"at t = {t:.1f} s")


def plot_trajectories_xy(result: SimResult, ax=None) -> Figure:
    """UAV and UGV paths on the X-Y plane (m), with start and end markers."""
    fig, ax = _figure_axes(ax, (10.5, 7.5))  # (the legend beside the plot)
    n = result.n_ugv
    pose = result.ugv_pose
    colors = ugv_colors(n)
    _draw_target_at(ax, result, result.t_end)
    draw_obstacles(ax, result.scenario)
    m = thinned(len(result.uav_t))
    x = result.uav_x
    ax.plot(x[m, 0], x[m, 1], color=UAV_COLOR, lw=1.8, label="UAV (its projection is the virtual leader)")
    ax.plot(x[0, 0], x[0, 1], color=UAV_COLOR, marker="o", mfc="white", ls="none")
    ax.plot(x[-1, 0], x[-1, 1], color=UAV_COLOR, marker="s", ls="none")
    if many(n):
        ax.add_collection(LineCollection(_ugv_paths(result), colors=colors, linewidths=1.0), autolim=True)
        size = marker_area(n, 40.0)
        ax.scatter(pose[0, :, 0], pose[0, :, 1], s=size, facecolor="white", edgecolors=colors, linewidths=0.8,
                   zorder=3)
        ax.scatter(pose[-1, :, 0], pose[-1, :, 1], s=size, marker="s", color=colors, zorder=3)
        ax.autoscale_view()
        ugv_colorbar(fig, ax, n, shrink=0.8)
    else:
        idx = thinned(len(result.ugv_t))
        for i, (name, c) in enumerate(zip(result.scenario.ugv_names, colors)):
            ax.plot(pose[idx, i, 0], pose[idx, i, 1], color=c, lw=1.5, label=name)
            ax.plot(pose[0, i, 0], pose[0, i, 1], color=c, marker="o", mfc="white", ms=7, ls="none")
            ax.plot(pose[-1, i, 0], pose[-1, i, 1], color=c, marker="s", ms=6, ls="none")
    _mark_failed(ax, result, len(result.ugv_t) - 1)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.grid(True, alpha=0.3)
    handles = ax.get_legend_handles_labels()[0]
    if many(n):  # below the plot: a big team fills it, and "best" does not see a LineCollection
        handles = handles + [_team_legend_handle(n)] + _start_end_legend_handles()
        fig.legend(handles=handles, loc="outside lower center", fontsize="small", ncol=3)
    else:
        # Beside the plot: inside, "best" still hid a start marker or a stretch of path (obstacles' R3).
        ax.legend(handles=handles + _start_end_legend_handles(), loc="upper left", bbox_to_anchor=(1.01, 1.0),
                  borderaxespad=0.0, fontsize="small")
    ax.set_title(_title(result, "trajectories on the X-Y plane"))
    return fig


def _snapshot(ax, result: SimResult, t: float, full_extent: bool):
    """One top-view snapshot at time t (s): trails so far, robots with heading arrows, UAV, target, circle."""
    k = index_at(result.ugv_t, t)
    n = result.n_ugv
    pose = result.ugv_pose
    colors = ugv_colors(n)
    _draw_target_at(ax, result, t, "at the panel's time")
    draw_obstacles(ax, result.scenario, label=False)
    if many(n):
        ax.add_collection(LineCollection(_ugv_paths(result, k), colors=colors, linewidths=0.7, alpha=0.35))
        ax.scatter(pose[k, :, 0], pose[k, :, 1], s=marker_area(n, 42.0), color=colors, zorder=3, lw=0)
    else:
        idx = thinned(k + 1)
        for i, (name, c) in enumerate(zip(result.scenario.ugv_names, colors)):
            ax.plot(pose[idx, i, 0], pose[idx, i, 1], color=c, lw=1.0, alpha=0.45)
            ax.plot(pose[k, i, 0], pose[k, i, 1], color=c, marker="o", ms=7, ls="none", label=name)
    _mark_failed(ax, result, k)
    mk = index_at(result.uav_t, t)
    uav = result.uav_x[thinned(mk + 1), :2]
    ax.plot(uav[:, 0], uav[:, 1], color=UAV_COLOR, lw=0.8, alpha=0.45)
    ax.plot(uav[-1, 0], uav[-1, 1], color=UAV_COLOR, marker="X", ms=9, ls="none", label="UAV")
    # Zoom: the first panel shows the whole run, the others the robots now, the circle and the UAV.
    target = target_position(result, t)
    pts = [pose[thinned(len(result.ugv_t)), :, :2].reshape(-1, 2), result.uav_x[thinned(len(result.uav_t)), :2],
           obstacle_points(result.scenario)] if full_extent else [pose[k, :, :2], uav[-1:], target[None]]
    pts = np.vstack(pts)
    r = result.scenario.formation.d_targ
    lo = np.minimum(pts.min(axis=0), target - r) - 0.8
    hi = np.maximum(pts.max(axis=0), target + r) + 0.8
    # Square limits, so that every panel keeps the same size at equal aspect.
    half = set_square_limits(ax, lo, hi)
    # Arrows of 14 % of the panel, shorter in a big team: at most about the spacing on the circle, so that
    # neighbours' arrows do not cover each other (and at least 2 % of the panel, to stay visible).
    arrow = 0.14 * half if not many(n) else min(0.14 * half, max(0.8 * result.scenario.d_neigh, 0.02 * half))
    psi = pose[k, :, 2]
    ax.quiver(pose[k, :, 0], pose[k, :, 1], arrow * np.cos(psi), arrow * np.sin(psi), color=colors,
              angles="xy", scale_units="xy", scale=1.0, width=0.008 if not many(n) else 0.003, zorder=3)
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.grid(True, alpha=0.3)


def plot_formation_snapshots(result: SimResult, axes=None) -> Figure:
    """Four top views (m): initial, coordinated motion, start of surrounding, final; headings as arrows."""
    fig, axes = _figure_panels(axes, 4, (11, 10.5), nrows=2, ncols=2)
    n = result.n_ugv
    for k, (ax, (label, t)) in enumerate(zip(axes, snapshot_times(result))):
        _snapshot(ax, result, t, full_extent=k == 0)
        ax.set_title(f"({'abcd'[k]}) {label}, t = {t:.1f} s")
    # The first panel's entries, and what only later panels show (a failed UGV).
    shown = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            shown.setdefault(lab, h)
    handles = list(shown.values())
    if many(n):
        handles.append(Line2D([], [], color="0.3", marker="o", ls="none", label=f"{n} UGVs (colour bar)"))
        ugv_colorbar(fig, list(axes), n, shrink=0.6)
    handles.append(Line2D([], [], color="0.3", marker=r"$\rightarrow$", ms=14, ls="none", label="heading"))
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 6))
    fig.suptitle(_title(result, "formation snapshots (trails: path so far)"))
    return fig


EVENT_GAP = 0.03  # events closer than this fraction of the time axis share one label


def _mark_events(axes, events, t0: float, t1: float):
    """Dotted vertical lines at events [(label, time in s)] on axes, labelled upright above the first one
    (whose time axis runs t0..t1 s); events closer than EVENT_GAP of the axis share a label, so that no
    two labels overlap and none runs off the figure."""
    for ax in axes:
        for _, tm in events:
            ax.axvline(tm, color="0.35", ls=":", lw=1.0)
    groups: list[tuple[float, list[str]]] = []
    for label, tm in sorted(events, key=lambda e: e[1]):
        text = f"{label} {tm:.1f} s"
        if groups and tm - groups[-1][0] < EVENT_GAP * (t1 - t0):
            groups[-1][1].append(text)
        else:
            groups.append((tm, [text]))
    top = axes[0].secondary_xaxis("top")
    top.set_xticks([tm for tm, _ in groups], ["\n".join(texts) for _, texts in groups], fontsize="small")
    top.tick_params(labelrotation=90)


def _vs_reference(result: SimResult, axes, cols, labels, scale, unit, min_span, what):
    fig, axes = _figure_panels(axes, 3, (9, 7.5), nrows=3, sharex=True)
    m = thinned(len(result.uav_t))
    t = result.uav_t[m]
    for ax, col, label in zip(axes, cols, labels):
        ref = scale * result.uav_ref[m, col]
        val = scale * result.uav_x[m, col]
        ax.plot(t, ref, color=REFERENCE_COLOR, ls="--", lw=1.5, label=f"{label} reference")
        ax.plot(t, val, color=UAV_COLOR, lw=1.0, label=label)
        # A constant signal would otherwise be scaled up to show rounding noise.
        lo, hi = min(ref.min(), val.min()), max(ref.max(), val.max())
        if hi - lo < min_span:
            mid = 0.5 * (lo + hi)
            ax.set_ylim(mid - 0.5 * min_span, mid + 0.5 * min_span)
        ax.set_ylabel(f"{label} ({unit})")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    if result.t_on_target is not None:
        _mark_events(axes, [("UAV on target", result.t_on_target)], t[0], t[-1])
    axes[-1].set_xlabel("time (s)")
    axes[-1].set_xlim(t[0], t[-1])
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


def _series(t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Polylines (n, K, 2) of n series values (K, n) over times t (K,), for a LineCollection."""
    return np.stack([np.broadcast_to(t, values.T.shape), values.T], axis=-1)


def _phase_counts(ax, result: SimResult, idx, end: float):
    """A big team's phases: how many UGVs are in each phase over time, stacked (dark is further along), the last
    row's held to end (s)."""
    t = np.append(result.ugv_t[idx], end)
    ph = result.ugv_phase[idx]
    ph = np.vstack([ph, ph[-1:]])
    counts = [np.count_nonzero(ph == code, axis=1) for code in range(len(PHASE_NAMES))]
    ax.stackplot(t, counts, colors=PHASE_COLORS, step="post", edgecolor="0.5", lw=0.3)
    ax.set_ylim(0, result.n_ugv)
    ax.set_ylabel("UGVs in\neach phase")
    ax.grid(True, alpha=0.3, axis="y")


def plot_distances(result: SimResult, axes=None) -> Figure:
    """Distances (m) to the target and between final angular neighbours over time (s), and each UGV's phase."""
    n = result.n_ugv
    big = many(n)
    fig, axes = _figure_panels(axes, 3, (10, 9), nrows=3, sharex=True,
                               gridspec_kw={"height_ratios": [3, 3, 1.6 if big else 0.4 + 0.25 * n]})
    sc = result.scenario
    idx = thinned(len(result.ugv_t))
    t = result.ugv_t[idx]
    xy = result.ugv_pose[idx, :, :2]
    names = sc.ugv_names
    colors = ugv_colors(n)
    d = np.linalg.norm(xy - target_position(result, t)[:, None, :], axis=2)
    pairs = neighbour_pairs(result)
    ax = axes[0]
    if big:
        ax.add_collection(LineCollection(_series(t, d), colors=colors, linewidths=0.8), autolim=True)
        ax.autoscale_view()
    else:
        for i in range(n):
            ax.plot(t, d[:, i], color=colors[i], lw=1.3, label=names[i])
    ax.axhline(sc.formation.d_targ, color="0.2", ls="--", lw=1.0, label=f"d_targ = {sc.formation.d_targ:g} m")
    ax.set_ylabel("distance to target (m)")
    ax.legend(loc="upper right", fontsize="small", ncol=1 if big else 2)
    ax = axes[1]
    handles = []
    if big:
        dij = np.stack([np.linalg.norm(xy[:, i] - xy[:, j], axis=1) for i, j in pairs], axis=1)
        ax.add_collection(LineCollection(_series(t, dij), colors=[colors[i] for i, _ in pairs], linewidths=0.8),
                          autolim=True)
        ax.autoscale_view()
    else:
        for i, j in pairs:
            dij = np.linalg.norm(xy[:, i] - xy[:, j], axis=1)
            # A pair is drawn in both robots' colours: solid in one, dashed in the other on top.
            a, = ax.plot(t, dij, color=colors[i], lw=1.6)
            b, = ax.plot(t, dij, color=colors[j], lw=1.6, ls=(0, (3, 3)))
            handles.append(((a, b), f"{names[i]}-{names[j]}"))
    d_neigh = survivor_d_neigh(sc, len(survivors(result)))
    ref = ax.axhline(d_neigh, color="0.2", ls="--", lw=1.0)
    handles.append((ref, f"d_neigh = {d_neigh:.3f} m"))
    title = (f"final angular neighbours: {len(pairs)} pairs,\neach in its first UGV's colour" if big
             else "final angular neighbours")
    ax.legend([h for h, _ in handles], [s for _, s in handles], handler_map={tuple: HandlerTuple(ndivide=1)},
              loc="upper right", fontsize="small", ncol=1 if big else 2, title=title, title_fontsize="small")
    ax.set_ylabel("neighbour distance (m)")
    for ax in axes[:2]:
        ax.grid(True, alpha=0.3)
    _mark_events(axes[:2], milestones(result), t[0], t[-1])
    ax = axes[2]
    # The phases run a little past the last row, so that the last one shows (the run ends on DONE, which the
    # whole team reaches at its last row and was drawn with no width).
    end = t[-1] + 0.015 * max(t[-1] - t[0], 1e-9)
    if big:
        _phase_counts(ax, result, idx, end)
        ugv_colorbar(fig, list(axes[:2]), n, shrink=0.8)
    else:
        tt = result.ugv_t
        dt = np.diff(tt, append=tt[-1] + (tt[-1] - tt[-2] if len(tt) > 1 else 0.0))
        for i in range(n):
            for a, b, code in _phase_runs(result.ugv_phase[:, i]):
                right = end if b == len(tt) else tt[b - 1] + dt[b - 1]
                ax.broken_barh([(tt[a], right - tt[a])], (i - 0.4, 0.8), color=PHASE_COLORS[code], lw=0)
        ax.set_yticks(range(n), names)
        for label, c in zip(ax.get_yticklabels(), colors):
            label.set_color(c)
        ax.set_ylim(n - 0.5, -0.5)
        ax.set_ylabel("phase")
    ax.set_xlabel("time (s)")
    fig.legend(handles=[Patch(facecolor=c, edgecolor="0.5", label=p) for p, c in zip(PHASE_NAMES, PHASE_COLORS)],
               loc="outside lower center", ncol=5, fontsize="small", title="phase", title_fontsize="small")
    ax.set_xlim(t[0], end)
    fig.suptitle(_title(result, "distances to the target and between neighbours; phases"))
    return fig


FLOOR_M = 1e-6  # m: the tracking figure draws smaller errors at this floor (a log axis has no zero)
FLOOR_PCT = 1e-3  # %, the same for the neighbour error


def _log_axis_with_floor(ax, lowest: float, floor: float, floor_text: str):
    """A log y axis for values >= floor. When some value (lowest is the smallest) is below the floor, they
    are drawn on it and a shaded band under the floor says so: no value looks like zero, none disappears."""
    ax.set_yscale("log")
    if lowest >= floor:
        return
    bottom = floor / 4
    ax.set_ylim(bottom=bottom)
    ax.axhspan(bottom, floor, color="0.92", lw=0, zorder=0)
    ax.text(0.995, np.sqrt(bottom * floor), f"below {floor_text}: drawn at {floor_text}", fontsize="x-small",
            color="0.35", ha="right", va="center", transform=ax.get_yaxis_transform())


def plot_tracking(result: SimResult, axes=None) -> Figure:
    """The formation's errors over time (metrics.tracking, tracking.csv): distances of the UAV and of the
    UGVs' centroid from the target, the largest radius error, and the largest neighbour error."""
    fig, axes = _figure_panels(axes, 2, (10, 6), nrows=2, sharex=True)
    track = tracking(result, thinned(len(result.ugv_t)))  # the rows drawn only: each row depends on its time
    t = track[:, 0]
    ax = axes[0]
    for col, color, label in ((3, UAV_COLOR, "UAV to target"), (6, "tab:green", "UGV centroid to target"),
                              (4, "0.3", "largest |distance to target - d_targ|")):
        ax.plot(t, np.maximum(track[:, col], FLOOR_M), color=color, lw=1.3, label=label)
    ax.set_ylabel("error (m)")
    _log_axis_with_floor(ax, float(track[:, [3, 4, 6]].min()), FLOOR_M, "1 µm")
    # Beside the panel: inside, it hid the UAV's error as it caught a moving target.
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize="small")
    ax = axes[1]
    ax.plot(t, np.maximum(track[:, 5], FLOOR_PCT), color="0.3", lw=1.3)
    ax.set_ylabel("largest neighbour error (%)")
    _log_axis_with_floor(ax, float(track[:, 5].min()), FLOOR_PCT, "0.001 %")
    ax.set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    _mark_events(axes, milestones(result), t[0], t[-1])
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


def write_figures(result: SimResult, out_dir, names=None, progress: bool = False) -> list[Path]:
    """Write the figures (all, or those named) as out_dir/<name>.png; returns their paths. progress: a bar
    of figures on stderr when it is a terminal and drawing takes a while (report.progress)."""
    from .progress import progress_bar

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    unknown = set(names or ()) - set(FIGURES)
    if unknown:
        raise ValueError(f"unknown figure(s) {', '.join(sorted(unknown))}; known: {', '.join(FIGURES)}")
    paths = []
    names = list(names or FIGURES)
    with progress_bar(len(names), "figures", "figure", quiet=not progress, leave=False) as bar:
        for name in names:
            bar.set_postfix_str(name)
            fig = FIGURES[name](result)
            path = out / f"{name}.png"
            atomic_path(path, lambda tmp: fig.savefig(tmp, dpi=DPI))  # whole or absent
            fig.clear()
            paths.append(path)
            bar.update()
    return paths
