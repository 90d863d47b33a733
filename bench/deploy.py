"""Deployment over Zenoh on loopback (issue 13, docs/deploy.md): message latency, the largest team that holds
real time at 100 Hz control, CPU per node, lockstep throughput.

Parts (all by default):
  latency   one node pings another every millisecond with a UGV command (64 bytes, through the nodes' own
            session, queue and decoding): one-way latency and round trip, median and p99
  team      `airground launch` of airground.swarm.swarm_scenario(N), wall clock at 1x with --patience 0 (a late
            command is held, never waited for), for N = 3, 5, 8, ...: a team holds real time when at least
            99 % of the UGV commands are applied in the step they were computed for and the world's clock
            slipped by less than 1 % of the run (it slips when it falls 20 ms behind); also how late the
            world's steps were (p99) and the CPU of every node during the run (% of one core);
            one untimed launch of the first team comes first
  lockstep  `airground launch paper-3 --clock lockstep` over its first 20 s: control steps per second

Writes bench/results-deploy.json (git-ignored; --only updates the parts it runs). Needs the extra 'deploy'.

How to run (from the repository root; about 10 minutes on a 2-core machine):
    pip install -e '.[deploy]'
    python bench/deploy.py
    python bench/deploy.py --only team --ns 3,5,8
"""

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import tomli_w

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from common import load_average, machine, version  # noqa: E402

PARTS = ("latency", "team", "lockstep")
CLI = [sys.executable, "-m", "airground.cli"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stats_ms(v) -> dict:
    a = np.sort(np.asarray(v)) * 1e3
    return {"median_ms": float(np.median(a)), "p99_ms": float(a[int(0.99 * (len(a) - 1))]), "samples": len(a)}


def echo(port: int) -> None:
    """The far end of the latency part: answer every ping with the time it came in."""
    from airground.deploy import wire
    from airground.deploy.net import Node

    node = Node("echo", wire.Keys("bench"), 1, f"tcp/127.0.0.1:{port}", None)
    node.subscribe("bench/ping")
    node.declare_alive()
    idle = time.monotonic()
    while time.monotonic() - idle < 5.0:
        item = node.next(0.5)
        if item is None or item[0] == "alive":
            continue
        idle = time.monotonic()
        msg = node.decode(item[1])
        if msg is None:
            continue
        rec = msg[2]
        node.put("bench/pong", wire.pack_ugv_command(0, 1, rec["t"], rec["k"], item[3], 0.0, 0, 0))
    node.close()
    os._exit(0)


def part_latency(n: int = 5000) -> dict:
    from airground.deploy import wire
    from airground.deploy.net import Node

    port = free_port()
    far = subprocess.Popen([sys.executable, __file__, "--echo", str(port)])
    node = Node("ping", wire.Keys("bench"), 1, "tcp/127.0.0.1:0", f"tcp/127.0.0.1:{port}")
    node.subscribe("bench/pong")
    deadline = time.monotonic() + 20.0
    while "echo" not in node.alive:
        if time.monotonic() > deadline:
            raise SystemExit("the echo node did not come up")
        node.next(0.05)
    time.sleep(0.5)
    one_way, rtt = [], []
    for k in range(n):
        t = time.monotonic()
        node.put("bench/ping", wire.pack_ugv_command(0, 1, t, k, 0.0, 0.0, 0, 0))
        while True:
            item = node.next(1.0)
            if item is None:
                break
            if item[0] == "alive":
                continue
            rec = node.decode(item[1])[2]
            if int(rec["k"]) == k:
                one_way.append(float(rec["u1"]) - t)
                rtt.append(item[3] - t)
                break
        time.sleep(max(0.0, t + 0.001 - time.monotonic()))
    node.close()
    far.wait(timeout=30)
    return {"messages": n, "bytes": 16 + wire.UGV_COMMAND.itemsize, "one_way": _stats_ms(one_way),
            "round_trip": _stats_ms(rtt)}


def _launch(scenario: Path, out: Path, *options, timeout: float = 1800) -> dict:
    t0 = time.monotonic()
    r = subprocess.run([*CLI, "launch", str(scenario), "--out", str(out), "--no-figures", "--force", *options],
                       capture_output=True, text=True, timeout=timeout)
    wall = time.monotonic() - t0
    if not (out / "deploy.json").is_file():
        raise SystemExit(f"launch of {scenario.name} wrote no results: {r.stderr.strip()[-500:]}")
    report = json.loads((out / "deploy.json").read_text())
    report["launch_wall_s"] = wall
    return report


def _cpu(report: dict) -> dict:
    nodes = report["nodes"]
    pct = {name: 100.0 * v.get("run_cpu_s", v["cpu_s"]) / v.get("run_wall_s", v["wall_s"])
           for name, v in nodes.items() if v.get("wall_s")}
    ugvs = [v for k, v in pct.items() if k.startswith("R")]
    return {"world_pct": pct.get("world"), "uav_pct": pct.get("uav"),
            "ugv_pct_mean": float(np.mean(ugvs)) if ugvs else None, "ugv_pct_max": max(ugvs) if ugvs else None}


def _team_launch(n: int, duration: float, work: Path, name: str) -> dict:
    """`airground launch` of swarm_scenario(n) for duration simulated seconds, wall clock at 1x with
    --patience 0 (the team part's setting): its deploy.json."""
    from airground.swarm import swarm_scenario

    path = work / f"{name}.toml"
    path.write_text(tomli_w.dumps(swarm_scenario(n, seed=0, duration=duration).replace(name=name).to_dict()))
    return _launch(path, work / name, "--clock", "wall", "--speed", "1", "--patience", "0")


def part_team(ns, duration: float, work: Path) -> dict:
    # One untimed launch first, as the peers get one untimed step: the first launch of a run missed real time
    # where the same team launched again held it (2026-12-24: 3 UGVs, 94.5 % and then 99.9 % on time).
    _team_launch(ns[0], 2.0, work, "warm-up")
    rows = []
    for n in ns:
        print(f"team: {n} UGVs, {duration:g} s at 1x (load {load_average():.1f}) ...", flush=True)
        rep = _team_launch(n, duration, work, f"swarm-{n}")
        lateness = rep["step_lateness"]["p99_ms"] if rep["step_lateness"] else None
        on_time = rep["commands_on_time_pct"]
        holds = on_time is not None and on_time >= 99.0 and rep["clock_slipped_s"] < 0.01 * duration
        row = {"n": n, "holds_real_time": holds, "commands_on_time_pct": on_time, "step_lateness_p99_ms": lateness,
               "clock_slipped_s": rep["clock_slipped_s"], "sim_over_wall": rep["sim_over_wall"],
               "ugv_command_rtt": rep["ugv_command_rtt"], "uav_command_rtt": rep["uav_command_rtt"],
               "cpu": _cpu(rep), "load_average": load_average()}
        rows.append(row)
        print(f"  on time {on_time:.2f} %, lateness p99 {lateness:.1f} ms, slipped {rep['clock_slipped_s']:.2f} s, "
              f"speed {rep['sim_over_wall']:.2f}x, command RTT median {rep['ugv_command_rtt']['median_ms']:.2f} ms; "
              f"CPU world {row['cpu']['world_pct']:.0f} %, UAV {row['cpu']['uav_pct']:.0f} %, UGV "
              f"{row['cpu']['ugv_pct_mean']:.1f} % each -> {'holds' if holds else 'does not hold'} real time",
              flush=True)
        if not holds and len(rows) >= 2 and not rows[-2]["holds_real_time"]:
            break
    held = [r["n"] for r in rows if r["holds_real_time"]]
    return {"duration_s": duration, "rows": rows, "largest_team_in_real_time": max(held) if held else None}


def part_lockstep(work: Path, duration: float = 20.0) -> dict:
    from airground import load_scenario

    sc = load_scenario("paper-3").replace(duration=duration, name="paper-3-lockstep")
    path = work / "paper-3-lockstep.toml"
    path.write_text(tomli_w.dumps(sc.to_dict()))
    print(f"lockstep: paper-3, {duration:g} s (load {load_average():.1f}) ...", flush=True)
    rep = _launch(path, work / "lockstep", "--clock", "lockstep")
    steps = rep["sim_over_wall"] / sc.sim.ugv_dt
    print(f"  {steps:.0f} control steps/s ({rep['sim_over_wall']:.2f}x real time), UAV answer RTT median "
          f"{rep['uav_command_rtt']['median_ms']:.2f} ms, UGV command RTT median "
          f"{rep['ugv_command_rtt']['median_ms']:.2f} ms", flush=True)
    return {"duration_s": duration, "control_steps_per_s": steps, "sim_over_wall": rep["sim_over_wall"],
            "uav_steps_per_control_step": round(sc.sim.ugv_dt / sc.sim.uav_dt),
            "ugv_command_rtt": rep["ugv_command_rtt"], "uav_command_rtt": rep["uav_command_rtt"], "cpu": _cpu(rep)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split("\n", 2)[2])
    p.add_argument("--only", default=",".join(PARTS), help=f"comma-separated parts, from {', '.join(PARTS)}")
    p.add_argument("--ns", default="3,5,8,12,16,24,32", help="team part: team sizes (default 3,5,8,12,16,24,32)")
    p.add_argument("--duration", type=float, default=20.0, help="team part: simulated seconds per run (default 20)")
    p.add_argument("--out", type=Path, default=HERE / "results-deploy.json", help="JSON results")
    p.add_argument("--echo", type=int, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.echo:
        echo(args.echo)
    only = [s.strip() for s in args.only.split(",") if s.strip()]
    results = {"machine": machine(), "zenoh": version("eclipse-zenoh"), "load_average_start": load_average(),
               "date": time.strftime("%Y-%m-%d %H:%M")}
    with tempfile.TemporaryDirectory(prefix="airground-bench-deploy-") as tmp:
        work = Path(tmp)
        if "latency" in only:
            print(f"latency: 5000 pings at 1 kHz (load {load_average():.1f}) ...", flush=True)
            results["latency"] = lat = part_latency()
            ow, rt = lat["one_way"], lat["round_trip"]
            print(f"  one way median {ow['median_ms']:.3f} ms, p99 {ow['p99_ms']:.3f} ms; "
                  f"round trip median {rt['median_ms']:.3f} ms, p99 {rt['p99_ms']:.3f} ms", flush=True)
        if "team" in only:
            results["team"] = team = part_team([int(x) for x in args.ns.split(",")], args.duration, work)
            largest = team["largest_team_in_real_time"]
            print("largest team that holds real time at 100 Hz: "
                  + (f"{largest} UGVs" if largest is not None else f"none of {args.ns} UGVs"), flush=True)
        if "lockstep" in only:
            results["lockstep"] = part_lockstep(work)
    results["load_average_end"] = load_average()
    if set(only) != set(PARTS) and args.out.is_file():  # a partial run updates the parts it ran
        results = {**json.loads(args.out.read_text()), **results}
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
