"""Zenoh sessions for the nodes: peer mode, the endpoints asked for, no multicast scouting; one inbound queue
per node fed by the subscribers' callbacks; who is alive; joining the world; counters.

Every node listens (peers connect to each other directly: a Zenoh peer does not route for others) and all
but the world connect to the world's endpoint; gossip tells each the others' endpoints.
"""

import json
import os
import queue
import re
import resource
import signal
import time
from contextlib import contextmanager

from ..brain.records import WireError
from . import wire

# Zenoh's runtimes (RX, TX, acceptor, network) handed over to one application worker: a node's traffic is a few
# hundred small messages a second, and fewer threads to wake per message cost 2-3x less CPU (measured: a
# 1 kHz ping-pong, 93 and 57 us of CPU per message against 186 and 160 us), which is what lets a team hold real
# time on a small machine. Set ZENOH_RUNTIME to override; it is read when the first session opens.
RUNTIME = ("(rx: (handover: app), tx: (handover: app), acc: (handover: app), net: (handover: app), "
           "app: (worker_threads: 1, max_blocking_threads: 1))")
os.environ.setdefault("ZENOH_RUNTIME", RUNTIME)

ENDPOINT = re.compile(r"^(tcp|udp|tls|quic)/(\[[0-9a-fA-F:.]+\]|[^\s:/\[\]]+):\d{1,5}$")
LOOPBACK_ANY = "tcp/127.0.0.1:0"


class DeployError(Exception):
    """A fault a node reports in one sentence and exits with: code 2 for bad input, 1 otherwise."""

    def __init__(self, message: str, code: int = 1):
        super().__init__(message)
        self.code = code


class Stopped(Exception):
    """The node was asked to stop (SIGINT, SIGTERM)."""


def check_endpoint(endpoint: str, option: str) -> str:
    if not ENDPOINT.match(endpoint):
        raise DeployError(f"{option} {endpoint!r} is not a Zenoh endpoint; give one like tcp/127.0.0.1:7447.", 2)
    return endpoint


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
LINGER_S = 30.0  # s of wall time at most a node stays on the network after sending its counters (Node.finish)


@contextmanager
def signals_to_the_main_thread():
    """SIGINT and SIGTERM blocked in the calling thread for the block, so that the threads started in it
    (Zenoh's runtime threads, and the Python thread that runs each callback of a subscriber or a queryable)
    inherit that mask and never receive them: Python handles signals in the main thread only, and a node
    should not depend on how one reaches it from another thread. Every Zenoh call of airground's that starts
    threads goes through this. (It did not, alone, cure a world node that missed every SIGINT for 30 s under
    load, cause not found: launch also asks the world over the network, Launch.stop.)"""
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)


def open_session(listen: str | None, connect: str | None):
    """A Zenoh session in peer mode, listening on listen and connecting to connect, without multicast
    scouting (gossip over the connected peers finds the rest of the team); its threads never receive SIGINT
    or SIGTERM (signals_to_the_main_thread)."""
    with signals_to_the_main_thread():
        return _open(listen, connect)


def _open(listen: str | None, connect: str | None):
    import zenoh

    c = zenoh.Config()
    c.insert_json5("mode", '"peer"')
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("scouting/gossip/enabled", "true")
    c.insert_json5("scouting/delay", "0")  # do not wait in open for peers: joining the world retries instead
    c.insert_json5("listen/endpoints", json.dumps([listen] if listen else []))
    c.insert_json5("connect/endpoints", json.dumps([connect] if connect else []))
    c.insert_json5("connect/retry", "{period_init_ms: 100, period_max_ms: 500, period_increase_factor: 2}")
    try:
        return zenoh.open(c)
    except zenoh.ZError as e:
        text = str(e).split(" at /")[0]
        if listen and ("Address already in use" in text or "Can not create a new TCP listener" in text
                       or "listener" in text.lower()):
            raise DeployError(f"cannot listen on {listen}: the address is in use or not this machine's.", 1) from None
        raise DeployError(f"cannot open a Zenoh session ({text}).", 1) from None


def install_stop_signals() -> None:
    """SIGINT and SIGTERM end the node through Stopped, raised in the main thread."""
    def handler(signum, frame):
        raise Stopped()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)


def cpu_seconds() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


class Node:
    """One process on the team's network: its session, one queue of (key, bytes, attachment, arrival time)
    that every subscription feeds, the liveliness of the others, and its counters."""

    def __init__(self, name: str, keys: wire.Keys, run: int, listen: str | None, connect: str | None):
        import zenoh

        self.zenoh = zenoh
        self.name = name
        self.keys = keys
        self.run = run
        self.t_start = time.monotonic()
        self.session = open_session(listen, connect)
        # A queue.Queue, not a SimpleQueue: SimpleQueue.get(timeout=...) can wait for ever. When it takes its
        # lock at once but finds the queue empty, it recomputes the time left, and if the deadline passed
        # meanwhile (a timeout of microseconds, a preempted thread) that is negative, which its lock wait
        # reads as "no timeout" (CPython 3.11, Modules/_queuemodule.c). A world that waits so for a message
        # that only its own next step would bring stalls the whole team. Queue waits on a Condition, which
        # checks the time left in Python.
        self.inbox: queue.Queue = queue.Queue()
        self.alive: set[str] = set()
        self.ready: set[str] = set()
        self.gone: set[str] = set()
        self.counts = {"received": 0, "sent": 0, "refused": {"version": 0, "run": 0, "damaged": 0, "sender": 0}}
        self._subs = []
        self._pubs = {}
        self._tokens = []
        self.cpu_start = cpu_seconds()
        live = self.session.liveliness()
        with signals_to_the_main_thread():
            self._subs.append(live.declare_subscriber(keys.alive_all, self._on_alive, history=True))
            self._subs.append(live.declare_subscriber(keys.ready_all, self._on_ready, history=True))

    # Liveliness: who is on the network (alive/<node>) and who sees the whole team (ready/<node>).
    def _on_alive(self, sample):
        node = self.keys.node_of(sample.key_expr)
        if sample.kind == self.zenoh.SampleKind.PUT:
            self.alive.add(node)
            self.gone.discard(node)
        else:
            self.alive.discard(node)
            self.gone.add(node)
        self.inbox.put(("alive", node, sample.kind == self.zenoh.SampleKind.PUT, time.monotonic()))

    def _on_ready(self, sample):
        node = self.keys.node_of(sample.key_expr)
        if sample.kind == self.zenoh.SampleKind.PUT:
            self.ready.add(node)
        else:
            self.ready.discard(node)

    def declare_alive(self) -> None:
        self._tokens.append(self.session.liveliness().declare_token(self.keys.alive(self.name)))

    def declare_ready(self) -> None:
        self._tokens.append(self.session.liveliness().declare_token(self.keys.ready(self.name)))

    def subscribe(self, key: str) -> None:
        q = self.inbox

        def on_sample(sample):
            a = sample.attachment
            q.put((str(sample.key_expr), sample.payload.to_bytes(), None if a is None else a.to_bytes(),
                   time.monotonic()))

        with signals_to_the_main_thread():
            self._subs.append(self.session.declare_subscriber(key, on_sample))

    def publisher(self, key: str):
        if key not in self._pubs:
            z = self.zenoh
            self._pubs[key] = self.session.declare_publisher(key, congestion_control=z.CongestionControl.BLOCK,
                                                             express=True)
        return self._pubs[key]

    def put(self, key: str, data: bytes, attachment: bytes | None = None) -> None:
        if attachment is None:
            self.publisher(key).put(data)
        else:
            self.publisher(key).put(data, attachment=attachment)
        self.counts["sent"] += 1

    def decode(self, data: bytes):
        """wire.decode, counting what is received and what is refused; None for a refused message."""
        self.counts["received"] += 1
        try:
            return wire.decode(data, self.run)
        except WireError as e:
            self.counts["refused"][wire.refusal_reason(e)] += 1
            return None

    def refuse_sender(self) -> None:
        self.counts["refused"]["sender"] += 1

    def next(self, timeout: float | None):
        """The next inbound item, or None after timeout seconds."""
        try:
            return self.inbox.get(timeout=timeout) if timeout is None or timeout > 0 else self.inbox.get_nowait()
        except queue.Empty:
            return None

    def join(self, role: str, clock: str, timeout: float, connect: str) -> dict:
        """Ask the world to take this node into the run; the world's answer (clock, speed, ...). DeployError
        when nobody answers within timeout seconds or the world refuses."""
        payload = json.dumps({"node": self.name, "role": role, "run": self.run, "clock": clock,
                              "zid": str(self.session.zid())})
        deadline = self.t_start + timeout  # counted from before the session opened
        while True:
            for reply in self.session.get(self.keys.join, payload=payload, timeout=1.0):
                if reply.ok is None:
                    continue
                answer = json.loads(reply.ok.payload.to_bytes())
                if not answer.get("ok"):
                    raise DeployError(answer.get("reason", f"the world refused {self.name}."), 2)
                return answer
            if time.monotonic() > deadline:
                raise DeployError(f"nothing answers at {connect}: no world node of this team "
                                  f"({self.keys.prefix}) is reachable there (waited {timeout:g} s).", 1)
            time.sleep(0.1)

    def wait_team(self, team: list[str], timeout: float, stop_if_gone: str | None = "world") -> None:
        """Wait until every node of team is alive on the network (its links to this node are up), then say
        so with a ready token."""
        deadline = time.monotonic() + timeout
        team = set(team) - {self.name}
        while not team <= self.alive:
            if stop_if_gone and stop_if_gone in self.gone:
                raise DeployError("the world went away before the run started.", 1)
            if time.monotonic() > deadline:
                missing = ", ".join(sorted(team - self.alive))
                raise DeployError(f"{missing} did not come up within {timeout:g} s.", 1)
            self.next(0.05)
        self.declare_ready()

    def mark_run(self) -> None:
        """The run starts now: CPU and wall time are also counted from here (run_cpu_s, run_wall_s)."""
        self._run_mark = (cpu_seconds(), time.monotonic())

    def stats(self) -> dict:
        out = {"node": self.name, **self.counts, "cpu_s": cpu_seconds() - self.cpu_start,
               "wall_s": time.monotonic() - self.t_start}
        mark = getattr(self, "_run_mark", None)
        if mark is not None:
            out.update(run_cpu_s=cpu_seconds() - mark[0], run_wall_s=time.monotonic() - mark[1])
        return out

    def refused_sentence(self) -> str | None:
        r = self.counts["refused"]
        total = sum(r.values())
        if not total:
            return None
        parts = [f"{v} {what}" for v, what in ((r["run"], "of another run"), (r["version"], "of another wire version"),
                                               (r["damaged"], "damaged"), (r["sender"], "from a wrong sender"))
                 if v]
        return f"{self.name}: refused {total} message{'s' if total > 1 else ''} ({', '.join(parts)})."

    def send_stats(self, extra: dict | None = None) -> None:
        s = self.stats()
        if extra:
            s.update(extra)
        sender = -1 if self.name == "uav" else wire.WORLD_SENDER
        if self.name.startswith("R") and self.name[1:].isdigit():
            sender = int(self.name[1:]) - 1
        try:
            self.put(self.keys.stats(self.name), wire.encode_stats(sender, self.run, s))
        except Exception:
            pass

    def finish(self, stopped: str, counts: dict, log) -> int:
        """A brain node's end: say why it stopped (the world went away) or send its counters and stay on the
        network until the world has gone (LINGER_S at most), say what it refused, and return the exit code (0
        when the world told it to stop)."""
        if stopped == "gone":
            log(f"{self.name}: the world went away; stopping.")
        else:
            self.send_stats(counts)
            # Stay on the network until the world has gone (it goes once it has every node's counters and
            # has written the results), so that closing the session cannot cut the counters off on their way.
            deadline = time.monotonic() + LINGER_S
            while "world" not in self.gone and time.monotonic() < deadline:
                self.next(0.1)
        sentence = self.refused_sentence()
        if sentence:
            log(sentence)
        return 0 if stopped == "stop" else 1

    def close(self) -> None:
        try:
            for t in self._tokens:
                t.undeclare()
            self.session.close()
        except Exception:
            pass
