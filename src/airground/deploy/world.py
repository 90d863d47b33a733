"""The world node: the stand-in for the physical robots. `airground node world SCENARIO --listen ... --out DIR`.

It holds every plant (the unicycles and the quadrotor, sim.engine's State and kernels), publishes to each UGV
its pose, velocity and the UGVs it senses (ugv/<name>/sensed), and to the UAV its state at every UAV step
(uav/state); it applies the commands that come back (ugv/<name>/cmd, uav/cmd), checks and logs as the engine
does (collisions, divergence, the end of the mission), applies the scenario's failures, and records the run
with sim.io.save_result into the same results folder as `airground run`, plus deploy.json (the clock, the
nodes' counters, latencies, lateness, the failures it detected).

It decides nothing for a robot: the brains are in the other nodes. It is also the rendezvous: nodes join
through its queryable world/join (the run's identity, a name not taken), and it starts once every node of the
team says it sees the whole team (ready/<node>).

Clocks:
- lockstep: each control step it sends the UAV its state and waits for its answer, sends every UGV what it
  senses and waits for every command, then the UAV's other steps one answer at a time: the run is the
  in-process engine's, step for step (run_steps), and its files are byte-identical to `airground run`'s.
- wall: it steps in real time (times --speed). The UGVs' side never waits: a command that came in during a
  step is applied over that step, else the robot keeps its last one; a UGV without a command for WATCHDOG_S
  stops, and one silent for ugv_timeout_s (and at least FAIL_WALL_S of wall time) is recorded as failed from
  its last command on. The quadrotor's inner loop is synchronous: at every UAV step the body waits for the
  rotor speeds of the state it sent (a flight controller runs that loop on board and never misses a step); a
  UAV silent for UAV_SILENCE_WALL_S ends the run. When the world falls more than MAX_LAG_S behind, its clock
  slips instead of rushing to catch up; deploy.json says by how much.
"""

import json
import math
import os
import signal
import threading
import time

import numpy as np

from ..brain.records import DONE, PHASE_NAMES, new_record
from ..brain.ugv import ugv_fail
from ..coordination.index import gather
from ..sim import engine
from ..uav.dynamics import rk4_step
from . import wire
from .net import DeployError, Node, signals_to_the_main_thread

WATCHDOG_S = 0.25  # s of simulated time without a command after which a UGV's body stops it (wall clock)
UAV_SILENCE_WALL_S = 2.0  # s of wall time without a rotor command after which the run ends (wall clock)
MAX_LAG_S = 0.02  # s of wall time behind the clock after which the world's clock slips (wall clock)
FAIL_WALL_S = 1.0  # a UGV is recorded failed only after this much wall time of silence as well
COUNTERS_WAIT_S = 10.0  # s of wall time the world waits after its STOP for the counters of the nodes running then
# (it goes on as soon as all have come)
LOCKSTEP_PATIENCE = 10.0  # s of wall time the lockstep world waits for a node that is still on the network
MAX_SAMPLES = 200_000
LAUNCHER_POLL_S = 0.5  # s of wall time between two looks whether the launcher is still there


class World:
    def __init__(self, sc, seed: int, clock: str, speed: float, keys: wire.Keys, listen: str, wait: float,
                 patience: float = 0.1, log=print):
        self.sc = sc
        self.seed = seed
        self.lockstep = clock == "lockstep"
        self.clock = clock
        self.speed = speed
        self.patience = patience
        self.waited = 0
        self.keys = keys
        self.wait = wait
        self.log = log
        self.names = sc.ugv_names
        self.team = ["uav", *self.names]
        self.run = wire.run_id(sc, seed)
        self.state = engine.init(sc, seed)
        s = self.state
        self.st = s.st[0]
        self.n = sc.n_ugv
        self.dt, self.uav_dt, self.n_sub = float(s.cw["dt"]), float(s.cw["uav_dt"]), int(s.cw["n_sub"])
        self.near = np.empty((wire.SENSED_NEIGHBOURS, 6))
        self.cmds = [None] * self.n  # newest UGV_COMMAND of each UGV
        self.cmd_arrival = np.full(self.n, -math.inf)  # wall time of each UGV's newest command
        self.uav_reply = None
        self.uav_arrival = -math.inf
        self.bcasts: dict[int, np.void] = {}
        self.node_stats: dict[str, dict] = {}
        self.counted: set[str] = set()  # the nodes running at the STOP, whose counters end() waits for
        self.detected: list[dict] = []  # failures the world detected: {"ugv", "at", "how", "detected_at"}
        self.sent_at_ugv = np.zeros(self.n)  # wall time each UGV's sensed message of the step went out
        self.sent_at_uav = {}
        self.rtt_ugv: list[float] = []
        self.rtt_uav: list[float] = []
        self.lag: list[float] = []
        self.slipped = 0.0
        self.on_time = 0
        self.held = 0
        self.stop_flag = False
        self.stop_reason = None
        self.started = False
        self._lock = threading.Lock()
        self._holders: dict[str, str] = {}
        self.node = Node("world", keys, self.run, listen, None)
        with signals_to_the_main_thread():
            self._queryable = self.node.session.declare_queryable(keys.join, self._on_join)
        for key in (keys.all_cmd(), keys.uav_cmd, keys.broadcast, keys.all_stats, keys.interrupt):
            self.node.subscribe(key)
        self.node.declare_alive()

    # Joining: one node per name, of this run, before the start.
    def _on_join(self, query):
        try:
            req = json.loads(query.payload.to_bytes()) if query.payload is not None else {}
        except ValueError:
            req = {}
        name = str(req.get("node", "?"))
        with self._lock:
            if req.get("run") != self.run:
                reason = (f"{name} was started with another scenario or seed than the world's "
                          f"({self.sc.name}, seed {self.seed}).")
            elif name not in self.team:
                reason = f"{name} is not a node of {self.sc.name} (its UGVs are {self.names[0]} .. {self.names[-1]})."
            elif (name in self._holders and self._holders[name] != req.get("zid")
                  and self._connected(self._holders[name])):
                reason = f"{name} is already running on this network."
            elif req.get("clock") != self.clock:
                reason = f"the world runs --clock {self.clock}; start {name} with --clock {self.clock}."
            elif self.started:
                reason = f"the run has started; {name} cannot join it now."
            else:
                reason = None
                self._holders[name] = req.get("zid")
                self.node.gone.discard(name)
        answer = {"ok": True, "clock": self.clock, "speed": self.speed, "wait": self.wait} if reason is None else {
            "ok": False, "reason": reason}
        query.reply(self.keys.join, json.dumps(answer))

    def _connected(self, zid) -> bool:
        """Whether the session zid is still a peer of the world's (a node that joined and died is not)."""
        try:
            return str(zid) in {str(z) for z in self.node.session.info.peers_zid()}
        except Exception:
            return True

    # Inbound messages.
    def _handle(self, item) -> None:
        key = item[0]
        if key == "alive":
            return
        if key == self.keys.interrupt:  # a host asks for the end of the run, as Ctrl-C does
            self.stop_flag = True
            return
        msg = self.node.decode(item[1])
        if msg is None:
            return
        kind, sender, rec, extra = msg
        keys = self.keys
        if key == keys.uav_cmd:
            if kind != wire.KIND_UAV_COMMAND or sender != -1:
                self.node.refuse_sender()
                return
            if self.uav_reply is None or rec["n"] > self.uav_reply["n"]:
                self.uav_reply = rec
                self.uav_arrival = item[3]
                sent = self.sent_at_uav.pop(int(rec["n"]), None)
                if sent is not None and len(self.rtt_uav) < MAX_SAMPLES:
                    self.rtt_uav.append(item[3] - sent)
        elif key.endswith("/cmd"):
            name = keys.node_of(key)
            j = self.names.index(name) if name in self.names else None
            if kind != wire.KIND_UGV_COMMAND or j is None or sender != j:
                self.node.refuse_sender()
                return
            old = self.cmds[j]
            if old is None or rec["k"] > old["k"]:
                self.cmds[j] = rec
                self.cmd_arrival[j] = item[3]
                if int(rec["k"]) == int(self.st["k"]) and len(self.rtt_ugv) < MAX_SAMPLES:
                    self.rtt_ugv.append(item[3] - self.sent_at_ugv[j])
        elif key == keys.broadcast:
            if kind != wire.KIND_BROADCAST or sender != -1:
                self.node.refuse_sender()
            else:
                a = item[2]
                number = int.from_bytes(a, "little") if a is not None and len(a) == 8 else len(self.bcasts)
                self.bcasts[number] = rec
        elif kind == wire.KIND_STATS:
            self.node_stats[keys.node_of(key)] = rec

    def _pump(self, until: float | None = None) -> None:
        """Handle what has come in; with until (monotonic time), keep handling what comes until then."""
        while True:
            left = 0.0 if until is None else until - time.monotonic()
            item = self.node.next(min(left, 0.1)) if left > 0 else self.node.next(0)
            if item is not None:
                self._handle(item)
            elif left <= 0 or self.stop_flag:
                return

    def _pump_one(self, timeout: float) -> None:
        """Wait up to timeout for one message, handle it and whatever else has come in."""
        item = self.node.next(timeout)
        while item is not None:
            self._handle(item)
            item = self.node.next(0)

    def _end_run(self, reason: str) -> None:
        """Stop at the end of this step (the robots keep their last commands until then)."""
        if not self.stop_flag:
            self.stop_reason = reason
            self.log(f"world: {reason}; the run stops here.")
        self.stop_flag = True

    # Start.
    def wait_for_team(self) -> None:
        deadline = time.monotonic() + self.wait
        while not set(self.team) <= self.node.ready:
            if self.stop_flag:
                raise DeployError("stopped before the team came up.", 130)
            if time.monotonic() > deadline:
                missing = sorted(set(self.team) - self.node.ready, key=self.team.index)
                raise DeployError(f"{', '.join(missing)} did not join within {self.wait:g} s; start "
                                  f"{'it' if len(missing) == 1 else 'them'} with --connect to this world's endpoint.")
            self._pump(time.monotonic() + 0.05)
        with self._lock:
            self.started = True

    def warm_up(self) -> None:
        """Load (or compile) the world's kernels on a scratch run, before the clock starts."""
        real = self.state, self.st
        self.state = engine.init(self.sc, self.seed)
        self.st = self.state.st[0]
        try:
            t = self._begin()
            self._sense(t, 0)
            self._apply_ugv(t, {})
            self._apply_uav(0, None, t)
            self._end_step()
        finally:
            self.state, self.st = real

    # One control step, in the engine's order (run_steps).
    def _begin(self) -> float:
        w = self.state.world
        t = int(self.st["k"]) * self.dt
        for i in range(self.n):
            w.talking[i] = t < w.fail_t[i]
        return t

    def _sense(self, t: float, n_bcast: int, publish: bool = False) -> None:
        s = self.state
        w, c = s.world, s.c
        k = int(self.st["k"])
        engine.sense(w)
        talking = w.talking.astype(np.uint8).tobytes()
        flags0 = wire.FLAG_LOCKSTEP if self.lockstep else 0
        for i in range(self.n):
            flags = flags0
            m = 0
            near = self.near
            if w.talking[i]:
                m, nearest = gather(i, w.pose[i, 0], w.pose[i, 1], c["sense_radius"], w.sensed, w.sgrid, near)
                if m > near.shape[0]:
                    near = np.empty((m, 6))
                    gather(i, w.pose[i, 0], w.pose[i, 1], c["sense_radius"], w.sensed, w.sgrid, near)
                w.nearest[i] = nearest
            else:
                flags |= wire.FLAG_FAILED
            if publish:
                p, v = w.pose[i], w.sensed[i]
                data = wire.pack_sensed(self.run, t, k, p[0], p[1], p[2], v[2], v[3], flags, n_bcast, talking, near[:m])
                self.sent_at_ugv[i] = time.monotonic()
                self.node.put(self.keys.sensed(self.names[i]), data)

    def _apply_ugv(self, t: float, cmds: dict, stop: bool = True) -> bool:
        """The UGVs' commands of this step (index -> (u1, u2, phase, team)), failures, separation, log. False on
        a collision (the run then stops, here unless stop is false)."""
        s = self.state
        w, mem, st, cw = s.world, s.mem, self.st, s.cw
        for i, (u1, u2, phase, team) in cmds.items():
            if w.talking[i]:
                w.u[i, 0] = u1
                w.u[i, 1] = u2
                mem[i]["phase"] = phase
                mem[i]["team"] = team
        all_done = t >= cw["events_until"]
        for i in range(self.n):
            if not w.talking[i]:
                ugv_fail(mem[i])
                w.u[i, 0] = 0.0
                w.u[i, 1] = 0.0
            elif mem[i]["phase"] != DONE:
                all_done = False
        self._all_done = all_done
        if engine.separation(w, cw, st):
            st["collisions"] += 1
            st["status"] = engine.COLLISION
            if stop:
                self._stop()
            return False
        if int(st["k"]) % s.logs.ugv_every == 0:
            engine.log_ugv(st, t, w, mem, s.logs)
        return True

    def _apply_uav(self, sub: int, rec, t: float) -> None:
        """The UAV's answer for this UAV step (None: keep the last rotor speeds), its log, the quadrotor's step."""
        s = self.state
        m = s.uav.mem[0]
        if rec is not None:
            m["w"] = rec["w"]
            m["ref"] = rec["ref"]
            m["att"] = rec["att"]
            m["on_target"] = bool(rec["on_target"])
            m["t_on_target"] = rec["t_on_target"]
            m["next_broadcast"] = rec["n_bcast"]
            self.st["n_bcast"] = rec["n_bcast"]
            self.st["sat_steps"] += int(rec["clipped"] > 0)
        if sub == 0 and int(self.st["k"]) % s.logs.uav_every == 0:
            engine.log_uav(self.st, t, s.uav.x, m, s.logs)
        rk4_step(s.uav.x, m["w"], self.uav_dt, s.cu, s.uav.work)  # the engine's scratch, as run_steps passes it

    def _end_step(self) -> None:
        s = self.state
        st = self.st
        engine.end_step(self._all_done, st, s.mem, s.uav, s.world, s.cw, s.obstacles)  # run_steps' own end
        if st["status"] != engine.RUNNING:
            self._stop()
        elif st["n_ugv_log"] >= s.logs.ugv.shape[0] - 2 or st["n_uav_log"] >= s.logs.uav.shape[0] - 2:
            s.keep_logs()

    def _stop(self) -> None:
        s = self.state
        engine.finish(self.st, s.mem, s.uav, s.world, s.logs, s.world.sgrid, s.cw)
        s.keep_logs()

    def _uav_state(self, n: int, t_mission: float) -> None:
        data = wire.pack_uav_state(self.run, n * self.uav_dt, n, t_mission, self.state.uav.x)
        self.sent_at_uav[n] = time.monotonic()
        if len(self.sent_at_uav) > 64:
            self.sent_at_uav.pop(next(iter(self.sent_at_uav)))
        self.node.put(self.keys.uav_state, data)

    def _fail(self, i: int, at: float, how: str) -> None:
        w = self.state.world
        if at < w.fail_t[i]:
            w.fail_t[i] = at
            self.detected.append({"ugv": self.names[i], "at": at, "how": how,
                                  "detected_at": int(self.st["k"]) * self.dt})
            self.log(f"world: {self.names[i]} {how}; recorded as failed at t = {at:.2f} s.")

    # Lockstep.
    def _wait_uav(self, n: int):
        deadline = time.monotonic() + LOCKSTEP_PATIENCE
        while self.uav_reply is None or int(self.uav_reply["n"]) < n:
            if "uav" in self.node.gone:
                self._end_run(f"the UAV node went away at t = {n * self.uav_dt:.2f} s")
            elif time.monotonic() > deadline:
                self._end_run(f"the UAV node sent no rotor speeds for {LOCKSTEP_PATIENCE:g} s")
            if self.stop_flag:
                return None
            self._pump_one(0.05)
        return self.uav_reply

    def _wait_ugvs(self, k: int, t: float) -> dict:
        w = self.state.world
        deadline = time.monotonic() + LOCKSTEP_PATIENCE
        while True:
            waiting = [i for i in range(self.n) if w.talking[i] and (self.cmds[i] is None or self.cmds[i]["k"] < k)]
            if not waiting or self.stop_flag:
                break
            for i in waiting:
                if self.names[i] in self.node.gone:
                    self._fail(i, t, "went away (its node left the network)")
                    w.talking[i] = False
            if time.monotonic() > deadline:
                for i in waiting:
                    self._fail(i, t, f"sent no command for {LOCKSTEP_PATIENCE:g} s")
                    w.talking[i] = False
            self._pump_one(0.05)
        return {i: _command(self.cmds[i]) for i in range(self.n)
                if w.talking[i] and self.cmds[i] is not None and self.cmds[i]["k"] == k}

    def _run_lockstep(self) -> None:
        """The engine's control step (run_steps), with one liberty that changes no number: the UAV's steps,
        which do not depend on the UGVs, are exchanged while the UGVs decide, and undone if the UGVs' part of
        the step ends the run (the engine stops before the UAV's steps then)."""
        st, n_sub, s = self.st, self.n_sub, self.state
        while st["status"] == engine.RUNNING:
            if self.stop_flag:
                return
            k = int(st["k"])
            t = self._begin()
            self._uav_state(k * n_sub, t)
            rec = self._wait_uav(k * n_sub)
            if rec is None:
                return
            self._sense(t, int(rec["n_bcast"]), publish=True)
            before = (s.uav.x.copy(), s.uav.mem.copy(), int(st["sat_steps"]), int(st["n_uav_log"]), int(st["n_bcast"]))
            self._apply_uav(0, rec, t)
            for sub in range(1, n_sub):
                n = k * n_sub + sub
                self._uav_state(n, n * self.uav_dt)
                self._apply_uav(sub, None if self.stop_flag else self._wait_uav(n), t)
            cmds = self._wait_ugvs(k, t)
            if self.stop_flag:  # finish this step with the commands that came in, the others held
                cmds = self._held(k)
            if not self._apply_ugv(t, cmds, stop=False):
                s.uav.x[:] = before[0]
                s.uav.mem[:] = before[1]
                st["sat_steps"], st["n_uav_log"], st["n_bcast"] = before[2:]
                self._stop()
                return
            self._end_step()
            self._progress(t)

    # Wall clock.
    def _held(self, k: int) -> dict:
        """Each talking UGV's newest command of step k or before (its last one held), unless the watchdog
        stopped it."""
        w = self.state.world
        out = {}
        for i in range(self.n):
            rec = self.cmds[i]
            if not w.talking[i] or rec is None:
                continue
            if int(rec["k"]) == k:
                self.on_time += 1
            else:
                self.held += 1
            u1, u2, phase, team = _command(rec)
            if (k - int(rec["k"])) * self.dt > WATCHDOG_S:
                u1 = u2 = 0.0
            out[i] = (u1, u2, phase, team)
        return out

    def _silent_ugvs(self, t: float, now: float) -> None:
        w = self.state.world
        timeout = float(self.state.cw["ugv_timeout"])
        for i in range(self.n):
            if not w.talking[i]:
                continue
            rec = self.cmds[i]
            last_k = -1 if rec is None else int(rec["k"])
            last_t = (last_k + 1) * self.dt
            since = self.t_wall_start if rec is None else self.cmd_arrival[i]
            if t - last_t > timeout and now - since > FAIL_WALL_S:
                self._fail(i, max(last_t, 0.0), "fell silent")
                w.talking[i] = False

    def _wait_uav_wall(self, n: int):
        """The rotor speeds for UAV step n: the quadrotor's inner loop is synchronous (a flight controller runs
        it on board and never misses a step), so the body waits for them; a UAV silent for UAV_SILENCE_WALL_S
        ends the run (until then, and after, its last rotor speeds are held)."""
        while self.uav_reply is None or int(self.uav_reply["n"]) < n:
            if "uav" in self.node.gone:
                self._end_run(f"the UAV node went away at t = {n * self.uav_dt:.2f} s")
            elif time.monotonic() - self.sent_at_uav.get(n, math.inf) > UAV_SILENCE_WALL_S:
                self._end_run(f"the UAV node fell silent at t = {n * self.uav_dt:.2f} s")
            if self.stop_flag:
                break
            self._pump_one(0.05)
        return self.uav_reply

    def _wait_late_ugvs(self, k: int, now: float) -> None:
        """Give a UGV still on the network whose command of step k is late up to `patience` s of wall time
        (the clock slips by the wait); one that has not answered for a second is not waited for."""
        if self.patience <= 0:
            return
        w = self.state.world
        deadline = now + self.patience
        waited = False
        while True:
            late = [i for i in range(self.n) if w.talking[i] and self.cmds[i] is not None and self.cmds[i]["k"] < k
                    and self.names[i] not in self.node.gone and now - self.cmd_arrival[i] < 1.0]
            if not late or self.stop_flag or time.monotonic() > deadline:
                self.waited += waited
                return
            waited = True
            self._pump_one(0.005)

    def _run_wall(self) -> None:
        st, n_sub = self.st, self.n_sub
        self.t_wall_start = self.epoch = time.monotonic()
        period = self.uav_dt / self.speed
        t = self._begin()
        self._sense(t, 0, publish=True)
        self._uav_state(0, t)
        n = 0
        while True:
            rec = self._wait_uav_wall(n)
            target = self.epoch + (n + 1) * period
            self._pump(target)
            now = time.monotonic()
            k, sub = divmod(n, n_sub)
            t = k * self.dt
            if sub == 0 and len(self.lag) < MAX_SAMPLES:
                self.lag.append(now - target)
            if now - target > MAX_LAG_S:  # far behind: the clock slips rather than rushing to catch up
                self.slipped += now - target
                self.epoch += now - target
            self._apply_uav(sub, rec, t)
            n += 1
            if n % n_sub == 0:
                self._wait_late_ugvs(k, now)
                self._silent_ugvs(t, time.monotonic())
                if not self._apply_ugv(t, self._held(k)):
                    return
                self._end_step()
                self._progress(t)
                if st["status"] != engine.RUNNING or self.stop_flag:
                    return
                t = self._begin()
                self._sense(t, 0, publish=True)
            self._uav_state(n, n * self.uav_dt if n % n_sub else (n // n_sub) * self.dt)

    _last_progress = 0.0
    _last_print = 0.0

    def _progress(self, t: float) -> None:
        now = time.monotonic()
        if now - self._last_progress < 1.0:
            return
        first = self._last_progress == 0.0
        self._last_progress = now
        mem = self.state.mem
        phases = {}
        for i in range(self.n):
            phases[PHASE_NAMES[int(mem[i]["phase"])]] = phases.get(PHASE_NAMES[int(mem[i]["phase"])], 0) + 1
        info = {"t": t, "duration": self.sc.duration, "phases": phases,
                "lag_s": max(self.lag[-100:]) if self.lag else 0.0}
        try:
            self.node.put(self.keys.progress, json.dumps(info).encode())
        except Exception:
            pass
        if first or now - self._last_print >= 5.0:
            self._last_print = now
            text = ", ".join(f"{k} {v}" for k, v in phases.items())
            self.log(f"world: t = {t:.1f} s of {self.sc.duration:g} s ({text})")

    def run_mission(self) -> None:
        self.t_wall_start = time.monotonic()
        self.node.mark_run()
        if self.lockstep:
            self._run_lockstep()
        else:
            self._run_wall()
        self.t_end_wall = time.monotonic()
        if self.st["status"] == engine.RUNNING:
            engine.interrupt(self.state)

    def end(self, out, force: bool):
        """Tell every node the run has ended, gather their counters, and write the results folder."""
        st = self.st
        stop = new_record(wire.STOP, t=st["t_end"], status=st["status"])
        data = wire.encode(wire.KIND_STOP, wire.WORLD_SENDER, self.run, stop)
        self.node.put(self.keys.stop, data)
        deadline = time.monotonic() + COUNTERS_WAIT_S
        # The nodes running at the STOP; each sends its counters, then goes (its token may go away before
        # its counters arrive: they come on another channel).
        self.counted = set(self.team) - self.node.gone - {d["ugv"] for d in self.detected}
        n_bcast = int(st["n_bcast"])
        while time.monotonic() < deadline and (not self.counted <= set(self.node_stats) or (
                self.lockstep and len(self.bcasts) < n_bcast)):
            self._pump_one(0.05)
        return self._save(out, force)

    def _save(self, out, force: bool):
        from ..sim.io import save_result

        s = self.state
        numbers = sorted(b for b in self.bcasts if b < int(self.st["n_bcast"]))
        for row, b in enumerate(numbers):
            s.medium.bcast[row] = self.bcasts[b]
        self.st["n_bcast"] = len(numbers)
        result = engine.result(s)
        if self.detected:
            failures = [{"ugv": f.ugv, "at": f.at} for f in self.sc.failures]
            failures += [{"ugv": d["ugv"], "at": d["at"]} for d in self.detected]
            result.scenario = self.sc.replace(failures=failures)
        path = save_result(result, out, force=force)
        (path / "deploy.json").write_text(json.dumps(self.report(), indent=2) + "\n")
        return result

    def report(self) -> dict:
        def stats(v):
            if not v:
                return None
            a = np.sort(np.array(v)) * 1e3
            return {"median_ms": float(np.median(a)), "p99_ms": float(a[int(0.99 * (len(a) - 1))]),
                    "max_ms": float(a[-1]), "samples": len(a)}

        applied = self.on_time + self.held
        return {
            "clock": self.clock, "speed": self.speed if not self.lockstep else None, "run": self.run,
            "prefix": self.keys.prefix, "stopped_because": self.stop_reason,
            "detected_failures": self.detected,
            "ugv_command_rtt": stats(self.rtt_ugv), "uav_command_rtt": stats(self.rtt_uav),
            "step_lateness": stats(self.lag) if not self.lockstep else None,
            "clock_slipped_s": None if self.lockstep else self.slipped,
            "sim_over_wall": (float(self.st["t_end"]) / (self.t_end_wall - self.t_wall_start)
                              if getattr(self, "t_end_wall", None) else None),
            "commands_on_time_pct": 100.0 * self.on_time / applied if applied else None,
            "patience_s": None if self.lockstep else self.patience,
            "steps_waited_for_a_late_command": None if self.lockstep else self.waited,
            "nodes": {"world": self.node.stats(), **self.node_stats},
            "nodes_without_counters": sorted(self.counted - set(self.node_stats)),
        }

    def close(self) -> None:
        try:
            self._queryable.undeclare()
        except Exception:
            pass
        self.node.close()


def _watch_launcher(world, pid: int) -> None:
    """End the run as Ctrl-C does once the launcher (the world's parent, pid) is gone, killed for instance:
    the world then writes what has run so far, and the other nodes end with it. Each node has a session of its
    own, so no signal to the launcher reaches them."""
    while os.getppid() == pid:
        time.sleep(LAUNCHER_POLL_S)
    world._end_run(f"the launcher (pid {pid}) is gone")


def run(sc, seed: int, listen: str, out, clock: str, speed: float, prefix: str, wait: float, force: bool,
        patience: float = 0.1, log=print, launcher: int | None = None):
    """The world node's life: listen, wait for the team, run the mission, end it, write the results; returns
    the SimResult (or raises DeployError). launcher: the pid of the airground launch that started it, whose
    end ends the run (_watch_launcher)."""
    world = World(sc, seed, clock, speed, wire.Keys(prefix), listen, wait, patience, log)

    def flag(signum, frame):
        world.stop_flag = True

    previous = [signal.signal(sig, flag) for sig in (signal.SIGINT, signal.SIGTERM)]
    if launcher is not None:
        threading.Thread(target=_watch_launcher, args=(world, launcher), daemon=True).start()
    try:
        world.warm_up()
        log(f"world: listening on {listen}; waiting for {', '.join(world.team)}")
        world.wait_for_team()
        log(f"world: the team is up; {sc.name} runs ({clock} clock"
            + (f", {speed:g}x real time)" if clock == "wall" else ")"))
        world.run_mission()
        return world.end(out, force)
    finally:
        for sig, prev in zip((signal.SIGINT, signal.SIGTERM), previous):
            signal.signal(sig, prev)
        world.close()


def _command(rec) -> tuple:
    return rec["u1"], rec["u2"], rec["phase"], rec["team"]
