"""A random policy on the PettingZoo environment: every UGV an agent, each drawing (u1, u2) uniformly within
its limits, until the episode ends (a collision, the commands bypassing the brains' safety brake, or the
time limit), a few episodes in a row.

    python examples/random_policy.py
    python examples/random_policy.py --scenario lossy-links --episodes 5 --seed 3
"""

import argparse

import numpy as np

from airground.env import parallel_env


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--scenario", default="paper-3", help="a built-in scenario or a scenario file")
    p.add_argument("--episodes", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-steps", type=int, default=None, help="stop an episode after this many steps")
    args = p.parse_args(argv)
    if args.episodes < 1 or (args.max_steps is not None and args.max_steps < 1):
        p.error("--episodes and --max-steps must be at least 1")
    try:
        env = parallel_env(args.scenario)
    except ValueError as e:  # (ScenarioError is one): one sentence and exit 2, as airground's own commands
        p.error(str(e))
    for agent in env.possible_agents:
        env.action_space(agent).seed(args.seed + env.possible_agents.index(agent))
    for episode in range(args.episodes):
        obs, infos = env.reset(seed=args.seed + episode)
        returns = dict.fromkeys(env.agents, 0.0)
        steps = 0
        while env.agents and (args.max_steps is None or steps < args.max_steps):
            actions = {agent: env.action_space(agent).sample() for agent in env.agents}
            obs, rewards, terminations, truncations, infos = env.step(actions)
            for agent, r in rewards.items():
                returns[agent] += r
            steps += 1
        status = env.run.status.label
        each = ", ".join(f"{a} {r:.2f}" for a, r in returns.items())
        print(f"episode {episode}: {steps} steps, t = {env.run.t:.2f} s, {status}; returns {each} "
              f"(mean {np.mean(list(returns.values())):.2f})")
    env.close()


if __name__ == "__main__":
    main()
