"""The learning environments (airground.env): the PettingZoo and Gymnasium API checks, seeding, what an agent
observes, the velocity action, rewards and endings, the batched API, and the expert reproducing simulate()."""

import math
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
pytest.importorskip("pettingzoo")

from gymnasium.utils.env_checker import check_env  # noqa: E402
from pettingzoo.test import parallel_api_test  # noqa: E402

from airground import Status, load_scenario, simulate  # noqa: E402
from airground.env import (  # noqa: E402
    ENV_ID,
    FormationEnv,
    FormationVectorEnv,
    expert_policy,
    observation_fields,
    parallel_env,
)

# In two test processes (README) the environment's tests share one: a cold cache then compiles its kernels
# (the batch's step and the observations, about a minute) once, not in each process.
pytestmark = pytest.mark.xdist_group("env")

FIELDS = observation_fields(4, 4)
F = {name: k for k, name in enumerate(FIELDS)}


def _same_result(res, ref):
    for name in ("ugv_t", "ugv_pose", "ugv_u", "ugv_phase", "uav_t", "uav_x", "uav_w", "uav_ref", "broadcasts"):
        a, b = getattr(res, name), getattr(ref, name)
        assert a.shape == b.shape and np.array_equal(a, b), name
    assert (res.status, res.t_end, res.t_formation, res.min_separation, res.collisions) == (
        ref.status, ref.t_end, ref.t_formation, ref.min_separation, ref.collisions)


def _engine_run(sc, seed):
    from airground.sim import engine

    state = engine.init(sc, seed)
    engine.step(state, 10**9)
    return state


def _received_times(state):
    """The send time of what each UGV last received from each (N, N), -1: nothing."""
    from airground.sim import engine

    return np.array([engine.received(state, i)[3] for i in range(state.scenario.n_ugv)])


def _random_actions(env, rng, agents):
    return {a: rng.uniform(env.action_space(a).low, env.action_space(a).high) for a in agents}


@pytest.mark.slow
@pytest.mark.parametrize("action", ["command", "velocity"])
def test_the_parallel_env_passes_the_pettingzoo_api_test(action):
    parallel_api_test(parallel_env("paper-3", action=action), num_cycles=300)


def test_a_failed_ugv_is_a_terminated_agent_and_the_others_go_on():
    sc = load_scenario("failure").replace(failures=[{"ugv": "R2", "at": 0.5}])
    env = parallel_env(sc)
    parallel_api_test(env, num_cycles=200)
    env.reset(seed=1)
    done = {}
    while env.agents and env.run.t < 1.0:
        _, _, term, trunc, info = env.step({})
        if term["R2"] if "R2" in term else False:
            assert info["R2"]["phase"] == "FAILED" and env.run.t == pytest.approx(0.51)
        done.update({a: t for a, t in term.items() if t})
    assert done == {"R2": True} and "R2" not in env.agents and len(env.agents) == 5


def test_a_gymnasium_episode_terminated_by_a_failure_takes_no_step_before_reset():
    """The engine runs on after R2 fails (the others respace), but for FormationEnv that failure ended the
    episode: a step after it is refused as after DONE or the timeout, and reset() starts a new one."""
    sc = load_scenario("failure").replace(failures=[{"ugv": "R2", "at": 0.5}])
    env = FormationEnv(sc)
    env.reset(seed=1)
    brains = np.full((sc.n_ugv, 2), np.nan)
    terminated = truncated = False
    while not (terminated or truncated):
        _, _, terminated, truncated, info = env.step(brains)
    assert terminated and info["status"] == "running" and info["t"] == pytest.approx(0.51)
    with pytest.raises(RuntimeError, match="the episode has ended: call reset"):
        env.step(brains)
    env.reset(seed=1)
    assert env.step(brains)[2:4] == (False, False)  # a new episode steps again
    on = FormationEnv(sc, terminate_on_failure=False)
    on.reset(seed=1)
    for _ in range(60):  # past the failure, without ending
        assert on.step(brains)[2:4] == (False, False)
    assert on.run.t == pytest.approx(0.6)


@pytest.mark.parametrize("action", ["command", "velocity"])
def test_the_gymnasium_env_passes_check_env(action):
    with warnings.catch_warnings():
        # Its only warnings: the observation space is unbounded (distances, ages, positions).
        warnings.filterwarnings("ignore", message=".*Box observation space (minimum|maximum) value is")
        check_env(gym.make(ENV_ID, scenario="paper-3", action=action).unwrapped)


@pytest.mark.slow
def test_gym_make_takes_a_builtin_name_a_file_or_a_scenario(tmp_path):
    import tomli_w

    sc = load_scenario("paper-5").replace(duration=5.0)
    path = tmp_path / "five.toml"
    path.write_text(tomli_w.dumps(sc.to_dict()))
    for scenario in ("paper-5", str(path), sc):
        env = gym.make(ENV_ID, scenario=scenario)
        obs, _ = env.reset(seed=3)
        assert obs.shape == (5, len(FIELDS)) and obs.dtype == np.float32
        assert env.action_space.shape == (5, 2) and env.action_space.dtype == np.float64
        env.close()
    envs = gym.make_vec(ENV_ID, num_envs=3, scenario="lossy-links")  # (the links of the other batch tests)
    assert isinstance(envs.unwrapped, FormationVectorEnv)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (3, 5, len(FIELDS))
    with pytest.raises(ValueError, match="action"):
        FormationEnv("paper-3", action="torque")


# A fresh process that makes a Gymnasium environment and a vector one (on lossy-links, as the other batch
# tests), resets and steps each, and prints how many functions numba compiled meanwhile.
_MAKE_ENVS = """
from numba.core import event
n = []
class Count(event.Listener):
    def on_start(self, ev): pass
    def on_end(self, ev): n.append(ev.data.get("dispatcher"))
event.register("numba:compile", Count())
import gymnasium as gym
import airground.env
env = gym.make(airground.env.ENV_ID, scenario="paper-5")
env.reset(seed=3)
env.step(env.action_space.sample())
envs = gym.make_vec(airground.env.ENV_ID, num_envs=2, scenario="lossy-links")
envs.reset(seed=0)
envs.step(envs.action_space.sample())
print(len(n), n)
"""


@pytest.mark.slow
def test_a_new_process_makes_its_environments_without_compiling_once_the_cache_holds_them():
    """The kernels load from the cache, and so do the typed lists of teams (kernels.typed_list): numba's own
    typed-list functions are compiled again in every process, about 2 s before the first reset (measured:
    a warm first reset of paper-5 2.5 s with them, 0.4 s without)."""
    import subprocess
    import sys

    for _ in range(2):  # the first fills the cache with whatever is missing, the second counts
        done = subprocess.run([sys.executable, "-c", _MAKE_ENVS], capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr
    assert done.stdout.split()[0] == "0", done.stdout


def test_the_same_seed_gives_the_same_episode_and_another_seed_another_on_lossy_links():
    sc = load_scenario("lossy-links").replace(duration=20.0)

    def episode(seed, steps=600):
        env = parallel_env(sc)
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(7)
        trace = [np.stack([obs[a] for a in env.possible_agents])]
        rewards = []
        for k in range(steps):
            acts = {a: None for a in env.agents} if k % 2 else _random_actions(env, rng, env.agents)
            obs, rew, *_ = env.step(acts)
            trace.append(np.stack([obs[a] for a in env.possible_agents]))
            rewards.append(list(rew.values()))
        return trace + [np.array(rewards)], _received_times(env.engine_state)

    a, ia = episode(5)
    b, ib = episode(5)
    c, ic = episode(6)
    assert all(np.array_equal(x, y) for x, y in zip(a, b)) and np.array_equal(ia, ib)
    assert not np.array_equal(ia, ic)  # other link draws: other messages received


def test_an_episode_observes_its_own_seed_s_messages_whatever_the_episodes_before():
    """On faulty links the seed draws which messages arrive: a reset with seed 6 shows the agents the messages of
    seed 6, in a fresh environment as in one that ran seed 0 before (the observations read the first episode's
    link draws before), single and batched."""
    sc = load_scenario("lossy-links").replace(duration=6.0)

    def trace(env, steps=300):
        out = [env.reset(seed=6)[0].copy()]
        for _ in range(steps):
            out.append(env.step(np.full((sc.n_ugv, 2), np.nan))[0].copy())
        return np.stack(out)

    used = FormationEnv(sc)
    used.reset(seed=0)
    assert np.array_equal(trace(FormationEnv(sc)), trace(used))
    fresh, reused = FormationVectorEnv(2, sc), FormationVectorEnv(2, sc)
    reused.reset(seed=[0, 1])
    a = [fresh.reset(seed=[6, 7])[0].copy()]
    b = [reused.reset(seed=[6, 7])[0].copy()]
    for _ in range(300):
        a.append(fresh.step(np.full((2, sc.n_ugv, 2), np.nan))[0].copy())
        b.append(reused.step(np.full((2, sc.n_ugv, 2), np.nan))[0].copy())
    assert np.array_equal(np.stack(a), np.stack(b))
    assert np.array_equal(np.stack(a)[:, 0], trace(FormationEnv(sc)))  # team 0 of the batch is the single env


def test_actions_of_another_shape_or_for_unknown_agents_are_refused_not_reshaped():
    env = FormationEnv("paper-3", render_mode="rgb_array")
    for before_reset in (lambda: env.step(np.zeros((3, 2))), env.render, env.result, env.state,
                         parallel_env("paper-3").state):
        with pytest.raises(RuntimeError, match="reset"):
            before_reset()
    env.reset(seed=0)
    for bad in (np.zeros((2, 3)), np.zeros(6), np.zeros((3, 2, 1))):
        with pytest.raises(ValueError, match=r"must have shape \(3, 2\); got one of shape"):
            env.step(bad)
    env.step(np.zeros((3, 2)))  # the right one still steps
    vec = FormationVectorEnv(2, "lossy-links")  # (lossy-links, as the other batch tests: one compiled batch step)
    n = vec.n
    vec.reset(seed=[0, 1])
    for bad in (np.zeros((1, 2 * n, 2)), np.zeros((2, 2 * n)), np.zeros(4 * n)):
        with pytest.raises(ValueError, match=rf"must have shape \(2, {n}, 2\)"):
            vec.step(bad)
    par = parallel_env("paper-3")
    par.reset(seed=0)
    with pytest.raises(ValueError, match="'R9' is not an agent of this environment; its agents are R1 .. R3"):
        par.step({"R9": (0.0, 0.0)})
    with pytest.raises(ValueError, match=r"the action of R1 must have shape \(2,\)"):
        par.step({"R1": (0.0, 0.0, 0.0)})
    with pytest.raises(ValueError, match="must be a dict"):
        par.step([(0.0, 0.0)] * 3)
    # text, booleans, complex numbers and objects were converted (or failed in numpy's words)
    for bad, kind in ((("ab", "1"), "text"), ((True, False), "booleans"), ((1 + 2j, 0.0), "complex numbers"),
                      ((object(), 0.0), "objects")):
        with pytest.raises(ValueError, match=rf"the action of R1 must be real numbers; got {kind}"):
            par.step({"R1": bad})
    with pytest.raises(ValueError, match="must be real numbers; got text"):
        env.step([["1", "2"]] * 3)


def test_reset_refuses_a_seed_it_would_wrap_or_misread():
    env = FormationEnv("lossy-links")
    for seed in (2**63, -1, 2.5, True):
        with pytest.raises((ValueError, gym.error.Error)):
            env.reset(seed=seed)
    with pytest.raises(ValueError, match="seed = 9223372036854775808 is not allowed"):
        env.reset(seed=2**63)  # (it played seed 0's episode)
    env.reset(seed=np.int64(3))
    vec = FormationVectorEnv(2, "lossy-links")
    for seed, words in (("1234", "must be an integer"), (2.5, "must be an integer"), ([2**63] * 2, r"2\^63 - 1"),
                        ([1, 2, 3], "3 seeds for 2 teams")):
        with pytest.raises(ValueError, match=words):
            vec.reset(seed=seed)
    a = vec.reset(seed=np.int64(3))[0].copy()
    assert np.array_equal(a, vec.reset(seed=[3, 4])[0])
    with pytest.raises(ValueError, match="seed = -1 is not allowed"):
        parallel_env("lossy-links").reset(seed=-1)


@pytest.mark.parametrize("options, words", [
    ({"k_msg": 2.7}, "k_msg = 2.7 is not allowed; it must be an integer from 0 to 1000"),
    ({"k_msg": "x"}, "k_msg = 'x'"),
    ({"k_sense": 10**6}, "k_sense = 1000000"),
    ({"control_steps": 1.9}, "control_steps = 1.9"),
    ({"control_steps": None}, "control_steps = None"),
    ({"random_start": "no"}, "random_start = 'no' is not allowed; it must be True or False"),
    ({"terminate_on_failure": "False"}, "terminate_on_failure = 'False'"),
    ({"rewards": ["circle"]}, "rewards = \\['circle'\\] is not allowed; it must be a dict"),
    ({"rewards": {"circle": "big"}}, "rewards\\['circle'\\] = 'big' is not allowed; a weight is a finite number"),
    ({"rewards": {"circle": float("nan")}}, "rewards\\['circle'\\] = nan"),
    ({"action": "steer"}, "action = 'steer' is not allowed; it must be one of"),
])
def test_environment_options_are_checked_not_bent(options, words):
    """Each option of the environments is what it says or a ValueError naming it (2.7 was truncated to 2, the
    string 'False' taken as True, a NaN weight gave NaN rewards)."""
    with pytest.raises(ValueError, match=words):
        FormationEnv("paper-3", **options)
    if "terminate_on_failure" not in options:
        with pytest.raises(ValueError, match=words):
            parallel_env("paper-3", **options)
    for n in (2.5, "2", 0):
        with pytest.raises(ValueError, match="num_envs = .* is not allowed"):
            FormationVectorEnv(n, "paper-3")


def test_random_start_draws_start_poses_from_the_seed():
    env = FormationEnv("obstacles", random_start=True)
    p1 = env.reset(seed=11)[0][:, :2].copy()
    p2 = env.reset(seed=11)[0][:, :2].copy()
    p3 = env.reset(seed=12)[0][:, :2].copy()
    assert np.array_equal(p1, p2) and not np.array_equal(p1, p3)
    sc = env.scenario
    d = np.hypot(p3[:, 0] - sc.target.position[0], p3[:, 1] - sc.target.position[1])
    assert (d > sc.formation.d_targ + 1.0).all()


def test_an_agent_observes_what_its_brain_knows_and_senses_in_its_own_frame():
    sc = load_scenario("paper-5")
    env = parallel_env(sc)
    obs, _ = env.reset()
    assert obs["R1"][F["has_vl"]] == 0.0 and obs["R1"][F["msg0_mask"]] == 0.0  # nothing received yet
    for _ in range(700):  # 7 s: broadcasts and messages have arrived
        obs, *_ = env.step({})
    state = env.engine_state
    for i, a in enumerate(env.possible_agents):
        o = obs[a].astype(np.float64)
        x, y, psi = state.world.pose[i]
        m = state.mem[i]
        assert o[F["x"]] == np.float32(x) and o[F["cos_psi"]] == np.float32(math.cos(psi))
        assert o[F[f"phase_{['COORD', 'PARK', 'ORIENT', 'DONE', 'FAILED'][m['phase']]}"]] == 1.0
        assert o[F["has_vl"]] == 1.0
        dx, dy = m["vl_x"] - x, m["vl_y"] - y
        fx, fy = math.cos(psi) * dx + math.sin(psi) * dy, -math.sin(psi) * dx + math.cos(psi) * dy
        assert o[F["vl_dx"]] == pytest.approx(fx, abs=1e-5) and o[F["vl_dy"]] == pytest.approx(fy, abs=1e-5)
        assert o[F["vl_age"]] == pytest.approx(state.t - m["vl_t"], abs=1e-5)
        # The received messages, the nearest first, in its frame; ages at least the link's delay.
        masks = o[[F[f"msg{j}_mask"] for j in range(4)]]
        assert masks.tolist() == [1.0] * 4
        dist = np.hypot(o[[F[f"msg{j}_dx"] for j in range(4)]], o[[F[f"msg{j}_dy"] for j in range(4)]])
        assert np.all(np.diff(dist) >= -1e-5)
        assert (o[[F[f"msg{j}_age"] for j in range(4)]] >= sc.network.ugv_delay_s - 1e-6).all()
        # The sensed robots: every other UGV within the sensing radius, at its true distance.
        others = np.hypot(*(state.world.pose[:, :2] - state.world.pose[i, :2]).T)
        others[i] = np.inf
        within = np.sort(others[others < state.c["sense_radius"]])[:4]
        sensed = o[[F[f"sensed{j}_distance"] for j in range(4)]][:len(within)]
        assert np.allclose(sensed, within, atol=1e-5)


def test_the_velocity_action_is_followed_by_the_tracking_law_then_the_brain_parks():
    env = parallel_env("paper-3", action="velocity")
    env.reset()
    start = env.engine_state.world.pose.copy()
    for _ in range(300):
        env.step({"R1": np.array([0.6, 0.0]), "R2": np.array([0.0, 0.0])})  # R3: its brain
    pose = env.engine_state.world.pose
    ahead = (pose[0, :2] - start[0, :2]) @ np.array([math.cos(start[0, 2]), math.sin(start[0, 2])])
    assert ahead == pytest.approx(0.6 * 3.0, rel=0.05)  # the reference drives at min(|v|, 0.9 v_max)
    assert np.allclose(pose[1], start[1])  # v = 0: it stays
    # Everybody on its brain's velocity: the formation completes (the brain parks and orients).
    env2 = parallel_env("paper-3", action="velocity")
    env2.reset()
    while env2.agents:
        *_, info = env2.step({})
    assert info["R1"]["status"] == "done"


def test_the_velocity_action_is_the_brains_host_velocity_and_its_avoidance_holds():
    """action="velocity" calls the one brain: the same run as the engine's with each brain's host velocity set
    (brain.ugv, mem.host_vx/host_vy in the world frame, NaN for none), bit for bit; and since the brain's
    avoidance and brakes act on it, two UGVs told to drive straight at each other do not collide."""
    from airground.sim import engine

    sc = load_scenario("paper-3")
    env = FormationEnv(sc, action="velocity", control_steps=5)
    env.reset()
    state = engine.init(sc)
    actions = np.array([[0.5, 0.1], [np.nan, np.nan], [0.2, -0.3]])
    for _ in range(200):
        env.step(actions)
        psi = state.world.pose[:, 2]
        state.mem["host_vx"] = np.cos(psi) * actions[:, 0] - np.sin(psi) * actions[:, 1]
        state.mem["host_vy"] = np.sin(psi) * actions[:, 0] + np.cos(psi) * actions[:, 1]
        engine.step(state, 5)
    assert np.array_equal(env.unwrapped.engine_state.world.pose, state.world.pose)
    assert env.unwrapped.engine_state.mem.tobytes() == state.mem.tobytes()
    # The frame, by hand: R1 facing +y told "forward at 0.5" is told (0, 0.5) in the world; R2 facing -x told
    # "left at 0.4" is told (0, -0.4).
    turned = sc.replace(**{"ugv.poses": [[-10.0, -8.0, math.pi / 2], [10.0, -8.0, math.pi], [10.0, 8.0, 0.0]]})
    env = FormationEnv(turned, action="velocity")
    env.reset()
    env.step(np.array([[0.5, 0.0], [0.0, 0.4], [np.nan, np.nan]]))
    mem = env.unwrapped.engine_state.mem
    assert np.allclose(np.column_stack([mem["host_vx"], mem["host_vy"]])[:2], [[0.0, 0.5], [0.0, -0.4]],
                       atol=1e-15)
    assert np.isnan(mem["host_vx"][2]) and np.isnan(mem["host_vy"][2])
    head_on = sc.replace(**{"ugv.poses": [[-1.0, 5.0, 0.0], [1.0, 5.0, math.pi], [8.0, 8.0, 0.0]]})
    env = FormationEnv(head_on, action="velocity")
    env.reset()
    for _ in range(300):
        *_, term, _, info = env.step(np.array([[0.8, 0.0], [0.8, 0.0], [0.0, 0.0]]))
        assert info["status"] != "collision"
    assert env.unwrapped.engine_state.world.pose[:2, 0].tolist() != [-1.0, 1.0]  # they moved


def test_a_host_velocity_that_brings_a_ugv_to_its_slot_sideways_parks_and_the_brain_turns_it():
    """Under the even law a UGV parks only facing the target, which its dock law brings about; a host's velocity
    has no dock, so R1 brought to its slot along the circle stood there 0.015 rad off, in COORD, and the run
    stalled. It parks on its place alone, and ORIENT turns it to face the target: done."""
    sc = load_scenario("paper-3").replace(**{"formation.spacing": "even", "duration": 60.0})
    target, d_targ = np.array(sc.target.position), sc.formation.d_targ
    env = FormationEnv(sc, action="velocity")
    env.reset()
    pose = env.engine_state.world.pose
    for _ in range(6000):
        r = pose[0, :2] - target
        d, a = np.hypot(*r), math.atan2(r[1], r[0])
        out = r / d
        # R1's slot: a third of a turn from R2's or R3's bearing, the nearer (they follow their brains)
        slots = [math.atan2(*(pose[j, 1::-1] - target[::-1])) + s * 2 * math.pi / 3 for j in (1, 2) for s in (1, -1)]
        err = min((math.remainder(g - a, 2 * math.pi) for g in slots), key=abs)
        v = -0.75 * (d - d_targ) * out + 0.75 * d_targ * err * np.array([-out[1], out[0]])  # along the circle
        c, s = math.cos(pose[0, 2]), math.sin(pose[0, 2])
        act = np.array([[c * v[0] + s * v[1], -s * v[0] + c * v[1]], [np.nan, np.nan], [np.nan, np.nan]])
        *_, terminated, truncated, info = env.step(act)
        if terminated or truncated:
            break
    assert info["status"] == "done" and info["t"] < 30.0, info
    to_target = math.atan2(*(target - pose[0, :2])[::-1])
    assert abs(math.remainder(to_target - pose[0, 2], 2 * math.pi)) < sc.parking.heading_tol


def test_an_infinite_velocity_component_is_the_speed_limit_along_its_limit_direction():
    """[inf, 0] drives as [1e300, 0] does (at v_max straight ahead), [-inf, inf] as [-1e300, 1e300]; before,
    an infinite size made the saturation's scale 0 and inf x 0 = NaN, and the UGV's brain drove instead."""
    sc = load_scenario("paper-3")

    def poses(row):
        env = FormationEnv(sc, action="velocity")
        env.reset(seed=0)
        for _ in range(150):
            env.step(np.array([row, [np.nan, np.nan], [np.nan, np.nan]]))
        return env.engine_state.world.pose.copy()

    for infinite, finite in (([np.inf, 0.0], [1e300, 0.0]), ([-np.inf, np.inf], [-1e300, 1e300]),
                             ([0.0, -np.inf], [0.0, -1e300])):
        assert np.array_equal(poses(infinite), poses(finite)), infinite
    assert not np.array_equal(poses([np.inf, 0.0]), poses([np.nan, np.nan]))  # not the brain's own way


def test_collisions_end_the_episode_with_a_penalty_and_done_with_a_bonus():
    sc = load_scenario("paper-3").replace(**{"ugv.poses": [[-1.0, 5.0, 0.0], [1.0, 5.0, math.pi], [8.0, 8.0, 0.0]]})
    env = FormationEnv(sc)
    env.reset()
    for _ in range(200):
        obs, reward, term, trunc, info = env.step(np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 0.0]]))
        if term:
            break
    assert term and not trunc and info["status"] == "collision"
    assert info["agent_rewards"][0] < -5 and info["agent_rewards"][1] < -5 and info["agent_rewards"][2] > -1
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((3, 2)))


def test_a_team_held_still_stalls_and_ends_the_episode_also_without_terminate_on_failure():
    """Commands of zero once the UAV is on target: the engine ends the run stalled (it would idle until the
    duration) and every API ends its episode there, terminated, rather than returning the same observation
    for ever (the engine no longer advances)."""
    sc = load_scenario("paper-3").replace(duration=200.0)
    for make in (lambda: FormationEnv(sc, control_steps=10), lambda: FormationEnv(sc, control_steps=10,
                                                                                  terminate_on_failure=False)):
        env = make()
        env.reset(seed=0)
        for _ in range(1000):  # 100 s of the 200
            _, _, term, trunc, info = env.step(np.zeros((3, 2)))
            if term or trunc:
                break
        assert term and not trunc and info["status"] == "stalled" and info["t"] < 100.0, info
    # (The batch on lossy-links, as the other batch tests: a batch of paper-3's clean links would be compiled
    # for this test alone, 40 s of a cold suite.)
    lossy = load_scenario("lossy-links").replace(duration=200.0)
    vec = FormationVectorEnv(2, lossy, control_steps=10, terminate_on_failure=False)
    vec.reset(seed=0)
    still = np.zeros((2, lossy.n_ugv, 2))
    for _ in range(1000):
        _, _, term, trunc, info = vec.step(still)
        if term.any() or trunc.any():
            break
    assert term.all() and not trunc.any() and (info["status"] == int(Status.STALLED)).all(), info
    assert (info["t"] < 100.0).all(), info
    _, _, term, _, info = vec.step(still)  # reset at this step: both teams run again
    assert not term.any() and (info["t"] == 0.0).all()


def test_truncated_at_the_duration():
    env = FormationEnv(load_scenario("paper-3").replace(duration=0.5), control_steps=10)
    env.reset()
    for k in range(5):
        _, _, term, trunc, info = env.step(np.zeros((3, 2)))
    assert trunc and not term and info["t"] == pytest.approx(0.5)


def test_the_expert_reproduces_simulate_bit_for_bit_on_paper_3():
    sc = load_scenario("paper-3")
    env = parallel_env(sc)
    policy = expert_policy(env)
    obs, _ = env.reset()
    total = 0.0
    while env.agents:
        actions = policy(obs)
        assert all(env.action_space(a).contains(u) for a, u in actions.items())
        obs, rew, term, trunc, info = env.step(actions)
        total += sum(rew.values())
    _same_result(env.result(), simulate(sc))
    assert info["R1"]["status"] == "done" and total > 0


def test_the_expert_reproduces_simulate_bit_for_bit_on_lossy_links_through_gymnasium():
    sc = load_scenario("lossy-links")
    env = gym.make(ENV_ID, scenario=sc)
    policy = expert_policy(env)
    obs, _ = env.reset(seed=sc.seed)
    term = trunc = False
    while not (term or trunc):
        obs, _, term, trunc, info = env.step(policy(obs))
    assert info["status"] == "done"
    _same_result(env.unwrapped.result(), simulate(sc))


def test_the_expert_on_faulty_links_for_a_short_run_and_letting_the_brains_drive():
    sc = load_scenario("lossy-links").replace(duration=8.0)
    for passthrough in (False, True):
        env = FormationEnv(sc)
        policy = expert_policy(env, passthrough=passthrough)
        for seed in (4, 9):  # the second episode in the same environment, on the same arrays
            obs, _ = env.reset(seed=seed)
            trunc = False
            while not trunc:
                obs, _, _, trunc, _ = env.step(policy(obs))
            _same_result(env.result(), simulate(sc, seed=seed))


@pytest.mark.parametrize("action", ["command", "velocity"])
def test_the_batch_steps_teams_as_the_single_env_does(action):
    sc = load_scenario("lossy-links").replace(duration=3.0)
    B = 3
    vec = FormationVectorEnv(B, sc, action=action)
    singles = [FormationEnv(sc, action=action) for _ in range(B)]
    vobs, _ = vec.reset(seed=20)
    sobs = [e.reset(seed=20 + b)[0] for b, e in enumerate(singles)]
    assert np.array_equal(vobs, np.stack(sobs))
    rng = np.random.default_rng(0)
    for k in range(150):
        a = rng.uniform(-1.0, 1.0, size=(B, 5, 2))
        a[1] = np.nan  # team 1: the brains drive
        vobs, vrew, vterm, vtrunc, vinfo = vec.step(a)
        for b, e in enumerate(singles):
            o, r, te, tr, info = e.step(a[b])
            assert np.array_equal(vobs[b], o) and vrew[b] == r and (vterm[b], vtrunc[b]) == (te, tr)
            assert np.array_equal(vinfo["agent_rewards"][b], info["agent_rewards"])
    # Team 1 is simulate()'s run so far.
    ref = simulate(sc.replace(duration=1.5), seed=21)
    assert np.array_equal(vec.states[1].world.pose, ref.final_poses)


def test_a_team_read_in_place_is_refused_to_a_counted_kernel():
    """The batch reads each team in place, without a reference (env.kernels._item): a counted kernel would
    release what it never took, so compiling one that reads so is an error, and an uncounted one reads the
    item asked for."""
    from numba import njit, typed

    from airground.env.kernels import _item

    items = typed.List([np.arange(3.0) + 10.0 * k for k in range(4)])

    @njit(_nrt=False, no_cpython_wrapper=True)
    def third(items, out):
        out[0] = _item(items, 2)[1]

    @njit
    def read(items, out):
        third(items, out)

    out = np.zeros(1)
    read(items, out)
    assert out[0] == 21.0
    with pytest.raises(Exception, match="uncounted kernels only"):
        njit(lambda items: _item(items, 0)[0])(items)


def test_the_expert_of_the_batch_gives_every_team_its_brains_commands():
    sc = load_scenario("lossy-links").replace(duration=2.0)
    a, b = FormationVectorEnv(2, sc), FormationVectorEnv(2, sc)
    expert, brains = expert_policy(a), expert_policy(b, passthrough=True)
    oa, _ = a.reset(seed=3)
    ob, _ = b.reset(seed=3)
    for _ in range(120):
        actions = expert(oa)
        assert a.action_space.contains(actions)
        oa, ra, *_ = a.step(actions)
        ob, rb, *_ = b.step(brains(ob))
        assert np.array_equal(oa, ob) and np.array_equal(ra, rb)
    with pytest.raises(ValueError, match="passthrough"):
        expert_policy(FormationEnv(sc, action="velocity"))


def test_the_batch_resets_teams_that_ended_at_the_next_step():
    # (lossy-links throughout, as in the other batch tests: a kind of links is one more compile of the batch)
    sc = load_scenario("lossy-links").replace(duration=0.3)
    vec = FormationVectorEnv(2, sc, control_steps=10)
    vec.reset(seed=0)
    for _ in range(3):
        obs, rew, term, trunc, info = vec.step(np.zeros((2, 5, 2)))
    assert trunc.all() and info["t"] == pytest.approx([0.3, 0.3])
    obs, rew, term, trunc, info = vec.step(np.zeros((2, 5, 2)))
    assert not trunc.any() and (rew == 0).all() and (info["t"] == 0).all()
    assert np.array_equal(obs[0][:, :2], np.asarray(sc.ugv.poses, np.float32)[:, :2])
    obs, rew, term, trunc, info = vec.step(np.zeros((2, 5, 2)))
    assert info["t"] == pytest.approx([0.1, 0.1])
    # A team restarted with a new seed is simulate()'s run with that seed (lossy links: the seed matters).
    sc = load_scenario("lossy-links").replace(duration=0.5)
    vec = FormationVectorEnv(2, sc, control_steps=10)
    vec.reset(seed=0)
    for episode in range(2):
        seeds = [s.seed for s in vec.states]
        for _ in range(5):
            *_, trunc, _ = vec.step(np.full((2, 5, 2), np.nan))
        assert trunc.all()
        for b in range(2):
            assert np.array_equal(vec.states[b].world.pose, simulate(sc, seed=seeds[b]).final_poses)
            assert np.array_equal(_received_times(vec.states[b]), _received_times(_engine_run(sc, seeds[b])))
        vec.step(np.full((2, 5, 2), np.nan))  # the reset
    assert [s.seed for s in vec.states] != seeds


def test_an_episode_renders_and_gives_its_sim_result():
    env = FormationEnv(load_scenario("obstacles").replace(duration=1.0), render_mode="rgb_array", control_steps=20)
    env.reset()
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    env.step(np.zeros((env.run.n, 2)))
    res = env.result()
    assert res.status == Status.INTERRUPTED and res.t_end == pytest.approx(0.2)
    assert env.state().shape == (9 + 7 * env.run.n,)


def _example(name):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "examples" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"example_{name}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_examples_run(tmp_path, capsys):
    _example("random_policy").main(["--episodes", "1", "--max-steps", "50"])
    assert _example("expert").main(["--duration", "5"])
    png = tmp_path / "curve.png"
    curve = _example("train_cem").main(["--scenario", "lossy-links", "--iterations", "2", "--population", "4",
                                        "--elite", "2", "--duration", "2", "--out", str(png)])
    assert png.stat().st_size > 0 and curve.shape == (2, 3)
    assert "episode 0: 50 steps" in capsys.readouterr().out
    with pytest.raises(SystemExit) as e:  # an earlier curve is replaced only with --force
        _example("train_cem").main(["--out", str(png)])
    assert e.value.code == 2 and "exists; pass --force" in capsys.readouterr().err


@pytest.mark.parametrize("name, argv, words", [
    ("expert", ["--duration", "-5"], "--duration -5.0 is not allowed"),
    ("random_policy", ["--scenario", "nope"], "nope: no such scenario file"),
    ("train_cem", ["--iterations", "0"], "--iterations must be at least 1"),
    ("train_cem", ["--elite", "9", "--population", "4"], "--elite from 1 to --population - 1"),
    ("train_cem", ["--out", "notes.txt"], "ends in .png"),
])
def test_the_examples_say_what_is_wrong_with_their_arguments(name, argv, words, capsys):
    """Bad arguments are one argparse error and exit 2, before any episode runs (tracebacks, an IndexError after
    the expert's episode, or an elite bigger than the population used as the whole population, before)."""
    with pytest.raises(SystemExit) as e:
        _example(name).main(argv)
    err = capsys.readouterr().err
    assert e.value.code == 2 and words in err and "Traceback" not in err, err
