"""Peer: pyrvo (PyPI pyrvo), pybind11 bindings of the RVO2 C++ library (ORCA), N agents.

Agents start where airground's swarm puts its UGVs, with airground's UGV radius and top speed, and
head for their slot on the circle around the target. One step: for every agent, Python reads its
position and sets its preferred velocity towards its goal (unit speed, slowing within 1 m), then
``do_step()``: kd-tree neighbour search, ORCA half-planes and linear program per agent, integration.
A second variant times ``do_step()`` alone, to show the C++ library's own cost.
Agent defaults follow RVO2's Circle example: neighbour distance 15 m, 10 neighbours, time horizons 10 s.
"""

import math

MODULE = "pyrvo"
DISTRIBUTION = "pyrvo"
COMPUTES = ("ORCA velocity obstacles (RVO2 C++: kd-tree neighbours, half-planes, 2-D linear program) "
            "+ integration; preferred velocities set from Python")
COMPUTES_CORE = ("do_step() alone: ORCA + integration in C++, preferred velocities set once at the start "
                 "(no Python in the loop: the C++ library's own cost)")
NEIGHBOR_DIST, MAX_NEIGHBORS, TIME_HORIZON, TIME_HORIZON_OBST = 15.0, 10, 10.0, 10.0


def make(poses, goals, dt: float, radius: float, v_max: float, core_only: bool = False):
    """An RVO2 simulator with one agent per pose; returns a function making one step (core_only: the
    preferred velocities are set once here and a step is do_step() alone)."""
    import pyrvo

    sim = pyrvo.RVOSimulator(dt, NEIGHBOR_DIST, MAX_NEIGHBORS, TIME_HORIZON, TIME_HORIZON_OBST, radius, v_max)
    for x, y, _ in poses:
        sim.add_agent((float(x), float(y)))
    goals = [(float(x), float(y)) for x, y in goals]

    def step():
        for i, (gx, gy) in enumerate(goals):
            px, py = sim.get_agent_position(i).to_tuple()
            dx, dy = gx - px, gy - py
            d = math.hypot(dx, dy)
            if d > 1.0:
                dx, dy = dx / d, dy / d
            sim.set_agent_pref_velocity(i, (dx, dy))
        sim.do_step()

    if core_only:
        for i, (gx, gy) in enumerate(goals):
            dx, dy = gx - poses[i][0], gy - poses[i][1]
            d = max(math.hypot(dx, dy), 1e-9)
            sim.set_agent_pref_velocity(i, (dx / d, dy / d))
        return sim.do_step
    return step
