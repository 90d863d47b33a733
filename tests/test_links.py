"""Faulty links: delivery delays, jitter, loss, range, outages of the UAV link; seeded and repeatable."""

import math

import numpy as np
import pytest

from airground import load_scenario, simulate
from airground.brain.records import new_record
from airground.metrics import summary, tracking
from airground.network.links import (
    LINK_PARAMS,
    keep_silent,
    link_delay,
    lost,
    new_link_scratch,
    new_ring,
    publish,
    receive_links,
    senders_grid,
    track_moves,
)
from airground.scenario import delay_steps
from helpers import final_formation, random_scenario

DT = 0.01


def _row(j, k, moving):
    """Where UGV j is at step k: 10 m apart in a row, or (moving) swinging towards and away from the others."""
    if not moving:
        return j * 10.0, 0.0
    return j * 10.0 + 6.0 * math.sin(0.01 * k * (j + 1)), 2.0 * math.cos(0.013 * k * (j + 2))


def _received_run(n, steps, loss=0.0, jitter=0.0, reach=math.inf, delay=0.1, seed=0, timeout=1.0, moving=False,
                  silent=lambda j, k: False, sparse=False):
    """Drive links.receive_links for steps, UGVs sending every step (but when silent(j, k)), with the ring the
    engine keeps (it covers the timeout); return the step each receiver's newest message from each sender was
    sent at, -1 none, at every step (steps, n, n). sparse: through the senders' grid, as the engine does with
    a range limit, each receiver starting from an empty inbox; its rows listed must be ascending, and the
    others stay empty."""
    c = new_record(LINK_PARAMS, dt=DT, ugv_delay=delay, loss=loss, jitter=jitter, ugv_range=reach,
                   ugv_delay_steps=delay_steps(delay, DT))
    n_slots = max(delay_steps(delay + jitter, DT) + 1, delay_steps(timeout, DT) + 2)
    ring, lk = new_ring(n_slots, n), new_link_scratch(1, n, n_slots)
    pos, phase, team, sent = np.zeros((n, 2)), np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros(n)
    rows = np.zeros(n, np.int64)
    out = np.empty((steps, n, n), dtype=np.int64)
    listed = 0
    for k in range(steps):
        for j in range(n):
            if silent(j, k):
                keep_silent(ring, k, j)
            else:
                publish(ring, k, k * DT, j, *_row(j, k, moving), 0, n)
        track_moves(k, ring.pos, ring.t, lk.moved, lk.hist)
        if sparse:
            senders_grid(k, ring.pos, lk.moved, reach, lk.everyone, lk.senders)
        for i in range(n):
            sent[:] = -1.0
            m = receive_links(k, i, ring.pos, ring.phase, ring.team, ring.t, lk.moved, lk.hist, seed, DT,
                              c["ugv_delay_steps"], loss, delay, jitter, reach, lk.senders, sparse, pos, phase, team,
                              sent, rows)
            assert list(rows[:m]) == sorted(set(rows[:m])) and i in rows[:m]
            assert sparse or m == n
            assert np.all(sent[np.setdiff1d(np.arange(n), rows[:m])] == -1.0)
            listed += m
            out[k, i] = np.where(sent >= 0, np.round(sent / DT), -1)
    if sparse and not moving:
        assert listed < steps * n * n  # the senders far out of range were never looked at
    return out


def _stateful_run(n, steps, loss=0.0, jitter=0.0, reach=math.inf, delay=0.1, seed=0, moving=False,
                  silent=lambda j, k: False):
    """The per-link inboxes as the engine kept them before (N x N, updated step by step from a ring of the
    longest delay only): each receiver swaps the message it holds from a sender for a newer one that has
    arrived. The reference the stateless receive_links must agree with."""
    n_slots = delay_steps(delay + jitter, DT) + 1
    d = delay_steps(delay, DT)
    sent_at = {}  # (j, s) -> (x, y) for the messages sent
    held = np.full((n, n), -1, dtype=np.int64)
    out = np.empty((steps, n, n), dtype=np.int64)
    last = [None] * n
    for k in range(steps):
        for j in range(n):
            if not silent(j, k):
                sent_at[j, k] = _row(j, k, moving)
                last[j] = sent_at[j, k]
            elif last[j] is not None:
                sent_at.setdefault(("last", j, k), last[j])
        for i in range(n):
            for j in range(n):
                for s in range(k - d, max(int(held[i, j]), k - n_slots, -1), -1):
                    if (j, s) not in sent_at:
                        continue
                    if i != j:
                        if lost(seed, i, j, s, loss):
                            continue
                        pi = sent_at.get((i, s)) or sent_at.get(("last", i, s)) or (0.0, 0.0)
                        pj = sent_at[j, s]
                        if math.hypot(pi[0] - pj[0], pi[1] - pj[1]) > reach:
                            continue
                        if s * DT + link_delay(seed, i, j, s, delay, jitter) > k * DT + 1e-9:
                            continue
                    held[i, j] = s
                    break
        out[k] = held
    return out


def test_stateless_inboxes_are_the_stateful_ones_wherever_a_receiver_counts_a_sender():
    """The newest arrival, made again at every step from a ring that covers the timeout, is the message a
    receiver kept step by step, for every sender it counts (brain.inbox.heard); the others (a message older
    than the timeout, or none) count for nothing either way. Moving UGVs in and out of range, silences of
    one step and of a whole second (longer than the timeout), loss and jitter."""
    def silent(j, k):
        return (j == 1 and 150 <= k < 290) or (j == 2 and k % 7 == 0) or (j == 3 and k >= 400)

    timeout = 1.0
    for kw in (dict(loss=0.3, jitter=0.2, reach=9.0), dict(loss=0.95, jitter=0.05), dict(jitter=0.3, reach=12.0),
               dict(loss=0.5, reach=10.0, delay=0.0)):
        args = dict(kw, moving=True, silent=silent, seed=3)
        new, old = _received_run(5, 600, timeout=timeout, **args), _stateful_run(5, 600, **args)
        # Through the senders' grid (a range limit), the same inboxes.
        assert np.array_equal(_received_run(5, 600, timeout=timeout, sparse=True, **args), new), kw
        k = np.arange(600)[:, None, None]
        counted = (old >= 0) & ((k - old) * DT <= timeout + 1e-9)
        assert np.array_equal(new[counted], old[counted]), kw
        # Nothing where the stateful inbox had nothing counted, once the start (everybody counts) is over.
        late = (k * DT > timeout + 1e-9) & ~counted
        assert np.all((new[np.broadcast_to(late, new.shape)] == -1)
                      | ((k - new) * DT > timeout + 1e-9)[np.broadcast_to(late, new.shape)]), kw
        assert counted.any() and (~counted[k[:, 0, 0] * DT > timeout]).any(), kw


def test_fault_free_links_deliver_exactly_the_delay_late():
    got = _received_run(3, 50)
    for k in range(50):
        assert np.all(got[k] == (k - 10 if k >= 10 else -1))


def test_jitter_keeps_the_newest_arrival_and_never_goes_back():
    got = _received_run(4, 400, jitter=0.2)
    age = np.arange(400)[:, None, None] - got
    off = ~np.eye(4, dtype=bool)
    later = age[40:][:, off]
    assert later.min() >= 10 and later.max() <= 30  # delay .. delay + jitter
    assert np.all(np.diff(got, axis=0) >= 0)  # a receiver never swaps a newer message for an older one
    assert np.all(age[40:][:, ~off] == 10)  # itself: no jitter


def test_loss_rate_and_range():
    got = _received_run(3, 2000, loss=0.3)
    fresh = np.diff(got, axis=0)[100:][:, ~np.eye(3, dtype=bool)]
    # Each step one new message per link; with 30 % loss about 70 % of steps bring a new one.
    assert abs((fresh > 0).mean() - 0.7) < 0.03
    far = _received_run(3, 50, reach=15.0)  # UGVs 10 m apart: neighbours hear each other, the ends do not
    assert far[-1, 0, 1] >= 0 and far[-1, 0, 2] == -1 and far[-1, 2, 0] == -1 and far[-1, 1, 2] >= 0
    assert np.array_equal(_received_run(3, 50, reach=15.0, sparse=True), far)


def test_seeded_links_repeat_bit_for_bit_and_other_seeds_differ():
    sc = load_scenario("lossy-links").replace(duration=30.0)
    a, b = simulate(sc), simulate(sc)
    other = simulate(sc, seed=1)
    assert np.array_equal(a.ugv_pose, b.ugv_pose) and np.array_equal(a.ugv_phase, b.ugv_phase)
    assert not np.array_equal(a.ugv_pose, other.ugv_pose)


def test_bad_links_still_end_done_within_one_percent():
    """30 % loss, 0.2 s jitter and a 5 s UAV outage (the built-in lossy-links, with a 10 m range too, and a
    random team of 8)."""
    sc = load_scenario("lossy-links")
    nw = sc.network
    assert nw.loss == 0.3 and nw.jitter_s == 0.2 and nw.outages[0][1] - nw.outages[0][0] == 5.0
    assert nw.ugv_range == 10.0
    for s in (sc, random_scenario(8, 3).replace(**{"network.loss": 0.3, "network.jitter_s": 0.2,
                                                   "network.outages": [[5.0, 10.0]]})):
        r = simulate(s)
        m = summary(r)
        assert m["status"] == "done" and m["collisions"] == 0
        assert m["max_neighbour_error_pct"] <= 1.0 and m["max_distance_error_pct"] <= 1.0


def test_outage_holds_the_last_broadcast():
    sc = load_scenario("lossy-links").replace(**{"network.loss": 0.0, "network.jitter_s": 0.0,
                                                  "network.ugv_range": None, "network.outages": [[0.0, 4.0]],
                                                  "duration": 6.0,
                                                  "log.ugv_rate_hz": 100.0})
    r = simulate(sc)
    moving = np.any(np.abs(r.ugv_u[:, :, 0]) > 0, axis=1)
    # Nothing sent before 4 s gets through; the first broadcast after it is sent at 4 s, arriving at 4.5 s.
    assert r.ugv_t[np.argmax(moving)] == pytest.approx(4.5)


def test_during_an_outage_the_ugvs_carry_the_last_broadcast_on():
    """An escort with a 10 s outage once in formation: nothing gets through (the run differs from the one
    without), yet the UGVs keep the formation on the moving target by carrying the last virtual leader on
    with its velocity."""
    sc = load_scenario("escort").replace(duration=70.0)
    cut = simulate(sc.replace(**{"network.outages": [[45.0, 55.0]]}))
    clear = simulate(sc)
    gap = (clear.ugv_t >= 45.0) & (clear.ugv_t <= 56.0)
    assert not np.array_equal(cut.ugv_pose[gap], clear.ugv_pose[gap])
    track = tracking(cut)
    during = track[(track[:, 0] >= 45.0) & (track[:, 0] <= 56.0)]
    assert during[:, 6].max() < 0.05 and during[:, 4].max() < sc.parking.radius_tol
    assert cut.status.label == "done"


def test_a_range_limited_team_still_ends_done():
    r = simulate(load_scenario("paper-5").replace(**{"formation.spacing": "even", "network.ugv_range": 12.0,
                                                     "avoidance.method": "region-nearest"}))
    assert r.status.label == "done" and final_formation(r)[0] <= 0.1


def _faulty_swarm(n, duration, **more):
    from airground.swarm import swarm_scenario

    return swarm_scenario(n).replace(**{"network.loss": 0.1, "network.jitter_s": 0.1, "duration": duration, **more})


def test_per_link_runs_are_the_same_in_parallel_or_not_and_on_any_number_of_threads():
    """Each receiver's inbox is made on its thread's scratch from the ring and hash draws: the visiting order
    and the threads change nothing (sim.parallel on and off; 1 and 2 threads)."""
    from numba import get_num_threads, set_num_threads

    for more in ({}, {"network.ugv_range": 4.0}):
        sc = _faulty_swarm(40, 2.0, **more)
        off = simulate(sc.replace(**{"sim.parallel": "off"}))
        on = simulate(sc.replace(**{"sim.parallel": "on"}))
        threads = get_num_threads()
        try:
            set_num_threads(1)
            one = simulate(sc.replace(**{"sim.parallel": "on"}))
        finally:
            set_num_threads(threads)
        for r in (on, one):
            assert np.array_equal(r.ugv_pose, off.ugv_pose) and np.array_equal(r.ugv_phase, off.ugv_phase)
            assert np.array_equal(r.ugv_u, off.ugv_u)


@pytest.mark.slow
def test_a_large_per_link_team_is_accepted_and_runs():
    """No cap on the team size with faulty links: memory is the ring (team x timeout), not team squared."""
    from airground.sim import engine

    sc = _faulty_swarm(2500, 1.0, **{"network.ugv_range": 5.0})
    state = engine.init(sc)
    assert state.medium.ring.t.size < 2500 * 200
    engine.step(state, 3)
    assert state.status.label == "running" and state.t == pytest.approx(0.03)
    _, _, _, sent = engine.received(state, 0)
    assert (sent == -1.0).all()  # nothing has arrived yet (0.1 s delay), not even its own
    engine.step(state, 10)
    _, _, _, sent = engine.received(state, 0)
    assert sent[0] == pytest.approx(0.02) and 0 < (sent >= 0).sum() < 100  # itself, and a few in range


def test_the_memory_of_a_per_link_team_grows_with_the_timeout_not_the_team_squared():
    """Per-link delivery keeps the messages of ugv_timeout_s; a run that would not fit is refused before it
    starts (cli.estimate_run), naming that key as the largest part."""
    from airground.cli import estimate_run

    # (No message is older than the run: the ring holds the timeout or the whole run, whichever is shorter.)
    small, long = _faulty_swarm(2500, 1.0), _faulty_swarm(2500, 400.0, **{"network.ugv_timeout_s": 300.0})
    assert estimate_run(small, figures=False)["memory"] < 1e9
    parts = estimate_run(long, figures=False)["parts"]
    assert "network.ugv_timeout_s" in max(parts, key=parts.get)
