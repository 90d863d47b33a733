"""Benchmark: agent-steps per second of the learning environments (airground.env), not a timed test.

What is measured (paper-5: five UGVs, one control step per environment step, random commands drawn in
advance and replayed, so that the policy costs nothing; an episode that ends is reset inside the timing):
* python     parallel_env: the PettingZoo API, dicts in and out (goal 20,000 agent-steps/s);
* gym        FormationEnv: the Gymnasium API, one (5, 2) array in, one (5, D) array out;
* brains     parallel_env stepped with {} (every brain drives: no set_command);
* batch B    FormationVectorEnv(B): B teams in one compiled call on all threads (goal 1,000,000);
then where the time of one team's step goes, on one thread: the engine's control step (UAV brain and
quadrotor at 1 ms, the medium, five UGV brains, unicycles, checks), its UAV part alone, and the
environment's observations and rewards.

Each line is the median of --rounds measurements of at least --seconds each; the machine is shared, so
the one-minute load average is printed too. Results go to bench/results_env.json.

How to run (from the repository root):
    pip install -e '.[rl]'
    python bench/env.py
    python bench/env.py --rounds 3 --seconds 2 --batch 64,256
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from common import load_average, machine, median, version  # noqa: E402

RESULTS = HERE / "results_env.json"
SCENARIO = "paper-5"
PYTHON_GOAL, BATCH_GOAL = 20_000, 1_000_000


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--seconds", type=float, default=3.0, help="wall time per measurement (default 3)")
    p.add_argument("--batch", default="16,64,256,1024", help="team counts of the batched API")
    p.add_argument("--scenario", default=SCENARIO)
    return p.parse_args(argv)


def _timed(step, seconds: float) -> tuple[int, float, float]:
    """Call step() for at least seconds of wall time: (calls, wall seconds, CPU seconds of this process)."""
    calls = 0
    t0 = time.perf_counter()
    c0 = time.process_time()
    while True:
        step()
        calls += 1
        dt = time.perf_counter() - t0
        if dt >= seconds and calls >= 10:
            return calls, dt, time.process_time() - c0


def _rates(agent_steps: int, calls: int, dt: float, cpu: float, **extra) -> dict:
    """Agent-steps per second of wall time, and per second of this process's CPU time (what one core does
    when the machine is not shared)."""
    return {"agent_steps_per_s": agent_steps / dt, "agent_steps_per_cpu_s": agent_steps / cpu,
            "us_per_call": 1e6 * dt / calls, **extra}


def python_api(scenario, seconds, brains=False):
    from airground.env import parallel_env

    env = parallel_env(scenario)
    env.reset(seed=0)
    n = len(env.possible_agents)
    rng = np.random.default_rng(0)
    lo, hi = env.action_space("R1").low, env.action_space("R1").high
    table = [{a: rng.uniform(lo, hi) for a in env.possible_agents} for _ in range(1000)]
    k = [0]

    def step():
        if not env.agents:
            env.reset()
        env.step({} if brains else table[k[0] % 1000])
        k[0] += 1

    calls, dt, cpu = _timed(step, seconds)
    return _rates(calls * n, calls, dt, cpu)


def gym_api(scenario, seconds):
    from airground.env import FormationEnv

    env = FormationEnv(scenario)
    env.reset(seed=0)
    n = env.run.n
    rng = np.random.default_rng(0)
    table = rng.uniform(env.action_space.low, env.action_space.high, size=(1000, n, 2))
    k = [0]
    done = [False]

    def step():
        if done[0]:
            env.reset()
        _, _, term, trunc, _ = env.step(table[k[0] % 1000])
        done[0] = term or trunc
        k[0] += 1

    calls, dt, cpu = _timed(step, seconds)
    return _rates(calls * n, calls, dt, cpu)


def batch_api(scenario, B, seconds):
    from airground.env import FormationVectorEnv

    envs = FormationVectorEnv(B, scenario)
    envs.reset(seed=0)
    n = envs.n
    rng = np.random.default_rng(0)
    sp = envs.single_action_space
    table = rng.uniform(sp.low, sp.high, size=(64, B, n, 2))
    envs.step(table[0])  # compiled on first use (cached after)
    k = [0]

    def step():
        envs.step(table[k[0] % 64])
        k[0] += 1

    calls, dt, cpu = _timed(step, seconds)
    return _rates(calls * B * n, calls, dt, cpu, team_steps_per_s=calls * B / dt)


def profile(scenario, seconds):
    """CPU microseconds per control step of one team on one thread: the engine's step, its UAV part alone (10
    steps of the UAV brain and the quadrotor at 1 ms), and the environment's observations and rewards."""
    from numba import njit, typed

    from airground.brain.uav import uav_control, uav_mission
    from airground.env import kernels
    from airground.env.core import TeamRun
    from airground.sim import engine
    from airground.uav.dynamics import rk4

    @njit
    def engine_only(teams, n):
        team = teams[0]
        for _ in range(n):
            kernels._advance(team, team.st[0].k + 1, team.medium.seed)

    @njit
    def uav_only(x, mem, path, work, cu_arr, n, n_sub, uav_dt, out):
        cu = cu_arr[0]
        for k in range(n):
            for sub in range(n_sub):
                tu = (k * n_sub + sub) * uav_dt
                uav_mission(tu, mem[0], x, path, cu, out)
                uav_control(tu, mem[0], x, path, cu)
                rk4(x, mem[0].w, uav_dt, cu, work)

    @njit
    def observe_only(teams, extras, p_arr, seed, n, obs, rew, term, trunc):
        team, ex = teams[0], extras[0]
        for _ in range(n):
            kernels.observe_team(team, ex, p_arr[0], seed, 0.0, False, obs, rew, term, trunc)

    out = {}
    steps = 2000
    run = TeamRun(scenario)

    def engine_part():
        run.reset(0, np.random.default_rng(0))
        engine_only(run.teams, steps)  # the first 20 s of the mission: flight, approach

    engine_part()
    calls, _, cpu = _timed(engine_part, seconds)
    out["engine_step_us"] = 1e6 * cpu / (calls * steps)
    state = engine.init(run.scenario)
    cw = state.cw
    bcast = np.zeros(4, state.medium.bcast.dtype)

    def uav_part():
        st = engine.init(run.scenario)
        uav_only(st.uav.x, st.uav.mem, st.uav.path, st.uav.work, np.array([st.cu]), steps, int(cw["n_sub"]),
                 float(cw["uav_dt"]), bcast)

    uav_part()
    calls, _, cpu = _timed(uav_part, seconds)
    out["uav_part_us"] = 1e6 * cpu / (calls * steps)
    run.reset(0, np.random.default_rng(0))
    for _ in range(500):
        run.step(np.full((run.n, 2), np.nan))
    obs, rew = np.zeros_like(run.obs), np.zeros(run.n)
    term, trunc = np.zeros(run.n, np.bool_), np.zeros(run.n, np.bool_)
    teams, extras = typed.List([run.teams[0]]), typed.List([run.extras[0]])
    observe_only(teams, extras, run.params, np.int64(run.state.seed), 1, obs, rew, term, trunc)

    def observe_part():
        observe_only(teams, extras, run.params, np.int64(run.state.seed), steps, obs, rew, term, trunc)

    calls, _, cpu = _timed(observe_part, seconds)
    out["observe_us"] = 1e6 * cpu / (calls * steps)
    out["ugv_and_medium_us"] = out["engine_step_us"] - out["uav_part_us"]
    return out


def main(argv=None):
    args = parse_args(argv)
    import numba

    import airground.env  # noqa: F401  (compiles or loads the kernels)

    batch = [int(b) for b in args.batch.split(",") if b]
    print(f"airground.env on {args.scenario}: {numba.get_num_threads()} threads, load {load_average():.2f}")
    rounds = []
    for r in range(args.rounds):
        row = {"load": load_average(), "python": python_api(args.scenario, args.seconds),
               "gym": gym_api(args.scenario, args.seconds),
               "brains": python_api(args.scenario, args.seconds, brains=True)}
        for B in batch:
            row[f"batch {B}"] = batch_api(args.scenario, B, args.seconds)
        rounds.append(row)
        print(f"round {r + 1}/{args.rounds} (load {row['load']:.2f}): "
              + ", ".join(f"{k} {v['agent_steps_per_s']:,.0f}" for k, v in row.items() if k != "load"))
    keys = [k for k in rounds[0] if k != "load"]
    med = {k: median(r[k]["agent_steps_per_s"] for r in rounds) for k in keys}
    med_cpu = {k: median(r[k]["agent_steps_per_cpu_s"] for r in rounds) for k in keys}
    prof = profile(args.scenario, args.seconds)
    print("\nagent-steps per second (median of rounds), of wall time and per CPU second of this process:")
    for k in keys:
        goal = PYTHON_GOAL if k in ("python", "gym") else (BATCH_GOAL if k.startswith("batch") else None)
        note = "" if goal is None else f"   goal {goal:,}: {'met' if med[k] >= goal else 'missed'}"
        print(f"  {k:<12} {med[k]:>12,.0f}   per CPU s {med_cpu[k]:>12,.0f}{note}")
    print("\none team's control step on one thread (CPU us):")
    for k, v in prof.items():
        print(f"  {k:<20} {v:8.2f}")
    RESULTS.write_text(json.dumps({"scenario": args.scenario, "machine": machine(), "threads": numba.get_num_threads(),
                                   "versions": {d: version(d) for d in ("airground", "numba", "gymnasium",
                                                                        "pettingzoo")},
                                   "median_agent_steps_per_s": med, "median_agent_steps_per_cpu_s": med_cpu,
                                   "profile_cpu_us": prof, "rounds": rounds},
                                  indent=2))
    print(f"\nwrote {RESULTS.relative_to(Path(os.getcwd())) if RESULTS.is_relative_to(os.getcwd()) else RESULTS}")


if __name__ == "__main__":
    main()
