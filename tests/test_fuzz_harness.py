"""bench/fuzz.py itself: a few episodes come out clean, and its checks do catch a broken world."""

from __future__ import annotations

import csv
import json
import pathlib
import sys

import numpy as np
import pytest

BENCH = pathlib.Path(__file__).resolve().parents[1] / "bench"
sys.path.insert(0, str(BENCH))

import fuzz  # noqa: E402
from fuzz_cases import build_map, draw_case  # noqa: E402

from tbde.world import WorldConfig  # noqa: E402
from tbde.world.cells import FREE, OBSTACLE  # noqa: E402
from tbde.world.world import ExplorationWorld  # noqa: E402


def test_five_episodes_are_clean(tmp_path):
    summary = fuzz.fuzz(5, seed=1, workers=0, out=str(tmp_path), rerun_every=2, progress=False)
    assert (summary["crashes"], summary["hangs"], summary["violations"]) == (0, 0, 0), summary
    assert summary["reruns"] == 3 and sum(summary["outcomes"].values()) + summary["refused"] == 5
    rows = list(csv.DictReader(open(tmp_path / "episodes.csv")))
    assert sorted(int(r["seed"]) for r in rows) == [1, 2, 3, 4, 5]
    assert json.loads((tmp_path / "summary.json").read_text()) == summary


def test_cases_are_reproducible_and_valid():
    for seed in range(40):
        case = draw_case(seed)
        assert case == draw_case(seed)
        WorldConfig(**case["config"])  # every drawn config is valid
    kinds = {draw_case(s)["map"]["kind"] for s in range(40)}
    assert kinds == {"paper", "noise", "rooms", "floor_plan", "image"}


@pytest.mark.parametrize("fmt", ["png", "pgm", "yaml", "png16", "png_rgba", "png_rgb"])
def test_imported_images_match_what_was_written(tmp_path, fmt):
    spec = {"kind": "image", "seed": 5, "resolution": 0.1, "pattern": "rooms", "format": fmt,
            "negate": fmt == "pgm", "unknown": 0.03, "size": [30, 41], "room": [4, 12], "gap": [1, 3],
            "door_p": 0.8, "wall": True}
    grid, problem = build_map(spec, str(tmp_path))
    assert problem is None and grid.shape == (30, 41)


def _world():
    case = {"map": {"kind": "paper", "seed": 3, "resolution": 0.1, "size": [40, 40], "n_obstacles": None}}
    grid, _ = build_map(case["map"])
    world = ExplorationWorld(grid, WorldConfig(n_robots=2, sensor_range_m=1.5), seed=0)
    world.reset()
    return world


def test_checker_catches_a_known_cell_that_disagrees_with_the_truth():
    world = _world()
    check = fuzz.Checker(world)
    check(world, {})
    r, c = np.argwhere(world.global_map == FREE)[0]
    world._global[r, c] = OBSTACLE
    with pytest.raises(fuzz.Violation, match="global map") as err:
        check(world, {})
    assert err.value.kind == "known_cell_wrong"


def test_checker_catches_a_forgotten_cell():
    world = _world()
    check = fuzz.Checker(world)
    check(world, {})
    r, c = np.argwhere(world.local_map(1) != 0)[0]
    world._maps[1, r, c] = 0
    with pytest.raises(fuzz.Violation, match="robot 1's map") as err:
        check(world, {})
    assert err.value.kind == "known_area_shrank"


def test_checker_catches_a_robot_where_it_does_not_fit():
    world = _world()
    check = fuzz.Checker(world)
    r, c = world.cells()[0]
    check.fits[r, c] = False
    with pytest.raises(fuzz.Violation, match="robot 0") as err:
        check(world, {})
    assert err.value.kind == "robot_does_not_fit"


def test_replay_reports_a_clean_case(capsys):
    result = fuzz.replay(1, 0.12)
    assert result["status"] in ("ok", "refused") and not result["violations"]
    assert '"seed": 1' in capsys.readouterr().err


@pytest.mark.slow
def test_watchdog_kills_a_hung_episode_and_goes_on():
    """A budget no episode can meet: each case is a hang, and its worker is killed and replaced."""
    pool = fuzz.Pool(1, timeout_s=1e-3)
    try:
        results = list(pool.run([(draw_case(7), False), (draw_case(8), False)]))
    finally:
        pool.close()
    assert [r["status"] for r in results] == ["hang", "hang"]
    assert [r["seed"] for r in results] == [7, 8]
    assert not pool.slots[0]["proc"].is_alive()
