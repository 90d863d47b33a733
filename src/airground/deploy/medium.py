"""The scenario's medium at one receiver: which of the messages that came in over the real network it
takes, from their send times and the scenario's seeded draws (network.links), exactly as the in-process
engine delivers them (docs/design.md, "Communication").

A UGV keeps every status message it received (and its own) for the few steps the longest delay spans, and
every broadcast newer than the one it holds. At control step k it takes, from each sender, the newest status
that the link did not lose, that was sent within range and whose delay has passed, and the newest broadcast
that passed the same rules; a message that has not come in yet is not taken, so the real network's delay adds
to the scenario's.
"""

import math

import numpy as np

from ..brain.records import BROADCAST
from ..network.links import UAV_SENDER, in_outage, link_delay, lost


class Receiver:
    """What UGV i holds of the others' messages, and the rules it takes them by (cl: network.links.LINK_PARAMS;
    n_slots: sim.build.ring_steps, how many steps of messages the medium keeps)."""

    def __init__(self, i: int, n: int, cl, seed: int, n_slots: int, outages: np.ndarray, period: float):
        self.i, self.n = i, n
        self.cl = cl
        self.seed = int(seed)
        self.n_slots = n_slots
        self.outages = np.asarray(outages, dtype=np.float64).reshape(-1, 2)
        self.period = period
        self.dt = float(cl["dt"])
        self.delay_steps = int(cl["ugv_delay_steps"])
        self.sent = [{} for _ in range(n)]  # per sender: step -> (t, x, y, phase, team)
        self.held = np.full(n, -1, dtype=np.int64)  # per sender: the step of the status it holds
        self.bcast: dict[int, np.void] = {}  # number -> BROADCAST record, newer than the one held
        self.heard = -1  # number of the broadcast it holds
        self._last_prune = 0

    def step_of(self, t: float) -> int:
        return int(round(t / self.dt))

    def add_status(self, j: int, rec) -> int:
        s = self.step_of(float(rec["t"]))
        self.sent[j][s] = (rec["t"], rec["x"], rec["y"], rec["phase"], rec["team"])
        return s

    def has_status(self, j: int, s: int) -> bool:
        return s in self.sent[j]

    def add_broadcast(self, number: int, rec) -> None:
        if number > self.heard:
            self.bcast[number] = rec

    def has_broadcasts(self, upto: int) -> bool:
        """Whether every broadcast numbered below upto that could still be taken has come in."""
        return all(b in self.bcast for b in range(self.heard + 1, upto))

    def _said_at(self, j: int, s: int):
        """j's message of step s, or its last before (a silent sender's last), or None."""
        msgs = self.sent[j]
        if s in msgs:
            return msgs[s]
        before = [x for x in msgs if x < s]
        return msgs[max(before)] if before else None

    def fill(self, inbox, k: int) -> None:
        """Receiver i's inbox at control step k: from each sender the newest status that has reached it."""
        cl, i = self.cl, self.i
        newest = k - self.delay_steps
        for j in range(self.n):
            msgs = self.sent[j]
            if not msgs:
                continue
            for s in range(newest, max(int(self.held[j]), k - self.n_slots, -1), -1):
                m = msgs.get(s)
                if m is None:
                    continue
                t_sent, x, y, phase, team = m
                if j != i:
                    if lost(self.seed, i, j, s, cl["loss"]):
                        continue
                    mine = self._said_at(i, s)
                    if mine is not None and math.hypot(mine[1] - x, mine[2] - y) > cl["ugv_range"]:
                        continue
                    if s * self.dt + link_delay(self.seed, i, j, s, cl["ugv_delay"], cl["jitter"]) > k * self.dt + 1e-9:
                        continue
                inbox.pos[j, 0] = x
                inbox.pos[j, 1] = y
                inbox.phase[j] = phase
                inbox.team[j] = team
                inbox.t[j] = t_sent
                self.held[j] = s
                break
        if k - self._last_prune >= 100:
            self._prune(k)

    def _prune(self, k: int) -> None:
        """Forget the status messages no step will take again (its own newest one stays, for the range)."""
        self._last_prune = k
        oldest = k - self.n_slots
        for j, msgs in enumerate(self.sent):
            old = [s for s in msgs if s <= oldest]
            if j == self.i and old:
                old.remove(max(old))
            for s in old:
                del msgs[s]

    def broadcast_arrived(self, t: float, upto: int | None = None) -> np.ndarray:
        """The newest broadcast (numbered below upto, if given) that has reached the receiver by t and is newer
        than the one it holds, as an array of 0 or 1 BROADCAST records; it then holds it."""
        cl = self.cl
        numbers = sorted((b for b in self.bcast if upto is None or b < upto), reverse=True)
        for b in numbers:
            ts = float(self.bcast[b]["t"])
            if in_outage(ts, self.outages) or lost(self.seed, self.i, UAV_SENDER, b, cl["loss"]):
                continue
            if ts + link_delay(self.seed, self.i, UAV_SENDER, b, cl["uav_delay"], cl["jitter"]) <= t + 1e-9:
                rec = self.bcast[b]
                self.heard = b
                for old in [x for x in self.bcast if x <= b]:
                    del self.bcast[old]
                return np.array([rec], dtype=BROADCAST)
        return np.zeros(0, BROADCAST)

    def broadcast_number(self, rec, attachment: bytes | None) -> int:
        """A broadcast's number: the UAV's count, sent along as an 8-byte attachment; without one (another
        driver), the period it falls in."""
        if attachment is not None and len(attachment) == 8:
            return int.from_bytes(attachment, "little")
        return int(math.floor(float(rec["t"]) / self.period + 1e-9))
