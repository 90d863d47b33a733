"""The built-in law as a policy (airground.env.expert_policy)."""

import numpy as np

from .core import Lookahead


def _run_of(env):
    e = getattr(env, "unwrapped", env)
    if hasattr(e, "run"):
        return e, e.run
    if hasattr(e, "states"):
        return e, None
    raise TypeError(f"expert_policy needs an airground environment, got {type(env).__name__}")


def expert_policy(env, passthrough: bool = False):
    """The robots' own brains as a policy of env (parallel_env, FormationEnv or FormationVectorEnv, wrapped
    or not): policy(observations) returns the actions that make the episode simulate()'s run.

    By default the actions are the commands (u1, u2) the brains give at this step, read off a copy of the
    run stepped once with every brain driving (their decision depends only on the state at the step's start):
    in the action space, usable as labels for imitation, and applied through engine.set_command they are the
    brains' commands bit for bit (float64 actions, saturated by the engine to limits they already respect).
    With passthrough=True the actions are NaN, which the environments read as "let the brain drive":
    nearly free, in either action mode, but not in the action space. The lookahead needs action="command"
    (a brain's coordination velocity is internal to its decision) and control_steps=1.
    """
    e, run = _run_of(env)
    velocity = (run.action if run is not None else e.action) == "velocity"
    steps = int((run.params if run is not None else e.params)[0]["control_steps"])
    if not passthrough and (velocity or steps != 1):
        raise ValueError("the expert's commands need action='command' and control_steps=1; use passthrough=True")

    if run is not None and hasattr(e, "possible_agents"):  # PettingZoo
        index = {a: i for i, a in enumerate(e.possible_agents)}
        look = Lookahead()

        def policy(observations):
            if passthrough:
                return {a: np.full(2, np.nan) for a in observations}
            u = look.commands(e.run.state)
            return {a: u[index[a]].copy() for a in observations}

        return policy

    if run is not None:  # Gymnasium, one team
        look = Lookahead()

        def policy(observation):
            if passthrough:
                return np.full((e.run.n, 2), np.nan)
            return look.commands(e.run.state)

        return policy

    looks = {}

    def policy(observations):  # Gymnasium vector: every team
        if passthrough:
            return np.full((e.num_envs, e.n, 2), np.nan)
        out = np.empty((e.num_envs, e.n, 2))
        for b, state in enumerate(e.states):
            look = looks.setdefault(b, Lookahead())
            out[b] = look.commands(state)
        return out

    return policy
