"""`airground launch SCENARIO --out DIR`: the world, the UAV and one node per UGV, each its own process, on
loopback; progress; every process stopped at the end or on Ctrl-C.

The world listens on tcp/127.0.0.1:<a free port>; the other nodes connect to it and listen on loopback
ports of their own. Each node's output goes to DIR.logs/<node>.log, beside the results folder DIR. A node
that exits before the run starts stops the launch (its last line is shown); once the run has started a
node's end is the world's business (a UGV that goes away is a failure of the run).
"""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from . import wire
from .net import DeployError, open_session, signals_to_the_main_thread

STOP_GRACE_S = 2.0  # nodes end within this after the world has; then they are terminated


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _listening(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.2)
        return s.connect_ex(("127.0.0.1", port)) == 0


def check_port(port: int | None) -> None:
    """Refuse a --port that something already listens on: the nodes would join whatever listens there (another
    team's world), since the launcher knows its world is up by the port answering."""
    if port is not None and _listening(port):
        raise DeployError(f"something already listens on tcp/127.0.0.1:{port}; choose another --port or leave it "
                          f"out for a free one.", 2)


def _last_line(path: Path) -> str:
    try:
        lines = [x for x in path.read_text(errors="replace").splitlines() if x.strip()]
    except OSError:
        return ""
    return lines[-1] if lines else ""


def logs_folder(out: Path) -> Path:
    """Where launch writes each node's output: DIR.logs beside the results folder DIR, which a run replaces
    whole."""
    return out.parent / f"{out.name}.logs"


def check_logs_folder(out: Path, force: bool) -> None:
    """Refuse a logs folder (logs_folder) that launch would spoil: a file in its place, a folder holding files
    other than nodes' logs (<node>.log), or an earlier launch's logs without force (sim.io.ResultsFolderError,
    ResultsExistError)."""
    from ..sim.io import ResultsExistError, ResultsFolderError

    logs = logs_folder(out)
    if not logs.exists() and not logs.is_symlink():
        return
    if not logs.is_dir():
        raise ResultsFolderError(f"{logs} is a file, not a folder, and launch writes each node's output there "
                                 f"(beside --out {out}); move it or choose another --out.")
    entries = sorted(os.listdir(logs))
    foreign = [e for e in entries if not (e.endswith(".log") and (logs / e).is_file())]
    if foreign:
        raise ResultsFolderError(f"{logs} holds files airground does not write ({', '.join(foreign[:3])}), and "
                                 f"launch writes each node's output there; choose another --out.")
    if entries and not force:
        raise ResultsExistError(f"{logs} holds the node logs of an earlier launch; pass --force to replace them "
                                f"or --out to choose another directory.")


class Launch:
    def __init__(self, scenario_arg: str, sc, out: Path, seed, clock: str, speed: float, prefix: str, port: int | None,
                 wait: float, force: bool, patience: float = 0.1, err=sys.stderr):
        self.sc = sc
        self.out = out
        self.err = err
        self.port = port or free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.keys = wire.Keys(prefix)
        self.logs = logs_folder(out)  # (checked first: check_logs_folder: nodes' logs only, and with force)
        self.logs.mkdir(parents=True, exist_ok=True)
        for old in self.logs.glob("*.log"):  # an earlier launch's, of nodes this one may not have
            old.unlink()
        arg = str(Path(scenario_arg).resolve()) if Path(scenario_arg).is_file() else scenario_arg
        common = [arg, "--clock", clock, "--prefix", prefix] + ([] if seed is None else ["--seed", str(seed)])
        base = [sys.executable, "-m", "airground", "node"]
        self.cmds = {"world": base + ["world", *common, "--listen", self.endpoint, "--out", str(out), "--speed",
                                      repr(speed), "--wait", repr(wait), "--patience", repr(patience), "--no-figures",
                                      "--launcher", str(os.getpid())]
                     + (["--force"] if force else [])}
        peer = ["--connect", self.endpoint, "--listen", "tcp/127.0.0.1:0", "--timeout", "20"]
        self.cmds["uav"] = base + ["uav", *common, *peer]
        for name in sc.ugv_names:
            self.cmds[name] = base + ["ugv", name, *common, *peer]
        self.procs: dict[str, subprocess.Popen] = {}
        self._files = []
        self.started = False
        self.progress = None
        self.session = None  # the Zenoh session that follows the run (wait)

    def _spawn(self, name: str) -> None:
        f = open(self.logs / f"{name}.log", "w")
        self._files.append(f)
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.procs[name] = subprocess.Popen(self.cmds[name], stdout=f, stderr=subprocess.STDOUT,
                                            stdin=subprocess.DEVNULL, start_new_session=True, env=env)

    def say(self, text: str) -> None:
        print(text, file=self.err, flush=True)

    def start(self) -> None:
        check_port(self.port)  # again: the port may have been taken since the command line's check
        self._spawn("world")
        deadline = time.monotonic() + 60.0
        while not _listening(self.port):
            if self.procs["world"].poll() is not None:
                raise DeployError(f"the world node ended before listening: {_last_line(self.logs / 'world.log')}")
            if time.monotonic() > deadline:
                raise DeployError(f"the world node did not listen on {self.endpoint} within 60 s.")
            time.sleep(0.05)
        for name in ["uav", *self.sc.ugv_names]:
            self._spawn(name)
        pids = ", ".join(f"{name} {p.pid}" for name, p in self.procs.items())
        self.say(f"launched on {self.endpoint} (pids: {pids}); logs in {self.logs}/")

    def _watch(self):
        session = open_session(None, self.endpoint)

        def on_progress(sample):
            try:
                self.progress = json.loads(sample.payload.to_bytes())
            except ValueError:
                pass

        with signals_to_the_main_thread():
            sub = session.declare_subscriber(self.keys.progress, on_progress)
        return session, sub

    def wait(self) -> int:
        """Follow the run until the world ends; the world's exit code."""
        session, sub = self._watch()
        self.session = session
        world = self.procs["world"]
        last_print = 0.0
        tty = self.err.isatty()
        try:
            while world.poll() is None:
                time.sleep(0.1)
                p = self.progress
                if p is not None and not self.started:
                    self.started = True
                if not self.started:
                    for name, proc in self.procs.items():
                        if name != "world" and proc.poll() is not None:
                            line = _last_line(self.logs / f"{name}.log")
                            self.stop()
                            raise DeployError(f"{name} ended before the run started (exit {proc.returncode}): {line}",
                                              2 if proc.returncode == 2 else 1)
                now = time.monotonic()
                if p is not None and (tty or now - last_print >= 5.0):
                    last_print = now
                    phases = ", ".join(f"{k} {v}" for k, v in p["phases"].items())
                    line = f"t = {p['t']:7.1f} s of {p['duration']:g} s   {phases}"
                    print(("\r" + line + "   ") if tty else line, end="" if tty else "\n", file=self.err, flush=True)
        except KeyboardInterrupt:
            if tty:
                print(file=self.err)
            self.say("stopping (Ctrl-C): the world writes what has run so far...")
            self.stop()
        finally:
            if tty and self.started:
                print(file=self.err)
            sub.undeclare()
            self.session = None
            session.close()
        self._reap(at_once=not self.started)  # a world that ended before the run (its nodes not yet joined)
        return world.returncode

    def stop(self) -> None:
        """Ask the world to end the run (it tells the nodes), then wait for everybody. The world is asked over
        the network and by SIGINT, once a second until it ends (30 s, then it is killed): a node with Zenoh
        threads has been seen to miss a SIGINT for good, and the message does not depend on signals."""
        world = self.procs.get("world")
        if world is not None and world.poll() is None:
            deadline = time.monotonic() + 30.0
            while world.poll() is None and time.monotonic() < deadline:
                if self.session is not None:
                    import zenoh

                    try:
                        self.session.put(self.keys.interrupt, b"")
                    except zenoh.ZError:  # the session is going: SIGINT alone
                        pass
                world.send_signal(signal.SIGINT)
                try:
                    world.wait(timeout=1.0)
                except subprocess.TimeoutExpired:
                    pass
            if world.poll() is None:
                world.kill()
                world.wait()
        self._reap(at_once=not self.started)

    def _reap(self, at_once: bool = False) -> None:
        """The nodes end within STOP_GRACE_S of the world; stragglers are terminated, then killed. at_once (a
        launch that stopped, or whose world ended, before its run started: the nodes are still coming up and
        would wait for the world until their --timeout): they are terminated at once, without a word."""
        deadline = time.monotonic() + STOP_GRACE_S
        for sig in ((signal.SIGTERM,) if at_once else (None, signal.SIGTERM)) + (signal.SIGKILL,):
            for name, proc in self.procs.items():
                if proc.poll() is None and sig is not None:
                    if sig == signal.SIGTERM and not at_once:
                        self.say(f"{name} did not end within {STOP_GRACE_S:g} s of the world; terminating it.")
                    proc.send_signal(sig)
            while time.monotonic() < deadline and any(p.poll() is None for p in self.procs.values()):
                time.sleep(0.05)
            if all(p.poll() is not None for p in self.procs.values()):
                break
            deadline = time.monotonic() + 1.0
        for f in self._files:
            f.close()
        self._files = []

    def exit_codes(self) -> dict:
        return {name: p.returncode for name, p in self.procs.items()}
