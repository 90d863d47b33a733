"""The medium: how the UAV's periodic broadcast and the UGVs' status messages travel (docs/design.md,
"Communication").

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

from ..coordination.index import build_grid, cell_members, cells_around, empty_grid, empty_slots, farther, merge_sort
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
        ring.pos[slot, j, 0] = ring.pos[prev, j, 0]  # (element by element, as airground.jit asks)
        ring.pos[slot, j, 1] = ring.pos[prev, j, 1]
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


@kernel(inline="always")
def _apart(dx, dy):
    """The distance of (dx, dy) for the bounds of _last_in_reach, whose margin covers its rounding: the square
    root of the sum of squares, faster than math.hypot (which the tests of range use, where the last bit can
    matter) and within a unit in the last place of it."""
    return math.sqrt(dx * dx + dy * dy)


@kernel(uncounted=True)
def _last_in_reach(apart, lo, hi, travel, i, j, reach):
    """The newest step s in (lo, hi) at which i and j may have been within reach, or lo: their distance then
    is at least apart + travel[i, s] + travel[j, s] (track_moves), which only shrinks the older s is, so the
    steps where it exceeds reach are the newest ones, found by bisection. NaN counts as within reach."""
    n_slots = travel.shape[1]
    if not apart + travel[i, (hi - 1) % n_slots] + travel[j, (hi - 1) % n_slots] > reach:
        return hi - 1
    hi -= 1  # apart at hi exceeds reach; lo is past the ring, or apart there does not
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if apart + travel[i, mid % n_slots] + travel[j, mid % n_slots] > reach:
            hi = mid
        else:
            lo = mid
    return lo


@kernel(uncounted=True)
def _newest_heard(k, i, j, ring_t, loss_hash, delay_hash, dt, delay_steps, loss, base, jitter):
    """newest_arrived (below) where every message is in range: no range limit, or i == j (a range check can
    only fail on NaN, which it lets through). Called on its own for every link without a range limit, so
    that the call carries no history it does not read."""
    n_slots = ring_t.shape[0]
    newest = k - delay_steps
    oldest = max(k - n_slots, -1)
    now = k * dt + 1e-9
    slot = newest % n_slots
    for s in range(newest, oldest, -1):
        if ring_t[slot, j] == s * dt:  # else j sent nothing at step s
            if i == j:
                return s
            # Whether it has arrived first: in the jitter's window most have not, and their loss is not drawn.
            delay = base if jitter == 0.0 else base + jitter * _uniform(_fold(delay_hash, s))
            if not (s * dt + delay > now) and not (loss > 0.0 and _uniform(_fold(loss_hash, s)) < loss):
                return s
        slot = slot - 1 if slot > 0 else n_slots - 1
    return -1


@kernel(uncounted=True)
def newest_arrived(k, i, j, ring_t, hist, loss_hash, delay_hash, dt, delay_steps, loss, base, jitter, reach):
    """The step at which j sent the newest of its messages in the ring (ring_t: Ring.t; hist: the ring by
    sender, track_moves, which a range limit reads) that has reached receiver i by control step k, or -1. A
    message reaches i unless it was lost on the link or i and j were farther apart than reach when it was
    sent, at its send time + base + a jitter draw; a receiver always hears itself, without loss or jitter.
    loss_hash, delay_hash: link_hash of the link's two kinds of draw.

    With a range limit the messages sent while i and j were surely too far apart are not looked at: from a
    step at which they were apart by d, the older steps where d less how far each has moved in between
    (travel, track_moves) still exceeds reach (_last_in_reach). Pairs out of range, now or for a while,
    cost a few looks instead of one per message.

    This is the whole per-link state: keeping, step after step, the newest arrival that is newer than the one
    held gives the same message, since every message arrives within the ring's length of its sending and is
    visited at its arrival step. The ring (held_steps) also covers ugv_timeout, so that a message older than
    it, which a stateful inbox could still hold, counts neither as valid nor in the team (brain.inbox.heard),
    as none at all does then."""
    if reach == math.inf or i == j:
        return _newest_heard(k, i, j, ring_t, loss_hash, delay_hash, dt, delay_steps, loss, base, jitter)
    n_slots = ring_t.shape[0]
    newest = k - delay_steps
    oldest = max(k - n_slots, -1)
    if newest <= oldest:
        return -1
    now = k * dt + 1e-9
    hpos, ht, travel = hist
    margin = 1e-9 * (1.0 + reach)  # for the rounding of the distances and the travel
    cur = k % n_slots
    d = _apart(hpos[i, cur, 0] - hpos[j, cur, 0], hpos[i, cur, 1] - hpos[j, cur, 1])
    s = _last_in_reach(d - travel[i, cur] - travel[j, cur] - margin, oldest, newest + 1, travel, i, j, reach)
    while s > oldest:
        slot = s % n_slots
        if ht[j, slot] == s * dt:  # else j sent nothing at step s
            dx = hpos[i, slot, 0] - hpos[j, slot, 0]
            dy = hpos[i, slot, 1] - hpos[j, slot, 1]
            if farther(dx, dy, reach):
                apart = _apart(dx, dy) - travel[i, slot] - travel[j, slot] - margin
                s = _last_in_reach(apart, oldest, s, travel, i, j, reach)
                continue
            delay = base if jitter == 0.0 else base + jitter * _uniform(_fold(delay_hash, s))
            if not (s * dt + delay > now) and not (loss > 0.0 and _uniform(_fold(loss_hash, s)) < loss):
                return s
        s -= 1
    return -1


@kernel
def track_moves(k, ring_pos, ring_t, moved, hist):
    """moved[k % R]: the farthest any UGV's message of step k lies from its message of step k - 1, m (0 at
    k = 0). Their sum over the ring bounds how far a UGV has moved since any message the ring holds.
    hist = (pos (N, R, 2), t (N, R), travel (N, R)): the ring by sender, so that one link's messages lie
    together (pos, t: Ring columns transposed), and how far UGV j's messages have moved in all to step k,
    travel[j, k % R], m: the difference of two steps is how far it moved between them."""
    hpos, ht, travel = hist
    slot = k % moved.shape[0]
    prev = (k - 1) % ring_pos.shape[0]
    best = 0.0
    for j in range(ring_pos.shape[1]):
        hpos[j, slot, 0] = ring_pos[slot, j, 0]
        hpos[j, slot, 1] = ring_pos[slot, j, 1]
        ht[j, slot] = ring_t[slot, j]
        d = 0.0
        if k > 0:
            d = math.hypot(ring_pos[slot, j, 0] - ring_pos[prev, j, 0], ring_pos[slot, j, 1] - ring_pos[prev, j, 1])
            if d > best:
                best = d
        travel[j, slot] = travel[j, prev] + d if k > 0 else 0.0
    moved[slot] = best


@kernel
def reach_now(reach, moved):
    """How far from a receiver now a sender can be whose messages in the ring may have reached it, m: reach
    plus twice the farthest anyone moved since the oldest message of the ring (moved, track_moves); inf for
    an unlimited range."""
    if reach == math.inf:
        return math.inf
    far = reach + 2.0 * moved.sum()
    return far + 1e-9 * (1.0 + far)


@kernel
def senders_grid(k, ring_pos, moved, reach, everyone, grid):
    """The grid (coordination.index) of the positions in the messages of step k (ring_pos: Ring.pos), with
    cells of reach_now: the senders that may have reached a receiver are in the cells around its own."""
    build_grid(ring_pos[k % ring_pos.shape[0]], everyone, reach_now(reach, moved), grid[0], grid[1], grid[2],
               grid[3])


@kernel(uncounted=True)
def receive_links(k, i, ring_pos, ring_phase, ring_team, ring_t, moved, hist, seed, dt, delay_steps, loss, base,
                  jitter, reach, grid, sparse, pos, phase, team, sent, rows):
    """Receiver i's inbox at control step k on per-link delivery (brain.inbox.Inbox columns pos, phase, team,
    sent; sent -1: nothing held): from each sender, its newest message that has reached i (newest_arrived).
    Returns m, the number of rows it wrote, listed in ascending order in rows[:m] (Inbox.rows).

    With a range limit a sender farther from i now than reach_now cannot have been in range for any of its
    messages in the ring: it holds nothing. Without sparse, every row is written and listed. With sparse,
    the senders are found through grid (senders_grid of this step), only the rows of senders near enough are
    written and listed, and the others are left as they were: the caller keeps them holding nothing. Both
    give the same inbox."""
    n = ring_t.shape[1]
    cur = k % ring_t.shape[0]
    px = ring_pos[cur, i, 0]
    py = ring_pos[cur, i, 1]
    far = reach_now(reach, moved)
    loss_i = _fold(_fold(np.uint64(seed), _LOSS_DRAW), i + 2)
    delay_i = _fold(_fold(np.uint64(seed), _DELAY_DRAW), i + 2)
    n_slots = ring_t.shape[0]
    keys, order, meta, table = grid
    full = not sparse or not far < math.inf or meta[2] != far
    m = n
    if not full:
        m = 0
        lo_x, hi_x, lo_y, hi_y = cells_around(px, py, far, meta)
        for ix in range(lo_x, hi_x + 1):
            for iy in range(lo_y, hi_y + 1):
                lo, hi = cell_members(table, ix, iy, meta, n)
                for q in range(lo, hi):
                    j = order[q]
                    dx = ring_pos[cur, j, 0] - px
                    dy = ring_pos[cur, j, 1] - py
                    # (a NaN distance is not farther: such a sender is visited, as in the scan)
                    if not farther(dx, dy, far):
                        rows[m] = j
                        m += 1
        for q in range(int(meta[4]), n):  # the senders the grid does not hold: not at a finite position
            rows[m] = order[q]
            m += 1
        sort_ints(rows[:m])
    for q in range(m):
        j = q
        if full:
            rows[q] = q
        else:
            j = rows[q]
        sent[j] = -1.0
        if full and far < math.inf and math.hypot(ring_pos[cur, j, 0] - px, ring_pos[cur, j, 1] - py) > far:
            continue
        loss_hash = _fold(loss_i, j + 2) if loss > 0.0 else np.uint64(0)
        delay_hash = _fold(delay_i, j + 2) if jitter > 0.0 else np.uint64(0)
        if reach == math.inf:
            s = _newest_heard(k, i, j, ring_t, loss_hash, delay_hash, dt, delay_steps, loss, base, jitter)
        else:
            s = newest_arrived(k, i, j, ring_t, hist, loss_hash, delay_hash, dt, delay_steps, loss, base, jitter,
                               reach)
        slot = cur
        if s < 0 and 0.0 <= ring_t[cur, j] <= (k - n_slots) * dt + 1e-9 and math.hypot(
                ring_pos[cur, j, 0] - px, ring_pos[cur, j, 1] - py) <= reach:
            # j fell silent before the oldest message of the ring: i keeps the last message j sent (the ring
            # holds no older history to tell whether that one was lost on this link). Too old to be valid,
            # it tells where j stopped (brain.inbox.receive keeps the even slots clear of it).
            s = int(round(ring_t[cur, j] / dt))
        elif s >= 0:
            slot = s % n_slots
        if s >= 0:
            pos[j, 0] = ring_pos[slot, j, 0]
            pos[j, 1] = ring_pos[slot, j, 1]
            phase[j] = ring_phase[slot, j]
            team[j] = ring_team[slot, j]
            sent[j] = ring_t[slot, j]
    return m


@kernel
def sort_ints(a):
    """Sort a short array of distinct integers in place (insertion sort; a merge sort beyond 32)."""
    if a.shape[0] > 32:
        merge_sort(a, a, False)
        return
    for k in range(1, a.shape[0]):
        v = a[k]
        m = k - 1
        while m >= 0 and a[m] > v:
            a[m + 1] = a[m]
            m -= 1
        a[m + 1] = v


# The stored messages, as columns: the ring of sent status messages, slot k % R holding those of step k
# (R, N). Per-link delivery adds, per thread w, the scratch of one receiver's inbox at a time (row w of
# LinkScratch: pos (W, N, 2), phase, team, t (W, N), valid (W, N), a grid and the even slots as columns
# with a leading W; coordination.index; the rows it lists, rows (W, N)), moved (R,) and the ring by sender,
# hist (track_moves), and with a range limit the senders' grid of each step (senders_grid) and its mask of
# every row (N,).
Ring = namedtuple("Ring", "pos phase team t")
LinkScratch = namedtuple("LinkScratch", "pos phase team t valid grid slots rows moved hist senders everyone")


def new_ring(n_slots: int, n: int) -> Ring:
    return Ring(np.zeros((n_slots, n, 2)), np.zeros((n_slots, n), np.int64), np.zeros((n_slots, n), np.int64),
                np.full((n_slots, n), -1.0))


def new_link_scratch(workers: int, n: int, n_slots: int, ranged: bool = True) -> LinkScratch:
    """Scratch for workers receivers at a time in a team of n (n = 0: none, when every link is the same).
    Without ranged (no range limit) the ring by sender, hist, holds no UGV: only a range limit reads it, and
    the engine then does not call track_moves."""
    h = n if ranged else 0
    grid = [np.stack([g] * workers) for g in empty_grid(max(n, 1))]
    slots = [np.stack([s] * workers) for s in empty_slots(max(n, 1))]
    return LinkScratch(np.zeros((workers, n, 2)), np.zeros((workers, n), np.int64), np.zeros((workers, n), np.int64),
                       np.full((workers, n), -1.0), np.zeros((workers, n), dtype=np.bool_), tuple(grid), tuple(slots),
                       np.zeros((workers, n), dtype=np.int64), np.zeros(max(n_slots, 1)),
                       (np.zeros((h, max(n_slots, 1), 2)), np.full((h, max(n_slots, 1)), -1.0),
                        np.zeros((h, max(n_slots, 1)))),
                       empty_grid(max(n, 1)),
                       np.ones(max(n, 1), dtype=np.bool_))
