"""A second host for the robot brains, in plain Python: one ugv_step call per UGV and one UAV brain call per
UAV step, over a simple in-memory transport that keeps every message sent. It shares nothing with the
engine but the brains, the medium's draws (network.links) and the plants, so agreeing with simulate() bit
for bit shows that the brains are the whole of the robots' decision."""

import math

import numpy as np

from airground.brain import Sensed, uav_control, uav_mission, ugv_fail, ugv_step
from airground.brain.inbox import new_inbox
from airground.brain.records import BROADCAST, DONE, UAV_MEMORY, new_memories
from airground.coordination.index import gather, no_grid
from airground.network.links import UAV_SENDER, in_outage, link_delay, lost
from airground.sim.build import events_until, flight_plan, link_params, pack_obstacles, uav_params, ugv_params
from airground.uav.dynamics import rk4_step
from airground.ugv.kinematics import unicycle_step


class Transport:
    """Every status message sent, by sender and step; a receiver takes, from each sender, the newest that
    has reached it through the medium's rules (delay, jitter, loss, range at the time it was sent)."""

    def __init__(self, n, cl, seed, n_slots):
        self.sent = [{} for _ in range(n)]  # per sender: step -> (t, x, y, phase, team)
        self.last = [None] * n  # per sender: its newest message
        self.held = np.full((n, n), -1)  # per receiver and sender: the step of the message it holds
        self.cl, self.seed, self.n_slots = cl, seed, n_slots

    def send(self, k, t, j, x, y, phase, team):
        self.sent[j][k] = self.last[j] = (t, x, y, phase, team)

    def said_at(self, j, s):
        """j's message of step s, or the last before it when j was silent then (a failed UGV's last)."""
        while s >= 0 and s not in self.sent[j]:
            s -= 1
        return self.sent[j].get(s)

    def fill(self, inbox, i, k):
        cl = self.cl
        for j in range(len(self.sent)):
            for s in range(k - cl["ugv_delay_steps"], max(self.held[i, j], k - self.n_slots, -1), -1):
                if s not in self.sent[j]:
                    continue
                t_sent, x, y, phase, team = self.sent[j][s]
                if j != i:
                    if lost(self.seed, i, j, s, cl["loss"]):
                        continue
                    mine = self.said_at(i, s)
                    if math.hypot(mine[1] - x, mine[2] - y) > cl["ugv_range"]:
                        continue
                    delay = link_delay(self.seed, i, j, s, cl["ugv_delay"], cl["jitter"])
                    if s * cl["dt"] + delay > k * cl["dt"] + 1e-9:
                        continue
                inbox.pos[j] = (x, y)
                inbox.phase[j], inbox.team[j], inbox.t[j] = phase, team, t_sent
                self.held[i, j] = s
                break


def run(sc, seed=None):
    """Run scenario sc to its end; returns a dict of the logs and outcome that simulate() also gives."""
    seed = sc.seed if seed is None else seed
    n, dt, uav_dt = sc.n_ugv, sc.sim.ugv_dt, sc.sim.uav_dt
    n_sub = round(dt / uav_dt)
    c, cu, cl = ugv_params(sc), uav_params(sc), link_params(sc)
    obstacles = pack_obstacles(sc)
    mem = new_memories(sc.ugv.poses)
    inboxes = [new_inbox(n) for _ in range(n)]
    uav_in = [np.zeros(0, BROADCAST) for _ in range(n)]  # the broadcasts that reached each UGV this step
    pose = np.array(sc.ugv.poses, dtype=float)
    u = np.zeros((n, 2))
    fail_t = {sc.ugv_names.index(f.ugv): f.at for f in sc.failures}
    path = flight_plan(sc)
    x = np.zeros(12)
    x[:3] = sc.uav.position
    um = np.zeros(1, UAV_MEMORY)[0]
    broadcasts = []  # BROADCAST records, in the order sent
    heard_bcast = np.full(n, -1)
    out = np.zeros(1, BROADCAST)
    ring_steps = math.ceil((sc.network.ugv_delay_s + sc.network.jitter_s) / dt - 1e-9) + 1
    transport = Transport(n, cl, seed, ring_steps)
    outages = np.array(sc.network.outages, float).reshape(-1, 2)
    events_over = events_until(sc)  # the scenario's schedule, as every host reads it
    every = max(1, int(math.floor(1.0 / (sc.log.ugv_rate_hz * dt) + 1e-9)))
    uav_every = max(1, int(math.floor(1.0 / (sc.log.uav_rate_hz * dt) + 1e-9)))
    log_pose, log_u, log_phase, log_uav = [], [], [], []

    def mission(t):
        if uav_mission(t, um, x, path, cu, out):
            broadcasts.append(out[0].copy())

    n_steps = int(round(sc.duration / dt))
    status, k = "timeout", 0
    while k < n_steps:
        t = k * dt
        talking = [t < fail_t.get(i, math.inf) for i in range(n)]
        mission(t)
        for i in range(n):
            arrived = []
            for b in range(len(broadcasts) - 1, heard_bcast[i], -1):
                ts = broadcasts[b]["t"]
                if in_outage(ts, outages) or lost(
                        seed, i, UAV_SENDER, b, cl["loss"]):
                    continue
                if ts + link_delay(seed, i, UAV_SENDER, b, cl["uav_delay"], cl["jitter"]) <= t + 1e-9:
                    arrived = [b]
                    break
            if arrived and talking[i]:
                heard_bcast[i] = arrived[0]
                uav_in[i] = np.array([broadcasts[arrived[0]]], dtype=BROADCAST)
            else:
                uav_in[i] = np.zeros(0, BROADCAST)
        for j in range(n):
            if talking[j]:
                transport.send(k, t, j, pose[j, 0], pose[j, 1], mem[j]["phase"], mem[j]["team"])
        everyone = np.column_stack([pose[:, :2], u[:, 0] * np.cos(pose[:, 2]), u[:, 0] * np.sin(pose[:, 2])])
        for i in range(n):
            if not talking[i]:
                continue
            transport.fill(inboxes[i], i, k)
            near = np.empty((n, 6))
            m, _ = gather(i, pose[i, 0], pose[i, 1], c["sense_radius"], everyone, no_grid(n), near)
            sensed = Sensed(*pose[i], *everyone[i, 2:], near, m, obstacles)
            u[i] = ugv_step(t, mem[i], uav_in[i], inboxes[i], sensed, c)
        # Done once every working UGV is and every scheduled event is over: each failure noticed (its last
        # message delivered, then the timeout), each outage over and its next broadcast arrived, the last
        # way-point reached.
        done = t >= events_over
        for i in range(n):
            if not talking[i]:
                ugv_fail(mem[i])
                u[i] = 0.0
            elif mem[i]["phase"] != DONE:
                done = False
        if k % every == 0:
            log_pose.append(pose.copy())
            log_u.append(u.copy())
            log_phase.append(mem["phase"].copy())
        for sub in range(n_sub):
            tu = (k * n_sub + sub) * uav_dt
            if sub > 0:
                mission(tu)
            uav_control(tu, um, x, path, cu)
            if sub == 0 and k % uav_every == 0:
                log_uav.append(np.concatenate([[t], x, um["w"], um["ref"][:3], um["att"]]))
            rk4_step(x, um["w"], uav_dt, cu)
        for i in range(n):
            pose[i] = unicycle_step(*pose[i], *u[i], dt)
        k += 1
        if done:
            status = "done"
            break
    log_pose.append(pose.copy())
    log_u.append(u.copy())
    log_phase.append(mem["phase"].copy())
    log_uav.append(np.concatenate([[k * dt], x, um["w"], um["ref"][:3], um["att"]]))
    return dict(status=status, t_end=k * dt, ugv_pose=np.array(log_pose), ugv_u=np.array(log_u),
                ugv_phase=np.array(log_phase), uav=np.array(log_uav),
                broadcast_t=np.array([b["t"] for b in broadcasts]))
