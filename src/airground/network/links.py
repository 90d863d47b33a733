"""The simulated network (SPEC 2 and our faults): the UAV's periodic broadcast and UGV-to-UGV messages.

Every message may be lost (probability loss per message and link), delayed by the link's delay plus a
uniform jitter, and is dropped when the UGVs are farther apart than ugv_range when it is sent; broadcasts
sent during an outage of the UAV link are lost. Each receiver keeps the newest message of each sender
(by send time). The draws are a hash of (seed, link, message), so a run repeats bit for bit whatever the
order the links are visited in. Without loss, jitter and range limit every receiver gets the same
messages, and the engine keeps one shared copy (the ring of sent messages) instead of one per receiver.
"""

import math

import numpy as np

from ..jit import kernel
from ..sim.layout import JITTER, LOSS, UAV_DELAY, UGV_DELAY, UGV_DELAY_STEPS, UGV_DT, UGV_RANGE, UGV_TIMEOUT

# Columns of the UAV broadcast log: send time, virtual leader x, y, park flag, UAV reference velocity x, y.
B_T, B_X, B_Y, B_FLAG, B_VX, B_VY = range(6)
N_BCAST_COLUMNS = 6
# What a UGV message says besides the position: the sender's phase and how many UGVs it counts in the team.
M_PHASE, M_TEAM = range(2)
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
    """For every UGV i: got[i] = the newest broadcast (index into bcast) that has reached it by time t and is
    newer than last[i], its newest so far, or -1. A broadcast reaches UGV i unless it was sent during an
    outage or lost on the link, send time + delay + jitter after it was sent. Without loss and jitter every
    UGV gets the same broadcasts, so the first one's answer is everybody's."""
    same = c[LOSS] == 0.0 and c[JITTER] == 0.0
    for i in range(got.shape[0]):
        if same and i > 0:
            got[i] = got[0] if got[0] > last[i] else -1
            continue
        got[i] = -1
        for b in range(n_sent - 1, int(last[i]), -1):
            ts = bcast[b, B_T]
            if in_outage(ts, outages) or lost(seed, i, UAV_SENDER, b, c[LOSS]):
                continue
            if ts + link_delay(seed, i, UAV_SENDER, b, c[UAV_DELAY], c[JITTER]) <= t + 1e-9:
                got[i] = b
                break


@kernel
def publish(hist, hist_status, hist_t, k, t, positions, phases, teams, talking):
    """Store the messages the UGVs send at control step k, time t (position, [phase, team count], send time)
    in the ring of sent messages. A UGV that has stopped talking sends nothing: its entry keeps its last
    message."""
    n_slots = hist.shape[0]
    slot = k % n_slots
    prev = (k - 1) % n_slots
    for j in range(positions.shape[0]):
        if talking[j]:
            hist[slot, j, 0] = positions[j, 0]
            hist[slot, j, 1] = positions[j, 1]
            hist_status[slot, j, M_PHASE] = phases[j]
            hist_status[slot, j, M_TEAM] = teams[j]
            hist_t[slot, j] = t
        elif k == 0:
            hist_t[slot, j] = -1.0
        else:
            hist[slot, j] = hist[prev, j]
            hist_status[slot, j] = hist_status[prev, j]
            hist_t[slot, j] = hist_t[prev, j]


@kernel
def received_slot(k, delay_steps, n_slots):
    """Slot of the ring holding the messages delivered at step k on fault-free links (sent delay_steps
    before), or -1 before any arrives."""
    if k < delay_steps:
        return -1
    return (k - delay_steps) % n_slots


@kernel
def deliver(k, hist, hist_status, hist_t, inbox_pos, inbox_status, inbox_t, inbox_step, seed, c):
    """Per-link delivery at control step k: each receiver's inbox (N, N, ...) takes, from each sender, the
    newest message that has arrived (sent at most ring length - 1 steps before) and is newer than the one it
    holds. A receiver always hears itself, without loss or jitter."""
    n = hist.shape[1]
    n_slots = hist.shape[0]
    dt = c[UGV_DT]
    base = c[UGV_DELAY]
    jitter = c[JITTER]
    reach = c[UGV_RANGE]
    newest_sent = k - int(c[UGV_DELAY_STEPS])
    for i in range(n):
        for j in range(n):
            self_link = i == j
            for s in range(newest_sent, max(int(inbox_step[i, j]), k - n_slots, -1), -1):
                slot = s % n_slots
                if hist_t[slot, j] != s * dt:
                    continue  # j sent nothing at step s
                if not self_link:
                    if lost(seed, i, j, s, c[LOSS]):
                        continue
                    if math.hypot(hist[slot, i, 0] - hist[slot, j, 0], hist[slot, i, 1] - hist[slot, j, 1]) > reach:
                        continue
                    if s * dt + link_delay(seed, i, j, s, base, jitter) > k * dt + 1e-9:
                        continue
                inbox_pos[i, j, 0] = hist[slot, j, 0]
                inbox_pos[i, j, 1] = hist[slot, j, 1]
                inbox_status[i, j] = hist_status[slot, j]
                inbox_t[i, j] = hist_t[slot, j]
                inbox_step[i, j] = s
                break


@kernel
def heard(sent_t, t, valid, c):
    """valid[j]: a message from j is held and j was heard within the timeout. Returns the number of UGVs
    this receiver still counts in the team: all but those silent for longer than the timeout (every UGV
    counts as heard at t = 0, when the team sets off)."""
    timeout = c[UGV_TIMEOUT]
    team = 0
    for j in range(sent_t.shape[0]):
        valid[j] = sent_t[j] >= 0.0 and t - sent_t[j] <= timeout + 1e-9
        if t - max(sent_t[j], 0.0) <= timeout + 1e-9:
            team += 1
    return team
