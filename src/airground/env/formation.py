"""The Gymnasium environments: one policy commands the whole team (FormationEnv, registered as
airground/Formation-v0), and B teams stepped in one compiled call (FormationVectorEnv, its vector entry
point). See airground.env for observations, actions, rewards and endings."""

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..sim import engine
from ..sim.result import Status
from . import kernels
from .core import (
    MAX_SEED,
    MAX_TEAMS,
    TeamRun,
    as_actions,
    as_scenario,
    check_flag,
    check_seed,
    copy_state,
    env_params,
    int_option,
    start_poses,
)
from .kernels import new_extras, obs_size, team_of
from .views import RunViews

# The engine's endings that terminate an episode: all but the duration's (truncated). STALLED is one: the
# engine stops a team that no longer moves short of the formation (it would idle until the duration).
_ENDED = (int(Status.DONE), int(Status.COLLISION), int(Status.DIVERGED), int(Status.INTERRUPTED),
          int(Status.STALLED))
# Whether a status code is in _ENDED, as a table: the batch's step looks its teams up in it (np.isin costs
# more than the rest of the step's Python).
_IS_ENDED = np.isin(np.arange(max(Status) + 1), _ENDED)


def _spaces(sc, action: str, obs_dim: int):
    n, c = sc.n_ugv, sc.ugv
    lim = np.array([c.v_max, c.w_max]) if action == "command" else np.array([c.v_max, c.v_max])
    lim = np.tile(lim, (n, 1))
    return (spaces.Box(-np.inf, np.inf, (n, obs_dim), np.float32), spaces.Box(-lim, lim, dtype=np.float64))


class FormationEnv(RunViews, gym.Env):
    """One airground team as a Gymnasium environment: observation (N, D) float32, one row per UGV; action
    (N, 2) float64, a command (u1, u2) per UGV (or a desired velocity, action="velocity"; a NaN row lets
    that UGV's brain drive); reward the sum of the UGVs' rewards. Terminated on DONE, a collision, a
    divergence, a stall, or (terminate_on_failure) when a UGV fails; truncated at the scenario's duration
    (airground.env, "Endings")."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, scenario="paper-3", *, action="command", k_msg=4, k_sense=4, control_steps=1, rewards=None,
                 random_start=False, terminate_on_failure=True, render_mode=None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None")
        self.render_mode = render_mode
        self.run = TeamRun(scenario, action, k_msg, k_sense, control_steps, rewards, random_start)
        self.scenario = self.run.scenario
        self.terminate_on_failure = check_flag("terminate_on_failure", terminate_on_failure)
        self.observation_space, self.action_space = _spaces(self.scenario, action, self.run.obs_dim)
        self._np_random, _ = gym.utils.seeding.np_random(self.scenario.seed)
        self._renderer = None
        self._ended = False  # terminated by a failure while the engine runs on: no step before reset()

    def reset(self, *, seed=None, options=None):
        seed = None if seed is None else check_seed(seed)  # (reset's options are accepted and unused, as the API
        super().reset(seed=seed)                           # checks expect)
        self.run.reset(seed, self.np_random)
        self._ended = False
        return self.run.obs.copy(), self._info()

    def step(self, action):
        self._started()
        if self._ended:
            raise RuntimeError("the episode has ended: call reset()")
        run = self.run
        alive = ~run.term
        run.step(as_actions(action, (run.n, 2), "the action (one row (u1, u2) or (vx, vy) per UGV)"))
        status = run.status_code
        terminated = status in _ENDED or (self.terminate_on_failure and bool((run.term & alive).any()))
        truncated = status == int(Status.TIMEOUT)
        self._ended = terminated or truncated
        return run.obs.copy(), float(run.rew[alive].sum()), terminated, truncated, self._info()

    def _info(self):
        run = self.run
        return {"status": run.status.label, "t": run.t, "phase": run.phases(), "agent_rewards": run.rew.copy()}


class FormationVectorEnv(VectorEnv):
    """num_envs teams of one scenario stepped in one call: a numba loop over their engine states on all
    threads (kernels.step_batch: the engine's run_steps and the brains, as in simulate()). Observations
    (B, N, D), actions (B, N, 2) as FormationEnv's (NaN rows: the brains drive), rewards (B,) the teams' sums;
    infos["agent_rewards"] (B, N) for multi-agent training, infos["status"], infos["t"]. Teams that ended
    are reset at the next step (AutoresetMode.NEXT_STEP)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs=8, scenario="paper-3", *, action="command", k_msg=4, k_sense=4, control_steps=1,
                 rewards=None, random_start=False, terminate_on_failure=True, render_mode=None):
        if render_mode is not None:
            raise ValueError("FormationVectorEnv does not render; render one FormationEnv instead")
        self.num_envs = B = int_option("num_envs", num_envs, 1, MAX_TEAMS)
        self.scenario = sc = as_scenario(scenario)
        self.action = action
        self.params = env_params(sc, action, k_msg, k_sense, control_steps, rewards)
        self.random_start = check_flag("random_start", random_start)
        self.terminate_on_failure = check_flag("terminate_on_failure", terminate_on_failure)
        n = sc.n_ugv
        self.n = n
        D = obs_size(int(k_msg), int(k_sense))
        self.single_observation_space, self.single_action_space = _spaces(sc, action, D)
        self.observation_space = batch_space(self.single_observation_space, B)
        self.action_space = batch_space(self.single_action_space, B)
        self.render_mode = None
        self._obs = np.zeros((B, n, D), np.float32)
        self._rew = np.zeros((B, n))
        self._term = np.zeros((B, n), np.bool_)
        self._trunc = np.zeros((B, n), np.bool_)
        self._mode = np.zeros(B, np.int64)
        self._done = np.zeros(B, np.bool_)
        self._status = np.zeros(B, np.int64)
        self._seed = np.zeros(B, np.int64)
        self._t = np.zeros(B)
        self._np_random, _ = gym.utils.seeding.np_random(sc.seed)
        self._template = None
        self.states = []
        self._ex = []
        self.teams = None
        self.extras = None
        self._resets = 0

    def _fresh(self, seed: int):
        """A run of the scenario at t = 0 (random start poses with random_start)."""
        if self.random_start:
            sc = self.scenario.replace(**{"ugv.poses": start_poses(self.scenario, self.np_random).tolist()})
            return engine.init(sc, seed)
        if self._template is None:
            self._template = engine.init(self.scenario, seed)
        return self._template

    def _restart(self, b: int, seed: int) -> None:
        """Team b back at t = 0 with engine seed seed, in its own arrays (so that the typed lists the batch
        kernel reads stay valid; its seed goes to the kernel in self._seed)."""
        fresh = self._fresh(seed)
        state = self.states[b]
        copy_state(state, fresh)
        state.scenario = fresh.scenario
        state.seed = seed
        state.medium = state.medium._replace(seed=np.int64(seed))
        self._seed[b] = seed

    def _seeds(self, seed):
        B = self.num_envs
        if seed is None:
            if self._resets == 0:
                return [(self.scenario.seed + b) % (MAX_SEED + 1) for b in range(B)]
            return [int(s) for s in self.np_random.integers(0, MAX_SEED, size=B, endpoint=True)]
        if isinstance(seed, (int, np.integer)):
            return [(check_seed(seed) + b) % (MAX_SEED + 1) for b in range(B)]
        if isinstance(seed, (str, bytes)) or not hasattr(seed, "__len__"):
            raise ValueError(f"seed = {seed!r} is not allowed; it must be an integer (team b gets seed + b) or one "
                             f"integer per team ({B}).")
        seeds = [check_seed(s) for s in seed]
        if len(seeds) != B:
            raise ValueError(f"{len(seeds)} seeds for {B} teams; give one per team, or one integer (team b gets "
                             "seed + b).")
        return seeds

    def reset(self, *, seed=None, options=None):
        seeds = self._seeds(seed)  # checked before anything changes
        if seed is not None:
            self._np_random, _ = gym.utils.seeding.np_random(seeds[0])
        self._resets += 1
        if self.teams is None:  # built once: typed lists cost milliseconds per team to build or change
            self.states = [engine.init(self.scenario, s) for s in seeds]
            self._ex = [new_extras(s) for s in self.states]
            self.teams = kernels.typed_list([team_of(s) for s in self.states])
            self.extras = kernels.typed_list(self._ex)
        for b, s in enumerate(seeds):
            self._restart(b, s)
        self._mode[:] = 2
        self._call(np.full((self.num_envs, self.n, 2), np.nan))
        self._done[:] = False
        return self._obs.copy(), self._infos()

    def _call(self, actions):
        kernels.step_batch(self.teams, self.extras, self._seed, actions, self.params, self._mode, self._obs,
                           self._rew, self._term, self._trunc, self._status, self._t)

    def step(self, actions):
        if self.teams is None:
            raise RuntimeError("call reset() first")
        a = np.ascontiguousarray(as_actions(actions, (self.num_envs, self.n, 2), "the actions (one (UGVs, 2) block per "
                                                                                  "team)"))
        done = np.flatnonzero(self._done)
        if len(done):
            seeds = self.np_random.integers(0, MAX_SEED, size=len(done), endpoint=True)
            for b, s in zip(done, seeds):
                self._restart(int(b), int(s))
        self._mode[:] = 1
        self._mode[done] = 2
        alive = ~self._term
        alive[done] = True
        self._call(a)
        status = self._status
        terminated = _IS_ENDED[status]
        if self.terminate_on_failure:
            terminated |= (self._term & alive).any(axis=1)
        truncated = status == int(Status.TIMEOUT)
        terminated[done] = False
        truncated[done] = False
        self._done = terminated | truncated
        rewards = np.where(alive, self._rew, 0.0).sum(axis=1)
        return self._obs.copy(), rewards, terminated, truncated, self._infos()

    def _infos(self):
        return {"agent_rewards": self._rew.copy(), "status": self._status.copy(), "t": self._t.copy()}

    def close_extras(self, **kwargs):
        self.states = []
        self._ex = []
        self.teams = None
        self.extras = None
