"""Fixtures shared by the test modules: tiny and small maps, their worlds, the tiny Hydra training
configs and folders of hand-drawn map images.

Two sizes of world recur:

* tiny: 40 x 40 maps (4 m) and a 1.5 m LiDAR, the ``preset=smoke`` training world (training,
  PettingZoo);
* small: 120 x 120 maps (12 m) and a 4 m LiDAR with 5-cell frontier clusters, which leaves
  something to explore in a fraction of a second (classical methods, the world, the sweeps).

The factories take keywords that override the defaults, e.g. ``tiny_world(n_robots=3)``.

The ``slow`` marker (registered in pyproject.toml) marks the end-to-end training runs, the
multi-process and CLI tests and the few others over about a second: ``make test`` runs everything,
``make test-fast`` (``pytest -m "not slow"``, on every core) the rest in about 30 s on 2 cores.
"""

from __future__ import annotations

import functools
import os
import pathlib

import cv2
import numpy as np
import pytest

from tbde.world import WorldConfig, random_map

# Under pytest-xdist every core runs a worker: torch's default of one thread per core in each worker would
# put 4 threads on 2 cores (a test ~15x slower). One thread each, set before any test module imports torch.
if os.environ.get("PYTEST_XDIST_WORKER"):
    for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_var, "1")

#: the side of the tiny maps in cells (the smoke preset's map_size)
TINY_SIZE = 40
#: the side of the small maps in cells
SMALL_SIZE = 120


# ------------------------------------------------------------------------------------------ maps
@pytest.fixture(scope="session")
def tiny_map():
    """``tiny_map(seed)``: the 40 x 40 random map of that seed (built once; a GridMap is read-only)."""
    return functools.cache(lambda seed: random_map(seed, size=TINY_SIZE))


@pytest.fixture(scope="session")
def tiny_maps(tiny_map):
    """The two tiny maps of seeds 0 and 1."""
    return [tiny_map(0), tiny_map(1)]


@pytest.fixture(scope="session")
def small_map():
    """``small_map(seed)``: the 120 x 120 random map of that seed (built once)."""
    return functools.cache(lambda seed: random_map(seed, size=SMALL_SIZE))


# ---------------------------------------------------------------------------------------- worlds
@pytest.fixture(scope="session")
def tiny_world():
    """``tiny_world(**overrides)``: the WorldConfig of the tiny maps (1.5 m LiDAR)."""

    def make(**overrides) -> WorldConfig:
        return WorldConfig(**{"sensor_range_m": 1.5, **overrides})

    return make


@pytest.fixture(scope="session")
def small_world():
    """``small_world(**overrides)``: the WorldConfig of the small maps (4 m LiDAR, 5-cell clusters)."""

    def make(**overrides) -> WorldConfig:
        return WorldConfig(**{"sensor_range_m": 4.0, "min_frontier_size": 5, **overrides})

    return make


# --------------------------------------------------------------------------------------- configs
@pytest.fixture(scope="session")
def compose_cfg():
    """``compose_cfg(name, *overrides)``: tbde/configs/<name>.yaml composed with Hydra overrides, as the
    typed object (``compose_cfg("train", "preset=cpu_small")``)."""
    # Imported here: tbde.cli pulls in torch, which the world-only test modules do without.
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from tbde.cli.configs import CONFIG_DIR  # also registers the config schemas

    def make(name: str, *overrides: str):
        with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
            return OmegaConf.to_object(compose(name, overrides=list(overrides)))

    return make


@pytest.fixture(scope="session")
def tiny_cfg(compose_cfg):
    """``tiny_cfg(out, *overrides)``: the smoke-preset training config (seconds per run) writing to out."""

    def make(out, *overrides: str):
        return compose_cfg("train", "preset=smoke", f"out={out}", *overrides)

    return make


# ----------------------------------------------------------------------------------- map folders
@pytest.fixture
def map_folder(tmp_path):
    """``map_folder(name, **images)``: a new folder tmp_path/name holding one PNG per keyword
    (``room=array`` writes room.png; uint8, 255 free, 0 obstacle), returned as a path."""

    def make(name: str, **images: np.ndarray) -> pathlib.Path:
        folder = tmp_path / name
        folder.mkdir()
        for stem, img in images.items():
            assert cv2.imwrite(str(folder / f"{stem}.png"), img)
        return folder

    return make
