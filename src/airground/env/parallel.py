"""The PettingZoo environment: every UGV an agent (airground.env)."""

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding

try:
    from pettingzoo import ParallelEnv
except ImportError as e:  # pragma: no cover - the rl extra brings it
    raise ImportError("airground.env.parallel_env needs PettingZoo: pip install 'airground[rl]'") from e

from .core import TeamRun, as_actions, check_seed
from .views import RunViews


class AirGroundParallelEnv(RunViews, ParallelEnv):
    """A PettingZoo ParallelEnv of one airground team: the agents R1..Rn are the UGVs (see airground.env for
    observations, actions, rewards and endings)."""

    metadata = {"name": "airground_formation_v0", "render_modes": ["rgb_array"], "render_fps": 10,
                "is_parallelizable": True}

    def __init__(self, scenario="paper-3", *, action="command", k_msg=4, k_sense=4, control_steps=1, rewards=None,
                 random_start=False, render_mode=None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None")
        self.render_mode = render_mode
        self.run = TeamRun(scenario, action, k_msg, k_sense, control_steps, rewards, random_start)
        sc = self.run.scenario
        self.scenario = sc
        self.possible_agents = list(sc.ugv_names)
        self.agents = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        c = sc.ugv
        lim = np.array([c.v_max, c.w_max]) if action == "command" else np.array([c.v_max, c.v_max])
        self.observation_spaces = {a: spaces.Box(-np.inf, np.inf, (self.run.obs_dim,), np.float32)
                                   for a in self.possible_agents}
        self.action_spaces = {a: spaces.Box(-lim, lim, dtype=np.float64) for a in self.possible_agents}
        self.state_space = spaces.Box(-np.inf, np.inf, (self.run.state_dim(),), np.float32)
        self._np_random, _ = seeding.np_random(sc.seed)
        self._actions = np.full((sc.n_ugv, 2), np.nan)
        self._renderer = None

    def observation_space(self, agent):
        return self.observation_spaces[agent]

    def action_space(self, agent):
        return self.action_spaces[agent]

    def reset(self, seed=None, options=None):
        seed = None if seed is None else check_seed(seed)
        if seed is not None:
            self._np_random, _ = seeding.np_random(seed)
        self.run.reset(seed, self._np_random)
        self.agents = list(self.possible_agents)
        return self._observations(self.agents), self._infos(self.agents)

    def step(self, actions):
        """actions: {agent: (u1, u2)} (or a desired velocity); an agent left out, or given None, is driven
        by its own brain this step."""
        if not self.agents:
            raise RuntimeError("every agent is done: call reset()")
        if not isinstance(actions, dict):
            raise ValueError(f"the actions must be a dict {{agent: (u1, u2)}}; got a {type(actions).__name__}.")
        a = self._actions
        a.fill(np.nan)
        for agent, act in actions.items():
            if agent not in self._index:
                raise ValueError(f"{agent!r} is not an agent of this environment; its agents are "
                                 f"{self.possible_agents[0]} .. {self.possible_agents[-1]}.")
            if act is not None:
                a[self._index[agent]] = as_actions(act, (2,), f"the action of {agent}")
        live = self.agents
        self.run.step(a)
        run = self.run
        obs = self._observations(live)
        idx = self._index
        rewards = {ag: float(run.rew[idx[ag]]) for ag in live}
        terminations = {ag: bool(run.term[idx[ag]]) for ag in live}
        truncations = {ag: bool(run.trunc[idx[ag]]) for ag in live}
        infos = self._infos(live)
        self.agents = [ag for ag in live if not (terminations[ag] or truncations[ag])]
        return obs, rewards, terminations, truncations, infos

    def _observations(self, agents):
        obs = self.run.obs
        idx = self._index
        return {ag: obs[idx[ag]].copy() for ag in agents}

    def _infos(self, agents):
        run = self.run
        status, t = run.status.label, run.t
        phases = run.phases()
        idx = self._index
        return {ag: {"phase": phases[idx[ag]], "status": status, "t": t} for ag in agents}
