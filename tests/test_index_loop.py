"""`mjmanip bench index-loop`: random weld-line designs that reach the task, each with its own nested
gains; Spearman ρ of every index of the design thesis with the closed loop's time per waypoint."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.stats import spearmanr

from mjmanip.benchmarks import index_loop


def test_draws_are_seeded_and_reach_the_task():
    X, draws = index_loop.draw_designs(2, seed=5)
    again, draws_again = index_loop.draw_designs(2, seed=5)
    assert X == again and draws == draws_again >= 2
    other, _ = index_loop.draw_designs(2, seed=6)
    assert other != X


def test_correlations_are_spearmans_over_the_designs_that_reach_every_waypoint():
    rng = np.random.default_rng(0)
    recs = []
    for k in range(8):
        t = float(rng.uniform(0.5, 2.0))
        reached = 4 if k != 3 else 2  # design 3's gains miss two waypoints: not in the nested set
        recs.append({"k": k, "indices": {n: float(rng.uniform(0.1, 1.0)) for n in index_loop.INDEX_NAMES},
                     "weighted_fitness": t + float(rng.normal(0, 0.1)),
                     "nested": {"time_per_waypoint_s": t, "feasible": k % 2 == 0 and reached == 4, "reached": reached,
                                "goals": 4, "worst_overshoot_px": float(rng.uniform(0, 30))},
                     "transferred": {"time_per_waypoint_s": 2 * t, "feasible": False, "reached": 4, "goals": 4}})
    recs.append({"k": 8, "refused": "out of reach"})
    c = index_loop.correlations(recs)
    assert c["designs"] == 8 and c["n"] == {"nested": 7, "nested_feasible": 4, "transferred": 8}
    use = [r for r in recs if "indices" in r and r["nested"]["reached"] == 4]
    expect = spearmanr([r["indices"]["cn"] for r in use], [r["nested"]["time_per_waypoint_s"] for r in use]).statistic
    assert c["rho"]["cn"]["nested"] == pytest.approx(expect)
    assert c["rho_nested_transferred"] == pytest.approx(1.0)  # the transferred time is 2 × the nested here
    text = index_loop.table_markdown(recs, c, "test")
    assert "| cn (lower) |" in text and "weighted_fitness (lower)" in text and "(n = 7)" in text


@pytest.mark.slow
def test_the_command_writes_its_table_and_figure_and_resumes(tmp_path):
    out = tmp_path / "il"
    args = ["--designs", "3", "--budget", "1", "--workers", "1", "--no-progress", "--out", str(out)]
    assert index_loop.main(args) == 0
    res = json.loads((out / "index_loop.json").read_text())
    assert len(res["records"]) == 3 and not res["partial"]
    for r in res["records"]:
        assert r["runs"] == 1 and r["nested"]["goals"] == 4 and set(r["indices"]) == set(index_loop.INDEX_NAMES)
        assert math.isfinite(r["weighted_fitness"])
    assert (out / "index_loop.md").read_text().startswith("Index–loop correlation: 3 of 3 designs")
    assert (out / "index_loop.png").stat().st_size > 0
    first = res["records"]
    assert index_loop.main(["--resume", str(out), "--no-progress"]) == 0  # nothing left to run: the same records
    assert json.loads((out / "index_loop.json").read_text())["records"] == first
    with pytest.raises(SystemExit):
        index_loop.main(["--designs", "2", "--resume", str(out)])  # other settings: refused
