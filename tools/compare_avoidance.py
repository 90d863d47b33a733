"""Compare the collision avoidance strategies on the same scenarios and write the table of docs/avoidance.md.

    python tools/compare_avoidance.py      # run every scenario with every method, rewrite the table

Each scenario runs once per method ("avoidance.method" replaced, every other key as it is): the built-in
paper-3, paper-5 (also with even spacing) and obstacles, a 30-UGV swarm, a tight cluster of 12 that sets
off together, and random teams made the way the tests make them. The table goes between the
<!-- comparison --> markers of docs/avoidance.md.
"""

import math
import sys
from pathlib import Path

import numpy as np

from airground import load_scenario, simulate
from airground.metrics import summary
from airground.scenario import scenario_from_dict
from airground.swarm import random_poses, swarm_scenario

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from helpers import random_scenario as random_team  # noqa: E402  (the random teams of the tests)

PAGE = Path(__file__).resolve().parents[1] / "docs" / "avoidance.md"
START, END = "<!-- comparison -->", "<!-- /comparison -->"
METHODS = ("region", "region-nearest", "orca", "cbf")


def cluster(n: int, seed: int):
    """n UGVs 0.7 m apart in a 4 x 6 m box 10 m from the target: they set off together and cross."""
    rng = np.random.default_rng(seed)
    poses = random_poses(rng, n, [-14.0, -3.0], [-10.0, 3.0], 0.7)
    return scenario_from_dict({
        "name": f"cluster-{n}", "seed": seed, "target": {"position": [0.0, 0.0]}, "formation": {"d_targ": 3.0},
        "ugv": {"poses": poses.tolist()}, "uav": {"position": [-12.0, -9.0, 3.0]},
    }, f"cluster n={n} seed={seed}")


def scenarios():
    p3, p5 = load_scenario("paper-3"), load_scenario("paper-5")
    yield "paper-3", p3
    yield "paper-3, even spacing", p3.replace(**{"formation.spacing": "even"})
    yield "paper-5", p5
    yield "paper-5, even spacing", p5.replace(**{"formation.spacing": "even"})
    yield "obstacles", load_scenario("obstacles")
    yield "swarm of 30", swarm_scenario(30, seed=1).replace(**{"log.ugv_rate_hz": 5.0})
    yield "cluster of 12", cluster(12, seed=7)
    for n, seed in ((8, 14), (10, 15), (12, 16), (16, 5)):
        yield f"random {n} UGVs (seed {seed})", random_team(n, seed)


def _num(v, fmt):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def table() -> str:
    rows = ["| scenario | method | status | time to formation, s | min separation, m | min obstacle clearance, m "
            "| max neighbour error, % | max radius error, % | max heading error, deg |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for label, sc in scenarios():
        for method in METHODS:
            s = summary(simulate(sc.replace(**{"avoidance.method": method})))
            rows.append(f"| {label} | `{method}` | {s['status']} | {_num(s['t_formation'], '.2f')} | "
                        f"{_num(s['min_separation'], '.3f')} | {_num(s['min_obstacle_clearance'], '.3f')} | "
                        f"{_num(s['max_neighbour_error_pct'], '.2f')} | {_num(s['max_distance_error_pct'], '.3f')} | "
                        f"{_num(s['max_heading_error_deg'], '.2f')} |")
            print(rows[-1], flush=True)
    return "\n".join(rows) + "\n"


def render(text: str, body: str) -> str:
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{START}\n{body}{END}{tail}"


if __name__ == "__main__":
    if len(sys.argv) > 1:
        sys.exit(__doc__)
    PAGE.write_text(render(PAGE.read_text(), table()))
