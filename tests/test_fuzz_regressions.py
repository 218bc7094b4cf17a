"""Cases bench/fuzz.py found, minimised (one robot, nearest frontier, default reward and comm), each run
through the fuzz harness's checks. The `fuzz_seed` is the case's seed in ``bench/fuzz.py --replay``."""

from __future__ import annotations

import math
import pathlib
import sys

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "bench"))

import fuzz  # noqa: E402


def _case(fuzz_seed: int, world_seed: int, map_spec: dict, **config) -> dict:
    config = {"n_robots": 1, "comm_range_m": math.inf, "completion_coverage": 0.99,
              "frontier_pipeline": "robust", **config}
    return {"seed": fuzz_seed, "world_seed": world_seed, "map": map_spec, "config": config,
            "method": {"name": "nearest_frontier", "params": {}}}


#: A robot plans through cells whose clearance disk holds cells it has not seen (unknown counts as free)
#: and checks its path only after each tick's scan, so it could end a tick nearer than its radius to an
#: obstacle: a LiDAR that does not reach one cell past the robot's radius (451), or a step per tick that
#: carries the robot round a corner it could not see behind (297: 4 cells a tick, 221: 21). The world now
#: refuses both (a robot moves at most one cell per tick; its LiDAR reaches 2 radii + 1.42 cells).
UNSEEN_CLEARANCE = {
    451: _case(451, 299548237, {"kind": "image", "seed": 409600247, "resolution": 0.1, "pattern": "noise",
                                "format": "png_rgb", "negate": True, "unknown": 0.006, "size": [70, 31],
                                "density": 0.108, "blur": 1.064, "wall": True},
               sensor_range_m=0.308, speed_mps=0.378, robot_radius_m=0.228, dt_s=0.05, min_frontier_size=6),
    297: _case(297, 923427380, {"kind": "noise", "seed": 591422788, "resolution": 0.1, "size": [28, 21],
                                "density": 0.409, "blur": 3.251, "wall": True},
               sensor_range_m=0.389, speed_mps=1.233, robot_radius_m=0.201, dt_s=0.332),
    221: _case(221, 171205467, {"kind": "image", "seed": 563900423, "resolution": 0.05, "pattern": "paper",
                                "format": "yaml", "negate": False, "unknown": 0.01, "size": [108, 108],
                                "n_obstacles": 11},
               sensor_range_m=3.178, speed_mps=2.49, robot_radius_m=0.122, dt_s=0.424),
}


REFUSED_FIELD = {451: "sensor_range_m", 297: "speed_mps", 221: "speed_mps"}


@pytest.mark.parametrize("fuzz_seed", sorted(UNSEEN_CLEARANCE))
def test_configs_whose_robots_could_overlap_unseen_obstacles_are_refused(fuzz_seed):
    result = fuzz.run_case(UNSEEN_CLEARANCE[fuzz_seed])
    assert result["status"] == "refused" and REFUSED_FIELD[fuzz_seed] in result["error"], result


def _keeping_up(case: dict) -> dict:
    """The same case with a step of at most one cell per tick and a LiDAR that reaches past the robot."""
    config, res = dict(case["config"]), case["map"]["resolution"]
    config["speed_mps"] = min(config["speed_mps"], math.floor(1000 * res / config["dt_s"]) / 1000)
    config["sensor_range_m"] = max(config["sensor_range_m"],
                                   math.ceil(1000 * (2 * config["robot_radius_m"] + 1.5 * res)) / 1000)
    return {**case, "config": config}


@pytest.mark.parametrize("fuzz_seed", sorted(UNSEEN_CLEARANCE))
def test_the_same_cases_with_sensing_that_keeps_up_break_no_invariant(fuzz_seed):
    """Maps agree with the truth, nothing known is forgotten, every robot fits where it stands at every
    tick, the time cap holds, reruns are identical."""
    result = fuzz.run_case(_keeping_up(UNSEEN_CLEARANCE[fuzz_seed]), rerun=True)
    assert result["status"] == "ok", result


#: Seed 711 of the 10k run: a robot part way into a segment whose end its last scan had just found next to
#: a wall finished the segment anyway (it now turns back to the cell it came from).
TURN_BACK = {"seed": 711, "world_seed": 1337289165,
             "map": {"kind": "image", "seed": 657895594, "resolution": 0.1, "pattern": "paper",
                     "format": "png", "negate": False, "unknown": 0.027, "size": [31, 31],
                     "n_obstacles": None},
             "config": {"n_robots": 1, "sensor_range_m": 0.358, "comm_range_m": 1.527, "speed_mps": 2.431,
                        "robot_radius_m": 0.103, "start_spread_m": 0.904, "dt_s": 0.04, "max_time_s": 108.889,
                        "completion_coverage": 0.99, "frontier_pipeline": "robust", "min_frontier_size": 22},
             "method": {"name": "random_frontier", "params": {"seed": 3}}}


def test_a_robot_turns_back_from_a_cell_where_it_no_longer_fits():
    result = fuzz.run_case(TURN_BACK, rerun=True)
    assert result["status"] == "ok", result
