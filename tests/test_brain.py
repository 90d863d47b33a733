"""The robot brains as one seam: the UGV's phase machine transition by transition, the receive rules, the
message records and their wire form, the engine's host interface, and a second host in plain Python that
reproduces simulate() bit for bit."""

import math

import numpy as np
import pytest

from airground import ScenarioError, Status, load_scenario, simulate
from airground.brain import Sensed, hear_uav, ugv_fail, ugv_step
from airground.brain.inbox import heard, new_inbox
from airground.brain.records import (
    BROADCAST,
    COORD,
    DONE,
    FAILED,
    KIND_BROADCAST,
    KIND_STATUS,
    ORIENT,
    PARK,
    STATUS,
    UGV_MEMORY,
    UGV_PARAMS,
    WIRE_VERSION,
    WireError,
    decode,
    encode,
    new_memories,
    new_record,
)
from airground.brain.ugv import known_target
from airground.coordination.index import gather, no_grid
from airground.coordination.obstacles import no_obstacles
from airground.geometry import chord
from airground.sim import engine
from airground.sim.build import ugv_params
from airground.strategies import AVOIDANCE, FALLBACK, SPACING
from twin import run as run_twin

SC = load_scenario("paper-3").replace(**{"formation.spacing": "even"})
C = ugv_params(SC)
D = SC.formation.d_targ


def _on_circle(n, offset=0.0):
    """Poses of n UGVs on the even n-gon of radius d_targ around the origin, each facing the target."""
    a = offset + 2 * np.pi * np.arange(n) / n
    return np.column_stack([D * np.cos(a), D * np.sin(a), a + np.pi])


class Team:
    """n UGV brains and what a host hands them: every UGV hears every other's status of now."""

    def __init__(self, poses, c=C):
        self.pose = np.array(poses, dtype=float)
        self.n = len(self.pose)
        self.c = c
        self.mem = new_memories(self.pose)
        self.inbox = new_inbox(self.n)

    def tell(self, t, phases=None, teams=None, silent=()):
        """Fill the inbox with everybody's status sent at t (silent ones keep their last, or none)."""
        for j in range(self.n):
            if j in silent:
                continue
            self.inbox.pos[j] = self.pose[j, :2]
            self.inbox.phase[j] = self.mem[j]["phase"] if phases is None else phases[j]
            self.inbox.team[j] = self.n if teams is None else teams[j]
            self.inbox.t[j] = t

    def step(self, i, t, uav=()):
        everyone = np.column_stack([self.pose[:, :2], np.zeros((self.n, 2))])
        near = np.empty((self.n, 6))
        m, _ = gather(i, *self.pose[i, :2], self.c["sense_radius"], everyone, no_grid(self.n), near)
        sensed = Sensed(*self.pose[i], 0.0, 0.0, near, m, no_obstacles())
        arrived = np.array(list(uav), dtype=BROADCAST)
        return ugv_step(t, self.mem[i], arrived, self.inbox, sensed, self.c)


def _broadcast(t, park, x=0.0, y=0.0):
    return new_record(BROADCAST, t=t, x=x, y=y, park=park)


def test_a_ugv_without_a_virtual_leader_stands_still():
    team = Team(_on_circle(3) * [3, 3, 1])
    team.tell(0.0)
    assert team.step(0, 0.0) == (0.0, 0.0) and team.mem[0]["phase"] == COORD


def test_the_newest_broadcast_is_held_and_the_park_flag_latches():
    mem = new_memories(np.zeros((1, 3)))[0]
    hear_uav(1.0, mem, np.array([_broadcast(0.5, 0, 4.0, 5.0)], dtype=BROADCAST))
    assert (mem["vl_x"], mem["vl_y"], mem["vl_t"], mem["has_vl"], mem["park_flag"]) == (4.0, 5.0, 0.5, True, False)
    hear_uav(2.0, mem, np.array([_broadcast(1.5, 1, 1.0, 2.0)], dtype=BROADCAST))
    assert mem["park_flag"] and mem["park_flag_t"] == 2.0 and mem["vl_x"] == 1.0
    hear_uav(3.0, mem, np.array([_broadcast(2.5, 0, 0.0, 0.0)], dtype=BROADCAST))
    assert mem["park_flag"] and mem["park_flag_t"] == 2.0  # latched: a later broadcast without it keeps it
    hear_uav(4.0, mem, np.zeros(0, BROADCAST))
    assert mem["vl_t"] == 2.5  # nothing arrived: sample and hold


def test_the_even_law_places_the_target_where_the_broadcast_reports_it_and_the_paper_law_at_the_leader():
    """A broadcast sent while the UAV still flies: the virtual leader is the UAV's ground projection, the
    target (tx, ty) where its flight ends. The even law spaces around the target at once; the paper's law,
    the reproduction, around the leader."""
    mem = new_memories(np.zeros((1, 3)))[0]
    hear_uav(1.0, mem, np.array([new_record(BROADCAST, t=0.5, x=-9.0, y=-7.0, tx=1.5, ty=-2.0)], dtype=BROADCAST))
    assert (mem["vl_x"], mem["vl_y"], mem["target_x"], mem["target_y"]) == (-9.0, -7.0, 1.5, -2.0)
    assert known_target(mem, 1.0, C) == (1.5, -2.0)
    paper = ugv_params(SC.replace(**{"formation.spacing": "paper"}))
    assert known_target(mem, 1.0, paper) == (-9.0, -7.0)
    moving = ugv_params(load_scenario("moving-target"))
    mem["vl_vx"], mem["vl_vy"] = 0.5, 0.0
    assert known_target(mem, 3.0, moving) == (-9.0 + 0.5 * 2.5, -7.0)  # carried on with the UAV's velocity


@pytest.mark.parametrize("name", ["paper-3", "moving-target"])
def test_every_broadcast_reports_where_the_target_is_at_its_send_time(name):
    """The UAV brain's broadcast: its ground projection, and the target it found, where it is when sent (a
    fixed target where the scenario puts it; a moving one on its way-points, linear between them)."""
    from airground.brain.records import new_uav_memory
    from airground.brain.uav import uav_mission
    from airground.sim.build import flight_plan, uav_params

    sc = load_scenario(name)
    p, path, mem = uav_params(sc), flight_plan(sc), new_uav_memory()
    x = np.zeros(12)
    x[:3] = sc.uav.position
    out = np.zeros(1, BROADCAST)
    points = sc.target.path(sc.duration) if sc.target.moves else None
    for t in np.arange(0.0, 40.0, 1.0):
        assert uav_mission(t, mem[0], x, path, p, out)
        b = out[0]
        assert (b["x"], b["y"], b["t"]) == (x[0], x[1], t)
        if points is None:
            assert (b["tx"], b["ty"]) == tuple(sc.target.position)
        else:
            times = [q[0] for q in points]
            want = [np.interp(t, times, [q[1] for q in points]), np.interp(t, times, [q[2] for q in points])]
            assert [b["tx"], b["ty"]] == pytest.approx(want, abs=1e-9)


def test_silence_longer_than_the_timeout_means_gone():
    valid = np.zeros(3, dtype=np.bool_)
    sent = np.array([9.5, 8.9, -1.0])  # R2 silent for 1.1 s, R3 never heard from
    every = np.arange(3)
    assert heard(sent, 10.0, valid, 1.0, every) == 1 and list(valid) == [True, False, False]
    assert heard(np.array([-1.0, -1.0]), 0.5, np.zeros(2, dtype=np.bool_), 1.0, every[:2]) == 2  # at the start, all


def test_rows_an_inbox_does_not_list_hold_nothing_and_count_as_such():
    """An inbox that lists only some rows (where the medium limits the range) counts the others as holding
    nothing: in the team until the timeout, then gone; never valid, parked or in the slots."""
    sent = np.array([9.5, -1.0, 9.8, -1.0, -1.0])
    for t, want in ((0.5, 5), (10.0, 2)):
        full, part = np.zeros(5, dtype=np.bool_), np.zeros(5, dtype=np.bool_)
        t0 = sent.copy() if t > 1 else np.array([0.2, -1.0, 0.4, -1.0, -1.0])
        assert heard(t0, t, full, 1.0, np.arange(5)) == heard(t0, t, part, 1.0, np.array([0, 2])) == want
        assert list(full) == list(part)


def test_even_law_parks_only_facing_the_target():
    team = Team(_on_circle(3, offset=0.1))
    team.pose[0, 2] += 0.5  # on its slot, the flag received, but facing 0.5 rad away: it docks on
    team.tell(10.0)
    team.step(0, 10.0, [_broadcast(9.5, 1)])
    assert team.mem[0]["phase"] == COORD


def test_within_the_spacing_test_a_docking_ugv_turns_in_place_to_face_the_target():
    """Half the spacing test along the circle from its slot, facing 0.3 rad away: it passes the test where it
    stands, so it turns in place (brain.ugv.TURN_IN_PLACE) and parks facing the target within a second
    (0.73 s). The polar law, which it followed down to a quarter of the test, first turned it further away,
    to 1.9 rad, and parked it after 3.8 s."""
    from airground.ugv.kinematics import unicycle_step

    team = Team(_on_circle(3, offset=0.1))
    test = C["gap_tol"] * 2 * np.pi * D / 3  # the spacing test's distance, m
    a = 0.1 + 0.5 * test / D
    team.pose[0] = [D * np.cos(a), D * np.sin(a), a + np.pi + 0.3]
    start = team.pose[0].copy()
    off = []
    for k in range(300):
        t = 10.0 + k * C["dt"]
        team.tell(t)
        u1, u2 = team.step(0, t, [_broadcast(t - 0.5, 1)] if k == 0 else [])
        if team.mem[0]["phase"] != COORD:
            break
        team.pose[0] = unicycle_step(*team.pose[0], u1, u2, C["dt"])
        off.append(math.remainder(team.pose[0, 2] - (a + np.pi), 2 * np.pi))
    assert team.mem[0]["phase"] == PARK and k * C["dt"] < 1.0, (k, team.mem[0]["phase"])
    assert all(0.0 <= x <= 0.3 for x in off)  # it turned straight back, no swing
    assert np.hypot(*(team.pose[0, :2] - start[:2])) < 0.5 * test


def _drive_from_behind(spacing, steps):
    """UGV 0 of three, 3 d_targ out and facing straight away from the target, after the first broadcast;
    its path (steps + 1, 3) under the given spacing law (the others stand on the circle)."""
    from airground.ugv.kinematics import unicycle_step

    c = ugv_params(SC.replace(**{"formation.spacing": spacing}))
    poses = _on_circle(3)
    poses[0] = [3 * D, 0.0, 0.0]
    team = Team(poses, c)
    path = [team.pose[0].copy()]
    for k in range(steps):
        t = 10.0 + k * c["dt"]
        team.tell(t)
        u1, u2 = team.step(0, t, [_broadcast(t - 0.5, 0)] if k == 0 else [])
        team.pose[0] = unicycle_step(*team.pose[0], u1, u2, c["dt"])
        path.append(team.pose[0].copy())
    return np.array(path)


def test_the_even_law_turns_in_place_towards_a_way_behind_it_and_the_papers_law_loops():
    """Facing away from the way it must go, an even-law UGV turns on the spot (brain.ugv.TURN_FIRST) until
    the way lies within 90 degrees of its heading, then drives. The paper's law, the reproduction, keeps its
    reference robot driving while it turns, so the robot first loops outwards."""
    even = _drive_from_behind("even", 400)
    ahead = np.abs(np.angle(np.exp(1j * (even[:, 2] - np.pi)))) < 0.5 * np.pi  # T lies ahead of its heading
    first = int(np.argmax(ahead))
    assert 0 < first < 400
    assert np.hypot(*(even[first, :2] - even[0, :2])) < 0.02  # turned on the spot
    assert np.hypot(*even[-1, :2]) < 3 * D - 1.0  # then drove in
    paper = _drive_from_behind("paper", first)
    assert np.hypot(*paper[-1, :2]) > 3 * D + 0.2  # the loop carried it outwards


def test_the_reference_robot_runs_at_the_limits_under_the_even_law_and_at_0_9_under_the_papers():
    """tracking.ref_fraction's default is the spacing law's (scenario.REF_FRACTION); a file's value wins. An
    even-law UGV far from its slot drives at v_max."""
    for spacing, frac in (("paper", 0.9), ("even", 1.0)):
        sc = SC.replace(**{"formation.spacing": spacing})
        assert sc.ref_fraction == frac and ugv_params(sc)["ref_fraction"] == frac
        assert ugv_params(sc.replace(**{"tracking.ref_fraction": 0.5}))["ref_fraction"] == 0.5
    even = _drive_from_behind("even", 400)
    speed = np.hypot(*np.diff(even[:, :2], axis=0).T) / C["dt"]
    assert 0.99 * SC.ugv.v_max < speed.max() <= SC.ugv.v_max * (1 + 1e-12)


def _first_command(approach_gain, silent_beside):
    """UGV 0 of three, 1.5 m outside its slot (beyond dock_radius) and facing it, after the first broadcast;
    with silent_beside, a fourth UGV 1.2 m beside it (within sensing) that fell silent. Its first (u1, u2)."""
    c = ugv_params(SC.replace(**{"coordination.approach_gain": approach_gain}))
    poses = _on_circle(3)
    poses[0] = [D + 1.5, 0.0, np.pi]
    if silent_beside:
        poses = np.vstack([poses, [D + 1.5, 1.2, 0.5 * np.pi]])
    team = Team(poses, c)
    team.tell(0.0)
    team.tell(10.0, silent=(3,) if silent_beside else ())  # older than ugv_timeout: fell silent
    return team.step(0, 10.0, [_broadcast(9.5, 0)])


def test_the_even_law_approaches_faster_heading_at_its_slot_but_only_in_the_open():
    """Heading straight at a slot 1.5 m away, the reference robot runs at approach_gain (1.5 /s, saturated at
    v_max), not k_lin (0.75 m/s); beside a UGV that fell silent it keeps k_lin (brain.ugv._in_the_open)."""
    k_lin = SC.coordination.k_lin
    assert _first_command(k_lin, False)[0] == pytest.approx(k_lin * 1.5)
    assert _first_command(SC.coordination.approach_gain, False)[0] == pytest.approx(SC.ugv.v_max)
    slow = _first_command(k_lin, True)
    assert slow[0] > 0.1 and _first_command(SC.coordination.approach_gain, True) == slow


def test_coord_to_park_only_with_the_flag_on_the_slot():
    team = Team(_on_circle(3, offset=0.1))
    team.tell(10.0)
    team.step(0, 10.0, [_broadcast(9.5, 0)])
    assert team.mem[0]["phase"] == COORD  # on its slot, but no park flag yet
    team.step(0, 10.01, [_broadcast(9.51, 1)])
    assert team.mem[0]["phase"] == PARK
    assert (team.mem[0]["xg"], team.mem[0]["yg"]) == tuple(team.pose[0, :2])  # parks where it is
    team.pose[0, :2] *= 1.2  # pushed off the circle: coordinates again
    team.tell(10.02)
    team.step(0, 10.02)
    assert team.mem[0]["phase"] == COORD


def test_park_to_orient_once_every_other_reports_parked_in_the_same_team():
    team = Team(_on_circle(3, offset=0.1))  # facing the target: the even law parks only so (docked)
    team.tell(10.0)
    team.step(0, 10.0, [_broadcast(9.5, 1)])
    assert team.mem[0]["phase"] == PARK
    team.tell(10.01, phases=[PARK, PARK, COORD])
    team.step(0, 10.01)
    assert team.mem[0]["phase"] == PARK
    team.tell(10.02, phases=[PARK, PARK, PARK], teams=[3, 3, 2])  # R3 counts another team: not parked with us
    team.step(0, 10.02)
    assert team.mem[0]["phase"] == PARK
    team.tell(10.03, phases=[PARK, PARK, DONE])
    team.step(0, 10.03)
    assert team.mem[0]["phase"] in (ORIENT, DONE)  # docked, ORIENT has nothing to turn: DONE at once


def test_orient_turns_in_place_then_done_facing_the_target():
    team = Team(_on_circle(3, offset=0.1))
    team.pose[0, 2] += 1.0  # on the circle, facing 1 rad away from the target
    team.mem[0]["phase"] = ORIENT
    team.mem[0]["team"] = 3
    team.mem[0]["has_vl"] = True
    team.tell(10.0)
    u1, u2 = team.step(0, 10.0)
    assert team.mem[0]["phase"] == ORIENT and u1 == 0.0 and u2 < 0  # turns in place, towards the target
    team.pose[0, 2] -= 1.0 - 0.5 * C["heading_tol"]
    team.step(0, 10.01)
    assert team.mem[0]["phase"] == DONE


def test_a_done_ugv_spaces_again_when_its_team_changes():
    team = Team(_on_circle(3, offset=0.1))
    team.mem["phase"] = DONE
    team.mem["team"] = 3
    team.mem["has_vl"] = True
    team.tell(10.0)
    team.step(0, 10.0)
    assert team.mem[0]["phase"] == DONE
    team.tell(12.0, silent=(2,))  # R3 silent for 2 s, longer than the timeout
    team.step(0, 12.0)
    assert team.mem[0]["phase"] == COORD and team.mem[0]["team"] == 2


def test_a_failed_ugv_stops_and_its_brain_decides_nothing():
    team = Team(_on_circle(3, offset=0.1) * [2, 2, 1])
    team.tell(10.0)
    team.step(0, 10.0, [_broadcast(9.5, 0)])
    ugv_fail(team.mem[0])
    before = team.mem[0].copy()
    assert team.step(0, 10.01, [_broadcast(9.6, 1)]) == (0.0, 0.0)
    assert team.mem[0]["phase"] == FAILED and team.mem[0].tobytes() == before.tobytes()  # (host_vx is NaN)


def test_records_are_built_in_one_place_with_every_field():
    assert set(C.dtype.names) == set(UGV_PARAMS.names)
    assert C["d_neigh"] == chord(D, 3) == 2 * D * math.sin(math.pi / 3)
    assert C["spacing"] == SPACING.code("even") and C["avoidance"] == AVOIDANCE.code(SC.avoidance.method)
    assert C["fallback"] == FALLBACK.code(SC.parking.fallback)
    assert UGV_MEMORY.names[:2] == ("id", "phase")
    with pytest.raises(ValueError, match="allowed: paper, even"):
        SPACING.code("uneven")


def test_memories_start_with_none_yet_and_a_host_call_out_of_its_arrays_is_refused():
    """A memory made by new_record started with a host velocity of zero, not NaN, and held its robot still;
    mem.id outside the inbox, or sensed.m above sensed.near's rows, read outside the arrays (a segmentation
    fault), and an x of 3 states flew the UAV from garbage."""
    from airground.brain import uav_step
    from airground.brain.records import UAV_MEMORY, new_uav_memory
    from airground.sim.build import flight_plan, uav_params

    made = new_record(UGV_MEMORY, id=1)
    assert made["id"] == 1 and np.isnan(made["host_vx"]) and np.isnan(made["host_vy"]) and made["xr"] == 0.0
    assert np.isnan(new_record(UAV_MEMORY)["t_on_target"]) and np.isnan(new_uav_memory()[0]["t_on_target"])
    team = Team(_on_circle(3) * [3, 3, 1])
    team.tell(0.0)
    team.mem[0]["id"] = 3
    with pytest.raises(IndexError, match=r"^ugv_step: mem.id is not a row of the inbox"):
        team.step(0, 0.0)
    team.mem[0]["id"] = 0
    near = np.empty((3, 6))
    wrong = Sensed(*team.pose[0], 0.0, 0.0, near, 4, no_obstacles())
    with pytest.raises(ValueError, match=r"^ugv_step: sensed.m must be from 0 to the number of rows"):
        ugv_step(0.0, team.mem[0], np.zeros(0, BROADCAST), team.inbox, wrong, C)
    out = np.zeros(1, BROADCAST)
    with pytest.raises(ValueError, match=r"^uav_step: x must hold the UAV's 12 states"):
        uav_step(0.0, new_uav_memory()[0], np.zeros(3), flight_plan(SC), uav_params(SC), out)


def test_messages_round_trip_through_their_wire_form():
    status = new_record(STATUS, t=1.25, x=-3.0, y=4.5, phase=PARK, team=5)
    data = encode(KIND_STATUS, 2, 77, status)
    assert len(data) == 16 + STATUS.itemsize
    kind, sender, back = decode(data, 77)
    assert (kind, sender) == (KIND_STATUS, 2) and back.tobytes() == status.tobytes()
    b = new_record(BROADCAST, t=3.0, x=1.0, y=2.0, vx=0.5, vy=0.0, park=1)
    assert decode(encode(KIND_BROADCAST, -1, 77, b), 77)[2]["vx"] == 0.5
    with pytest.raises(WireError, match="of run 77, not of this run 78"):
        decode(data, 78)
    other = bytearray(data)
    other[2] = WIRE_VERSION + 1
    with pytest.raises(WireError, match="wire version"):
        decode(bytes(other), 77)
    with pytest.raises(WireError, match="bytes"):
        decode(data[:-1], 77)
    with pytest.raises(WireError, match="shorter"):
        decode(b"AG", 77)


def test_stepping_the_engine_one_step_at_a_time_is_simulate():
    sc = load_scenario("paper-3").replace(duration=12.0)
    state = engine.init(sc)
    while engine.step(state, 1) == Status.RUNNING:
        pass
    one, whole = engine.result(state), simulate(sc)
    for name in ("ugv_pose", "ugv_u", "ugv_phase", "uav_x", "uav_w", "broadcasts"):
        assert np.array_equal(getattr(one, name), getattr(whole, name)), name
    assert (one.status, one.t_end, one.min_separation) == (whole.status, whole.t_end, whole.min_separation)


def test_a_host_can_replace_one_robots_command():
    sc = load_scenario("paper-3").replace(duration=10.0)
    state = engine.init(sc)
    for args in ((-1, 0.0, 0.0), (state.scenario.n_ugv, 0.0, 0.0), (1, 0.1), (1, float("nan"), 0.0), (1, "0", 0.0),
                 (1, True, 0.0)):
        with pytest.raises(ScenarioError):  # no UGV, or not a command (a NaN was saturated to a full one)
            engine.set_command(state, *args)
    engine.set_command(state, 1, 0.0, 5.0)  # R2 held still, turning as fast as it may
    assert engine.step(state, 500) == Status.RUNNING
    assert np.allclose(state.world.pose[1, :2], sc.ugv.poses[1][:2])
    assert state.world.u[1, 1] == pytest.approx(sc.ugv.w_max)
    assert state.mem[1]["has_vl"]  # its brain still runs
    assert not np.allclose(state.world.pose[0, :2], sc.ugv.poses[0][:2])  # the others drive on
    engine.set_command(state, 1, None)
    engine.step(state, 100)
    assert not np.allclose(state.world.pose[1, :2], sc.ugv.poses[1][:2])


def _same(name, seconds=None):
    sc = load_scenario(name)
    if seconds is not None:
        sc = sc.replace(duration=seconds)
    r, w = simulate(sc), run_twin(sc)
    assert w["status"] == r.status.label and w["t_end"] == r.t_end
    assert np.array_equal(r.ugv_pose, w["ugv_pose"]) and np.array_equal(r.ugv_u, w["ugv_u"])
    assert np.array_equal(r.ugv_phase, w["ugv_phase"])
    assert np.array_equal(np.column_stack([r.uav_t, r.uav_x, r.uav_w, r.uav_ref]), w["uav"])
    assert np.array_equal(r.broadcasts[:, 0], w["broadcast_t"])


def test_a_plain_python_host_of_the_brains_is_simulate_bit_for_bit():
    _same("paper-3", seconds=40.0)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper-3", "paper-5", "lossy-links", "failure"])
def test_a_plain_python_host_is_simulate_on_faulty_links_and_failures(name):
    _same(name)


@pytest.mark.parametrize("silent", [True, False])
def test_a_ugv_held_beside_a_silent_ugv_turns_with_its_reference_on_it(silent):
    """R1 in COORD drives at R2, 0.5025 m ahead, which the brake holds it short of; its reference robot had
    driven on beyond R2. Beside a UGV that fell silent (a failed one, which never makes way) the brain puts the
    reference back on the robot and turns in place towards its avoidance velocity, so that it drives round;
    beside one still heard it waits, its reference driving on (that one will move)."""
    team = Team([[-6.0, 0.0, 0.0], [-5.5, 0.05, math.pi]])
    t = 10.0
    team.tell(t)
    if silent:
        team.inbox.t[1] = t - 2.0  # heard once, silent for longer than the timeout
    team.mem[0]["xr"], team.mem[0]["yr"], team.mem[0]["psir"] = -4.0, 0.0, 0.0
    u1, u2 = team.step(0, t, [_broadcast(9.5, 0)])
    assert team.mem[0]["phase"] == COORD and u1 == 0.0
    on_robot = (team.mem[0]["xr"], team.mem[0]["yr"]) == (-6.0, 0.0)
    assert on_robot == silent
    if silent:
        assert u2 != 0.0
