"""The anchors' protocols (issue 23): ``protocol=ariadne`` and ``protocol=marvel`` set their world, and every
episode records their metrics (total and longest robot's travel, the distances at 90 % explored)."""

from __future__ import annotations

import math
import sys

import cv2
import numpy as np
import pytest

from tbde.config import ConfigError
from tbde.evaluation.anchors import ANCHOR_COLUMNS, anchor_metrics, anchors_markdown, world_anchor_metrics
from tbde.evaluation.store import read_rows, write_rows
from tbde.evaluation.sweep import RESULT_COLUMNS
from tbde.world import ExplorationWorld, GridMap, WorldConfig

WALL, FREE, START = 127, 195, 208  # DungeonMaps grey levels (tbde.world.map_sets)
RES = 0.4


# ------------------------------------------------------------------------------------------- protocols
def test_each_protocol_composes_with_its_documented_world(compose_cfg):
    ariadne = compose_cfg("eval", "protocol=ariadne", "maps=dungeon:/maps")
    assert (ariadne.team_sizes, ariadne.comm_ranges_m, ariadne.runs) == ([1], [math.inf], 1)
    env = ariadne.env
    assert (env.sensor_range_m, env.start, env.completion_coverage, env.completion_unknown_m2,
            env.max_time_s) == (16.0, "map", None, 10.0, 1205.0)
    assert ariadne.methods == ["nearest_frontier", "next_best_view", "planning_based"]

    marvel = compose_cfg("eval", "protocol=marvel", "maps=dungeon:/maps")
    assert (marvel.team_sizes, marvel.comm_ranges_m, marvel.runs) == ([4], [math.inf], 1)
    env = marvel.env
    assert (env.sensor_range_m, env.start, env.completion_coverage, env.completion_unknown_m2,
            env.max_time_s) == (10.0, "map", 0.99, None, 1448.0)

    # the command line still wins, and the other protocols are untouched
    mine = compose_cfg("eval", "protocol=marvel", "maps=dungeon:/maps", "team_sizes=[2]",
                       "env.sensor_range_m=5")
    assert mine.team_sizes == [2] and mine.env.sensor_range_m == 5 and mine.env.start == "map"
    paper = compose_cfg("eval", "protocol=paper")
    assert paper.env.start == "random" and paper.env.completion_unknown_m2 is None


@pytest.mark.parametrize("protocol", ["ariadne", "marvel"])
def test_a_protocol_needs_a_folder_of_its_maps(compose_cfg, protocol):
    for maps in ("random", "/some/folder", "houseexpo:/some/folder"):
        with pytest.raises(ConfigError, match=r"maps must be a folder of dungeon maps, maps=dungeon:"):
            compose_cfg("eval", f"protocol={protocol}", f"maps={maps}")


def test_the_unknown_area_rule_and_the_share_rule():
    cfg = WorldConfig(completion_coverage=None, completion_unknown_m2=10.0)
    assert cfg.covered_count(1000, RES) == 1000 - 62  # 10 m^2 of 0.16 m^2 cells: 62 may stay unknown
    assert cfg.covered_count(1000, 0.2) == 1000 - 250  # ARiADNE's 250 pixels at 0.2 m
    assert cfg.covered_count(40, RES) == 0  # a map smaller than the allowance: done at once
    both = WorldConfig(completion_coverage=0.99, completion_unknown_m2=10.0)
    assert both.covered_count(1000, RES) == 938 and both.covered_count(10_000, RES) == 9900  # either rule
    assert WorldConfig(completion_coverage=None).covered_count(1000, RES) == -1
    assert WorldConfig().covered_count(1000, RES) == 990
    for bad in (-1.0, math.inf, math.nan, "10", True):
        with pytest.raises(ConfigError, match="completion_unknown_m2"):
            WorldConfig(completion_unknown_m2=bad)


# --------------------------------------------------------------------------------------------- metrics
def test_anchor_metrics_on_hand_made_trails():
    # robot 0: 3 cells right, then 1 down (4 cells); robot 1: 2 diagonal steps, then stays
    trails = np.array([
        [(5, 5), (5, 6), (5, 7), (5, 8), (6, 8)],
        [(2, 2), (3, 3), (4, 4), (4, 4), (4, 4)],
    ])
    exact = [1.6, 2 * math.sqrt(2) * RES]
    explored = np.array([0.4, 0.7, 0.91, 0.95, 1.0])  # above 90 % from tick 2
    m = anchor_metrics(exact, explored, trails, RES)
    assert m["max_robot_m"] == 1.6
    assert m["distance_90_m"] == pytest.approx((2 + 2 * math.sqrt(2)) * RES, abs=1e-3)
    assert m["max_robot_90_m"] == pytest.approx(2 * math.sqrt(2) * RES, abs=1e-3)  # robot 1 led then
    later = anchor_metrics(exact, np.array([0.4, 0.7, 0.9, 0.95, 1.0]), trails, RES)  # 0.9 is not above
    assert later["distance_90_m"] == pytest.approx((3 + 2 * math.sqrt(2)) * RES, abs=1e-3)
    assert later["max_robot_90_m"] == pytest.approx(3 * RES, abs=1e-3)  # robot 0 leads at tick 3
    # the cells stood on run up to half a segment ahead of the robot: never past its exact distance
    assert anchor_metrics([1.0, 0.5], explored, trails, RES)["distance_90_m"] == pytest.approx(0.8 + 0.5)
    never = anchor_metrics([1.6, 1.1], np.array([0.1, 0.5, 0.9, 0.9, 0.9]), trails, RES)
    assert math.isnan(never["distance_90_m"]) and math.isnan(never["max_robot_90_m"])
    start = anchor_metrics([0.0, 0.0], np.full(5, 0.95), trails, RES)  # seen from the start
    assert start["distance_90_m"] == 0.0 == start["max_robot_90_m"]


def corridor(length: int = 40) -> GridMap:
    occupied = np.ones((5, length), bool)
    occupied[2, 1:-1] = False  # one row of free cells: the robot can only go straight
    return GridMap(occupied, resolution=RES, name="corridor")


def corridor_episode(**config):
    from tbde.methods import make_method
    from tbde.methods.episode import run_episode

    cfg = WorldConfig(**{"n_robots": 1, "sensor_range_m": 2.0, "comm_range_m": math.inf,
                         "start_spread_m": None, **config})
    world = ExplorationWorld(corridor(), cfg, seed=0)
    metrics = run_episode(world, make_method("nearest_frontier"), starts=[(2, 1)])
    return world, metrics, world_anchor_metrics(world, metrics)


def test_a_corridor_gives_the_distances_it_must():
    world, m, a = corridor_episode()
    assert m.completed
    assert a["max_robot_m"] == round(m.distance_m, 3)  # one robot: its distance is the team's
    # it drives straight on at 1 m/s: the far end (38 cells away) is seen 2 m before it
    end = world.trajectory(0)[-1]
    assert abs(m.distance_m - (end[1] - 1) * RES) <= RES / 2 + 1e-6
    assert m.distance_m == pytest.approx(m.time_s * 1.0, abs=RES)
    # at 90 % it has driven as far as the time says, to half a cell
    tick = int(np.flatnonzero(m.progress_coverage > 0.9)[0])
    assert a["distance_90_m"] == a["max_robot_90_m"]
    assert a["distance_90_m"] == pytest.approx(m.progress_t[tick] * 1.0, abs=RES / 2 + 0.1)
    assert 0 < a["distance_90_m"] < m.distance_m


def test_success_and_the_90_percent_distance_as_defined():
    _, full, a_full = corridor_episode()
    # the unknown-area rule ends it sooner: at most 0.5 m^2 (3 cells) of the corridor's 38 left unknown
    _, early, a_early = corridor_episode(completion_coverage=None, completion_unknown_m2=0.5)
    assert early.completed and early.distance_m < full.distance_m
    assert round((1 - early.coverage) * 38) == 3
    # 35 of 38 cells is above 90 %: it ended there, so its 90 % distance is its exact distance
    assert a_early["distance_90_m"] == round(early.distance_m, 3)
    assert a_early["distance_90_m"] == pytest.approx(a_full["distance_90_m"], abs=RES / 2)  # the same path
    _, sooner, a_sooner = corridor_episode(completion_coverage=None, completion_unknown_m2=2.0)
    assert sooner.completed and round((1 - sooner.coverage) * 38) == 12  # done before 90 %: no such distance
    assert math.isnan(a_sooner["distance_90_m"])
    # a cap before 90 %: no success, and no 90 % distance
    _, capped, a_capped = corridor_episode(max_time_s=3.0)
    assert not capped.completed and capped.truncated
    assert math.isnan(a_capped["distance_90_m"]) and math.isnan(a_capped["max_robot_90_m"])
    rows = [{"method": "nearest_frontier", "team_size": "1", "comm_range_m": "inf",
             "completed": str(int(m.completed)), "distance_m": str(m.distance_m), "time_s": str(m.time_s),
             **{k: str(v) for k, v in a.items()}}
            for m, a in ((full, a_full), (capped, a_capped))]
    table = anchors_markdown(rows)
    assert "| 1 | nearest_frontier | 2 | 50% |" in table
    assert f"| 1 | {a_full['distance_90_m']:.1f} (0.0) |" in table  # reached 90 % once


def test_a_results_file_without_the_new_columns_still_reads(tmp_path):
    old = [c for c in RESULT_COLUMNS if c not in ANCHOR_COLUMNS]
    row = dict.fromkeys(old, "1") | {"method": "nearest_frontier", "map_id": "a.png", "comm_range_m": "5"}
    write_rows(tmp_path / "results.csv", old, [row], "w")
    (got,) = read_rows(tmp_path / "results.csv", RESULT_COLUMNS)
    assert all(got[c] == "nan" for c in ANCHOR_COLUMNS) and got["time_s"] == "1"


# ------------------------------------------------------------------------------------------ end to end
def dungeon_png(path, seed: int) -> None:
    """A 60 x 60 pixel DungeonMaps-style floor (30 x 30 cells of 0.4 m): two rooms, a door, a start square."""
    img = np.full((60, 60), FREE, np.uint8)
    img[:2], img[-2:], img[:, :2], img[:, -2:] = WALL, WALL, WALL, WALL
    img[:, 30:32] = WALL
    img[20 + 4 * seed:28 + 4 * seed, 30:32] = FREE  # the door
    img[40:48, 8:16] = START  # 8 x 8 pixels: 16 cells once pooled
    assert cv2.imwrite(str(path), img)


@pytest.mark.parametrize("protocol", ["ariadne", "marvel"])
def test_a_protocol_run_writes_the_new_columns(tmp_path, monkeypatch, protocol):
    folder = tmp_path / "dungeon"
    folder.mkdir()
    for seed in (0, 1):
        dungeon_png(folder / f"img_{seed}.png", seed)
    out = tmp_path / "out"
    monkeypatch.setattr(sys, "argv", ["tbde-eval", f"protocol={protocol}", f"maps=dungeon:{folder}",
                                      "methods=[nearest_frontier]", "workers=1", "progress=false",
                                      f"out={out}"])
    from tbde.cli import evaluate

    try:
        evaluate.main()
    except SystemExit as end:
        assert not end.code
    rows = read_rows(out / "results.csv", RESULT_COLUMNS)
    team = 1 if protocol == "ariadne" else 4
    assert len(rows) == 2 and all(int(r["team_size"]) == team and r["comm_range_m"] == "inf" for r in rows)
    for r in rows:
        assert int(r["completed"])
        assert 0 < float(r["max_robot_m"]) <= float(r["distance_m"])
        assert 0 <= float(r["max_robot_90_m"]) <= float(r["distance_90_m"]) <= float(r["distance_m"])
    anchors = (out / "anchors.md").read_text()
    assert f"| {team} | nearest_frontier | 2 | 100% |" in anchors


def test_a_protocols_map_format_is_checked_by_name(compose_cfg):
    for bad in ("-1", "auto", "png"):
        with pytest.raises(ConfigError, match="protocol.map_format must be one of"):
            compose_cfg("eval", f"protocol.map_format={bad}")
    cfg = compose_cfg("eval", "protocol.map_format=houseexpo", "maps=houseexpo:/maps")
    assert cfg.protocol.map_format == "houseexpo"
