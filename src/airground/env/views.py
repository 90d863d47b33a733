"""The views both environments give of a run."""

from .render import Renderer


class RunViews:
    """What both environments show of their team's run (self.run, a TeamRun): the global state, the
    episode's SimResult, the engine's state, and a rendering (render_mode "rgb_array")."""

    def state(self):
        """The global state (for centralised critics): TeamRun.global_state."""
        self._started()
        return self.run.global_state()

    def result(self):
        """The episode's SimResult (TeamRun.result): airground's metrics, figures and reports work on it."""
        self._started()
        return self.run.result()

    def _started(self):
        """A RuntimeError until the first reset: there is no episode to show."""
        if self.run.state is None:
            raise RuntimeError("call reset() first: there is no episode yet")

    @property
    def engine_state(self):
        """The engine's state of the current episode (sim.engine.State)."""
        return self.run.state

    def render(self):
        if self.render_mode is None:
            return None
        self._started()
        if self._renderer is None:
            self._renderer = Renderer(self.scenario)
        return self._renderer.draw(self.run)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
