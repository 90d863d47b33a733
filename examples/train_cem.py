"""Train a linear policy with the cross-entropy method, numpy only, on the batched environment.

Every UGV runs the same linear policy over its own observation (decentralised, shared parameters):
(u1, u2) = clip(W f(obs) + b) within the limits, f the observation with distances scaled to tens of metres.
Each iteration draws a population of parameter vectors from a Gaussian, runs one episode per vector, all in
one FormationVectorEnv (one team per candidate, stepped together in compiled code), keeps the elite and
refits the Gaussian to it. The learning curve (population mean, elite mean, best, against the built-in
law's return on the same episode) goes to a PNG, which replaces an earlier one only with --force.

    python examples/train_cem.py                       # paper-3, 40 s episodes, under a minute
    python examples/train_cem.py --iterations 30 --population 48 --out cem.png
"""

import argparse
import os
import time
from pathlib import Path

import numpy as np

from airground import ScenarioError, load_scenario
from airground.env import FormationVectorEnv, observation_fields


def feature_scale(k_msg: int, k_sense: int) -> np.ndarray:
    """1 / 10 m for lengths (positions, offsets, distances, clearances), 1 for the rest."""
    lengths = ("x", "y", "dx", "dy", "distance", "radius_error", "clearance")
    return np.array([0.1 if name.split("_")[-1] in lengths or name.endswith("radius_error") else 1.0
                     for name in observation_fields(k_msg, k_sense)])


def episode_returns(envs, theta, scale, limit, seed):
    """The return of one episode of each team b under the linear policy theta[b] (B, 2 D + 2); the brains'
    own commands when theta is None."""
    B, n = envs.num_envs, envs.n
    obs, _ = envs.reset(seed=seed)
    D = obs.shape[2]
    if theta is not None:
        W = theta[:, :2 * D].reshape(B, 2, D)
        bias = theta[:, 2 * D:]
    total = np.zeros(B)
    running = np.ones(B, bool)
    while running.any():
        if theta is None:
            actions = np.full((B, n, 2), np.nan)
        else:
            actions = np.einsum("bnd,bkd->bnk", obs * scale, W) + bias[:, None, :]
            actions = np.clip(actions, -limit, limit)
        obs, reward, terminated, truncated, _ = envs.step(actions)
        total += np.where(running, reward, 0.0)
        running &= ~(terminated | truncated)
    return total


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--scenario", default="paper-3")
    p.add_argument("--iterations", type=int, default=30)
    p.add_argument("--population", type=int, default=32)
    p.add_argument("--elite", type=int, default=6)
    p.add_argument("--duration", type=float, default=40.0, help="episode length, s (the scenario's is shortened)")
    p.add_argument("--control-steps", type=int, default=10, help="control steps of 10 ms per decision")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="cem_learning_curve.png", help="the learning curve's PNG (default: %(default)s)")
    p.add_argument("--force", action="store_true", help="replace --out if it exists")
    args = p.parse_args(argv)
    if args.iterations < 1 or args.population < 2 or not 1 <= args.elite < args.population:
        p.error("--iterations must be at least 1, --population at least 2 and --elite from 1 to --population - 1")
    if not args.out.endswith(".png"):
        p.error(f"--out {args.out}: the learning curve is a PNG file, its name ends in .png")
    if os.path.lexists(args.out) and not args.force:
        p.error(f"--out {args.out} exists; pass --force to replace it, or choose another --out")
    try:
        sc = load_scenario(args.scenario).replace(duration=args.duration)
    except ScenarioError as e:  # one sentence and exit 2, as airground's own commands
        p.error(str(e).replace("duration = ", "--duration "))
    envs = FormationVectorEnv(args.population, sc, control_steps=args.control_steps)
    n, D = envs.n, envs.single_observation_space.shape[1]
    scale = feature_scale(4, 4)
    limit = envs.single_action_space.high[0]
    rng = np.random.default_rng(args.seed)
    mean, std = np.zeros(2 * D + 2), np.full(2 * D + 2, 0.5)
    expert = episode_returns(envs, None, scale, limit, args.seed)[0]
    print(f"{sc.name}, {n} UGVs, {args.duration:g} s episodes: the built-in law's return {expert:.2f}")
    curve = []
    for it in range(args.iterations):
        t0 = time.perf_counter()
        theta = mean + std * rng.standard_normal((args.population, mean.size))
        returns = episode_returns(envs, theta, scale, limit, args.seed)
        elite = theta[np.argsort(returns)[-args.elite:]]
        mean = elite.mean(axis=0)
        std = elite.std(axis=0) + 0.05 * 0.9 ** it  # a noise floor that shrinks, against an early collapse
        curve.append((returns.mean(), np.sort(returns)[-args.elite:].mean(), returns.max()))
        print(f"iteration {it + 1:>3}: mean {curve[-1][0]:8.2f}  elite {curve[-1][1]:8.2f}  best {curve[-1][2]:8.2f}"
              f"  ({time.perf_counter() - t0:.1f} s)")
    envs.close()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c = np.array(curve)
    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    x = np.arange(1, len(c) + 1)
    ax.plot(x, c[:, 0], label="population mean")
    ax.plot(x, c[:, 1], label=f"elite mean ({args.elite})")
    ax.plot(x, c[:, 2], label="best")
    ax.axhline(expert, color="k", ls="--", lw=1, label="built-in law")
    ax.set_xlabel("iteration")
    ax.set_ylabel("team return per episode")
    ax.set_title(f"cross-entropy method, linear policy, {sc.name} ({args.duration:g} s)", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out)
    print(f"wrote {Path(args.out)}")
    return c


if __name__ == "__main__":
    main()
