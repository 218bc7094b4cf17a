"""Tests for tbde.world.frontiers: the robust and paper frontier pipelines, targets, live-goal checks."""

import cv2
import numpy as np
import pytest

from tbde.world.cells import FREE, OBSTACLE, UNKNOWN
from tbde.world.frontiers import (
    CANNY_HIGH,
    CANNY_LOW,
    FrontierTargets,
    frontier_mask,
    frontier_targets,
    goal_is_live,
    in_live_cluster,
)
from tbde.world.shortest_paths import PathsFrom, Planner, reachable_from

_CHARS = {".": FREE, "#": OBSTACLE, "?": UNKNOWN}


def grid(text: str) -> np.ndarray:
    """A map from a picture: '.' free, '#' obstacle, '?' unknown."""
    rows = [line.strip() for line in text.strip().splitlines()]
    assert len({len(r) for r in rows}) == 1
    return np.array([[_CHARS[ch] for ch in row] for row in rows], dtype=np.uint8)


def free_reachable(known: np.ndarray, cell: tuple[int, int]) -> np.ndarray:
    """bool: free cells 4-connected to `cell` (what a point robot reaches)."""
    return reachable_from((known == FREE).astype(np.uint8), cell[0] * known.shape[1] + cell[1])


def disk(h, w, row, col, radius):
    r, c = np.mgrid[0:h, 0:w]
    return (r - row) ** 2 + (c - col) ** 2 <= radius * radius


def random_known(rng, h=30, w=34) -> np.ndarray:
    """Explored blobs in unknown space, with obstacles and some unknown holes."""
    known = np.full((h, w), UNKNOWN, np.uint8)
    for _ in range(int(rng.integers(2, 6))):
        r, c = rng.integers(0, h), rng.integers(0, w)
        known[disk(h, w, r, c, rng.uniform(2, 10))] = FREE
    known[(rng.random((h, w)) < 0.08) & (known == FREE)] = OBSTACLE
    known[(rng.random((h, w)) < 0.04)] = UNKNOWN
    return known


# --------------------------------------------------------------------------------------------------------
# independent references
# --------------------------------------------------------------------------------------------------------


def ref_robust_mask(known, dead=None):
    h, w = known.shape
    out = np.zeros((h, w), np.uint8)
    for r in range(h):
        for c in range(w):
            if known[r, c] != FREE or (dead is not None and dead[r, c]):
                continue
            for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                rr, cc = r + dr, c + dc
                if 0 <= rr < h and 0 <= cc < w and known[rr, cc] == UNKNOWN:
                    out[r, c] = 1
    return out


def ref_clusters(mask):
    """8-connected components by flood fill: a list of sorted flat-index arrays."""
    h, w = mask.shape
    seen = np.zeros_like(mask, dtype=bool)
    clusters = []
    for r0, c0 in np.argwhere(mask):
        if seen[r0, c0]:
            continue
        stack, cells = [(r0, c0)], []
        seen[r0, c0] = True
        while stack:
            r, c = stack.pop()
            cells.append(r * w + c)
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    rr, cc = r + dr, c + dc
                    if 0 <= rr < h and 0 <= cc < w and mask[rr, cc] and not seen[rr, cc]:
                        seen[rr, cc] = True
                        stack.append((rr, cc))
        clusters.append(np.array(sorted(cells), dtype=np.int64))
    return clusters


def _centroid(cells, w):
    r, c = np.divmod(cells, w)
    return r.sum() / len(cells), c.sum() / len(cells)


def ref_robust_targets(known, reachable, min_size=1, dead=None):
    """{frozenset(cluster cells): target} for the clusters that get a target."""
    h, w = known.shape
    out = {}
    for cells in ref_clusters(ref_robust_mask(known, dead)):
        if len(cells) < min_size:
            continue
        cy, cx = _centroid(cells, w)
        best, best_d2 = -1, np.inf
        cand = set()
        for u in cells:
            r, c = divmod(int(u), w)
            for rr in range(max(r - 1, 0), min(r + 2, h)):
                for cc in range(max(c - 1, 0), min(c + 2, w)):
                    if known[rr, cc] == FREE and reachable[rr, cc]:
                        cand.add(rr * w + cc)
        for q in sorted(cand):
            rr, cc = divmod(q, w)
            d2 = (rr - cy) ** 2 + (cc - cx) ** 2
            if d2 < best_d2:
                best, best_d2 = q, d2
        if best >= 0:
            out[frozenset(cells.tolist())] = best
    return out


def ref_paper_targets(known, reachable, min_size=1, dead=None):
    h, w = known.shape
    mask = (cv2.Canny(known, 600, 650) != 0).astype(np.uint8)
    if dead is not None:
        mask[dead != 0] = 0
    free = np.flatnonzero(known.ravel() == FREE)
    fr, fc = np.divmod(free, w)
    out = {}
    for cells in ref_clusters(mask):
        if len(cells) < min_size or free.size == 0:
            continue
        cy, cx = _centroid(cells, w)
        d2 = (fr - cy) ** 2 + (fc - cx) ** 2
        best = int(free[np.argmin(d2)])  # first (lowest index) of the nearest
        if reachable.flat[best]:
            out[frozenset(cells.tolist())] = best
    return out


def as_dict(ft: FrontierTargets):
    return {frozenset(ft.cluster_cells(i).tolist()): int(ft.cells[i]) for i in range(len(ft))}


def chebyshev_to(cells: np.ndarray, cell: int, w: int) -> int:
    r, c = np.divmod(cells, w)
    qr, qc = divmod(int(cell), w)
    return int(np.max(np.stack([np.abs(r - qr), np.abs(c - qc)]), axis=0).min())


# --------------------------------------------------------------------------------------------------------
# robust pipeline
# --------------------------------------------------------------------------------------------------------


def test_robust_mask_matches_definition():
    rng = np.random.default_rng(0)
    for _ in range(20):
        known = random_known(rng)
        dead = (rng.random(known.shape) < 0.1).astype(np.uint8)
        m = frontier_mask(known, "robust")
        assert m.dtype == np.uint8 and m.shape == known.shape
        np.testing.assert_array_equal(m, ref_robust_mask(known))
        np.testing.assert_array_equal(frontier_mask(known, "robust", dead), ref_robust_mask(known, dead))


def test_robust_mask_explicit():
    known = grid(
        """
        ?.?..
        .#...
        ....?
        ###..
        ?#...
        """
    )
    want = np.array(
        [
            [0, 1, 0, 1, 0],  # (0, 4): no unknown 4-neighbour (the map's edge does not count)
            [1, 0, 1, 0, 1],
            [0, 0, 0, 1, 0],
            [0, 0, 0, 0, 1],
            [0, 0, 0, 0, 0],  # (4, 0) is unknown but walled in: obstacles are never frontier
        ],
        np.uint8,
    )
    np.testing.assert_array_equal(frontier_mask(known, "robust"), want)
    # a diagonal-only unknown neighbour does not count
    known = grid(
        """
        ?..
        ...
        ...
        """
    )
    assert frontier_mask(known, "robust").sum() == 2  # (0, 1) and (1, 0), not (1, 1)


@pytest.mark.slow
def test_robust_targets_match_reference():
    rng = np.random.default_rng(1)
    n_targets = n_dropped = 0
    for _ in range(25):
        known = random_known(rng)
        free = np.argwhere(known == FREE)
        start = tuple(free[rng.integers(len(free))])
        reach = free_reachable(known, start)
        dead = (rng.random(known.shape) < 0.05).astype(np.uint8)
        for min_size in (1, 3, 8):
            for d in (None, dead):
                ft = frontier_targets(known, reach, "robust", min_size, d)
                want = ref_robust_targets(known, reach, min_size, d)
                assert as_dict(ft) == want
                assert ft.cells.dtype == np.int64 and ft.cluster_sizes.dtype == np.int64
                sizes = [ft.cluster_cells(i).size for i in range(len(ft))]
                np.testing.assert_array_equal(ft.cluster_sizes, sizes)
                assert np.all(ft.cluster_sizes >= min_size)
                assert np.all(known.ravel()[ft.cells] == FREE) and np.all(reach.ravel()[ft.cells])
                w = known.shape[1]
                assert all(chebyshev_to(ft.cluster_cells(i), ft.cells[i], w) <= 1 for i in range(len(ft)))
                n_targets += len(ft)
                n_dropped += len(ref_clusters(ref_robust_mask(known, d))) - len(ft)
    assert n_targets > 50 and n_dropped > 20  # the cases exercise both


def test_clusters_are_8_connected_and_min_size():
    known = grid(
        """
        ??????????
        ?.????????
        ??.???..??
        ???.??..??
        ??????????
        ..........
        """
    )
    # the diagonal chain (1,1)-(2,2)-(3,3) is one cluster of 3; the 2x2 block is one cluster of 4;
    # the bottom row is a third cluster of 10 (its cells all touch unknown above)
    reach = known == FREE  # every free cell may be a target here
    ft = frontier_targets(known, reach, "robust", min_size=1)
    assert sorted(ft.cluster_sizes.tolist()) == [3, 4, 10]
    labels = ft.labels
    assert labels.dtype == np.int32
    assert labels[1, 1] == labels[2, 2] == labels[3, 3] != 0
    assert labels[2, 6] == labels[3, 7] != labels[1, 1]
    assert np.all(labels[known != FREE] == 0)
    assert sorted(frontier_targets(known, reach, "robust", min_size=4).cluster_sizes.tolist()) == [4, 10]
    assert sorted(frontier_targets(known, reach, "robust", min_size=5).cluster_sizes.tolist()) == [10]
    assert len(frontier_targets(known, reach, "robust", min_size=11)) == 0
    # the chain's target is its middle cell (the centroid), the block's the cell nearest (2.5, 6.5)
    ft = frontier_targets(known, reach, "robust", min_size=3)
    got = {int(s): divmod(int(c), 10) for s, c in zip(ft.cluster_sizes, ft.cells, strict=True)}
    assert got[3] == (2, 2)
    assert got[4] == (2, 6)  # four cells tie at d^2 = 0.5: the lowest flat index wins
    assert got[10] == (5, 4)  # centroid (5, 4.5): (5, 4) and (5, 5) tie


def test_robust_target_of_explored_disk_is_on_the_ring():
    h = w = 31
    known = np.full((h, w), UNKNOWN, np.uint8)
    known[disk(h, w, 15, 15, 8)] = FREE
    reach = free_reachable(known, (15, 15))
    ft = frontier_targets(known, reach, "robust")
    assert len(ft) == 1
    ring = np.flatnonzero(frontier_mask(known, "robust").ravel())
    np.testing.assert_array_equal(np.sort(ft.cluster_cells(0)), ring)
    cy, cx = _centroid(ring, w)
    assert abs(cy - 15) < 1e-9 and abs(cx - 15) < 1e-9  # the centroid is the disk's centre
    assert chebyshev_to(ring, ft.cells[0], w) <= 1
    assert known.flat[ft.cells[0]] == FREE


def test_robust_target_of_unknown_hole_is_next_to_the_hole():
    h = w = 31
    known = np.full((h, w), FREE, np.uint8)
    known[12:19, 12:19] = UNKNOWN  # centroid of the frontier ring: (15, 15), unknown
    reach = free_reachable(known, (0, 0))
    ft = frontier_targets(known, reach, "robust")
    assert len(ft) == 1 and ft.cluster_sizes[0] == 28
    # four cells tie at distance 4 from the centroid; (11, 15) has the lowest index
    assert divmod(int(ft.cells[0]), w) == (11, 15)


def test_unreachable_cluster_gets_no_target():
    known = grid(
        """
        ..#..??
        ..#..??
        ..#..??
        ..#....
        """
    )
    left = free_reachable(known, (0, 0))
    assert len(frontier_targets(known, left, "robust")) == 0
    right = free_reachable(known, (0, 3))
    ft = frontier_targets(known, right, "robust")
    assert len(ft) == 1 and right.flat[ft.cells[0]]
    # the labels still show the unreachable cluster: only the targets are dropped
    assert frontier_targets(known, left, "robust").labels.max() == 1
    # only reachable cells are candidates: with column 3 alone reachable, the target is the cell there
    # nearest the centroid (1.8, 4.6)
    part = np.zeros_like(right)
    part[:, 3] = True
    ft = frontier_targets(known, part, "robust")
    assert len(ft) == 1 and divmod(int(ft.cells[0]), 7) == (2, 3)


def test_dead_cells_are_ignored():
    known = grid(
        """
        ??????
        ......
        ......
        ......
        ??????
        """
    )
    reach = known == FREE
    ft = frontier_targets(known, reach, "robust")
    assert sorted(ft.cluster_sizes.tolist()) == [6, 6]
    dead = np.zeros_like(known)
    dead[1, :] = 1  # the whole top cluster
    ft = frontier_targets(known, reach, "robust", dead=dead)
    assert ft.cluster_sizes.tolist() == [6]
    assert np.all(ft.labels[1] == 0)
    assert divmod(int(ft.cells[0]), 6)[0] in (2, 3)  # on or next to the bottom row
    dead[3, :3] = 1  # half the bottom one
    ft = frontier_targets(known, reach, "robust", dead=dead)
    assert ft.cluster_sizes.tolist() == [3]
    assert len(frontier_targets(known, reach, "robust", min_size=4, dead=dead)) == 0
    assert frontier_mask(known, "robust", dead)[3, :3].sum() == 0


def test_fully_known_map_has_no_frontier():
    known = grid(
        """
        ....
        .#..
        ....
        """
    )
    for pipeline in ("robust", "paper"):
        ft = frontier_targets(known, known == FREE, pipeline)
        assert len(ft) == 0 and ft.cells.shape == (0,) and ft.labels.max() == 0


def test_unknown_pipeline_raises():
    known = np.full((5, 5), FREE, np.uint8)
    with pytest.raises(ValueError):
        frontier_mask(known, "canny")
    with pytest.raises(ValueError):
        frontier_targets(known, known == FREE, "Robust")


def test_targets_carry_paths():
    rng = np.random.default_rng(2)
    for _ in range(10):
        known = random_known(rng)
        free = np.argwhere(known == FREE)
        start = tuple(int(x) for x in free[rng.integers(len(free))])
        trav = (known == FREE).astype(np.uint8)
        src = start[0] * known.shape[1] + start[1]
        planner = Planner(known.shape)
        paths = PathsFrom(planner, trav, src)
        ft = frontier_targets(known, paths.reachable, "robust", paths=paths)
        if len(ft) == 0:
            continue
        full = planner.search(trav, src)[0]
        np.testing.assert_array_equal(ft.distances, full[ft.cells])
        assert np.all(np.isfinite(ft.distances))
        d = full[ft.cells]
        tied = np.flatnonzero(d == d.min())
        assert ft.nearest() == tied[np.argmin(ft.cells[tied])]


# --------------------------------------------------------------------------------------------------------
# paper pipeline
# --------------------------------------------------------------------------------------------------------


def test_paper_thresholds():
    assert (CANNY_LOW, CANNY_HIGH) == (600, 650)
    rng = np.random.default_rng(3)
    differs = False
    for _ in range(10):
        known = random_known(rng)
        got = frontier_mask(known, "paper")
        assert got.dtype == np.uint8
        np.testing.assert_array_equal(got, (cv2.Canny(known, 600, 650) != 0).astype(np.uint8))
        differs |= not np.array_equal(got, (cv2.Canny(known, 300, 350) != 0).astype(np.uint8))
    assert differs  # lower thresholds would also pick up the obstacle edges


def _wall_map(thickness: int) -> np.ndarray:
    known = np.full((16, 20), UNKNOWN, np.uint8)
    known[:8] = FREE
    known[8 : 8 + thickness] = OBSTACLE
    return known


def test_one_cell_wall_is_a_paper_frontier_but_not_a_robust_one():
    known = _wall_map(1)
    reach = free_reachable(known, (0, 0))
    assert frontier_mask(known, "robust").sum() == 0
    paper = frontier_mask(known, "paper")
    assert paper.sum() >= 10
    rows = np.nonzero(paper)[0]
    assert rows.min() >= 7 and rows.max() <= 9  # along the wall
    ft = frontier_targets(known, reach, "paper")
    assert len(ft) >= 1  # the seen wall becomes a target that can never be cleared
    assert np.all(known.ravel()[ft.cells] == FREE)
    assert len(frontier_targets(known, reach, "robust")) == 0


def test_thick_wall_and_obstacle_unknown_boundary_are_not_paper_frontiers():
    assert frontier_mask(_wall_map(2), "paper").sum() == 0
    assert frontier_mask(_wall_map(3), "paper").sum() == 0
    obstacle_unknown = np.full((12, 12), UNKNOWN, np.uint8)
    obstacle_unknown[:, :6] = OBSTACLE
    assert frontier_mask(obstacle_unknown, "paper").sum() == 0
    free_obstacle = np.full((12, 12), OBSTACLE, np.uint8)
    free_obstacle[:, :6] = FREE
    assert frontier_mask(free_obstacle, "paper").sum() == 0
    free_unknown = np.full((12, 12), UNKNOWN, np.uint8)
    free_unknown[:, :6] = FREE
    m = frontier_mask(free_unknown, "paper")
    assert m.sum() >= 10 and set(np.nonzero(m)[1].tolist()) <= {5, 6}


def test_paper_target_of_a_ring_is_inside_explored_space():
    h = w = 31
    known = np.full((h, w), UNKNOWN, np.uint8)
    known[disk(h, w, 15, 15, 8)] = FREE
    reach = free_reachable(known, (15, 15))
    ft = frontier_targets(known, reach, "paper")
    assert len(ft) == 1
    edge = np.flatnonzero(frontier_mask(known, "paper").ravel())
    assert edge.size > 30
    assert divmod(int(ft.cells[0]), w) == (15, 15)  # the free cell nearest the centroid
    assert chebyshev_to(edge, ft.cells[0], w) > 1
    assert chebyshev_to(np.flatnonzero(frontier_mask(known, "robust").ravel()), ft.cells[0], w) > 1
    # the robust target of the same map is next to the ring
    rt = frontier_targets(known, reach, "robust")
    assert chebyshev_to(rt.cluster_cells(0), rt.cells[0], w) <= 1


def test_paper_targets_match_reference():
    rng = np.random.default_rng(4)
    seen = 0
    for _ in range(20):
        known = random_known(rng)
        free = np.argwhere(known == FREE)
        reach = free_reachable(known, tuple(free[rng.integers(len(free))]))
        dead = (rng.random(known.shape) < 0.05).astype(np.uint8)
        for min_size in (1, 5):
            for d in (None, dead):
                ft = frontier_targets(known, reach, "paper", min_size, d)
                assert as_dict(ft) == ref_paper_targets(known, reach, min_size, d)
                assert np.all(reach.ravel()[ft.cells])
                seen += len(ft)
    assert seen > 30


def test_paper_unreachable_target_drops_the_cluster():
    known = _wall_map(1)
    reach = np.zeros(known.shape, bool)
    assert len(frontier_targets(known, reach, "paper")) == 0


# --------------------------------------------------------------------------------------------------------
# goal_is_live and in_live_cluster
# --------------------------------------------------------------------------------------------------------


def test_goal_is_live_matches_mask():
    rng = np.random.default_rng(5)
    for _ in range(10):
        known = random_known(rng, 14, 17)
        dead = (rng.random(known.shape) < 0.2).astype(np.uint8)
        for d in (np.zeros_like(dead), dead):
            live = cv2.dilate(ref_robust_mask(known, d), np.ones((3, 3), np.uint8))
            for cell in range(known.size):
                assert goal_is_live(known, d, cell) == bool(live.flat[cell]), divmod(cell, known.shape[1])


def test_goal_is_live_explicit():
    known = grid(
        """
        ?.....
        ......
        ......
        """
    )
    dead = np.zeros_like(known)
    w = 6
    assert goal_is_live(known, dead, 1 * w + 1)  # (0, 1) and (1, 0) are frontier
    assert goal_is_live(known, dead, 0)  # the unknown goal itself: its neighbours are frontier
    assert not goal_is_live(known, dead, 2 * w + 2)
    assert not goal_is_live(known, dead, 5)  # corner far away
    dead[0, 1] = dead[1, 0] = 1
    assert not goal_is_live(known, dead, 1 * w + 1)


def _in_live(known, dead, cell, min_size):
    buf = np.full(max(min_size, 1) + 16, -7, np.int64)
    got = in_live_cluster(known, dead, cell, min_size, buf[: max(min_size, 1)])
    assert np.all(buf[max(min_size, 1) :] == -7), "in_live_cluster wrote past min_size queue entries"
    return bool(got)


def test_in_live_cluster_matches_cluster_sizes():
    rng = np.random.default_rng(6)
    for _ in range(6):
        known = random_known(rng, 14, 17)
        dead = (rng.random(known.shape) < 0.15).astype(np.uint8)
        h, w = known.shape
        for d in (np.zeros_like(dead), dead):
            size_of = np.zeros(known.size, np.int64)
            for cells in ref_clusters(ref_robust_mask(known, d)):
                size_of[cells] = len(cells)
            size_of = size_of.reshape(h, w)
            for cell in range(known.size):
                r, c = divmod(cell, w)
                block = size_of[max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2]
                biggest = int(block.max())
                for min_size in (1, 2, 3, 5, 9, 40):
                    want = biggest >= min_size
                    assert _in_live(known, d, cell, min_size) == want, ((r, c), min_size, biggest)


def test_in_live_cluster_explicit():
    known = grid(
        """
        ????????
        ....????
        ........
        ........
        ........
        """
    )
    # frontier: (1, 0..3) and (2, 4..7): the diagonal (1, 3)-(2, 4) joins them into one cluster of 8
    dead = np.zeros_like(known)
    w = 8
    cell = 3 * w + 0  # its 3x3 block holds no frontier cell
    assert not _in_live(known, dead, cell, 1)
    cell = 2 * w + 1  # next to (1, 0), (1, 1), (1, 2)
    assert _in_live(known, dead, cell, 8)
    assert not _in_live(known, dead, cell, 9)
    dead[1, 3] = 1  # cuts the cluster into 3 + 4
    assert _in_live(known, dead, cell, 3)
    assert not _in_live(known, dead, cell, 4)
    assert _in_live(known, dead, 3 * w + 6, 4)  # next to the right part
    assert not _in_live(known, dead, 3 * w + 6, 5)
