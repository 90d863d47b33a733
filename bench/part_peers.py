"""Part 'peers': airground's ground robots side by side with other simulators at equal N.

* N = 50: the Robotarium simulator (barrier certificates), its maximum team size;
* N = 500: ir-sim with its 'dash' and its 'rvo' behaviour;
* N = 1,000: pyrvo (ORCA in C++), driven from Python as its users do, and its do_step() alone.

Each round measures airground at that N, then the peer(s), A B A B. airground's side is the same
measurement as the scaling part: simulate(swarm_scenario(N).replace(duration=D)), the full mission law.
Peers start where airground's swarm starts (except the Robotarium, which keeps its own arena) and head
for the circle around the target. A peer's environment is built before its timer starts; one untimed
step comes first; then it steps until about MIN_SECONDS of wall time have passed.
"""

import time

import peer_irsim
import peer_pyrvo
import peer_robotarium
from common import median, missing, time_steps, version
from part_scaling import airground_swarm

from airground.sim.build import PARALLEL_FROM

MIN_SECONDS = 1.5
AIRGROUND_COMPUTES = ("full mission law per UGV (desired velocity eqs 1-3 with spacing, collision avoidance, "
                      "safety brake, delayed UAV and neighbour messages, phases COORD/PARK/ORIENT) and the UAV "
                      "at 1 ms (10 RK4 steps with its controller per 10 ms control step); decides on all CPU "
                      f"threads from {PARALLEL_FROM} UGVs on (its default); peers run on one thread")


def swarm_task(n: int):
    """Poses (N, 3) of airground's swarm-N, each robot's slot on the circle around the target (N, 2), and
    the UGVs' dt, radius, v_max, w_max."""
    import numpy as np

    from airground.swarm import swarm_scenario

    sc = swarm_scenario(n)
    poses = np.asarray(sc.ugv.poses, dtype=float)
    tx, ty = sc.target.position
    bearing = np.arctan2(poses[:, 1] - ty, poses[:, 0] - tx)
    goals = np.column_stack([tx + sc.formation.d_targ * np.cos(bearing), ty + sc.formation.d_targ * np.sin(bearing)])
    return poses.tolist(), goals.tolist(), sc.sim.ugv_dt, sc.ugv.radius, sc.ugv.v_max, sc.ugv.w_max


def measure_peer(make_step) -> dict:
    t0 = time.perf_counter()
    step = make_step()
    setup = time.perf_counter() - t0
    step()  # untimed first step
    m = time_steps(step, MIN_SECONDS)
    m["setup_s"] = setup
    m["ms_per_step"] = 1e3 / m["steps_per_s"]
    return m


def plan(folder):
    """The comparisons whose peer is installed: (key, N, peer label, module, distribution, make_step, computes)."""
    items = []
    if not missing("The Robotarium simulator", peer_robotarium.MODULE):
        n = peer_robotarium.MAX_ROBOTS
        items.append(("robotarium", n, "Robotarium (barrier certificates)", peer_robotarium.DISTRIBUTION,
                      lambda n=n: peer_robotarium.make(n), peer_robotarium.COMPUTES))
    if not missing("ir-sim", peer_irsim.MODULE):
        n = 500
        for beh in ("dash", "rvo"):
            def make(beh=beh, n=n):
                poses, goals, dt, radius, v_max, w_max = swarm_task(n)
                return peer_irsim.make(poses, goals, beh, dt, radius, v_max, w_max, folder)
            items.append((f"irsim_{beh}", n, f"ir-sim '{beh}'", peer_irsim.DISTRIBUTION, make,
                          peer_irsim.COMPUTES[beh]))
    if not missing("pyrvo", peer_pyrvo.MODULE):
        n = 1000

        for core in (False, True):
            def make(n=n, core=core):
                poses, goals, dt, radius, v_max, _ = swarm_task(n)
                return peer_pyrvo.make(poses, goals, dt, radius, v_max, core_only=core)
            items.append(("pyrvo_core" if core else "pyrvo", n, "pyrvo do_step alone" if core else "pyrvo (ORCA)",
                          peer_pyrvo.DISTRIBUTION, make, peer_pyrvo.COMPUTES_CORE if core else peer_pyrvo.COMPUTES))
    return items


def run(rounds: int) -> dict | None:
    with peer_irsim.temp_folder() as folder:
        items = plan(folder)
        if not items:
            return None
        print("== peers: ground robots at equal N; steps/s of wall time, medians of A B rounds")
        print(f"   airground computes: {AIRGROUND_COMPUTES}")
        for key, n, label, dist, _, computes in items:
            print(f"   {label} {version(dist)} at N = {n:,} computes: {computes}")
        ns = sorted({n for _, n, *_ in items})
        out = []
        for i in range(rounds):
            row = {}
            for n in ns:
                row[f"airground_{n}"] = airground_swarm(n, MIN_SECONDS)
                for key, m, _, _, make, _ in items:
                    if m == n:
                        row[key] = measure_peer(make)
            out.append(row)
            print(f"   round {i + 1}/{rounds}: " + "   ".join(
                f"{k} {v['steps_per_s']:,.1f}" for k, v in row.items()) + " steps/s")
        comparisons = []
        for key, n, label, dist, _, computes in items:
            a = median(r[f"airground_{n}"]["steps_per_s"] for r in out)
            b = median(r[key]["steps_per_s"] for r in out)
            comparisons.append({"key": key, "n": n, "peer": label, "distribution": dist, "version": version(dist),
                                "peer_computes": computes, "airground_steps_per_s": a, "peer_steps_per_s": b,
                                "ratio": a / b,
                                "per_round_ratio": [r[f"airground_{n}"]["steps_per_s"] / r[key]["steps_per_s"]
                                                    for r in out]})
        return {"what": "control steps per wall second at equal N", "airground_computes": AIRGROUND_COMPUTES,
                "comparisons": comparisons, "rounds": out}
