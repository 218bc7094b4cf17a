"""Tests for tbde.world.shortest_paths: traversability, exact 8-connected Dial shortest paths, early stops."""

import math

import numpy as np
import pytest

from tbde.world.cells import FREE, OBSTACLE, UNKNOWN
from tbde.world.shortest_paths import (
    PathsFrom,
    Planner,
    disk_kernel,
    disk_offsets,
    reachable_from,
    traversable_mask,
)

SQRT2 = math.sqrt(2.0)
STEPS = [(-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)]


# --------------------------------------------------------------------------------------------------------
# independent references
# --------------------------------------------------------------------------------------------------------


def _shift(a: np.ndarray, dr: int, dc: int, fill) -> np.ndarray:
    """out[r, c] = a[r + dr, c + dc], `fill` outside the array."""
    h, w = a.shape
    out = np.full_like(a, fill)
    out[max(0, -dr) : h - max(0, dr), max(0, -dc) : w - max(0, dc)] = a[
        max(0, dr) : h - max(0, -dr), max(0, dc) : w - max(0, -dc)
    ]
    return out


def reference_distances(trav: np.ndarray, sources) -> np.ndarray:
    """Bellman-Ford on the grid, vectorised with numpy (no queue, no buckets): the fixpoint of
    dist[v] = min over allowed steps u -> v of dist[u] + cost, where v must be traversable, u must be
    traversable or a source, and a diagonal step needs at least one traversable cell beside it."""
    t = trav.astype(bool)
    h, w = t.shape
    dist = np.full((h, w), np.inf)
    for s in np.atleast_1d(sources):
        dist[divmod(int(s), w)] = 0.0
    for _ in range(h * w + 1):
        new = dist.copy()
        for dr, dc in STEPS:
            # u = v + (dr, dc) is the predecessor of v
            du = _shift(dist, dr, dc, np.inf)
            if dr and dc:
                side_ok = _shift(t, dr, 0, False) | _shift(t, 0, dc, False)
                cand = np.where(side_ok, du + SQRT2, np.inf)
            else:
                cand = du + 1.0
            new = np.minimum(new, np.where(t, cand, np.inf))
        if np.array_equal(new, dist):
            return dist.ravel()
        dist = new
    raise AssertionError("Bellman-Ford did not converge")


def step_allowed(trav: np.ndarray, u: int, v: int, sources=()) -> bool:
    """The neighbour rule for one step u -> v (flat cells)."""
    h, w = trav.shape
    ur, uc = divmod(u, w)
    vr, vc = divmod(v, w)
    dr, dc = vr - ur, vc - uc
    if max(abs(dr), abs(dc)) != 1 or not (0 <= vr < h and 0 <= vc < w):
        return False
    if not trav[vr, vc] or not (trav[ur, uc] or u in sources):
        return False
    if dr and dc and not trav[ur, vc] and not trav[vr, uc]:
        return False
    return True


def path_length(path: np.ndarray, w: int) -> float:
    r, c = np.divmod(path, w)
    diag = (np.diff(r) != 0) & (np.diff(c) != 0)
    return float(np.sum(np.where(diag, SQRT2, 1.0)))


def random_trav(rng, h: int, w: int, p_blocked: float) -> np.ndarray:
    return (rng.random((h, w)) >= p_blocked).astype(np.uint8)


# --------------------------------------------------------------------------------------------------------
# disks and traversability
# --------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("radius", [0, 0.5, 1, 1.5, 2, 2.9, 3.6])
def test_disk_offsets_and_kernel(radius):
    off = disk_offsets(radius)
    r = int(math.floor(radius))
    want = {(a, b) for a in range(-r, r + 1) for b in range(-r, r + 1) if a * a + b * b <= radius * radius}
    got = [tuple(int(x) for x in o) for o in off]
    assert off.dtype == np.int32 and off.shape == (len(want), 2)
    assert len(set(got)) == len(got) and set(got) == want
    k = disk_kernel(radius)
    assert k.dtype == np.uint8 and k.shape == (2 * r + 1, 2 * r + 1)
    assert {(a - r, b - r) for a, b in zip(*np.nonzero(k), strict=True)} == want


def _reference_traversable(known: np.ndarray, radius: float) -> np.ndarray:
    h, w = known.shape
    out = np.zeros((h, w), dtype=np.uint8)
    obstacles = np.argwhere(known == OBSTACLE)
    for r in range(h):
        for c in range(w):
            if known[r, c] != FREE:
                continue
            if obstacles.size:
                d2 = ((obstacles - (r, c)) ** 2).sum(axis=1)
                if np.any(d2 <= radius * radius):
                    continue
            out[r, c] = 1
    return out


@pytest.mark.parametrize("radius", [0, 0.5, 1, 1.5, 2, 2.5])
def test_traversable_mask_matches_brute_force(radius):
    rng = np.random.default_rng(int(radius * 10))
    for _ in range(5):
        known = rng.choice(np.array([UNKNOWN, OBSTACLE, FREE], np.uint8), size=(17, 23), p=[0.15, 0.1, 0.75])
        known[0, 5] = known[-1, -1] = known[8, 0] = OBSTACLE  # obstacles on the border
        got = traversable_mask(known, disk_kernel(radius))
        assert got.dtype == np.uint8 and got.shape == known.shape
        np.testing.assert_array_equal(got, _reference_traversable(known, radius))


def test_traversable_mask_explicit():
    known = np.full((9, 9), FREE, np.uint8)
    known[4, 4] = OBSTACLE
    known[0, 8] = UNKNOWN
    t = traversable_mask(known, disk_kernel(1.5))
    assert t[0, 8] == 0  # unknown is blocked
    assert t[4, 4] == 0  # obstacle
    assert t[3, 3] == 0 and t[5, 5] == 0 and t[4, 3] == 0  # within 1.5 of the obstacle
    assert t[2, 4] == 1 and t[4, 6] == 1 and t[2, 2] == 1  # distance 2 and 2.83
    assert t.sum() == 81 - 1 - 9  # the unknown cell and the 3x3 block


# --------------------------------------------------------------------------------------------------------
# exact shortest paths
# --------------------------------------------------------------------------------------------------------


def _random_cases(n: int, seed: int):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        h, w = (int(x) for x in rng.integers(12, 26, size=2))
        trav = random_trav(rng, h, w, rng.uniform(0.2, 0.4))
        n_src = int(rng.integers(1, 9))
        sources = rng.choice(h * w, size=n_src, replace=False).astype(np.int64)
        yield trav, sources


def test_distances_equal_bellman_ford_single_source():
    for trav, sources in _random_cases(40, seed=1):
        planner = Planner(trav.shape)
        src = int(sources[0])  # may be blocked: the source is always allowed
        dist, parent, done, complete = planner.search(trav, src)
        ref = reference_distances(trav, [src])
        assert complete
        np.testing.assert_allclose(dist, ref, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(done != 0, np.isfinite(ref))
        assert parent[src] == -1


def test_distances_equal_bellman_ford_multi_source():
    for trav, sources in _random_cases(40, seed=2):
        planner = Planner(trav.shape)
        dist, parent, done, complete = planner.search(trav, sources)
        ref = reference_distances(trav, sources)
        assert complete
        np.testing.assert_allclose(dist, ref, rtol=0, atol=1e-9)
        assert np.all(dist[sources] == 0) and np.all(parent[sources] == -1)
        # every settled non-source cell's parent is one allowed step back with the right cost
        w = trav.shape[1]
        for v in np.flatnonzero(np.isfinite(ref)):
            if v in sources:
                continue
            u = int(parent[v])
            assert step_allowed(trav, u, int(v), set(sources.tolist()))
            cost = SQRT2 if (u // w != v // w and u % w != v % w) else 1.0
            assert dist[v] == pytest.approx(dist[u] + cost, abs=1e-9)


def test_duplicate_sources_and_planner_reuse():
    rng = np.random.default_rng(3)
    trav = random_trav(rng, 20, 20, 0.3)
    planner = Planner((20, 20))
    a = planner.search(trav, [45, 45, 300])[0]
    b = planner.search(trav, [300, 45])[0]
    np.testing.assert_array_equal(a, b)
    # a search on another map with the same planner does not see the first one's state
    other = random_trav(rng, 20, 20, 0.3)
    np.testing.assert_allclose(planner.search(other, 7)[0], reference_distances(other, [7]), atol=1e-9)


def _check_path(trav, source, goal, path, dist):
    w = trav.shape[1]
    assert path.dtype == np.int64
    assert path[0] == source and path[-1] == goal
    for u, v in zip(path[:-1], path[1:], strict=True):
        assert step_allowed(trav, int(u), int(v), {source}), (divmod(int(u), w), divmod(int(v), w))
    assert len(set(path.tolist())) == len(path)
    assert path_length(path, w) == pytest.approx(dist, abs=1e-9)


def test_paths_are_valid_and_shortest():
    for i, (trav, sources) in enumerate(_random_cases(25, seed=4)):
        src = int(sources[0])
        ref = reference_distances(trav, [src])
        goals = np.flatnonzero(np.isfinite(ref))
        # a full search first: every path is then traced from one parent tree
        full = PathsFrom(Planner(trav.shape), trav, src)
        np.testing.assert_allclose(full.distances(goals), ref[goals], atol=1e-9)
        for g in goals:
            _check_path(trav, src, int(g), full.path_to(int(g)), ref[g])
        # a fresh object searches only as far as the goal, and the path is still shortest
        rng = np.random.default_rng(i)
        for g in rng.choice(goals, size=min(5, goals.size), replace=False):
            lazy = PathsFrom(Planner(trav.shape), trav, src)
            _check_path(trav, src, int(g), lazy.path_to(int(g)), ref[g])
        assert np.array_equal(full.path_to(src), [src])


def test_path_from_blocked_source():
    trav = np.ones((7, 7), np.uint8)
    trav[3, :] = 0
    trav[3, 5] = 1  # a door
    src = 3 * 7 + 1  # inside the wall: the robot's own cell is always allowed
    paths = PathsFrom(Planner((7, 7)), trav, src)
    goal = 6 * 7 + 6
    p = paths.path_to(goal)
    _check_path(trav, src, goal, p, reference_distances(trav, [src])[goal])
    assert src not in p[1:]


def test_squeeze_rule():
    trav = np.zeros((4, 4), np.uint8)
    trav[1, 1] = trav[2, 2] = 1  # diagonal neighbours, both cells beside the step blocked
    planner = Planner((4, 4))
    a, b = 1 * 4 + 1, 2 * 4 + 2
    dist = planner.search(trav, a)[0]
    assert np.isinf(dist[b])
    assert not reachable_from(trav, a)[2, 2]
    with pytest.raises(ValueError):
        PathsFrom(planner, trav, a).path_to(b)
    # the same holds from a blocked source: the source does not count as a side cell
    trav2 = trav.copy()
    trav2[1, 1] = 0
    assert np.isinf(planner.search(trav2, a)[0][b])
    # with one side free the diagonal step is allowed and costs sqrt(2)
    for side in [(1, 2), (2, 1)]:
        t = trav.copy()
        t[side] = 1
        dist = planner.search(t, a)[0]
        assert dist[b] == pytest.approx(SQRT2, abs=1e-12)
        assert np.array_equal(PathsFrom(planner, t, a).path_to(b), [a, b])
        assert reachable_from(t, a)[2, 2]


def test_straight_and_diagonal_costs_on_open_map():
    h, w = 15, 21
    trav = np.ones((h, w), np.uint8)
    src = 7 * w + 10
    dist = Planner((h, w)).search(trav, src)[0].reshape(h, w)
    r, c = np.mgrid[0:h, 0:w]
    dr, dc = np.abs(r - 7), np.abs(c - 10)
    # octile distance: min(dr, dc) diagonals and |dr - dc| straight steps
    np.testing.assert_allclose(dist, np.minimum(dr, dc) * SQRT2 + np.abs(dr - dc), atol=1e-9)


# --------------------------------------------------------------------------------------------------------
# reachability
# --------------------------------------------------------------------------------------------------------


def test_reachable_from_equals_search():
    rng = np.random.default_rng(5)
    for _ in range(60):
        h, w = (int(x) for x in rng.integers(10, 30, size=2))
        trav = random_trav(rng, h, w, rng.uniform(0.2, 0.55))
        src = int(rng.integers(h * w))  # blocked in a good fraction of the cases
        dist = Planner((h, w)).search(trav, src)[0]
        before = trav.copy()
        reach = reachable_from(trav, src)
        np.testing.assert_array_equal(trav, before)  # the input is not modified
        assert reach.dtype == np.bool_ and reach.shape == (h, w)
        np.testing.assert_array_equal(reach.ravel(), np.isfinite(dist))
        assert reach.flat[src]
    # and PathsFrom.reachable is the same thing
    paths = PathsFrom(Planner((h, w)), trav, src)
    np.testing.assert_array_equal(paths.reachable, reach)


def test_reachable_from_does_not_modify_input():
    trav = np.zeros((5, 5), np.uint8)
    reach = reachable_from(trav, 12)
    assert trav.sum() == 0
    assert reach.sum() == 1 and reach[2, 2]


# --------------------------------------------------------------------------------------------------------
# early stops: nearest, stop cells
# --------------------------------------------------------------------------------------------------------


def _argmin_lowest_index(dist_full: np.ndarray, cells: np.ndarray) -> int:
    d = dist_full[cells]
    if not np.isfinite(d).any():
        return -1
    best = d.min()
    tied = np.flatnonzero(d == best)
    return int(tied[np.argmin(cells[tied])])


def test_nearest_explicit_ties():
    h, w = 15, 15
    trav = np.ones((h, w), np.uint8)
    src = 7 * w + 7
    f = lambda r, c: r * w + c
    # four cells at distance 5 (straight) and one at 5 * sqrt(2); the lowest flat index is (2, 7)
    cells = np.array([f(12, 7), f(7, 12), f(2, 7), f(7, 2), f(12, 12)])
    assert PathsFrom(Planner((h, w)), trav, src).nearest(cells) == 2
    # irrational ties: four cells at 2 + 2 sqrt(2) in mirror positions
    cells = np.array([f(11, 9), f(9, 11), f(5, 3), f(3, 5), f(3, 9)])
    dist = Planner((h, w)).search(trav, src)[0]
    assert len(set(dist[cells].tolist())) == 1  # bit-identical (mirror symmetry)
    assert PathsFrom(Planner((h, w)), trav, src).nearest(cells) == 3  # (3, 5) has the lowest index
    # a nearer cell anywhere in the list wins
    cells = np.append(cells, f(6, 6))
    assert PathsFrom(Planner((h, w)), trav, src).nearest(cells) == 5
    # the source itself is at distance 0
    assert PathsFrom(Planner((h, w)), trav, src).nearest([f(0, 0), src]) == 1


def test_nearest_nothing_reachable():
    trav = np.ones((10, 10), np.uint8)
    trav[:, 5] = 0
    paths = PathsFrom(Planner((10, 10)), trav, 0)
    assert paths.nearest([9, 19, 99]) == -1
    assert paths.nearest(np.array([], dtype=np.int64)) == -1
    assert paths.nearest([99, 2]) == 1


def test_nearest_matches_full_search_and_distances_stay_exact():
    rng = np.random.default_rng(6)
    for _ in range(40):
        h, w = (int(x) for x in rng.integers(12, 26, size=2))
        trav = random_trav(rng, h, w, rng.uniform(0.15, 0.4))
        src = int(rng.integers(h * w))
        cells = rng.choice(h * w, size=int(rng.integers(1, 12)), replace=False).astype(np.int64)
        planner = Planner((h, w))
        full = planner.search(trav, src)[0]
        paths = PathsFrom(planner, trav, src)
        want = _argmin_lowest_index(full, cells)
        assert paths.nearest(cells) == want
        # after an early stop, distances() is still the full search's
        np.testing.assert_array_equal(paths.distances(cells), full[cells])
        np.testing.assert_array_equal(paths.distances(np.arange(h * w)), full)
        # and nearest after a full search gives the same answer
        assert paths.nearest(cells) == want
        if want >= 0:
            p = paths.path_to(int(cells[want]))
            assert path_length(p, w) == pytest.approx(full[cells[want]], abs=1e-9)


def test_stop_cells_settle_the_whole_level():
    rng = np.random.default_rng(7)
    for _ in range(30):
        h, w = 20, 20
        trav = random_trav(rng, h, w, 0.25)
        src = int(rng.integers(h * w))
        planner = Planner((h, w))
        full = planner.search(trav, src)[0]
        reach = np.flatnonzero(np.isfinite(full) & (full > 3))
        if reach.size < 3:
            continue
        stops = rng.choice(reach, size=3, replace=False)
        dist, _, done, complete = planner.search(trav, src, stops)
        first = full[stops].min()
        level = math.floor(first)
        assert not complete
        done = done != 0
        # everything below the next level is settled, with the exact distance
        # exactly the cells up to that level are settled (ties with the stop cell included), exactly
        np.testing.assert_array_equal(done, np.isfinite(full) & (np.floor(full) <= level))
        np.testing.assert_allclose(dist[done], full[done], atol=1e-9)


# --------------------------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------------------------


def test_bad_input():
    planner = Planner((6, 7))
    trav = np.ones((6, 7), np.uint8)
    with pytest.raises(ValueError):
        planner.search(np.ones((7, 6), np.uint8), 0)
    with pytest.raises(ValueError):
        planner.search(trav, [])
    with pytest.raises(ValueError):
        planner.search(trav, -1)
    with pytest.raises(ValueError):
        planner.search(trav, 42)
    with pytest.raises(ValueError):
        planner.search(trav, list(range(9)))  # at most 8 sources
    planner.search(trav, 41)  # the last cell is fine
    planner.search(trav, list(range(8)))
    with pytest.raises(ValueError):
        PathsFrom(planner, np.ones((6, 6), np.uint8), 0).distances([1])


def test_path_to_unreachable_raises_and_distances_are_inf():
    trav = np.ones((6, 6), np.uint8)
    trav[:, 3] = 0
    paths = PathsFrom(Planner((6, 6)), trav, 0)
    with pytest.raises(ValueError):
        paths.path_to(5)
    d = paths.distances([5, 0, 2])
    assert np.isinf(d[0]) and d[1] == 0 and d[2] == 2
    with pytest.raises(ValueError):
        paths.path_to(3)  # a blocked cell
