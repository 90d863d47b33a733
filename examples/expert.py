"""The built-in law as a policy (airground.env.expert_policy) on the Gymnasium environment: one policy
commands the whole team with the commands its brains give; the episode is simulate()'s run, bit for bit.

    python examples/expert.py
    python examples/expert.py --scenario lossy-links
"""

import argparse

import gymnasium as gym
import numpy as np

import airground.env  # noqa: F401  (registers airground/Formation-v0)
from airground import ScenarioError, load_scenario, simulate
from airground.env import expert_policy
from airground.metrics import summary


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--scenario", default="paper-3", help="a built-in scenario or a scenario file")
    p.add_argument("--duration", type=float, default=None, help="shorten the scenario to this many seconds")
    args = p.parse_args(argv)
    try:
        sc = load_scenario(args.scenario)
        if args.duration is not None:
            sc = sc.replace(duration=args.duration)
    except ScenarioError as e:  # one sentence and exit 2, as airground's own commands
        p.error(str(e).replace("duration = ", "--duration "))
    env = gym.make("airground/Formation-v0", scenario=sc)
    policy = expert_policy(env)
    obs, info = env.reset(seed=sc.seed)
    total, steps, done = 0.0, 0, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        total += reward
        steps += 1
        done = terminated or truncated
    result = env.unwrapped.result()
    reference = simulate(sc)
    same = all(np.array_equal(getattr(result, k), getattr(reference, k)) for k in ("ugv_pose", "ugv_u", "uav_x"))
    s = summary(result)
    print(f"{sc.name}: {steps} steps, {info['status']} at t = {info['t']:.2f} s, team return {total:.2f}")
    print(f"  max neighbour error {s['max_neighbour_error_pct']:.2f} %, max heading error "
          f"{s['max_heading_error_deg']:.2f} deg, min separation {s['min_separation']:.3f} m")
    print(f"  the same trajectories as simulate(): {same}")
    env.close()
    return same


if __name__ == "__main__":
    raise SystemExit(0 if main() else 1)
