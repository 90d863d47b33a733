"""The simulated network (SPEC 2): the UAV's periodic broadcast delivered after a fixed delay and held by
each receiver, and UGV-to-UGV messages sent every control step and delivered a fixed number of steps late.
"""

from ..jit import kernel

# Columns of the UAV broadcast log: send time, virtual leader x, y, park flag.
B_T, B_X, B_Y, B_FLAG = range(4)


@kernel
def deliverable(bcast, n_sent, first, t, delay):
    """Index one past the last broadcast, from index first on, that has arrived by time t
    (send time + delay <= t). Broadcasts are in send order."""
    k = first
    while k < n_sent and bcast[k, B_T] + delay <= t + 1e-9:
        k += 1
    return k


@kernel
def publish(hist, hist_phase, k, positions, phases):
    """Store the messages the UGVs send at control step k (their positions and phases)."""
    slot = k % hist.shape[0]
    hist[slot] = positions
    hist_phase[slot] = phases


@kernel
def received_slot(k, delay_steps, n_slots):
    """Slot of the messages delivered at step k (sent at step k - delay_steps), or -1 before any arrives."""
    if k < delay_steps:
        return -1
    return (k - delay_steps) % n_slots
