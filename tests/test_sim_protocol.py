"""tbde-sim's protocol: paired starts in both engines, resumable results, Table 3 and its figures."""

from __future__ import annotations

import pytest

from tbde.evaluation.sim_protocol import COLUMNS, ENGINES, SimSweep, SimTask, run_sim_sweep, run_sim_task
from tbde.evaluation.sim_report import ratio_gap, table3_markdown
from tbde.evaluation.store import read_rows
from tbde.evaluation.sweep import SweepError, random_maps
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


# ------------------------------------------------------------------------------------------------ issue 20
def _fake_task(sweep, task):
    """The two rows of a task, made up at once (the sweep's bookkeeping, not its episodes, is under test)."""
    base = {"method": task.method, "team_size": task.team_size, "map_id": task.map_id, "run": task.run,
            "seed": 7, "outcome": "completed", "time_s": 5.6, "distance_m": 9.0, "coverage": 1.0,
            "map_agreement": 1.0, "wall_collisions": 0, "robot_collisions": 0, "stuck_events": 0,
            "decisions": 3, "wall_s": 0.1}
    return [{**base, "engine": "physics"}, {**base, "engine": "grid"}]


def _in_reverse(fn, sweep, tasks, workers, record, launcher="local", ray=None):
    for task in reversed(tasks):  # as a pool may finish them
        record(fn(sweep, task))


def test_sim_results_are_in_task_order_and_sim_json_is_written_atomically(tmp_path, monkeypatch):
    import os

    import tbde.evaluation.resumable as resumable
    import tbde.evaluation.sim_protocol as protocol

    monkeypatch.setattr(protocol, "run_sim_task", _fake_task)
    monkeypatch.setattr(resumable, "run_tasks", _in_reverse)
    sweep = _sweep(runs=2)
    rows = run_sim_sweep(sweep, tmp_path / "a", progress=False)
    expected = [(t.method, str(t.team_size), t.map_id, str(t.run), e) for t in sweep.tasks() for e in ENGINES]
    key = ("method", "team_size", "map_id", "run", "engine")
    assert [tuple(r[k] for k in key) for r in read_rows(tmp_path / "a" / "results.csv", COLUMNS)] == expected
    assert [tuple(r[k] for k in key) for r in rows] == expected

    def killed(*args):
        raise KeyboardInterrupt  # a kill between writing the new sim.json and its rename

    monkeypatch.setattr(os, "replace", killed)
    with pytest.raises(KeyboardInterrupt):
        run_sim_sweep(sweep, tmp_path / "b", progress=False)
    assert not (tmp_path / "b" / "sim.json").exists()  # no half-written settings
    assert [p.name for p in (tmp_path / "b").iterdir() if p.name != ".lock"] == []


def test_a_changed_map_or_corrupt_file_of_a_sim_sweep_is_refused(tmp_path, monkeypatch):
    import tbde.evaluation.sim_protocol as protocol
    import tbde.evaluation.sweep as sweep_mod

    monkeypatch.setattr(protocol, "run_sim_task", _fake_task)
    sweep = _sweep()
    run_sim_sweep(sweep, tmp_path, progress=False)
    path, ident = tmp_path / "results.csv", tmp_path / "sim.json"
    good, good_ident = path.read_text(), ident.read_text()
    other = random_maps(1, 5, 64).load("5")  # the generator of map 11 changed by an update
    real = sweep_mod._load_map
    monkeypatch.setattr(sweep_mod, "_load_map", lambda *args: other if args[3] == "11" else real(*args))
    with pytest.raises(SweepError, match=r"rows whose inputs have changed since they ran: map 11 \(4 rows"):
        run_sim_sweep(sweep, tmp_path, progress=False)
    monkeypatch.setattr(sweep_mod, "_load_map", real)
    path.write_text(good.replace("completed", "finished", 1))
    with pytest.raises(SweepError, match=rf"{path}, line 2, column outcome: 'finished' is not one of comp"):
        run_sim_sweep(sweep, tmp_path, progress=False)
    path.write_text(good)
    ident.write_text(good_ident[:10])
    with pytest.raises(SweepError, match=rf"{ident} is corrupt: line \d+, column \d+"):
        run_sim_sweep(sweep, tmp_path, progress=False)
    ident.write_text(good_ident)
    assert len(run_sim_sweep(sweep, tmp_path, progress=False)) == 8


def test_sim_defaults_follow_the_users_methods_and_teams():
    """tbde-sim team_sizes=[2] failed: the video's team defaulted to 3; methods without tbde_net, the same."""
    from tbde.config import ConfigError
    from tbde.evaluation.sim_run_config import SimRunConfig

    default = SimRunConfig()
    assert (default.baseline, default.video_method, default.video_team_size) == \
        ("nearest_frontier", "tbde_net", 3)
    assert SimRunConfig(team_sizes=[2]).video_team_size == 2
    assert SimRunConfig(team_sizes=[4, 2]).video_team_size == 4
    mine = SimRunConfig(methods=["random_frontier", "next_best_view"])
    assert (mine.baseline, mine.video_method) == ("random_frontier", "next_best_view")
    assert SimRunConfig(methods=["next_best_view"]).video_method == "next_best_view"
    with pytest.raises(ConfigError, match=r"video_team_size must be one of team_sizes \[2\], got 3"):
        SimRunConfig(team_sizes=[2], video_team_size=3)
    with pytest.raises(ConfigError, match="video_method must be one of the methods"):
        SimRunConfig(methods=["nearest_frontier"], video_method="tbde_net")
    with pytest.raises(ConfigError, match="baseline must be one of the methods"):
        SimRunConfig(methods=["random_frontier"], baseline="nearest_frontier")


def test_the_papers_tbde_net_is_its_own_row_never_beside_our_network():
    def row(method, engine, time):
        return {"method": method, "team_size": "2", "map_id": "m1", "run": "0", "engine": engine,
                "outcome": "completed", "time_s": str(time), "distance_m": "10", "coverage": "0.99",
                "wall_collisions": "0", "robot_collisions": "0", "stuck_events": "0", "map_agreement": "1",
                "wall_s": "1"}
    rows = [row(m, e, t) for m, t in (("tbde_net", 8), ("nearest_frontier", 10)) for e in ("physics", "grid")]
    lines = table3_markdown(rows).splitlines()
    ours = next(line for line in lines if line.startswith("| 2 | tbde_net |"))
    paper = next(line for line in lines if line.startswith("| 2 | TBDE-Net (paper) |"))
    nf = next(line for line in lines if line.startswith("| 2 | nearest_frontier |"))
    assert ours.endswith("| – |") and paper.endswith("| 31.2, 78.7 |") and nf.endswith("| 39.1, 89.9 |")
    assert "TBDE-Net (paper)" not in table3_markdown([r for r in rows if r["method"] == "nearest_frontier"])
