"""The paper's law (formation.spacing = "paper") on random teams, not only on the paper's two:
with the settled parking rule (docs/paper-law.md) they end done, at errors within the paper's tables."""

import pytest

from airground import simulate
from airground.metrics import summary
from helpers import paper_sweep_team

PAPER_MAX = 9.18  # %, the largest neighbour error of the paper's Table II
SIZES = range(3, 11)
PER_SIZE = 13  # 104 teams; seeds 1000 n + 100 + k, not the ones tools/paper_sweep.py prints by default


@pytest.mark.slow
def test_random_teams_of_3_to_10_end_done_under_the_papers_law():
    rows = []
    for n in SIZES:
        for k in range(PER_SIZE):
            sc = paper_sweep_team(n, 1000 * n + 100 + k)
            r = simulate(sc)
            s = summary(r)
            rows.append((n, sc.seed, s["status"], s["max_neighbour_error_pct"]))
            assert r.collisions == 0 and r.min_separation > 2 * sc.ugv.radius, sc.name
    done = [row for row in rows if row[2] == "done"]
    assert len(rows) >= 100 and len(done) >= 0.98 * len(rows), [row for row in rows if row[2] != "done"]
    assert max(row[3] for row in done) <= PAPER_MAX, max(done, key=lambda row: row[3])
