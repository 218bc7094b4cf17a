"""tbde-eval launcher=ray: the same results.csv as this process, resumption, rows written as the tasks finish,
what travels to a worker, and the launcher's settings failing early. One local Ray instance of 2 CPUs for the
module."""

from __future__ import annotations

import pathlib
import re
import shutil
import sys
import time

import pytest

import tbde.evaluation.sweep as sweep_mod
from tbde.config import ConfigError, RayConfig
from tbde.evaluation import Sweep, SweepError, folder_maps, random_maps, run_sweep
from tbde.evaluation.config import check_launcher
from tbde.evaluation.store import read_rows
from tbde.evaluation.sweep import RESULT_COLUMNS, run_task

# one xdist worker runs this module: its module fixture is built once
pytestmark = pytest.mark.xdist_group("eval_ray")


@pytest.fixture(scope="module")
def ray_instance():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False)
    yield ray
    ray.shutdown()


@pytest.fixture
def sweep(small_world):
    """Two methods, a team of 2, two 100 x 100 maps, one run: four episodes."""
    return Sweep(methods=("nearest_frontier", "random_frontier"), team_sizes=(2,), comm_ranges_m=(5.0,),
                 maps=random_maps(2, 1_000_000, size=100), runs=1, world=small_world())


def without_wall_s(path: pathlib.Path) -> list[str]:
    """The lines of a results.csv without wall_s (the one column that is not a function of the seeds)."""
    drop = RESULT_COLUMNS.index("wall_s")
    return [",".join(f for i, f in enumerate(line.split(",")) if i != drop)
            for line in path.read_text().splitlines()]


@pytest.mark.slow
def test_ray_gives_the_rows_of_this_process_and_resumes(tmp_path, sweep, ray_instance, monkeypatch):
    run_sweep(sweep, tmp_path / "local", workers=1, progress=False)
    run_sweep(sweep, tmp_path / "ray", launcher="ray", progress=False)
    for name in ("results.csv", "curves.csv"):
        assert without_wall_s(tmp_path / "ray" / name) == without_wall_s(tmp_path / "local" / name), name
    # Resumption: two rows kept, a third cut short by a kill; Ray runs the two missing episodes only.
    resumed = tmp_path / "resumed"
    resumed.mkdir()
    shutil.copy(tmp_path / "local" / "sweep.json", resumed)
    shutil.copy(tmp_path / "local" / "curves.csv", resumed)
    lines = (tmp_path / "local" / "results.csv").read_text().splitlines(keepends=True)
    (resumed / "results.csv").write_text("".join(lines[:3]) + lines[3][:-9])
    ran = tmp_path / "ran"
    ran.mkdir()
    real = run_task

    def marking(sw, task):  # pickled by value into the Ray worker: marks each episode it runs
        (ran / f"{task.method}-{task.map_id}").touch()
        return real(sw, task)

    monkeypatch.setattr(sweep_mod, "run_task", marking)
    run_sweep(sweep, resumed, launcher="ray", progress=False)
    assert sorted(p.name for p in ran.iterdir()) == ["nearest_frontier-1000001", "random_frontier-1000001"]
    assert (resumed / "results.csv").read_text().splitlines()[:3] == [line.rstrip("\n") for line in lines[:3]]
    for name in ("results.csv", "curves.csv"):
        assert without_wall_s(resumed / name) == without_wall_s(tmp_path / "local" / name), name


@pytest.mark.slow
def test_rows_are_written_as_the_ray_tasks_finish(tmp_path, sweep, ray_instance, monkeypatch):
    """The second map's episode (running beside the first one on the other CPU) waits until the first map's
    row is in results.csv: it would wait forever if rows were written at the end."""
    results = tmp_path / "out" / "results.csv"
    real = run_task

    def waiting(sw, task):
        if task.map_id == "1000001":
            deadline = time.monotonic() + 60
            while "1000000" not in {r["map_id"] for r in read_rows(results, RESULT_COLUMNS)}:
                if time.monotonic() > deadline:
                    raise RuntimeError("no row of the first map while the second one ran")
                time.sleep(0.05)
        return real(sw, task)

    monkeypatch.setattr(sweep_mod, "run_task", waiting)
    one = Sweep(**{**sweep.__dict__, "methods": ("nearest_frontier",)})
    rows = run_sweep(one, tmp_path / "out", launcher="ray", progress=False)
    assert [r["map_id"] for r in rows] == ["1000000", "1000001"]  # in task order at the end


@pytest.mark.slow
def test_the_cli_passes_the_launcher_on(tmp_path, ray_instance, monkeypatch):
    """tbde-eval launcher=ray in this process: it uses the module's Ray instance (a caller's connection)."""
    from tbde.cli.evaluate import main

    out = tmp_path / "cli"
    monkeypatch.setattr(sys, "argv", [
        "tbde-eval", f"out={out}", "launcher=ray", "n_maps=1", "runs=1", "team_sizes=[2]",
        "methods=[nearest_frontier]", "map_size=100", "env.sensor_range_m=4.0", "progress=false",
        f"hydra.run.dir={tmp_path / 'hydra'}", "hydra.output_subdir=null",
    ])
    seen = []
    import tbde.evaluation.resumable as resumable

    real = resumable.run_tasks
    monkeypatch.setattr(resumable, "run_tasks", lambda *a: seen.append(a[5:]) or real(*a))
    main()
    assert seen == [("ray", RayConfig())]
    assert len(read_rows(out / "results.csv", RESULT_COLUMNS)) == 1


@pytest.mark.slow
def test_tbde_sim_runs_on_ray_too(tmp_path, ray_instance):
    from tbde.evaluation.sim_protocol import COLUMNS, SimSweep, run_sim_sweep
    from tbde.physics.sim_config import SimConfig

    sweep = SimSweep(methods=("nearest_frontier",), team_sizes=(2,), maps=random_maps(2, 11, 64), runs=1,
                     sim=SimConfig(physics={"lidar": {"range_m": 3.0}}), start_spread_m=3.0)
    local = run_sim_sweep(sweep, tmp_path / "local", workers=1, progress=False)
    on_ray = run_sim_sweep(sweep, tmp_path / "ray", launcher="ray", progress=False)

    def rows(path):  # in the order the tasks finished
        return sorted(tuple(v for k, v in r.items() if k != "wall_s") for r in read_rows(path, COLUMNS))

    assert len(on_ray) == len(local) == 4
    assert rows(tmp_path / "ray" / "results.csv") == rows(tmp_path / "local" / "results.csv")


@pytest.mark.slow
def test_a_ray_task_carries_its_maps_and_checkpoints(tmp_path, small_world, map_folder):
    """A worker needs neither the map folder nor the checkpoint file: both travel with the task."""
    import numpy as np
    import torch

    from tbde.evaluation.launch import _ray_task, _shipped
    from tbde.methods.tbde_net import SHIPPED_CHECKPOINT

    img = np.full((80, 80), 255, np.uint8)
    img[0, :] = img[-1, :] = img[:, 0] = img[:, -1] = 0
    img[30:50, 30:50] = 0
    folder = map_folder("maps", room=img)
    ckpt = tmp_path / "policy.pt"
    shutil.copy(SHIPPED_CHECKPOINT, ckpt)
    sweep = Sweep(methods=("tbde_net",), team_sizes=(2,), comm_ranges_m=(5.0,), maps=folder_maps(folder),
                  runs=1, world=small_world(), method_params={"tbde_net": {"checkpoint": str(ckpt)}})
    task = sweep.tasks()[0]
    threads = torch.get_num_threads()
    try:
        expected, _ = run_task(sweep, task)
        payload = _shipped(sweep)
        shutil.rmtree(folder)
        ckpt.unlink()
        sweep_mod._load_map.cache_clear()
        got, _ = _ray_task(run_task, payload, task)
    finally:
        torch.set_num_threads(threads)  # a worker runs one torch thread; this test process goes on
    got.pop("wall_s"), expected.pop("wall_s")
    assert got == expected


@pytest.mark.slow
def test_the_launcher_settings_fail_early(compose_cfg, monkeypatch, tmp_path, sweep):
    cfg = compose_cfg("eval", "launcher=ray", "ray.address=auto")
    assert (cfg.launcher, cfg.ray.address, cfg.ray.num_cpus) == ("ray", "auto", None)
    with pytest.raises(ConfigError, match=r"launcher must be one of \['local', 'ray'\], got 'dask'"):
        compose_cfg("eval", "launcher=dask")
    with pytest.raises(ConfigError, match="launcher must be one of"):
        compose_cfg("sim", "launcher=dask")  # tbde-sim shares the launcher
    with pytest.raises(ConfigError, match="ray.num_cpus must be null when ray.address names a running"):
        compose_cfg("eval", "launcher=ray", "ray.address=auto", "ray.num_cpus=4")
    with pytest.raises(ConfigError, match="ray.num_cpus must be null or an integer >= 1"):
        check_launcher("ray", RayConfig(num_cpus=0))
    ray = pytest.importorskip("ray")
    if not ray.is_initialized():

        def no_cluster(**kw):  # what ray.init(address="auto") raises on a machine outside any cluster
            raise ConnectionError("Could not find any running Ray instance.")

        monkeypatch.setattr(ray, "init", no_cluster)
        with pytest.raises(SweepError, match="ray.address='auto': no Ray cluster to run on"):
            run_sweep(sweep, tmp_path / "auto", launcher="ray", ray=RayConfig(address="auto"), progress=False)
    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    missing = re.escape('launcher=ray needs Ray, which is not installed: pip install "tbde[ray]"')
    with pytest.raises(ConfigError, match=missing):
        compose_cfg("eval", "launcher=ray")
    monkeypatch.setattr(sweep_mod, "run_task", lambda *a: pytest.fail("an episode ran"))
    with pytest.raises(ConfigError, match="launcher=ray needs Ray"):
        run_sweep(sweep, tmp_path, launcher="ray", progress=False)
    assert not (tmp_path / "results.csv").exists()
