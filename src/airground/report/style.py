"""Colours and drawing helpers shared by every figure and the animation, so a robot looks the same in all."""

import numpy as np
from matplotlib import colormaps
from matplotlib.cm import ScalarMappable
from matplotlib.colors import ListedColormap, Normalize
from matplotlib.ticker import MaxNLocator

# tab10 without red (the target) and grey (broadcasts), in its usual order.
_UGV_PALETTE = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive",
                "tab:cyan")
UAV_COLOR = "black"
REFERENCE_COLOR = "tab:gray"  # references of the UAV controller, dashed
TARGET_COLOR = "tab:red"
BROADCAST_COLOR = "darkgoldenrod"
OBSTACLE_COLOR = "0.55"
# COORD, PARK, ORIENT, DONE: light to dark; FAILED apart, in red.
PHASE_COLORS = ("#f0f0f0", "#bdbdbd", "#737373", "#252525", "#d62728")


def ugv_colors(n: int) -> list:
    """One colour per UGV (n of them), the same in every figure and the animation."""
    if n <= len(_UGV_PALETTE):
        return list(_UGV_PALETTE[:n])
    cmap = colormaps["turbo"]
    return [cmap(k) for k in np.linspace(0.05, 0.95, n)]


# Past this many UGVs a figure colours them by number along a colour bar instead of a legend entry each.
LEGEND_MAX = 12
MAX_POINTS = 5000  # samples drawn of one time series or path at most (every k-th, the last one kept)


def many(n: int) -> bool:
    """Whether a team of n UGVs is drawn with a colour bar and shared artists rather than one legend entry
    and one artist per UGV."""
    return n > LEGEND_MAX


def thinned(k: int, max_points: int = MAX_POINTS) -> np.ndarray:
    """Indices of the samples of a series of k to draw: every m-th so that at most max_points (about), the
    first and the last always."""
    step = max(1, -(-k // max_points))
    idx = np.arange(0, k, step)
    return idx if len(idx) and idx[-1] == k - 1 else np.append(idx, k - 1)


def marker_area(n: int, few: float = 36.0) -> float:
    """Scatter marker area (points^2) of a team of n UGVs: smaller for big teams, so that markers on a
    circle do not merge."""
    return few if not many(n) else max(3.0, few * LEGEND_MAX / n)


def ugv_colorbar(fig, ax, n: int, nbins: int = 5, **options):
    """A colour bar of the UGVs' colours (ugv_colors) against their numbers R1, about nbins round numbers,
    Rn, beside ax (an Axes or a list of them; options go to Figure.colorbar)."""
    inner = [int(k) for k in MaxNLocator(nbins=nbins, integer=True, steps=[1, 2, 5, 10]).tick_values(1, n)
             if 0.1 * n < k < 0.9 * n]
    ticks = [1, *inner, n]
    mappable = ScalarMappable(norm=Normalize(0.5, n + 0.5), cmap=ListedColormap(ugv_colors(n)))
    bar = fig.colorbar(mappable, ax=ax, ticks=ticks, **options)
    bar.set_ticklabels([f"R{k}" for k in ticks])
    bar.set_label(f"UGV, by number (R1 .. R{n})")
    return bar


def circle_xy(center, radius: float, n: int = 200) -> np.ndarray:
    """Points (n, 2) of the circle of radius (m) around center (x, y), closed."""
    a = np.linspace(0.0, 2.0 * np.pi, n)
    return np.column_stack([center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)])


def draw_target(ax, scenario, label: bool = True, at=None, when: str = "", mark: bool = True):
    """Draw the target and the d_targ circle on a 2D or 3D Axes (at z = 0). A moving target: its path dotted,
    its start as a faint marker, and the target and circle at `at` (x, y), where it is at the time the figure
    shows (`when`, e.g. "at t = 90.5 s"), or at its start when no `at` is given; not mark: the path alone (an
    animation draws the target and its circle where they are in each frame)."""
    t = scenario.target.position
    now = t if at is None or not scenario.target.moves else at
    if scenario.target.moves:
        wp = scenario.target.path(scenario.duration)
        wp = wp[wp[:, 0] <= scenario.duration + 1.0]
        path_label = "target path" if label else None
        start_label = "target's start" if label and at is not None else None
        style = dict(color=TARGET_COLOR, ls=":", lw=2.0, label=path_label)
        if ax.name == "3d":
            ax.plot(wp[:, 1], wp[:, 2], 0.0, **style)
            if at is not None:
                ax.scatter([t[0]], [t[1]], [0.0], color=TARGET_COLOR, marker="x", s=25, alpha=0.6,
                           label=start_label)
        else:
            ax.plot(wp[:, 1], wp[:, 2], zorder=2.5, **style)  # above the UAV's path, which follows it
            if at is not None:
                ax.plot([t[0]], [t[1]], color=TARGET_COLOR, marker="x", ms=6, mew=1.2, alpha=0.6, ls="none",
                        label=start_label, zorder=2.5)
    if not mark:
        return
    c = circle_xy(now, scenario.formation.d_targ)
    circle_label = f"d_targ circle ({scenario.formation.d_targ:g} m)" if label else None
    target_label = (f"target T {when}".strip() if scenario.target.moves else "target T") if label else None
    if ax.name == "3d":
        ax.plot(c[:, 0], c[:, 1], 0.0, color=TARGET_COLOR, ls="--", lw=1.0, label=circle_label)
        ax.scatter([now[0]], [now[1]], [0.0], color=TARGET_COLOR, marker="x", s=60, label=target_label)
    else:
        ax.plot(c[:, 0], c[:, 1], color=TARGET_COLOR, ls="--", lw=1.0, label=circle_label, zorder=1)
        ax.plot([now[0]], [now[1]], color=TARGET_COLOR, marker="x", ms=9, mew=2, ls="none", label=target_label,
                zorder=2.6 if scenario.target.moves else 1)


def obstacle_outline(obstacle) -> np.ndarray:
    """Points (K, 2) of an obstacle's boundary (scenario.Obstacle), closed."""
    if obstacle.vertices:
        v = np.asarray(obstacle.vertices)
        return np.vstack([v, v[:1]])
    return circle_xy(obstacle.center, obstacle.radius)


def draw_obstacles(ax, scenario, label: bool = True):
    """Draw the scenario's obstacles on a 2D Axes (filled) or a 3D one (outlines at z = 0)."""
    for k, o in enumerate(scenario.obstacles):
        xy = obstacle_outline(o)
        name = "obstacles" if label and k == 0 else None
        if ax.name == "3d":
            ax.plot(xy[:, 0], xy[:, 1], 0.0, color=OBSTACLE_COLOR, lw=1.5, label=name)
        else:
            ax.fill(xy[:, 0], xy[:, 1], facecolor=OBSTACLE_COLOR, edgecolor="0.3", alpha=0.6, lw=1.0, label=name,
                    zorder=1)


def obstacle_points(scenario) -> np.ndarray:
    """Boundary points (K, 2) of every obstacle (for axis limits); (0, 2) without obstacles."""
    return np.vstack([np.zeros((0, 2))] + [obstacle_outline(o) for o in scenario.obstacles])


def set_square_limits(ax, lo, hi) -> float:
    """Set equal, square x and y limits of ax covering the box lo..hi (x, y), m; returns the half width."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    half = 0.5 * float(np.max(hi - lo))
    mid = 0.5 * (lo + hi)
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_aspect("equal", adjustable="box")
    return half
