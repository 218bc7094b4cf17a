"""The world's incremental frontiers and reachability (tbde/world/incremental.py) change no episode:
every decision's targets, every goal and the final metrics equal those of the from-scratch
computation (`ExplorationWorld._reference`), and the tile kernels equal their whole-map references."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from tbde.methods import make_method
from tbde.methods.episode import run_episode
from tbde.world import ExplorationWorld, WorldConfig, random_map
from tbde.world import tiles as tk
from tbde.world.cells import FREE, OBSTACLE, UNKNOWN
from tbde.world.frontiers import _nearest_free, frontier_mask, frontier_targets
from tbde.world.incremental import TILE_SHIFT, WorldIndex
from tbde.world.shortest_paths import Planner, reachable_from, traversable_mask


def replay(reference: bool, size: int, seed: int, config: WorldConfig, method: str):
    """Every decision's (robot, targets, cluster sizes and ids, labels) and goals, and the metrics."""
    world = ExplorationWorld(random_map(seed, size=size), config, seed=seed)
    world._reference = reference
    log = []

    def on_step(w, goals):
        if goals is None:
            return
        for robot in w.asking:
            t = w.targets(robot)
            log.append((robot, t.cells.tolist(), t.cluster_sizes.tolist(), t.cluster_ids.tolist(),
                        t.labels.tobytes(), t.cluster_cells(0).tolist()))
        log.append(sorted(goals.items()))

    params = {"seed": 5} if method == "random_frontier" else {}
    m = run_episode(world, make_method(method, **params), seed=seed, on_step=on_step)
    return log, m, world


def assert_same_episode(size, seed, config, method):
    (log_a, m_a, w_a), (log_b, m_b, w_b) = (replay(ref, size, seed, config, method) for ref in (True, False))
    assert len(log_a) == len(log_b) > 2
    for i, (a, b) in enumerate(zip(log_a, log_b, strict=True)):
        assert a == b, f"decision record {i} differs"
    assert m_a.summary() == m_b.summary()
    np.testing.assert_array_equal(m_a.progress_coverage, m_b.progress_coverage)
    np.testing.assert_array_equal(w_a.global_map, w_b.global_map)


FAST = [  # (pipeline, robots, comm range m, method)
    ("robust", 2, math.inf, "nearest_frontier"),
    ("robust", 3, 3.0, "nearest_frontier"),
    ("robust", 2, 3.0, "coordinated_utility"),
    ("paper", 2, math.inf, "nearest_frontier"),
    ("paper", 3, 3.0, "planning_based"),
]
WIDE = [(p, n, c, m) for p in ("robust", "paper") for n in (1, 2, 4) for c in (math.inf, 2.5)
        for m in ("nearest_frontier", "assignment", "random_frontier")]


@pytest.mark.parametrize(("pipeline", "robots", "comm", "method"), FAST)
def test_episodes_equal_the_reference(pipeline, robots, comm, method):
    config = WorldConfig(n_robots=robots, comm_range_m=comm, sensor_range_m=2.5, frontier_pipeline=pipeline)
    assert_same_episode(64, 10 + robots, config, method)


@pytest.mark.slow
@pytest.mark.parametrize(("pipeline", "robots", "comm", "method"), WIDE)
def test_more_episodes_equal_the_reference(pipeline, robots, comm, method):
    config = WorldConfig(n_robots=robots, comm_range_m=comm, sensor_range_m=3.0, frontier_pipeline=pipeline,
                         robot_radius_m=0.25 if robots == 4 else 0.15, min_frontier_size=4)
    assert_same_episode(90, 20 + robots, config, method)


# ------------------------------------------------------------------------------------- tile kernels
def cv2_labels(mask):
    return cv2.connectedComponents(mask, connectivity=8, ltype=cv2.CV_32S)


def test_clusters_are_numbered_as_opencv_numbers_them():
    rng = np.random.default_rng(0)
    for _ in range(300):
        h, w = rng.integers(1, 50, 2)
        mask = (rng.random((h, w)) < rng.choice([0.05, 0.2, 0.5])).astype(np.uint8)
        cells = rng.permutation(np.flatnonzero(mask))  # any order
        scratch = np.zeros(h * w, np.int32)
        labels, n_labels, sizes, centroids = tk.label_clusters(mask, cells.astype(np.int64), scratch)
        n_want, want = cv2_labels(mask)
        assert n_labels == n_want and not scratch.any()
        np.testing.assert_array_equal(labels, want.ravel()[cells])
        for lab in range(1, n_labels):
            rr, cc = np.nonzero(want == lab)
            assert sizes[lab] == rr.size
            np.testing.assert_array_equal(centroids[lab], [rr.sum() / rr.size, cc.sum() / cc.size])


def test_nearest_free_by_rings_equals_the_whole_map_scan():
    rng = np.random.default_rng(1)
    for _ in range(200):
        h, w = rng.integers(1, 40, 2)
        known = rng.choice(np.array([UNKNOWN, OBSTACLE, FREE], np.uint8), size=(h, w),
                           p=rng.dirichlet(np.ones(3)))
        k = int(rng.integers(1, 6))
        centroids = np.column_stack([rng.integers(0, h, k) + rng.choice([0, 0.5, 1 / 3, 0.9], k),
                                     rng.integers(0, w, k) + rng.choice([0, 0.5, 0.25], k)])
        centroids = np.minimum(centroids, [h - 1, w - 1])
        centroids[0] = 0
        sizes = rng.integers(1, 4, k)
        np.testing.assert_array_equal(tk.nearest_free(known, centroids, sizes, 2),
                                      _nearest_free(known, centroids, sizes, 2))


@pytest.mark.parametrize("pipeline", ["robust", "paper"])
@pytest.mark.parametrize("radius", [0.5, 1.5, 2.9])
def test_index_follows_random_changes(pipeline, radius):
    """After every batch of random changes (known cells, dead marks), the index's traversable mask,
    frontier mask, reachability and targets equal the from-scratch ones."""
    rng = np.random.default_rng(int(radius * 10) + len(pipeline))
    h, w = 45, 61
    truth = np.where(random_map(4, size=61).occupied[:h], OBSTACLE, FREE).astype(np.uint8)
    maps = np.zeros((1, h, w), np.uint8)
    dead = np.zeros((1, h, w), np.uint8)
    glob, glob_dead = np.zeros((h, w), np.uint8), np.zeros((h, w), np.uint8)
    index = WorldIndex((h, w), 1, pipeline, radius, Planner((h, w)))
    index.reset(maps, dead, glob, glob_dead)
    ntc = ((w - 1) >> TILE_SHIFT) + 1
    for step in range(25):
        r, c = rng.integers(0, h), rng.integers(0, w)
        rad = rng.integers(1, 9)
        rr, cc = np.mgrid[max(r - rad, 0) : min(r + rad + 1, h), max(c - rad, 0) : min(c + rad + 1, w)]
        pick = rng.random(rr.shape) < 0.7
        rr, cc = rr[pick], cc[pick]
        new = maps[0, rr, cc] == UNKNOWN
        rr, cc = rr[new], cc[new]
        maps[0, rr, cc] = truth[rr, cc]
        changed = [rr * w + cc]
        if step % 4 == 3:  # some dead frontier cells
            cells = np.flatnonzero(frontier_mask(maps[0], pipeline, dead[0]))
            cells = rng.choice(cells, min(cells.size, 5), replace=False) if cells.size else cells
            dead[0].flat[cells] = 1
            index.touch([0], cells)
        for q in np.concatenate(changed):  # what the tick loop flags
            qr, qc = divmod(int(q), w)
            m = index.margin
            for tr in range(max(qr - m, 0) >> TILE_SHIFT, (min(qr + m, h - 1) >> TILE_SHIFT) + 1):
                for tc in range(max(qc - m, 0) >> TILE_SHIFT, (min(qc + m, w - 1) >> TILE_SHIFT) + 1):
                    index.dirty[0, tr * ntc + tc] = 1
        trav = traversable_mask(maps[0], index.kernel)
        np.testing.assert_array_equal(index.traversable(0), trav)
        np.testing.assert_array_equal(index.frontier_mask(0), frontier_mask(maps[0], pipeline, dead[0]))
        free = np.flatnonzero(maps[0].ravel() == FREE)
        if free.size == 0:
            continue
        for sources in (rng.choice(free, 1), rng.choice(free, 3)):  # traversable or not
            reach = index.reach(0, sources)
            want = reachable_from(trav, sources)
            np.testing.assert_array_equal(reach.mask(), want)
            probe = rng.choice(h * w, 50)
            np.testing.assert_array_equal(index.reach(0, sources).contains(probe), want.ravel()[probe])
            for min_size in (1, 4):
                got = index.targets(0, index.reach(0, sources), min_size)
                ref = frontier_targets(maps[0], want, pipeline, min_size, dead[0])
                for field in ("cells", "cluster_sizes", "cluster_ids", "labels"):
                    np.testing.assert_array_equal(getattr(got, field), getattr(ref, field))


def test_a_stale_reach_is_refused():
    h = w = 20
    maps = np.zeros((1, h, w), np.uint8)
    maps[0, 5:15, 5:15] = FREE
    index = WorldIndex((h, w), 1, "robust", 1.0, Planner((h, w)))
    index.reset(maps, np.zeros_like(maps), np.zeros((h, w), np.uint8), np.zeros((h, w), np.uint8))
    index.dirty[0] = 1
    reach = index.reach(0, [10 * w + 10])
    assert reach.contains(np.array([6 * w + 6]))[0]
    maps[0, 3, 3] = FREE
    index.dirty[0] = 1
    index.traversable(0)  # the index moves on
    with pytest.raises(RuntimeError, match="changed"):
        reach.contains(np.array([6 * w + 6]))
