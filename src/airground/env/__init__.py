"""Learning environments on the robot brain: PettingZoo (every UGV an agent) and Gymnasium (one policy for
the team), on the engine's init / step / set_command (pip install 'airground[rl]').

    from airground.env import parallel_env, expert_policy
    env = parallel_env("paper-3")                      # a PettingZoo ParallelEnv, agents R1..Rn
    import gymnasium as gym
    import airground.env                               # registers airground/Formation-v0
    env = gym.make("airground/Formation-v0", scenario="paper-3")        # any built-in name, a file or a Scenario
    envs = gym.make_vec("airground/Formation-v0", num_envs=64, scenario="paper-5")   # FormationVectorEnv

Each environment step is control_steps (default 1) control steps of sim.engine: the UAV's brain and the
quadrotor, the medium with the scenario's delays, loss, jitter, range and outages, every UGV's brain, the
unicycles, the obstacles, the failures and the engine's checks, exactly as in simulate(). The actions only
replace the commands the UGVs apply (engine.set_command); each brain still runs, keeps its memory and its
phases, and its messages still go out.

Observation of an agent (float32, D = 25 + 5 k_msg + 6 k_sense; names: observation_fields(k_msg, k_sense)),
what its brain knows and senses, in its own frame (x forward, y to the left) unless said:
    own      x, y, cos psi, sin psi (world frame), u1, u2 (the command applied last);
    phase    its brain's phase, one-hot COORD, PARK, ORIENT, DONE, FAILED;
    leader   has_vl, where its brain places the target from the broadcast it last received (brain.ugv.
             known_target: the virtual leader, carried on with the UAV's velocity when the target moves; the
             target the broadcast reports under the even law) dx, dy, its distance minus d_targ, the
             broadcast's age (s), the park flag, the UAV's reference velocity vx, vy;
    misc     the team its brain counts / n, t / duration;
    messages the k_msg (default 4) nearest senders of the status messages it received at its last decision
             (delayed, lost, out of range as the medium made them; valid within the timeout): dx, dy, age
             (s), parked (phase PARK or later), mask;
    sensed   the k_sense (default 4) nearest robots its sensor gives its brain now (within the sensing
             radius, no delay): dx, dy, vx, vy, distance, mask;
    obstacle the nearest point of an obstacle's boundary: dx, dy, clearance (minus its radius), mask.
Empty slots are zero with mask 0.

Actions, float64 (so that a command goes through unchanged): action="command" (default): (u1, u2) within
[-v_max, v_max] x [-w_max, w_max]; the engine saturates whatever it gets. action="velocity": a desired
velocity (vx, vy) in the robot's frame when the action is taken, m/s, held in the world frame over the step,
that the robot's brain follows in COORD in place of its spacing law (brain.ugv, the host velocity): its
avoidance turns it clear of the others and the obstacles, a virtual reference robot steers along it
(ugv.control.reference_inputs), the robot tracks that robot with eq 5 (tracking_law), and the brakes hold; the
brain still decides when to park, and in PARK, ORIENT and DONE its own parking and orienting drive it; a
velocity faster than v_max is driven at v_max in its direction (one with infinite components along their
signs). In both modes a NaN action, or an agent left out of a PettingZoo action dict, lets that robot's brain
drive this step.

Rewards, per agent and step (the Gymnasium team's reward is their sum; weights: rewards={name: weight},
defaults in core.REWARDS), all measured against the true target (not what a robot believes):
    circle    +w (|d - d_targ| before the step - after): progress to the circle (1 per m);
    slot      +w (distance to its slot before - after): progress to its slot, the even polygon around the
              target in the UGVs' order of bearings (coordination.index.build_slots; 1 per m);
    spacing   -w dt mean min(1, |gap - d_neigh| / d_neigh) over its two angular neighbours (0.1 per s at
              100 % or more);
    near      -w dt x, x in [0, 1] how deep it is inside 2 radius + safety_margin of the nearest UGV or
              radius + safety_margin of an obstacle (1 per s);
    effort    -w dt ((u1 / v_max)^2 + (u2 / w_max)^2) (0.01 per s);
    collision -w for each UGV in a collision (10; all of them when the engine diverged);
    at the end of the episode, whatever ends it: -w |heading error from facing the target| / pi (1), and
              +w when the team is DONE (10).
A failed UGV gets nothing from its failure on.

Endings: terminated when the engine reports DONE (every working UGV DONE), a collision (two UGVs closer
than two radii, or a UGV touching an obstacle), a divergence, or a stall (the UAV on target, every UGV told
to park and none moved for sim.build.STALL_S = 30 s, or all DONE off the true formation: the run would idle
until its duration; info "status" "stalled"); a UGV's failure terminates its agent (the others go on) in
PettingZoo, and the episode in Gymnasium unless terminate_on_failure=False; truncated at the scenario's
duration.

Seeding: reset(seed=s) runs the engine with seed s (simulate(scenario, seed=s)'s link draws) and seeds the
environment's RNG; a reset without a seed uses the scenario's seed the first time, then a draw of that RNG.
With random_start=True the start poses are drawn from it too (core.start_poses); otherwise a scenario
without lossy links gives the same episode for every seed.

Options: action, k_msg, k_sense, control_steps, rewards, random_start, render_mode="rgb_array" (a top
view), terminate_on_failure (Gymnasium). result() gives the episode's SimResult, for airground's metrics,
figures and reports; state() a global state vector; engine_state the engine's State.

expert_policy(env) is the built-in law as a policy; with it an episode reproduces simulate() bit for bit.
FormationVectorEnv steps B teams in one compiled call on all threads (the batched API).
"""

import gymnasium as _gym

from .core import REWARDS
from .expert import expert_policy
from .formation import FormationEnv, FormationVectorEnv
from .kernels import obs_size, observation_fields

ENV_ID = "airground/Formation-v0"

__all__ = ["parallel_env", "expert_policy", "FormationEnv", "FormationVectorEnv", "ENV_ID", "REWARDS",
           "observation_fields", "obs_size"]


def parallel_env(scenario="paper-3", **options):
    """A PettingZoo ParallelEnv of scenario (a built-in name, a file or a Scenario); options as in the module
    docstring (action, k_msg, k_sense, control_steps, rewards, random_start, render_mode)."""
    from .parallel import AirGroundParallelEnv

    return AirGroundParallelEnv(scenario, **options)


def _register():
    if ENV_ID not in _gym.registry:
        _gym.register(id=ENV_ID, entry_point="airground.env.formation:FormationEnv",
                      vector_entry_point="airground.env.formation:FormationVectorEnv")


_register()
