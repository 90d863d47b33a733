"""The UAV's brain as a process: `airground node uav SCENARIO --connect tcp/HOST:PORT`.

At every UAV step its body (the world node, or the quadrotor's driver) sends its state on uav/state; it calls
brain.uav.uav_mission (the on-target flag and the broadcast when one is due) and brain.uav.uav_control (the
reference path and the cascaded controller), the functions the simulator calls; it publishes a broadcast on
uav/broadcast (its number in an 8-byte attachment) and the rotor speeds on uav/cmd.

With --clock wall it answers the newest state that came in (older ones are skipped); with --clock lockstep
it answers every one, in order.
"""

import numpy as np

from ..brain.records import BROADCAST, KIND_BROADCAST, new_uav_memory
from ..brain.uav import uav_control, uav_mission
from ..network.links import UAV_SENDER
from ..sim.build import flight_plan, uav_params
from . import wire
from .net import Node, Stopped, install_stop_signals


def warm_up(sc) -> None:
    """Load (or compile) the UAV brain's kernels for the argument types the node calls them with."""
    mem = new_uav_memory()
    x = np.zeros(12)
    x[:3] = sc.uav.position
    p = uav_params(sc)
    path = flight_plan(sc)
    uav_mission(np.float64(0.0), mem[0], x, path, p, np.zeros(1, BROADCAST))
    uav_control(np.float64(0.0), mem[0], x, path, p)


def run(sc, seed: int, connect: str, listen: str, clock: str, prefix: str, timeout: float, log=print) -> int:
    keys = wire.Keys(prefix)
    install_stop_signals()
    node = Node("uav", keys, wire.run_id(sc, seed), listen, connect)
    try:
        answer = node.join("uav", clock, timeout, connect)
        for key in (keys.uav_state, keys.stop):
            node.subscribe(key)
        warm_up(sc)
        node.declare_alive()
        node.wait_team(["world", *sc.ugv_names], timeout=float(answer.get("wait", 60.0)))
        return _loop(node, sc, clock == "lockstep", log)
    except Stopped:
        return 130
    finally:
        node.close()


def _loop(node: Node, sc, lockstep: bool, log) -> int:
    keys = node.keys
    p = uav_params(sc)
    path = flight_plan(sc)
    mem = new_uav_memory()
    m = mem[0]
    out = np.zeros(1, BROADCAST)
    counts = {"steps": 0, "skipped": 0, "broadcasts": 0}
    pending = None
    stopped = None

    def handle(item) -> None:
        nonlocal pending, stopped
        key = item[0]
        if key == "alive":
            if item[1] == "world" and not item[2]:
                stopped = stopped or "gone"
            return
        msg = node.decode(item[1])
        if msg is None:
            return
        kind, sender, rec, _ = msg
        if key == keys.stop:
            stopped = "stop"
        elif key == keys.uav_state:
            if kind != wire.KIND_UAV_STATE or sender != wire.WORLD_SENDER:
                node.refuse_sender()
                return
            if pending is not None:
                counts["skipped"] += 1
            pending = rec

    node.mark_run()
    while not stopped:
        item = node.next(0.2)
        if item is None:
            continue
        handle(item)
        if not lockstep:
            while (more := node.next(0)) is not None:
                handle(more)
        if pending is None or stopped:
            continue
        rec, pending = pending, None
        x = np.array(rec["x"], dtype=np.float64)
        if uav_mission(rec["t_mission"], m, x, path, p, out):
            number = int(m["next_broadcast"]) - 1
            node.put(keys.broadcast, wire.encode(KIND_BROADCAST, UAV_SENDER, node.run, out[0]),
                     attachment=number.to_bytes(8, "little"))
            counts["broadcasts"] += 1
        clipped = uav_control(rec["t"], m, x, path, p)
        node.put(keys.uav_cmd, wire.pack_uav_command(node.run, rec["t"], rec["n"], m, clipped))
        counts["steps"] += 1
    return node.finish(stopped, counts, log)
