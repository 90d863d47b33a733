"""The medium: how the UAV's periodic broadcast and the UGVs' status messages travel (docs/design.md,
"Medium").

Every message may be lost (probability loss per message and link), delayed by the link's delay plus a
uniform jitter, and is dropped when the UGVs are farther apart than ugv_range when it is sent; broadcasts
sent during an outage of the UAV link are lost. Each receiver keeps the newest message of each sender
(by send time). The draws are a hash of (seed, link, message), so a run repeats bit for bit whatever the
order the links are visited in. Without loss, jitter and range limit every receiver gets the same
messages, and the engine keeps one shared copy (the ring of sent messages) instead of one per receiver.
"""

import math
from collections import namedtuple

import numpy as np

from ..jit import kernel

LINK_PARAMS = np.dtype([
    ("dt", "f8"),               # control step, s: UGV messages are sent every step
    ("uav_delay", "f8"),        # UAV -> UGV delay, s
    ("ugv_delay", "f8"),        # UGV -> UGV delay, s
    ("ugv_delay_steps", "i8"),  # the same in control steps (the first step at or after send + delay)
    ("loss", "f8"),             # probability that one message on one link is lost
    ("jitter", "f8"),           # every message is delayed by its link's delay plus a draw in [0, jitter), s
    ("ugv_range", "f8"),        # UGVs hear only UGVs within this distance when it is sent, m (inf: any)
])
UAV_SENDER = -1  # sender number of the UAV in the draws (UGVs are 0..N-1)
_LOSS_DRAW, _DELAY_DRAW = 1, 2


@kernel
def _mix(z):
    """splitmix64 finaliser: a well-mixed 64-bit value of z."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@kernel
def draw(seed, kind, receiver, sender, message):
    """Uniform draw in [0, 1) for one message on one link: the same arguments always give the same value."""
    z = np.uint64(seed)
    for v in (kind, receiver + 2, sender + 2, message):
        z = _mix(z + np.uint64(0x9E3779B97F4A7C15) + np.uint64(v))
    return float(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@kernel
def link_delay(seed, receiver, sender, message, base, jitter):
    """Delivery delay of one message, s: the link's delay plus a uniform jitter in [0, jitter)."""
    if jitter == 0.0:
        return base
    return base + jitter * draw(seed, _DELAY_DRAW, receiver, sender, message)


@kernel
def lost(seed, receiver, sender, message, loss):
    """Whether one message on one link is lost."""
    return loss > 0.0 and draw(seed, _LOSS_DRAW, receiver, sender, message) < loss


@kernel
def in_outage(t, outages):
    """Whether time t falls in one of the UAV link's outages (K, 2) = [t0, t1)."""
    for k in range(outages.shape[0]):
        if outages[k, 0] <= t < outages[k, 1]:
            return True
    return False


@kernel
def newest_broadcasts(bcast, n_sent, t, last, got, seed, outages, c):
    """For every UGV i: got[i] = the newest broadcast (index into bcast, brain.records.BROADCAST records;
    c: LINK_PARAMS) that has reached it by time t and is
    newer than last[i], its newest so far, or -1. A broadcast reaches UGV i unless it was sent during an
    outage or lost on the link, send time + delay + jitter after it was sent. Without loss and jitter every
    UGV gets the same broadcasts, so the first one's answer is everybody's."""
    same = c.loss == 0.0 and c.jitter == 0.0
    for i in range(got.shape[0]):
        if same and i > 0:
            got[i] = got[0] if got[0] > last[i] else -1
            continue
        got[i] = -1
        for b in range(n_sent - 1, int(last[i]), -1):
            ts = bcast[b].t
            if in_outage(ts, outages) or lost(seed, i, UAV_SENDER, b, c.loss):
                continue
            if ts + link_delay(seed, i, UAV_SENDER, b, c.uav_delay, c.jitter) <= t + 1e-9:
                got[i] = b
                break


@kernel
def publish(ring, k, t, j, x, y, phase, team):
    """Store the status message (brain.records.STATUS fields) UGV j sends at control step k, time t, in the
    ring of sent messages (Ring)."""
    slot = k % ring.t.shape[0]
    ring.pos[slot, j, 0] = x
    ring.pos[slot, j, 1] = y
    ring.phase[slot, j] = phase
    ring.team[slot, j] = team
    ring.t[slot, j] = t


@kernel
def keep_silent(ring, k, j):
    """UGV j sends nothing at step k: its entry in the ring keeps its last message (none at k = 0)."""
    n_slots = ring.t.shape[0]
    slot = k % n_slots
    prev = (k - 1) % n_slots
    if k == 0:
        ring.t[slot, j] = -1.0
    else:
        ring.pos[slot, j] = ring.pos[prev, j]
        ring.phase[slot, j] = ring.phase[prev, j]
        ring.team[slot, j] = ring.team[prev, j]
        ring.t[slot, j] = ring.t[prev, j]


@kernel
def received_slot(k, delay_steps, n_slots):
    """Slot of the ring holding the messages delivered at step k on fault-free links (sent delay_steps
    before), or -1 before any arrives."""
    if k < delay_steps:
        return -1
    return (k - delay_steps) % n_slots


@kernel
def deliver(k, ring, inboxes, seed, c):
    """Per-link delivery at control step k: each receiver's inbox (Inboxes, N x N) takes, from each sender,
    the newest message of the ring that has arrived (sent at most ring length - 1 steps before) and is
    newer than the one it holds. A receiver always hears itself, without loss or jitter. c: LINK_PARAMS."""
    hist = ring.pos
    n = hist.shape[1]
    n_slots = hist.shape[0]
    hist_t = ring.t
    dt = c.dt
    base = c.ugv_delay
    jitter = c.jitter
    reach = c.ugv_range
    inbox_step = inboxes.step
    newest_sent = k - c.ugv_delay_steps
    for i in range(n):
        for j in range(n):
            self_link = i == j
            for s in range(newest_sent, max(int(inbox_step[i, j]), k - n_slots, -1), -1):
                slot = s % n_slots
                if hist_t[slot, j] != s * dt:
                    continue  # j sent nothing at step s
                if not self_link:
                    if lost(seed, i, j, s, c.loss):
                        continue
                    if math.hypot(hist[slot, i, 0] - hist[slot, j, 0], hist[slot, i, 1] - hist[slot, j, 1]) > reach:
                        continue
                    if s * dt + link_delay(seed, i, j, s, base, jitter) > k * dt + 1e-9:
                        continue
                inboxes.pos[i, j, 0] = hist[slot, j, 0]
                inboxes.pos[i, j, 1] = hist[slot, j, 1]
                inboxes.phase[i, j] = ring.phase[slot, j]
                inboxes.team[i, j] = ring.team[slot, j]
                inboxes.t[i, j] = hist_t[slot, j]
                inbox_step[i, j] = s
                break


# The stored messages, as columns: the ring of sent status messages, slot k % R holding those of step k
# (R, N); and the per-link inboxes (N, N), receiver i's row holding the newest from each sender, with the
# step it was sent at (step, -1: none yet).
Ring = namedtuple("Ring", "pos phase team t")
Inboxes = namedtuple("Inboxes", "pos phase team t step")


def new_ring(n_slots: int, n: int) -> Ring:
    return Ring(np.zeros((n_slots, n, 2)), np.zeros((n_slots, n), np.int64), np.zeros((n_slots, n), np.int64),
                np.full((n_slots, n), -1.0))


def new_inboxes(m: int) -> Inboxes:
    return Inboxes(np.zeros((m, m, 2)), np.zeros((m, m), np.int64), np.zeros((m, m), np.int64),
                   np.full((m, m), -1.0), np.full((m, m), -1, dtype=np.int64))
