"""render_mode="rgb_array": a top view of the team now, drawn with the report's style."""

import numpy as np


class Renderer:
    """One matplotlib figure (Agg, off screen) redrawn per frame: target, circle, obstacles, the UAV and each
    UGV as a heading arrow coloured by robot, its marker filled by its phase."""

    def __init__(self, scenario, size_px: int = 480):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        from ..report.style import draw_obstacles, draw_target, obstacle_points, set_square_limits, ugv_colors

        self.scenario = sc = scenario
        self.fig = Figure(figsize=(size_px / 100, size_px / 100), dpi=100)
        FigureCanvasAgg(self.fig)
        self.ax = ax = self.fig.add_axes((0.06, 0.06, 0.9, 0.9))
        draw_target(ax, sc, label=False)
        draw_obstacles(ax, sc, label=False)
        pts = np.vstack([np.asarray(sc.ugv.poses)[:, :2], [sc.uav.position[:2]], [sc.target.position],
                         obstacle_points(sc)])
        set_square_limits(ax, pts.min(axis=0) - 3.0, pts.max(axis=0) + 3.0)
        self.colors = ugv_colors(sc.n_ugv)
        self.dynamic = []

    def draw(self, run) -> np.ndarray:
        from ..report.style import PHASE_COLORS, UAV_COLOR

        for a in self.dynamic:
            a.remove()
        self.dynamic = []
        ax, state = self.ax, run.state
        pose, phase = state.world.pose, state.mem["phase"]
        length = max(0.5, 2.5 * self.scenario.ugv.radius)
        for i in range(len(pose)):
            x, y, psi = pose[i]
            self.dynamic.append(ax.arrow(x, y, length * np.cos(psi), length * np.sin(psi), width=0.06,
                                         color=self.colors[i], length_includes_head=True, zorder=3))
            self.dynamic += ax.plot([x], [y], "o", ms=7, mfc=PHASE_COLORS[phase[i]], mec=self.colors[i], zorder=4)
        ux, uy = state.uav.x[:2]
        self.dynamic += ax.plot([ux], [uy], "P", ms=10, color=UAV_COLOR, zorder=4)
        ax.set_title(f"t = {state.t:.2f} s, {state.status.label}", fontsize=9)
        self.fig.canvas.draw()
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()

    def close(self):
        self.fig = None
