"""One UGV's brain as a process: `airground node ugv R3 SCENARIO --connect tcp/HOST:PORT`.

It hears its body (the world node, or a real robot's driver) on ugv/<name>/sensed, the UAV on uav/broadcast
and the other UGVs on ugv/*/status; it takes messages through the scenario's medium at the receiver
(deploy.medium) and calls brain.ugv.ugv_step, the same function the simulator calls, once per sensed step;
it sends its status on ugv/<name>/status and its command on ugv/<name>/cmd.

Clocks: with --clock wall it decides on the newest sensed step as soon as it comes in, with whatever has come
in by then. With --clock lockstep it waits, before deciding step k, for every message the medium could
deliver at k: the broadcasts the UAV has sent (the world says how many) and the status of every UGV that
still talks (the world says who); a sender whose token has gone away is not waited for.
"""

import time

import numpy as np

from ..brain.inbox import new_inbox
from ..brain.records import KIND_STATUS, STATUS, new_memories, new_record
from ..brain.ugv import Sensed, ugv_fail, ugv_step
from ..network.links import UAV_SENDER
from ..sim.build import link_params, pack_obstacles, ring_steps, ugv_params
from . import wire
from .medium import Receiver
from .net import Node, Stopped, install_stop_signals

LOCKSTEP_PATIENCE = 5.0  # s of wall time a lockstep node waits for one message before going on without it


def warm_up(sc) -> None:
    """Load (or compile) the brain's kernels for the argument types a node calls them with."""
    n = sc.n_ugv
    mem = new_memories(sc.ugv.poses)
    near = np.zeros((wire.SENSED_NEIGHBOURS, 6))
    p = sc.ugv.poses[0]
    s = Sensed(np.float64(p[0]), np.float64(p[1]), np.float64(p[2]), np.float64(0.0), np.float64(0.0), near, 0,
               pack_obstacles(sc))
    ugv_step(np.float64(0.0), mem[0], np.zeros(0, wire.BROADCAST), new_inbox(n), s, ugv_params(sc))
    ugv_fail(mem[0])


def run(sc, name: str, seed: int, connect: str, listen: str, clock: str, prefix: str, timeout: float,
        log=print) -> int:
    names = sc.ugv_names
    i = names.index(name)
    n = sc.n_ugv
    keys = wire.Keys(prefix)
    run_id = wire.run_id(sc, seed)
    install_stop_signals()
    node = Node(name, keys, run_id, listen, connect)
    try:
        answer = node.join("ugv", clock, timeout, connect)
        for key in (keys.sensed(name), keys.broadcast, keys.all_status, keys.stop):
            node.subscribe(key)
        warm_up(sc)
        node.declare_alive()
        node.wait_team(["world", "uav", *names], timeout=float(answer.get("wait", 60.0)))
        return _loop(node, sc, i, n, seed, clock == "lockstep", log)
    except Stopped:
        return 130
    finally:
        node.close()


def _loop(node: Node, sc, i: int, n: int, seed: int, lockstep: bool, log) -> int:
    keys, names, name = node.keys, sc.ugv_names, sc.ugv_names[i]
    c = ugv_params(sc)
    cl = link_params(sc)
    obstacles = pack_obstacles(sc)
    mems = new_memories(sc.ugv.poses)
    mem = mems[i]
    inbox = new_inbox(n)
    rx = Receiver(i, n, cl, seed, ring_steps(sc), np.array(sc.network.outages, dtype=np.float64).reshape(-1, 2),
                  1.0 / sc.network.uav_rate_hz)
    delay = int(cl["ugv_delay_steps"])
    near = np.zeros((wire.SENSED_NEIGHBOURS, 6))
    status_key, cmd_key = keys.status(name), keys.cmd(name)
    masks: dict[int, np.ndarray] = {}
    suspects: set[int] = set()
    failed = False
    counts = {"steps": 0, "skipped": 0, "waited_out": 0}
    pending = None
    stopped = None  # why the loop ends: "stop" (the world ended the run) or "gone" (the world went away)

    def handle(item) -> None:
        nonlocal pending, stopped
        key, data = item[0], item[1]
        if key == "alive":
            if item[1] == "world" and not item[2]:
                stopped = stopped or "gone"
            return
        msg = node.decode(data)
        if msg is None:
            return
        kind, sender, rec, extra = msg
        if key == keys.broadcast:
            if kind != wire.KIND_BROADCAST or sender != UAV_SENDER:
                node.refuse_sender()
                return
            rx.add_broadcast(rx.broadcast_number(rec, item[2]), rec)
        elif key == keys.stop:
            stopped = "stop"
        elif key.endswith("/sensed"):
            if kind != wire.KIND_SENSED or sender != wire.WORLD_SENDER:
                node.refuse_sender()
                return
            if pending is not None:
                counts["skipped"] += 1
            pending = (rec, extra[0], extra[1])
        elif key.endswith("/status"):
            j = _index(keys.node_of(key), names)
            if kind != KIND_STATUS or j is None or sender != j:
                node.refuse_sender()
                return
            if j != i:
                rx.add_status(j, rec)
                suspects.discard(j)

    def drain() -> None:
        while True:
            item = node.next(0)
            if item is None:
                return
            handle(item)

    def missing(rec, talking) -> list[int]:
        """What step k still waits for in lockstep: broadcasts (-1) and the senders whose status is due."""
        k = int(rec["k"])
        out = [] if rx.has_broadcasts(int(rec["n_bcast"])) else [-1]
        s = k - delay
        mask = talking if s == k else masks.get(s)
        if s >= 0 and mask is not None:
            for j in range(n):
                if (j != i and mask[j] and j not in suspects and names[j] not in node.gone
                        and not rx.has_status(j, s)):
                    out.append(j)
        return out

    node.mark_run()
    while not stopped:
        if pending is None:
            item = node.next(0.2)
            if item is not None:
                handle(item)
            continue
        drain()
        if stopped or pending is None:
            continue
        rec, talking, rows = pending
        pending = None
        k, t = int(rec["k"]), rec["t"]
        if lockstep:  # who talked at each step, for the steps a status may still be due from
            masks[k] = talking
            masks.pop(k - rx.n_slots - 2, None)
        if int(rec["flags"]) & wire.FLAG_FAILED:
            if not failed:
                ugv_fail(mem)
                failed = True
                log(f"{name}: failed at t = {float(t):.2f} s; silent from now on.")
            continue
        if failed:
            continue
        # Its own status of this step first (the others may wait for it), then what it waits for.
        own = new_record(STATUS, t=t, x=rec["x"], y=rec["y"], phase=mem["phase"], team=mem["team"])
        node.put(status_key, wire.encode(KIND_STATUS, i, node.run, own))
        rx.add_status(i, own)
        if lockstep:
            deadline = time.monotonic() + LOCKSTEP_PATIENCE
            while not stopped and (wait := missing(rec, talking)):
                if time.monotonic() > deadline:
                    counts["waited_out"] += 1
                    suspects.update(j for j in wait if j >= 0)
                    if wait == [-1] or -1 in wait:
                        log(f"{name}: went on at step {k} without every broadcast the UAV has sent.")
                    break
                item = node.next(0.05)
                if item is not None:
                    handle(item)
            if stopped:
                break
        uav = rx.broadcast_arrived(float(t), int(rec["n_bcast"]) if lockstep else None)
        rx.fill(inbox, k)
        m = int(rec["m"])
        if m > near.shape[0]:
            near = np.zeros((m, 6))
        near[:m] = rows
        sensed = Sensed(rec["x"], rec["y"], rec["psi"], rec["vx"], rec["vy"], near, m, obstacles)
        u1, u2 = ugv_step(t, mem, uav, inbox, sensed, c)
        node.put(cmd_key, wire.pack_ugv_command(i, node.run, t, k, u1, u2, mem["phase"], mem["team"]))
        counts["steps"] += 1
    return node.finish(stopped, counts, log)


def _index(name: str, names: list[str]):
    try:
        return names.index(name)
    except ValueError:
        return None
