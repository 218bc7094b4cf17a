"""tbde-sim's protocol: paired starts in both engines, resumable results, Table 3 and its figures."""

from __future__ import annotations

import pytest

from tbde.evaluation.sweep import SweepError, random_maps, read_rows
from tbde.physics.protocol import COLUMNS, SimSweep, SimTask, run_sim_sweep, run_sim_task
from tbde.physics.report import ratio_gap, table3_markdown
from tbde.physics.sim_config import SimConfig


def _sweep(**kw) -> SimSweep:
    sim = SimConfig(physics={"lidar": {"range_m": 3.0}})  # a 3 m LiDAR on 6.4 m maps: a few seconds each
    args = dict(methods=("nearest_frontier", "random_frontier"), team_sizes=(2,), maps=random_maps(2, 11, 64),
                runs=1, sim=sim, start_spread_m=3.0) | kw
    return SimSweep(**args)


def test_a_task_runs_both_engines_from_the_same_starts():
    sweep = _sweep()
    task = SimTask("nearest_frontier", 2, "11", 0)
    seed, starts = sweep.starts(task)
    assert sweep.starts(SimTask("random_frontier", 2, "11", 0))[0] == seed  # every method: the same starts
    physics, grid = run_sim_task(sweep, task)
    assert (physics["engine"], grid["engine"]) == ("physics", "grid")
    assert physics["seed"] == grid["seed"] == seed
    episode = sweep.physics_episode(task)
    m = episode.run()
    x0, y0 = m.trajectories[0][0]
    assert episode._cell((x0, y0)) == tuple(starts[0])  # the physics robot starts on the grid world's cell
    assert physics["time_s"] == round(m.time_s, 3)  # episodes are deterministic


@pytest.mark.slow
def test_an_interrupted_sweep_resumes_without_repeating_or_losing_rows(tmp_path):
    sweep = _sweep()
    rows = run_sim_sweep(sweep, tmp_path, workers=1, progress=False)
    assert len(rows) == 2 * len(sweep.tasks()) == 8
    path = tmp_path / "results.csv"
    lines = path.read_text().splitlines()
    # killed between the two rows of the last task, and mid-way through writing the row before
    path.write_text("\n".join(lines[:-2]) + "\n" + lines[-2][:20])
    again = run_sim_sweep(sweep, tmp_path, workers=1, progress=False)
    key = ("method", "team_size", "map_id", "run", "engine")
    assert sorted(tuple(r[k] for k in key) for r in read_rows(path, COLUMNS)) == \
        sorted(tuple(str(r[k]) for k in key) for r in rows)
    assert len(again) == 8
    table = table3_markdown(read_rows(path, COLUMNS))
    assert "| 2 | random_frontier |" in table and "map agreement" in table
    with pytest.raises(SweepError, match="other settings"):
        run_sim_sweep(_sweep(sim=SimConfig(comm_range_m=8.0, physics={"lidar": {"range_m": 3.0}})), tmp_path,
                      workers=1, progress=False)


def test_the_ratio_gap_pairs_physics_and_grid_on_the_same_maps():
    def row(method, map_id, engine, time):
        return {"method": method, "team_size": "2", "map_id": map_id, "run": "0", "engine": engine,
                "outcome": "completed", "time_s": str(time)}
    rows = []
    for map_id, (a, b, c, d) in {"m1": (8, 10, 9, 10), "m2": (16, 20, 18, 20)}.items():
        rows += [row("x", map_id, "physics", a), row("nf", map_id, "physics", b), row("x", map_id, "grid", c),
                 row("nf", map_id, "grid", d)]
    gap, lo, hi, pairs = ratio_gap(rows, "x", 2, baseline="nf")
    assert pairs == 2 and gap == pytest.approx(24 / 30 - 27 / 30) and lo <= gap <= hi
    rows[0]["outcome"] = "exhausted"  # a pair counts only where all four episodes completed
    assert ratio_gap(rows, "x", 2, baseline="nf")[3] == 1


def test_a_sweep_that_cannot_run_fails_before_any_episode(tmp_path):
    with pytest.raises(SweepError, match="methods"):
        _sweep(methods=())
    with pytest.raises(ValueError, match="unknown method"):
        run_sim_sweep(_sweep(methods=("nearest_frontier", "teleport")), tmp_path, progress=False)
    assert not (tmp_path / "results.csv").exists()
