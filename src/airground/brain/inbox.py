"""A UGV's inbox and its receive rules (docs/design.md, "Inbox"): what it holds of the others' status
messages, and what it makes of them. How messages travel (delay, loss, jitter, range) is the medium's
business (network/); what a robot believes is its own, and lives here.

An Inbox holds the newest status message of each sender (brain.records.STATUS fields, as columns: pos
(N, 2), phase (N,), team (N,), t (N,) the send time, -1 for none) and the receiver's scratch for indexing
them: valid (N,) bool, a neighbour grid and the even slots (coordination.index). Row j is UGV j; the
receiver's own row is its own last message. rows lists the rows that may hold a message (every row, or,
where the medium limits the range, those of the senders that can have been in range: the receive rules
then cost what the receiver hears, not the team's size); every other row holds none (t -1, valid False,
and -1 as its rank in the slots), and the slots' order starts with the listed rows, in any order.
"""

from collections import namedtuple

import numpy as np

from ..coordination.index import build_grid, build_slots, empty_grid, empty_slots, keep_clear, row_of
from ..jit import kernel
from ..strategies import EVEN, PAPER
from .records import PARK

Inbox = namedtuple("Inbox", "pos phase team t valid grid slots rows")


def new_inbox(n: int) -> Inbox:
    """An empty inbox for a team of n UGVs (nobody heard yet)."""
    return Inbox(np.zeros((n, 2)), np.zeros(n, np.int64), np.zeros(n, np.int64), np.full(n, -1.0),
                 np.zeros(n, dtype=np.bool_), empty_grid(n), empty_slots(n), np.arange(n, dtype=np.int64))


@kernel(uncounted=True)
def heard(sent_t, t, valid, timeout, rows):
    """valid[j] for the rows listed (Inbox.rows): a message from j is held and j was heard within the timeout
    (s). Returns how many UGVs this receiver still counts in the team: all but those silent for longer than
    the timeout (silence means gone; every UGV counts as heard at t = 0, when the team sets off, so a row
    not listed, which holds nothing, counts until the timeout)."""
    team = 0
    for q in range(rows.shape[0]):
        j = row_of(rows, q, sent_t.shape[0])
        valid[j] = sent_t[j] >= 0.0 and t - sent_t[j] <= timeout + 1e-9
        if t - max(sent_t[j], 0.0) <= timeout + 1e-9:
            team += 1
    if t <= timeout + 1e-9:
        team += sent_t.shape[0] - rows.shape[0]
    return team


@kernel
def parked_in_team(phase, team, my_team):
    """Whether a message says PARK or later with the receiver's team count: a UGV that counts another team
    is still to notice a change (or this one is), and is not parked with it."""
    return phase >= PARK and team == my_team


@kernel(uncounted=True)
def count_parked(inbox, my_team):
    """How many valid messages of the inbox say parked with this team count (parked_in_team)."""
    n = 0
    for q in range(inbox.rows.shape[0]):
        j = row_of(inbox.rows, q, inbox.t.shape[0])
        if inbox.valid[j] and parked_in_team(inbox.phase[j], inbox.team[j], my_team):
            n += 1
    return n


@kernel
def failed_clearance(c):
    """How far the even slots keep from a UGV that fell silent (index.keep_clear), m: the safety brake's
    distance and the collision prediction region at rest, so that the robot of a slot beside it neither
    brakes nor turns away."""
    return c.safe_distance + c.region_base


@kernel(uncounted=True)
def receive(t, tx, ty, has_target, inbox, c):
    """The receive rules at time t: which senders are valid, how many UGVs the team counts, the indexes the
    spacing law queries (a grid of the received positions for the paper's law when c.grid_cell > 0; the
    even slots around the known target (tx, ty), once it has one, turned clear of any UGV that fell silent)
    and how many are parked with the team.
    Returns (team, parked). c: brain.records.UGV_PARAMS."""
    team = heard(inbox.t, t, inbox.valid, c.ugv_timeout, inbox.rows)
    if c.grid_cell > 0.0 and c.spacing == PAPER:
        g = inbox.grid
        build_grid(inbox.pos, inbox.valid, c.grid_cell, g[0], g[1], g[2], g[3])
    if c.spacing == EVEN and has_target:
        build_slots(tx, ty, inbox.pos, inbox.valid, inbox.rows, inbox.slots)
        keep_clear(inbox.slots, inbox.pos, inbox.t, inbox.valid, inbox.rows, c.d_targ, failed_clearance(c))
    return team, count_parked(inbox, team)
