"""The package outside a source checkout (issue 21): the wheel ships the configs and the checkpoints, so
its console scripts, installed into a folder of their own, run from an empty folder, no checkout in sight."""

from __future__ import annotations

import json
import os
import pathlib
import shutil
import subprocess
import sys
from importlib.metadata import version

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
TINY = ["map_size=40", "env.sensor_range_m=1.5"]


# one xdist worker runs this module: its module fixture is built once
pytestmark = pytest.mark.xdist_group("wheel")


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """``pip wheel`` of a copy of the source (so nothing is built in the checkout), installed with
    ``pip install --target``: {"site": the install folder, "bin": its console scripts, "run": a runner}."""
    setuptools = version("setuptools")
    assert int(setuptools.split(".")[0]) >= 77, (
        f"setuptools {setuptools} here; the build needs >=77 (the dev extra pins it) to build offline")
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / name, src / name)
    shutil.copytree(REPO / "tbde", src / "tbde", ignore=shutil.ignore_patterns("__pycache__", "*.nb[ic]"))
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run([*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(tmp / "dist"), str(src)],
                   check=True, cwd=tmp)
    (wheel,) = (tmp / "dist").glob("tbde-*.whl")
    site = tmp / "site"
    subprocess.run([*pip, "install", "--no-deps", "--target", str(site), str(wheel)], check=True, cwd=tmp)
    empty = tmp / "empty"
    empty.mkdir()
    # the dependencies come from this environment; tbde only from the install folder (PYTHONPATH comes
    # before site-packages and before the editable install's finder, and the checkout is not the cwd).
    # One torch thread: on 2 busy cores the default threads made the smoke run 20x slower.
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"} | {
        "PYTHONPATH": str(site), "OMP_NUM_THREADS": "1", "WANDB_MODE": "disabled"}

    def run(*argv: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, *argv], cwd=empty, env=env, capture_output=True, text=True,
                              timeout=300)

    yield {"site": site, "bin": site / "bin", "run": run, "empty": empty, "out": tmp / "out"}


def _ok(done: subprocess.CompletedProcess) -> None:
    assert done.returncode == 0, f"exit {done.returncode}\n{done.stdout[-2000:]}\n{done.stderr[-4000:]}"


@pytest.mark.slow
def test_the_wheel_ships_the_configs_and_checkpoints_and_its_commands_run_from_an_empty_folder(installed):
    site, bin_, run, out = installed["site"], installed["bin"], installed["run"], installed["out"]
    for data in ("configs/train.yaml", "configs/preset/smoke.yaml", "configs/protocol/paper.yaml",
                 "checkpoints/tbde_candidates_paper.pt", "checkpoints/dme_drl_paper.pt"):
        assert (site / "tbde" / data).is_file(), data
    assert sorted(p.name for p in bin_.iterdir()) == ["tbde-eval", "tbde-explore", "tbde-sim", "tbde-train"]

    where = run("-c", "import tbde; print(tbde.__file__)")
    _ok(where)
    assert pathlib.Path(where.stdout.strip()).is_relative_to(site), where.stdout

    _ok(run(str(bin_ / "tbde-explore"), *TINY, f"out={out / 'explore'}"))
    assert (out / "explore" / "metrics.json").is_file()

    # nearest frontier and the shipped TBDE-Net checkpoint, which must be the wheel's
    _ok(run(str(bin_ / "tbde-eval"), *TINY, "n_maps=1", "methods=[nearest_frontier,tbde_net]",
            "team_sizes=[2]", "comm_ranges_m=[5]", "runs=1", "workers=1", "progress=false",
            f"out={out / 'eval'}"))
    assert {"results.csv", "table.md", "sweep.json"} <= {p.name for p in (out / "eval").iterdir()}
    checkpoint = json.loads((out / "eval" / "sweep.json").read_text())["inputs"]["checkpoints"]["tbde_net"]
    assert pathlib.Path(checkpoint["file"]) == site / "tbde" / "checkpoints" / "tbde_candidates_paper.pt"

    _ok(run(str(bin_ / "tbde-train"), "preset=smoke", "progress=false", f"out={out / 'train'}"))
    assert (out / "train" / "checkpoints" / "last.pt").is_file()
    assert (out / "train" / "config.yaml").is_file()

    assert not any(installed["empty"].iterdir()), "a command wrote into its working folder"
