"""Each robot in its own process over Zenoh, on loopback: the same results as in process (lockstep, byte for
byte; wall clock, within the paper's bounds), the wire format, bad input, and faults (a node killed, the
world killed, Ctrl-C on launch)."""

import importlib.util
import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from airground import load_scenario, simulate
from airground.brain.records import (
    BROADCAST,
    FAILED,
    KIND_BROADCAST,
    KIND_STATUS,
    STATUS,
    WireError,
    encode,
    new_record,
)
from airground.sim.io import load_result, save_result
from helpers import alive

pytestmark = [pytest.mark.skipif(importlib.util.find_spec("zenoh") is None,
                                 reason="needs the extra 'deploy' (eclipse-zenoh)"),
              # In two test processes (README), the launches take turns: each is seven processes of its own.
              pytest.mark.xdist_group("deploy")]

CLI = [sys.executable, "-m", "airground.cli"]
SAME = ["ugv.csv", "uav.csv", "summary.json", "broadcasts.csv", "tracking.csv", "scenario.toml"]
PAPER_MAX = {"paper-3": 7.51, "paper-5": 9.18}
PAPER_MEAN = {"paper-3": (6.64 + 7.51 + 5.78) / 3, "paper-5": (7.14 + 0.34 + 9.18 + 2.72 + 8.50) / 5}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def scenario_file(tmp_path: Path, base: str, **changes) -> Path:
    sc = load_scenario(base).replace(**changes)
    path = tmp_path / f"{sc.name}.toml"
    path.write_text(tomli_w.dumps(sc.to_dict()))
    return path


def in_process(scenario, out: Path) -> Path:
    save_result(simulate(load_scenario(scenario)), out)
    return out


def launch(scenario, out: Path, *options, timeout=900):
    """`airground launch` to its end. Past timeout it gets SIGTERM, as from Ctrl-C, so that it stops every node
    it started (each runs in a session of its own, which killing the launcher alone would leave running), and
    the test fails."""
    proc = subprocess.Popen([*CLI, "launch", str(scenario), "--out", str(out), "--no-figures", *options],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        stdout, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.terminate()
        try:
            stdout, stderr = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
        pytest.fail(f"launch {scenario} did not end within {timeout} s; its stderr ends: {stderr[-2000:]}")
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)


def assert_same_files(a: Path, b: Path) -> None:
    for name in SAME:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def one_sentence(stderr: str) -> str:
    lines = [x for x in stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    return lines[0]


def launched_line(stderr) -> str:
    """The launcher's "launched on ... (pids: ...)" line from its stderr (after the compile notice, if the
    cache had to be filled)."""
    line = stderr.readline()
    while line and "pids: " not in line:
        line = stderr.readline()
    return line


def pids(stderr_line: str) -> dict:
    return {name: int(pid) for name, pid in re.findall(r"(\w+) (\d+)", stderr_line.split("pids: ")[1])}


class Progress:
    """The world's progress messages, heard from a session of our own."""

    def __init__(self, port: int):
        from airground.deploy.net import open_session

        self.t = None
        self.session = open_session(None, f"tcp/127.0.0.1:{port}")
        self.sub = self.session.declare_subscriber("airground/world/progress", self._on)

    def _on(self, sample):
        self.t = json.loads(sample.payload.to_bytes())["t"]

    def wait_for(self, t: float, timeout: float, proc=None) -> None:
        deadline = time.monotonic() + timeout
        while self.t is None or self.t < t:
            assert time.monotonic() < deadline, f"the run did not reach t = {t} s"
            assert proc is None or proc.poll() is None, "the launch ended early"
            time.sleep(0.05)

    def close(self):
        self.sub.undeclare()
        self.session.close()


# The wire.

def test_every_message_is_the_brain_header_then_its_record_and_others_are_refused():
    from airground.deploy import wire

    run = 1234
    st = new_record(STATUS, t=0.5, x=1.0, y=2.0, phase=1, team=3)
    assert wire.encode(KIND_STATUS, 2, run, st) == encode(KIND_STATUS, 2, run, st)
    kind, sender, rec, _ = wire.decode(encode(KIND_STATUS, 2, run, st), run)
    assert (kind, sender, float(rec["x"])) == (KIND_STATUS, 2, 1.0)
    rows = np.arange(12.0).reshape(2, 6)
    sensed = np.array((0.1, 10, 1.0, 2.0, 0.5, 0.3, 0.4, wire.FLAG_LOCKSTEP, 3, 3, 2), dtype=wire.SENSED)[()]
    packed = wire.pack_sensed(run, 0.1, 10, 1.0, 2.0, 0.5, 0.3, 0.4, wire.FLAG_LOCKSTEP, 3, b"\x01\x00\x01", rows)
    assert packed == wire.encode_sensed(wire.WORLD_SENDER, run, sensed, np.array([1, 0, 1], bool), rows)
    kind, sender, rec, (talking, got) = wire.decode(packed, run)
    assert kind == wire.KIND_SENSED and sender == wire.WORLD_SENDER and int(rec["k"]) == 10
    assert talking.tolist() == [True, False, True] and np.array_equal(got, rows)
    cmd = wire.pack_ugv_command(1, run, 0.1, 10, 0.5, -0.2, 0, 3)
    assert len(cmd) == 16 + wire.UGV_COMMAND.itemsize and float(wire.decode(cmd, run)[2]["u2"]) == -0.2
    x = np.arange(12.0)
    state = wire.pack_uav_state(run, 0.002, 2, 0.002, x)
    assert np.array_equal(wire.decode(state, run)[2]["x"], x)
    from airground.brain.records import new_uav_memory

    mem = new_uav_memory()[0]
    mem["w"] = (1, 2, 3, 4)
    reply = wire.decode(wire.pack_uav_command(run, 0.002, 2, mem, 1), run)[2]
    assert reply["w"].tolist() == [1, 2, 3, 4] and np.isnan(reply["t_on_target"]) and int(reply["clipped"]) == 1
    b = encode(KIND_BROADCAST, -1, run, new_record(BROADCAST, t=1.0))
    for bad, reason in ((b[:2] + b"\x09" + b[3:], "version"), (b, "run"), (b[:10], "damaged"),
                        (cmd[:2] + b"\x09" + cmd[3:], "version"), (cmd[:-1], "damaged")):
        with pytest.raises(WireError) as e:
            wire.decode(bad, run + (1 if bad is b else 0))
        assert wire.refusal_reason(e.value) == reason


def test_a_node_waits_for_a_message_no_longer_than_asked():
    """Node.next(timeout) returns None once timeout has passed, whatever its inbox went through before (items
    put and taken), and hands items over in order. Its inbox is a queue.Queue: queue.SimpleQueue.get(timeout)
    can wait for ever once the deadline passes while it takes its lock (net.Node), which stalled a wall-clock
    run of paper-3 at t = 40 s on a loaded machine, the world and every node waiting on each other."""
    import queue

    from airground.deploy import wire
    from airground.deploy.net import Node

    node = Node("probe", wire.Keys("probe-test"), 1, f"tcp/127.0.0.1:{free_port()}", None)
    try:
        assert type(node.inbox) is queue.Queue
        t0 = time.monotonic()
        for round_ in range(200):
            for j in range(3):
                node.inbox.put(("probe", bytes([j]), None, 0.0))
            assert [node.next(0.01)[1] for _ in range(3)] == [b"\x00", b"\x01", b"\x02"]
            assert node.next(1e-6) is None and node.next(0) is None
        assert time.monotonic() - t0 < 10.0
        t = time.monotonic()
        assert node.next(0.05) is None and 0.04 <= time.monotonic() - t < 5.0
    finally:
        node.close()


def test_deploy_defines_no_kernel():
    """deploy/ is left out of the compiled-kernel cache key (jit.configure): it must not define kernels."""
    for path in (Path(__file__).parents[1] / "src" / "airground" / "deploy").glob("*.py"):
        assert "@kernel" not in path.read_text() and "njit" not in path.read_text(), path.name


# Lockstep: the same run as in process, byte for byte.

class _QuietNode:
    """A network that carries nothing (for a world driven from the test)."""

    def __init__(self, name, keys, run, listen, connect):
        self.keys, self.run = keys, run
        self.alive, self.ready, self.gone = set(), set(), set()
        self.session = type("Session", (), {"declare_queryable": lambda self, key, handler: type(
            "Queryable", (), {"undeclare": lambda self: None})()})()

    def subscribe(self, key):
        pass

    def declare_alive(self):
        pass

    def put(self, key, data, attachment=None):
        pass

    def next(self, timeout):
        return None

    def stats(self):
        return {}

    def close(self):
        pass


def test_lockstep_world_undoes_the_uav_steps_of_a_step_that_ends_in_a_collision(monkeypatch):
    """The world exchanges the UAV's steps while the UGVs decide; when the UGVs' part of the step is a
    collision, the engine never ran those UAV steps, so the world undoes them: its UAV log is then the engine's
    of a run stopped at that step."""
    from airground.brain.records import new_uav_memory
    from airground.brain.uav import uav_control, uav_mission
    from airground.deploy import wire
    from airground.deploy import world as world_module
    from airground.sim import engine
    from airground.sim.build import flight_plan, uav_params

    sc = load_scenario("paper-3").replace(duration=1.0)
    monkeypatch.setattr(world_module, "Node", _QuietNode)
    w = world_module.World(sc, sc.seed, "lockstep", 1.0, wire.Keys(), "tcp/127.0.0.1:0", 1.0, log=lambda s: None)
    mem, path, p, out = new_uav_memory(), flight_plan(sc), uav_params(sc), np.zeros(1, BROADCAST)

    def uav_answers(n, t_mission):
        x = w.state.uav.x.copy()
        uav_mission(t_mission, mem[0], x, path, p, out)
        clipped = uav_control(n * w.uav_dt, mem[0], x, path, p)
        w.uav_reply = wire.decode(wire.pack_uav_command(w.run, n * w.uav_dt, n, mem[0], clipped), w.run)[2]

    monkeypatch.setattr(w, "_uav_state", uav_answers)
    monkeypatch.setattr(w, "_wait_ugvs", lambda k, t: {i: (0.0, 0.0, 0, 3) for i in range(3)})
    real = engine.separation
    monkeypatch.setattr(engine, "separation", lambda world, cw, st: int(st["k"]) == 20 or real(world, cw, st))
    w._run_lockstep()
    assert int(w.st["status"]) == engine.COLLISION and int(w.st["k"]) == 20
    ref = engine.init(sc.replace(duration=0.2))
    engine.step(ref, 100)
    got = np.concatenate([part[2] for part in w.state.parts])
    want = np.concatenate([part[2] for part in ref.parts])
    assert np.array_equal(got, want) and int(w.st["sat_steps"]) == int(ref.st[0]["sat_steps"])


@pytest.mark.slow
def test_lockstep_matches_in_process_and_refuses_messages_of_another_run_or_version(tmp_path):
    """A short paper-3 while a stranger on the network sends status messages and broadcasts of another run,
    of another wire version and damaged ones: they are counted, not applied."""
    from airground.deploy.net import open_session
    from airground.deploy.wire import run_id

    path = scenario_file(tmp_path, "paper-3", duration=3.0, name="p3-short")
    sc = load_scenario(path)
    port = free_port()
    stop = threading.Event()

    def stranger():
        while not stop.is_set():
            try:
                session = open_session("tcp/127.0.0.1:0", f"tcp/127.0.0.1:{port}")
                break
            except Exception:
                time.sleep(0.2)
        run = run_id(sc, sc.seed)
        other = encode(KIND_STATUS, 0, run + 1, new_record(STATUS, t=0.0, x=50.0, y=50.0))
        mine = encode(KIND_STATUS, 0, run, new_record(STATUS, t=0.0, x=50.0, y=50.0))
        old = mine[:2] + b"\x07" + mine[3:]
        bcast = encode(KIND_BROADCAST, -1, run + 1, new_record(BROADCAST, t=0.0, x=9.0, y=9.0, park=1))
        while not stop.is_set():
            for key, data in (("airground/ugv/R1/status", other), ("airground/ugv/R1/status", old),
                              ("airground/ugv/R1/status", mine[:20]), ("airground/uav/broadcast", bcast)):
                session.put(key, data)
            time.sleep(0.02)
        session.close()

    thread = threading.Thread(target=stranger, daemon=True)
    thread.start()
    try:
        r = launch(path, tmp_path / "deployed", "--clock", "lockstep", "--port", str(port))
    finally:
        stop.set()
        thread.join(timeout=10)
    assert r.returncode == 1, r.stderr  # a 3 s paper-3 times out, as in process
    assert_same_files(in_process(path, tmp_path / "in-process"), tmp_path / "deployed")
    report = json.loads((tmp_path / "deployed" / "deploy.json").read_text())
    assert report["clock"] == "lockstep" and report["detected_failures"] == []
    for name in ("R2", "R3"):
        refused = report["nodes"][name]["refused"]
        assert refused["run"] > 0 and refused["version"] > 0 and refused["damaged"] > 0, (name, refused)
    assert report["nodes"]["world"]["refused"]["run"] > 0  # the world hears broadcasts too
    assert r.stdout.splitlines()[0].startswith("p3-short: timeout at t = 3.00 s")


@pytest.mark.slow
def test_lockstep_paper_3_is_byte_identical_to_airground_run(tmp_path, paper3):
    save_result(paper3, tmp_path / "in-process")
    r = launch("paper-3", tmp_path / "deployed", "--clock", "lockstep")
    assert r.returncode == 0, r.stderr
    assert_same_files(tmp_path / "in-process", tmp_path / "deployed")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["lossy-links", "failure"])
def test_lockstep_lossy_links_and_a_failure_are_byte_identical_to_airground_run(tmp_path, name):
    """lossy-links: loss, jitter, a range limit and an outage, applied at each receiver from the seeded draws,
    over the whole run (not shortened). failure: R2 fails at 20 s (the world tells its node, which falls
    silent), the others notice and space for five."""
    r = launch(name, tmp_path / "deployed", "--clock", "lockstep")
    assert r.returncode == 0, r.stderr
    assert_same_files(in_process(name, tmp_path / "in-process"), tmp_path / "deployed")


# Wall clock.

@pytest.mark.slow
@pytest.mark.parametrize("name, spacing", [("paper-5", "paper"), ("paper-3", "even")])
def test_wall_clock_ends_done_within_the_in_process_bounds(tmp_path, name, spacing):
    """Both laws on the wall clock at --speed 2 (which this machine holds at 1.2x to 1.6x): the paper's on its
    5-UGV run, within the paper's errors, and the even law from paper-3's start, within its own (0.1 %
    spacing, 0.5 degree; done at 15 s, where the paper's law takes 104 s)."""
    path = scenario_file(tmp_path, name, **{"formation.spacing": spacing, "name": f"{name}-{spacing}"})
    r = launch(path, tmp_path / "deployed", "--clock", "wall", "--speed", "2")
    assert r.returncode == 0, r.stderr + r.stdout
    s = json.loads((tmp_path / "deployed" / "summary.json").read_text())
    assert s["status"] == "done"
    assert s["collisions"] == 0 and s["min_separation"] > 2 * load_scenario(name).ugv.radius
    assert all(d["error_pct"] <= 0.5 for d in s["distance_to_target"])
    if spacing == "paper":
        assert s["max_neighbour_error_pct"] <= PAPER_MAX[name]
        assert s["mean_neighbour_error_pct"] <= PAPER_MEAN[name]
        assert s["max_heading_error_deg"] <= 1.0
    else:
        assert s["max_neighbour_error_pct"] <= 0.1 and s["max_heading_error_deg"] <= 0.5
    assert s["uav_final_error"] <= 0.05
    report = json.loads((tmp_path / "deployed" / "deploy.json").read_text())
    assert report["clock"] == "wall" and report["speed"] == 2.0 and report["detected_failures"] == []
    assert report["nodes_without_counters"] == []
    assert set(report["nodes"]) == {"world", "uav", *load_scenario(name).ugv_names}
    assert report["ugv_command_rtt"]["samples"] > 0 and report["nodes"]["uav"]["skipped"] == 0


# Faults.

@pytest.mark.slow
def test_a_ugv_node_killed_mid_run_is_a_failure_and_the_others_respace(tmp_path):
    """SIGKILL of R2 at t ~ 10 s (the six, undisturbed, form at 15.4 s): the world records it failed from its
    last command on, the others notice its silence (the brain's failure path) and space evenly for five."""
    path = scenario_file(tmp_path, "failure", failures=[], name="kill")
    port = free_port()
    out = tmp_path / "deployed"
    proc = subprocess.Popen([*CLI, "launch", str(path), "--out", str(out), "--no-figures", "--clock", "wall",
                             "--speed", "2", "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = launched_line(proc.stderr)
    progress = Progress(port)
    try:
        progress.wait_for(10.0, timeout=300, proc=proc)
        killed_at = progress.t
        subprocess.run(["kill", "-KILL", str(pids(first)["R2"])], check=True)
        stdout, stderr = proc.communicate(timeout=600)
    finally:
        progress.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr + stdout
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "done" and s["collisions"] == 0
    [f] = s["failures"]
    assert f["ugv"] == "R2" and f["failed"] and killed_at - 2.0 <= f["at"] <= killed_at + 2.0
    assert s["survivors"] == ["R1", "R3", "R4", "R5", "R6"]
    assert s["max_neighbour_error_pct"] <= 1.0 and s["max_heading_error_deg"] <= 1.0
    report = json.loads((out / "deploy.json").read_text())
    [d] = report["detected_failures"]
    assert d["ugv"] == "R2" and d["how"] == "fell silent" and d["detected_at"] >= f["at"] + 1.0  # ugv_timeout_s
    r = load_result(out)
    # Its body held its last command for the watchdog's 0.25 s, then stopped it; FAILED once recorded.
    assert np.ptp(r.ugv_pose[r.ugv_t > f["at"] + 0.3, 1, :2], axis=0).max() == 0.0
    assert np.all(r.ugv_phase[r.ugv_t >= d["detected_at"], 1] == FAILED)


@pytest.mark.slow
def test_ctrl_c_on_launch_stops_every_node_and_leaves_an_interrupted_run(tmp_path):
    """Started with SIGINT ignored, as a script's background job is: airground takes it all the same (Python
    would keep the ignoring, and the launcher would run on)."""
    port = free_port()
    out = tmp_path / "deployed"
    proc = subprocess.Popen([*CLI, "launch", "paper-3", "--out", str(out), "--no-figures", "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    first = launched_line(proc.stderr)
    progress = Progress(port)
    try:
        progress.wait_for(1.0, timeout=300, proc=proc)
        proc.send_signal(signal.SIGINT)
        t0 = time.monotonic()
        stdout, stderr = proc.communicate(timeout=60)
        took = time.monotonic() - t0
    finally:
        progress.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr
    assert "terminating" not in stderr  # every node ended by itself once the world had stopped
    assert took < 15.0
    for pid in pids(first).values():
        assert not alive(pid)
    assert stdout.startswith("paper-3: interrupted at t = ")
    r = load_result(out)
    assert r.status.label == "interrupted" and 1.0 <= r.t_end < 300.0
    check = subprocess.run([*CLI, "check", str(out)], capture_output=True, text=True)
    assert check.returncode in (0, 1) and "Traceback" not in check.stderr


@pytest.mark.slow
def test_a_launcher_killed_mid_run_ends_the_run_and_every_node(tmp_path):
    """SIGKILL of airground launch, which cannot pass it on: the world sees its launcher gone (it passes
    --launcher), ends the run as on Ctrl-C and writes what has run so far; the other nodes end with it."""
    port = free_port()
    out = tmp_path / "deployed"
    proc = subprocess.Popen([*CLI, "launch", "paper-3", "--out", str(out), "--no-figures", "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = launched_line(proc.stderr)
    nodes = pids(first)
    progress = Progress(port)
    try:
        progress.wait_for(1.0, timeout=300, proc=proc)
        proc.kill()
        proc.wait()
        deadline = time.monotonic() + 30.0
        running = dict(nodes)
        while running and time.monotonic() < deadline:
            running = {n: p for n, p in running.items() if alive(p)}
            time.sleep(0.1)
    finally:
        progress.close()
        for p in nodes.values():  # never leave a node behind, whatever failed above
            try:
                os.kill(p, signal.SIGKILL)
            except ProcessLookupError:
                pass
    assert not running, f"still running 30 s after the launcher was killed: {sorted(running)}"
    r = load_result(out)
    assert r.status.label == "interrupted" and 1.0 <= r.t_end < 300.0
    assert json.loads((out / "deploy.json").read_text())["stopped_because"] == f"the launcher (pid {proc.pid}) is gone"


@pytest.mark.slow
def test_a_world_killed_mid_run_ends_the_launch_with_exit_1_and_every_node(tmp_path):
    """SIGKILL of the world node: no results, one sentence that says so and how the world ended, and exit 1
    (another end), not the world's -9 passed on as 247; every other node ends with it."""
    port = free_port()
    out = tmp_path / "deployed"
    proc = subprocess.Popen([*CLI, "launch", "paper-3", "--out", str(out), "--no-figures", "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    nodes = pids(launched_line(proc.stderr))
    progress = Progress(port)
    try:
        progress.wait_for(0.5, timeout=300, proc=proc)
        os.kill(nodes["world"], signal.SIGKILL)
        _, stderr = proc.communicate(timeout=60)
        running = sorted(n for n, p in nodes.items() if alive(p))
    finally:
        progress.close()
        if proc.poll() is None:
            proc.kill()
        for p in nodes.values():
            try:
                os.kill(p, signal.SIGKILL)
            except ProcessLookupError:
                pass
    assert proc.returncode == 1 and not running, (stderr, running)
    assert stderr.strip().splitlines()[-1].startswith("airground: the world wrote no results, killed by SIGKILL")
    assert not out.exists()


@pytest.mark.slow
def test_a_host_ends_the_run_by_the_interrupt_message_as_by_ctrl_c(tmp_path):
    """The message on airground/world/interrupt, without any signal: the world ends the run as on Ctrl-C, the
    nodes with it, and the folder holds a valid interrupted run (airground launch sends it with SIGINT)."""
    port = free_port()
    out = tmp_path / "deployed"
    proc = subprocess.Popen([*CLI, "launch", "paper-3", "--out", str(out), "--no-figures", "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    launched_line(proc.stderr)
    progress = Progress(port)
    try:
        progress.wait_for(1.0, timeout=300, proc=proc)
        progress.session.put("airground/world/interrupt", b"")
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        progress.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130 and "Ctrl-C" not in stderr, stderr
    assert stdout.startswith("paper-3: interrupted at t = ")
    r = load_result(out)
    assert r.status.label == "interrupted" and 1.0 <= r.t_end < 300.0


def _node(*args):
    return subprocess.Popen([*CLI, "node", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.slow
def test_every_node_ends_within_2_s_of_the_world_going_away(tmp_path):
    path = scenario_file(tmp_path, "paper-3", duration=120.0)
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    world = _node("world", str(path), "--listen", ep, "--out", str(tmp_path / "w"), "--no-figures")
    nodes = {}
    progress = None
    try:
        time.sleep(1.0)
        nodes = {name: _node(*(["uav"] if name == "uav" else ["ugv", name]), str(path), "--connect", ep,
                             "--timeout", "20")
                 for name in ("uav", "R1", "R2", "R3")}
        progress = Progress(port)
        progress.wait_for(0.5, timeout=300, proc=world)
        world.kill()
        t0 = time.monotonic()
        ended = {}
        while len(ended) < len(nodes) and time.monotonic() - t0 < 10.0:
            for name, p in nodes.items():
                if name not in ended and p.poll() is not None:
                    ended[name] = time.monotonic() - t0
            time.sleep(0.02)
    finally:
        if progress is not None:
            progress.close()
        for p in [world, *nodes.values()]:
            if p.poll() is None:
                p.kill()
    assert set(ended) == set(nodes) and max(ended.values()) <= 2.0, ended
    for name, p in nodes.items():
        assert p.returncode == 1
        assert one_sentence(p.stderr.read()) == f"{name}: the world went away; stopping."


@pytest.mark.slow
def test_bad_input_is_one_sentence_and_exit_2(tmp_path):
    r = subprocess.run([*CLI, "node", "ugv", "R9", "paper-3", "--connect", "tcp/127.0.0.1:1"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert one_sentence(r.stderr) == "airground: R9 is not a UGV of paper-3; its UGVs are R1 .. R3."
    r = subprocess.run([*CLI, "node", "uav", "paper-3", "--connect", "localhost"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "is not a Zenoh endpoint" in one_sentence(r.stderr)
    r = subprocess.run([*CLI, "launch", "paper-3", "--speed", "0", "--out", str(tmp_path / "x")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--speed" in one_sentence(r.stderr)
    for args, word in ((["--port", "70000"], "--port"), (["--port", "-1"], "--port"), (["--wait", "-1"], "--wait"),
                       (["--wait", "nan"], "--wait"), (["--patience", "nan"], "--patience"),
                       (["--patience", "-1"], "--patience"), (["--gif"], "--animate")):
        r = subprocess.run([*CLI, "launch", "paper-3", "--out", str(tmp_path / "x"), *args], capture_output=True,
                           text=True, timeout=60)
        assert r.returncode == 2 and word in one_sentence(r.stderr), (args, r.stderr)
    for timeout in ("-1", "nan", "0"):
        r = subprocess.run([*CLI, "node", "ugv", "R1", "paper-3", "--timeout", timeout], capture_output=True, text=True,
                           timeout=60)
        assert r.returncode == 2 and "--timeout" in one_sentence(r.stderr), r.stderr
    # A port something listens on: the launcher took it for its world, and the team joined what was there.
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        r = subprocess.run([*CLI, "launch", "paper-3", "--out", str(tmp_path / "x"), "--port", str(port)],
                           capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and one_sentence(r.stderr) == (
        f"airground: something already listens on tcp/127.0.0.1:{port}; choose another --port or leave it out for "
        f"a free one."), r.stderr
    assert not (tmp_path / "x").exists() and not (tmp_path / "x.logs").exists()


@pytest.mark.parametrize("prefix", ["a/**", "lab/*", "a//b", "/", "team 1", "a/$*"])
def test_a_prefix_with_wildcards_or_empty_chunks_is_refused(tmp_path, capsys, prefix):
    # "a/**" was taken: its subscriptions would have matched every other team's keys.
    from airground.cli import main

    for argv in (["launch", "paper-3", "--out", str(tmp_path / "x")], ["node", "ugv", "R1", "paper-3"],
                 ["node", "world", "paper-3", "--out", str(tmp_path / "x")]):  # (refused before a node's os._exit)
        assert main([*argv, "--prefix", prefix]) == 2
        assert "is not allowed; it must be a Zenoh key expression" in one_sentence(capsys.readouterr().err)
    assert not (tmp_path / "x").exists() and not (tmp_path / "x.logs").exists()


def test_launch_keeps_what_lies_where_its_node_logs_go(tmp_path, capsys):
    # DIR.logs beside --out DIR: a file there was a traceback, a folder of the user's had its world.log
    # replaced, and an earlier launch's logs were overwritten without --force. Refused before any node starts.
    from airground.cli import main

    cases = []
    afile = tmp_path / "a.logs"
    afile.write_text("precious")
    cases.append((tmp_path / "a", "is a file, not a folder"))
    mixed = tmp_path / "b.logs"
    mixed.mkdir()
    (mixed / "world.log").write_text("mine")
    (mixed / "notes.txt").write_text("mine")
    cases.append((tmp_path / "b", "holds files airground does not write (notes.txt)"))
    earlier = tmp_path / "c.logs"
    earlier.mkdir()
    (earlier / "world.log").write_text("an earlier launch")
    cases.append((tmp_path / "c", "holds the node logs of an earlier launch; pass --force"))
    for out, words in cases:
        assert main(["launch", "paper-3", "--out", str(out), "--no-figures"]) == 2
        assert words in one_sentence(capsys.readouterr().err)
    assert afile.read_text() == "precious" and (mixed / "world.log").read_text() == "mine"
    assert (earlier / "world.log").read_text() == "an earlier launch"
    assert main(["launch", "paper-3", "--out", str(tmp_path / "b"), "--no-figures", "--force"]) == 2  # never
    assert (mixed / "notes.txt").read_text() == "mine"


def test_launch_refuses_a_results_folder_before_any_node_starts(tmp_path):
    """launch writes its results when the mission ends: an --out that run would refuse (a file, a folder of the
    user's, a run without --force) is refused at once, before any node starts, and nothing is left beside it."""
    afile = tmp_path / "afile"
    afile.write_text("mine")
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    done = tmp_path / "done"
    save_result(simulate(load_scenario("paper-3").replace(duration=1.0)), done)
    for out, words in ((afile, "is a file"), (mine, "notes.txt"), (done, "--force")):
        t0 = time.monotonic()
        r = subprocess.run([*CLI, "launch", "paper-3", "--out", str(out)], capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and words in one_sentence(r.stderr), r.stderr
        assert "launched" not in r.stderr and time.monotonic() - t0 < 30
        assert not Path(f"{out}.logs").exists()
    assert afile.read_text() == "mine" and (mine / "notes.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "done", "mine"]
    r = subprocess.run([*CLI, "node", "world", "paper-3", "--out", str(mine)], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "notes.txt" in one_sentence(r.stderr), r.stderr
    # --force over a run, by a launch that fails (the team cannot join in 1 ms): the old run stays whole, the
    # logs of an earlier launch are replaced (one of a node this team has not was left beside the new ones),
    # and the nodes still coming up are stopped at once, without a word about them.
    before = {p.name: p.read_bytes() for p in done.iterdir()}
    (tmp_path / "done.logs").mkdir()
    (tmp_path / "done.logs" / "R9.log").write_text("an earlier launch's R9\n")
    r = subprocess.run([*CLI, "launch", "paper-3", "--out", str(done), "--force", "--wait", "0.001"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode != 0 and "Traceback" not in r.stderr and "did not end within" not in r.stderr, r.stderr
    assert {p.name: p.read_bytes() for p in done.iterdir()} == before
    assert "R9.log" not in os.listdir(tmp_path / "done.logs") and (tmp_path / "done.logs" / "world.log").exists()


@pytest.mark.slow
def test_a_node_that_cannot_reach_the_world_says_so_within_10_s():
    port = free_port()  # nobody listens there
    t0 = time.monotonic()
    r = subprocess.run([*CLI, "node", "ugv", "R1", "paper-3", "--connect", f"tcp/127.0.0.1:{port}"],
                       capture_output=True, text=True, timeout=60)
    assert time.monotonic() - t0 < 10.0
    assert r.returncode == 1
    assert one_sentence(r.stderr).startswith(f"airground: nothing answers at tcp/127.0.0.1:{port}")


@pytest.mark.slow
def test_a_second_node_of_a_running_name_or_of_another_run_is_refused(tmp_path):
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    world = _node("world", "paper-3", "--listen", ep, "--out", str(tmp_path / "w"), "--wait", "60")
    r1 = None
    try:
        time.sleep(1.0)
        r1 = _node("ugv", "R1", "paper-3", "--connect", ep, "--timeout", "20")
        time.sleep(3.0)
        cases = [(["ugv", "R1", "paper-3"], "airground: R1 is already running on this network."),
                 (["ugv", "R2", "paper-3", "--seed", "7"],
                  "airground: R2 was started with another scenario or seed than the world's (paper-3, seed 0)."),
                 (["ugv", "R2", "paper-3", "--clock", "lockstep"],
                  "airground: the world runs --clock wall; start R2 with --clock wall.")]
        for args, sentence in cases:
            r = subprocess.run([*CLI, "node", *args, "--connect", ep, "--timeout", "20"], capture_output=True,
                               text=True, timeout=60)
            assert r.returncode == 2 and one_sentence(r.stderr) == sentence, r.stderr
        assert r1.poll() is None  # the first R1 is still there, waiting for its team
    finally:
        for p in (world, r1):
            if p is not None and p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in (world, r1):
            if p is not None:
                p.wait(timeout=30)
