"""The views both environments give of a run."""

from .render import Renderer


class RunViews:
    """What both environments show of their team's run (self.run, a TeamRun): the global state, the
    episode's SimResult, the engine's state, and a rendering (render_mode "rgb_array")."""

    def state(self):
        """The global state (for centralised critics): TeamRun.global_state."""
        return self.run.global_state()

    def result(self):
        """The episode's SimResult (TeamRun.result): airground's metrics, figures and reports work on it."""
        return self.run.result()

    @property
    def engine_state(self):
        """The engine's state of the current episode (sim.engine.State)."""
        return self.run.state

    def render(self):
        if self.render_mode is None:
            return None
        if self._renderer is None:
            self._renderer = Renderer(self.scenario)
        return self._renderer.draw(self.run)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
