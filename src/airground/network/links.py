"""The medium: how the UAV's periodic broadcast and the UGVs' status messages travel (docs/design.md,
"Medium").

Every message may be lost (probability loss per message and link), delayed by the link's delay plus a
uniform jitter, and is dropped when the UGVs are farther apart than ugv_range when it is sent; broadcasts
sent during an outage of the UAV link are lost. Each receiver keeps the newest message of each sender
(by send time). The draws are a hash of (seed, link, message), so a run repeats bit for bit whatever the
order the links are visited in. Without loss, jitter and range limit every receiver gets the same
messages, and the engine keeps one shared copy (the ring of sent messages) instead of one per receiver;
with them, each receiver's inbox is made when it decides from the ring alone (receive_links), which then
holds every message younger than ugv_timeout (sim.build.held_steps): memory N x ring length, not N x N.
"""

import math
from collections import namedtuple

import numpy as np

from ..coordination.index import empty_grid, empty_slots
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
def _fold(z, v):
    """One step of the draws' hash: z with the value v folded in."""
    return _mix(z + np.uint64(0x9E3779B97F4A7C15) + np.uint64(v))


@kernel
def _uniform(z):
    """The hash z as a uniform value in [0, 1)."""
    return float(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@kernel
def link_hash(seed, kind, receiver, sender):
    """The draws' hash of one link before the message is folded in: the same for every message of the link,
    so that a receiver visiting many messages of one sender computes it once."""
    return _fold(_fold(_fold(np.uint64(seed), kind), receiver + 2), sender + 2)


@kernel
def draw(seed, kind, receiver, sender, message):
    """Uniform draw in [0, 1) for one message on one link: the same arguments always give the same value."""
    return _uniform(_fold(link_hash(seed, kind, receiver, sender), message))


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


@kernel(inline="always")
def publish(ring, k, t, j, x, y, phase, team):
    """Store the status message (brain.records.STATUS fields) UGV j sends at control step k, time t, in the
    ring of sent messages (Ring)."""
    slot = k % ring.t.shape[0]
    ring.pos[slot, j, 0] = x
    ring.pos[slot, j, 1] = y
    ring.phase[slot, j] = phase
    ring.team[slot, j] = team
    ring.t[slot, j] = t


@kernel(inline="always")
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
def newest_arrived(k, i, j, ring_pos, ring_t, loss_hash, delay_hash, dt, delay_steps, loss, base, jitter, reach):
    """The step at which j sent the newest of its messages in the ring (ring_pos, ring_t: Ring columns) that
    has reached receiver i by control step k, or -1. A message reaches i unless it was lost on the link or
    i and j were farther apart than reach when it was sent, at its send time + base + a jitter draw; a
    receiver always hears itself, without loss or jitter. loss_hash, delay_hash: link_hash of the link's two
    kinds of draw.

    This is the whole per-link state: keeping, step after step, the newest arrival that is newer than the one
    held gives the same message, since every message arrives within the ring's length of its sending and is
    visited at its arrival step. The ring (held_steps) also covers ugv_timeout, so that a message older than
    it, which a stateful inbox could still hold, counts neither as valid nor in the team (brain.inbox.heard),
    as none at all does then."""
    n_slots = ring_t.shape[0]
    newest = k - delay_steps
    oldest = max(k - n_slots, -1)
    if newest <= oldest:
        return -1
    slot = newest % n_slots
    now = k * dt + 1e-9
    for s in range(newest, oldest, -1):
        if ring_t[slot, j] == s * dt:  # else j sent nothing at step s
            if i == j:
                return s
            if not (loss > 0.0 and _uniform(_fold(loss_hash, s)) < loss):
                # (a range check against an unlimited range can only fail on NaN, which it lets through)
                if reach == math.inf or not (math.hypot(ring_pos[slot, i, 0] - ring_pos[slot, j, 0],
                                                        ring_pos[slot, i, 1] - ring_pos[slot, j, 1]) > reach):
                    delay = base if jitter == 0.0 else base + jitter * _uniform(_fold(delay_hash, s))
                    if not (s * dt + delay > now):
                        return s
        slot = slot - 1 if slot > 0 else n_slots - 1
    return -1


@kernel
def track_moves(k, ring_pos, moved):
    """moved[k % R]: the farthest any UGV's message of step k lies from its message of step k - 1, m (0 at
    k = 0). Their sum over the ring bounds how far a UGV has moved since any message the ring holds."""
    slot = k % moved.shape[0]
    best = 0.0
    if k > 0:
        prev = (k - 1) % ring_pos.shape[0]
        cur = k % ring_pos.shape[0]
        for j in range(ring_pos.shape[1]):
            d = math.hypot(ring_pos[cur, j, 0] - ring_pos[prev, j, 0], ring_pos[cur, j, 1] - ring_pos[prev, j, 1])
            if d > best:
                best = d
    moved[slot] = best


@kernel
def receive_links(k, i, ring_pos, ring_phase, ring_team, ring_t, moved, seed, dt, delay_steps, loss, base, jitter,
                  reach, pos, phase, team, sent):
    """Receiver i's inbox at control step k on per-link delivery (brain.inbox.Inbox columns pos, phase, team,
    sent; sent -1: nothing held): from each sender, its newest message that has reached i (newest_arrived).
    With a range limit a sender farther from i now than reach plus twice the farthest anyone moved since the
    oldest message of the ring (moved, track_moves) cannot have been in range for any of them, and is not
    visited message by message."""
    n_slots = ring_t.shape[0]
    cur = k % n_slots
    px = ring_pos[cur, i, 0]
    py = ring_pos[cur, i, 1]
    far = math.inf
    if reach < math.inf:
        far = reach + 2.0 * moved.sum()
        far += 1e-9 * (1.0 + far)
    loss_i = _fold(_fold(np.uint64(seed), _LOSS_DRAW), i + 2)
    delay_i = _fold(_fold(np.uint64(seed), _DELAY_DRAW), i + 2)
    for j in range(ring_t.shape[1]):
        sent[j] = -1.0
        if far < math.inf and math.hypot(ring_pos[cur, j, 0] - px, ring_pos[cur, j, 1] - py) > far:
            continue
        loss_hash = _fold(loss_i, j + 2) if loss > 0.0 else np.uint64(0)
        delay_hash = _fold(delay_i, j + 2) if jitter > 0.0 else np.uint64(0)
        s = newest_arrived(k, i, j, ring_pos, ring_t, loss_hash, delay_hash, dt, delay_steps, loss, base, jitter, reach)
        if s < 0 and 0.0 <= ring_t[cur, j] <= (k - n_slots) * dt + 1e-9 and math.hypot(
                ring_pos[cur, j, 0] - px, ring_pos[cur, j, 1] - py) <= reach:
            # j fell silent before the oldest message of the ring: i keeps the last message j sent (the ring
            # holds no older history to tell whether that one was lost on this link). Too old to be valid,
            # it tells where j stopped (brain.inbox.receive keeps the even slots clear of it).
            s = int(round(ring_t[cur, j] / dt))
            slot = cur
        elif s >= 0:
            slot = s % n_slots
        if s >= 0:
            pos[j, 0] = ring_pos[slot, j, 0]
            pos[j, 1] = ring_pos[slot, j, 1]
            phase[j] = ring_phase[slot, j]
            team[j] = ring_team[slot, j]
            sent[j] = ring_t[slot, j]


# The stored messages, as columns: the ring of sent status messages, slot k % R holding those of step k
# (R, N). Per-link delivery adds, per thread w, the scratch of one receiver's inbox at a time (row w of
# LinkScratch: pos (W, N, 2), phase, team, t (W, N), valid (W, N), a grid and the even slots as columns
# with a leading W; coordination.index), and moved (R,) (track_moves).
Ring = namedtuple("Ring", "pos phase team t")
LinkScratch = namedtuple("LinkScratch", "pos phase team t valid grid slots moved")


def new_ring(n_slots: int, n: int) -> Ring:
    return Ring(np.zeros((n_slots, n, 2)), np.zeros((n_slots, n), np.int64), np.zeros((n_slots, n), np.int64),
                np.full((n_slots, n), -1.0))


def new_link_scratch(workers: int, n: int, n_slots: int) -> LinkScratch:
    """Scratch for workers receivers at a time in a team of n (n = 0: none, when every link is the same)."""
    grid = [np.stack([g] * workers) for g in empty_grid(max(n, 1))]
    slots = [np.stack([s] * workers) for s in empty_slots(max(n, 1))]
    return LinkScratch(np.zeros((workers, n, 2)), np.zeros((workers, n), np.int64), np.zeros((workers, n), np.int64),
                       np.full((workers, n), -1.0), np.zeros((workers, n), dtype=np.bool_), tuple(grid), tuple(slots),
                       np.zeros(max(n_slots, 1)))
