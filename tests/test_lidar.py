"""tbde.world.lidar: the visibility trie and the compiled scan (coverage, occlusion, bookkeeping)."""

import math

import cv2
import numpy as np
import pytest

from tbde.world.cells import FREE, OBSTACLE, UNKNOWN
from tbde.world.lidar import flat_rays, ray_tree, scan_into, scan_marking
from tbde.world.maps import random_map

RADII = [0, 1, 1.5, 2, 5, 12.5, 20, 40]


def open_truth(h: int, w: int) -> np.ndarray:
    """uint8 ground truth, 1 = obstacle: an empty room with a 1-cell border wall."""
    t = np.zeros((h, w), np.uint8)
    t[0, :] = t[-1, :] = t[:, 0] = t[:, -1] = 1
    return t


class Scanner:
    """The buffers a world keeps for one team, and one scan call."""

    def __init__(self, truth: np.ndarray, n_maps: int = 1):
        h, w = truth.shape
        self.truth = np.ascontiguousarray(truth, dtype=np.uint8)
        self.maps = np.zeros((n_maps, h, w), np.uint8)
        self.own = np.zeros((h, w), np.uint8)
        self.global_map = np.zeros((h, w), np.uint8)
        self.stamp = np.zeros((h, w), np.int32)

    def scan(self, row, col, radius, members=(0,), step_id=1, own=None):
        rays = flat_rays(radius, self.truth.shape[1])
        visible = np.zeros(len(rays.nodes), np.uint8)
        seen = np.zeros(len(rays.cells), np.uint8)
        return scan_into(
            self.truth,
            row,
            col,
            rays.reach,
            rays.rows,
            rays.cols,
            rays.nodes,
            rays.parents,
            rays.side_a,
            rays.side_b,
            rays.cell_of,
            rays.cells,
            visible,
            seen,
            self.maps,
            np.asarray(members, dtype=np.int64),
            self.own if own is None else own,
            self.global_map,
            self.stamp,
            step_id,
        )


def disk_mask(h, w, row, col, radius):
    r, c = np.mgrid[0:h, 0:w]
    return (r - row) ** 2 + (c - col) ** 2 <= radius * radius


# --------------------------------------------------------------------------------------------------------
# the visibility tree
# --------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("radius", RADII + [0.99, 7.07, 33.3])
def test_ray_tree_structure(radius):
    tree = ray_tree(radius)
    off, par = tree.offsets, tree.parents
    r = int(math.floor(radius))
    want = {(a, b) for a in range(-r, r + 1) for b in range(-r, r + 1) if a * a + b * b <= radius * radius}
    got = [(int(a), int(b)) for a, b in off]
    assert off.dtype == np.int32 and par.shape == (len(got),)
    assert set(got) == want, "every cell in range is on some line, and no cell outside is"
    assert got[0] == (0, 0) and par[0] == -1
    assert np.all(par[1:] >= 0)
    idx = np.arange(1, len(got))
    assert np.all(par[1:] < idx), "a parent comes after its child"
    ring = np.abs(off).max(axis=1)
    step = np.abs(off[1:] - off[par[1:]]).max(axis=1)
    assert np.all(step == 1), "a parent is not one 8-step from its child"
    assert np.all(ring[par[1:]] == ring[1:] - 1), "a parent is not one Chebyshev ring closer"
    assert np.all(np.diff(ring) >= 0)  # breadth-first by ring
    # A node's children are distinct cells (it is a trie of lines).
    pairs = list(zip(par[1:].tolist(), got[1:], strict=True))
    assert len(set(pairs)) == len(pairs)
    assert tree.radius == float(radius)


def test_ray_tree_read_only_and_cached():
    tree = ray_tree(15.5)
    assert not tree.offsets.flags.writeable and not tree.parents.flags.writeable
    assert ray_tree(15.5) is tree


def test_ray_tree_chains_are_straight_lines():
    # Regression: the chain of parents to a cell used to drift up to 0.12 x range from the
    # straight line. Every chain now stays within one cell of the segment to its node.
    tree = ray_tree(40)
    off = tree.offsets.astype(float)
    for k in range(1, len(off)):
        end = off[k]
        length = np.hypot(*end)
        worst = 0.0
        j = tree.parents[k]
        while j > 0:
            p = off[j]
            worst = max(worst, abs(end[0] * p[1] - end[1] * p[0]) / length)
            j = tree.parents[j]
        assert worst <= 1.0, (end, worst)


@pytest.mark.parametrize("bad", [-1, -0.5, float("nan")])
def test_ray_tree_rejects_bad_radius(bad):
    with pytest.raises(ValueError):
        ray_tree(bad)


# --------------------------------------------------------------------------------------------------------
# coverage in open space
# --------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("radius", RADII)
def test_open_map_full_coverage(radius):
    half = int(math.ceil(radius)) + 3
    h = w = 2 * half + 1
    s = Scanner(open_truth(h, w))
    res = s.scan(half, half, radius)
    disk = disk_mask(h, w, half, half, radius)
    known = s.maps[0] != UNKNOWN
    np.testing.assert_array_equal(known, disk)  # no gaps inside, nothing outside
    assert np.all(s.maps[0][disk] == FREE)
    n = int(disk.sum())
    assert tuple(res) == (n, 0, n, 0, 0)
    np.testing.assert_array_equal(s.global_map, s.maps[0])
    np.testing.assert_array_equal(s.own, disk.astype(np.uint8))
    np.testing.assert_array_equal(s.stamp, np.where(disk, 1, 0))


@pytest.mark.parametrize("radius", [12.5, 40])
def test_open_map_off_centre_and_clipped_by_the_wall(radius):
    h, w = 60, 45
    truth = open_truth(h, w)
    for row, col in [(1, 1), (3, 40), (58, 22), (30, 2)]:
        s = Scanner(truth)
        res = s.scan(row, col, radius)
        disk = disk_mask(h, w, row, col, radius)
        known = s.maps[0] != UNKNOWN
        assert not np.any(known & ~disk)
        interior = disk.copy()
        interior[[0, -1], :] = False
        interior[:, [0, -1]] = False
        np.testing.assert_array_equal(known[interior], True)  # the whole room in range
        # the wall cells next to the robot are seen as walls
        for dr, dc in [(-1, 0), (1, 0), (0, -1), (0, 1)]:
            if truth[row + dr, col + dc]:
                assert s.maps[0][row + dr, col + dc] == OBSTACLE
        n_obst = int(np.sum(s.maps[0] == OBSTACLE))
        n_free = int(np.sum(s.maps[0] == FREE))
        assert tuple(res) == (n_obst + n_free, n_obst, n_free, n_obst, 0)
        assert np.all((s.maps[0] == OBSTACLE) == (known & (truth == 1)))


# --------------------------------------------------------------------------------------------------------
# occlusion
# --------------------------------------------------------------------------------------------------------


def test_straight_wall_blocks_everything_behind_it():
    h, w = 70, 70
    truth = open_truth(h, w)
    truth[:, 35] = 1  # a wall across the whole map
    s = Scanner(truth)
    res = s.scan(30, 20, 40)
    m = s.maps[0]
    assert np.all(m[:, 36:] == UNKNOWN)
    # the wall cells facing the robot are walls on the map
    assert np.all(m[15:46, 35] == OBSTACLE)
    # the robot's side of the wall is fully seen within range
    side = disk_mask(h, w, 30, 20, 40)
    side[:, 35:] = False
    side[[0, -1], :] = side[:, [0]] = False
    assert np.all(m[side] == FREE)
    assert res[1] == int(np.sum(m == OBSTACLE))


def test_thick_wall_blocks_everything_behind_it():
    h, w = 70, 70
    truth = open_truth(h, w)
    truth[40:43, :] = 1  # three cells thick, across the map
    s = Scanner(truth)
    s.scan(30, 35, 40)
    assert np.all(s.maps[0][41:] == UNKNOWN)  # not even the wall's inner rows
    assert np.all(s.maps[0][40, 20:51] == OBSTACLE)


def test_door_in_a_wall_lets_the_scan_through():
    h, w = 60, 60
    truth = open_truth(h, w)
    truth[:, 35] = 1
    truth[30, 35] = 0  # a 1-cell door straight ahead of the robot
    s = Scanner(truth)
    s.scan(30, 20, 30)
    assert np.all(s.maps[0][30, 21:51] == FREE)
    assert s.maps[0][30, 50] == FREE and s.maps[0][30, 51] == UNKNOWN  # exactly 30 cells
    # far from the door's axis it stays dark
    assert np.all(s.maps[0][:20, 36:] == UNKNOWN) and np.all(s.maps[0][41:, 36:] == UNKNOWN)


@pytest.mark.parametrize("anti", [False, True])
@pytest.mark.parametrize("origin", [(30, 10), (45, 40), (21, 20), (48, 47)])
def test_one_cell_diagonal_wall_is_opaque(origin, anti):
    n = 50
    truth = open_truth(n, n)
    i = np.arange(n)
    truth[i, i] = 1  # 8-connected only: every step across it is a diagonal squeeze
    row, col = origin
    if anti:
        truth = truth[:, ::-1].copy()
        col = n - 1 - col
    s = Scanner(truth)
    res = s.scan(row, col, 40)
    m = s.maps[0]
    r, c = np.mgrid[0:n, 0:n]
    cc = (n - 1 - c) if anti else c
    far = r < cc  # the robot is below the diagonal (row > col)
    assert not np.any(m[far] != UNKNOWN), "a cell on the far side of the diagonal wall was seen"
    on = r == cc
    seen_wall = (m != UNKNOWN) & on
    assert seen_wall.sum() >= 3  # from next to the wall only a few of its cells face the robot
    assert np.all(m[seen_wall] == OBSTACLE)
    # the near side is fully seen in range (it is convex, so every cell has a clear line)
    near = (r > cc) & disk_mask(n, n, row, col, 40) & (truth == 0)
    assert np.all(m[near] == FREE)
    assert res[1] == int(np.sum(m == OBSTACLE))


def test_diagonal_squeeze_between_two_obstacles_blocks():
    # the ray (12, 12) -> (11, 11) -> (10, 10) -> (9, 9): its last step passes between (9, 10) and (10, 9)
    truth = open_truth(21, 21)
    truth[9, 10] = truth[10, 9] = 1
    s = Scanner(truth)
    s.scan(12, 12, 4.5)
    assert s.maps[0][10, 10] == FREE
    assert s.maps[0][9, 10] == OBSTACLE and s.maps[0][10, 9] == OBSTACLE
    assert s.maps[0][9, 9] == UNKNOWN  # behind the squeeze
    # with one of the two opened, the diagonal step is allowed
    truth[10, 9] = 0
    s = Scanner(truth)
    s.scan(12, 12, 4.5)
    assert s.maps[0][9, 9] == FREE


def test_obstacle_cells_are_seen_but_not_seen_through():
    truth = open_truth(31, 31)
    truth[15, 20] = 1  # a single post straight east of the robot
    s = Scanner(truth)
    s.scan(15, 15, 12)
    assert s.maps[0][15, 20] == OBSTACLE
    assert np.all(s.maps[0][15, 21:28] == UNKNOWN)  # its shadow along the ray
    assert s.maps[0][15, 19] == FREE


# --------------------------------------------------------------------------------------------------------
# ground truth on random maps
# --------------------------------------------------------------------------------------------------------


def _free_positions(occupied: np.ndarray, n: int, seed: int):
    free = np.argwhere(~occupied)
    rng = np.random.default_rng(seed)
    return [tuple(int(x) for x in free[i]) for i in rng.choice(len(free), size=n, replace=False)]


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_random_maps_known_cells_agree_with_truth(seed):
    g = random_map(seed, size=160)
    truth = g.occupied.view(np.uint8)
    h, w = g.shape
    for row, col in _free_positions(g.occupied, 4, seed):
        s = Scanner(truth)
        res = s.scan(row, col, 40)
        m = s.maps[0]
        known = m != UNKNOWN
        assert m[row, col] == FREE
        np.testing.assert_array_equal(m[known] == OBSTACLE, g.occupied[known])
        np.testing.assert_array_equal(m[known] == FREE, ~g.occupied[known])
        assert not np.any(known & ~disk_mask(h, w, row, col, 40))
        assert tuple(res) == (known.sum(), (m == OBSTACLE).sum(), (m == FREE).sum(), (m == OBSTACLE).sum(), 0)
        # every known cell is reached by walking free cells from the robot (4-connected, which is what
        # 8-steps without diagonal squeezes amount to), then one step onto it
        free = (~g.occupied).astype(np.uint8)
        _, labels = cv2.connectedComponents(free, connectivity=4)
        region = (labels == labels[row, col]).astype(np.uint8)
        reach = cv2.dilate(region, np.ones((3, 3), np.uint8))
        assert np.all(reach[known] == 1)
        # and the robot's room in range is not left empty
        assert known.sum() >= 0.5 * np.sum(region.astype(bool) & disk_mask(h, w, row, col, 8))


# --------------------------------------------------------------------------------------------------------
# line of sight against an independent check
# --------------------------------------------------------------------------------------------------------


def _segment_distance(points: np.ndarray, d: np.ndarray):
    """Distance from each point to the segment from (0, 0) to d, and the segment parameter."""
    t = np.clip(points @ d / (d @ d), 0.0, 1.0)
    return np.hypot(*(points - t[:, None] * d).T), t


def test_solid_block_is_not_seen_through():
    h = w = 101
    truth = open_truth(h, w)
    truth[33:38, 44:49] = 1  # a 5 x 5 pillar
    s = Scanner(truth)
    s.scan(50, 50, 40)
    # the segment from (50, 50) to (12, 41) runs 5 cells inside the pillar, >= 1.4 cells from its sides
    d = np.array([-38.0, -9.0])
    pts = np.array([[r - 50.0, c - 50.0] for r in range(33, 38) for c in range(44, 49)])
    dist, t = _segment_distance(pts, d)
    assert np.sum((dist < 0.5) & (t > 0) & (t < 1)) >= 5  # the construction is what it claims
    assert s.maps[0][12, 41] == UNKNOWN


def test_clear_line_of_sight_is_seen():
    h = w = 101
    truth = open_truth(h, w)
    truth[30, 41] = 1  # a single post, 4.3 cells away from the segment (50, 50) -> (12, 41)
    s = Scanner(truth)
    s.scan(50, 50, 40)
    assert s.maps[0][12, 41] == FREE


def _dark_corridor_cells(g, row, col, radius) -> int:
    """Free cells in range, unknown after the scan, with no obstacle centre within 1.5 cells of the
    straight segment from the robot (a corridor 3 cells wide)."""
    h, w = g.shape
    s = Scanner(g.occupied.view(np.uint8))
    s.scan(row, col, radius)
    m = s.maps[0]
    obst = np.argwhere(g.occupied) - (row, col)
    obst = obst[np.abs(obst).max(axis=1) <= int(radius) + 2].astype(float)
    dark = 0
    for dr, dc in ray_tree(radius).offsets[1:]:
        r, c = row + dr, col + dc
        if 0 <= r < h and 0 <= c < w and m[r, c] == UNKNOWN and not g.occupied[r, c]:
            dist, _ = _segment_distance(obst, np.array([dr, dc], float))
            dark += not np.any(dist < 1.5)
    return dark


def test_corridor_check_is_honest_on_open_map():
    # the independent check itself: no dark corridor cells when the scan has nothing to hide behind
    g = random_map(0, size=120, n_obstacles=0)
    assert _dark_corridor_cells(g, 60, 60, 40) == 0


def test_random_map_clear_corridor_is_seen():
    g = random_map(0, size=120)
    assert sum(_dark_corridor_cells(g, r, c, 40) for r, c in [(73, 116), (60, 49), (100, 32)]) == 0


# --------------------------------------------------------------------------------------------------------
# members, global map, own cells, step stamps
# --------------------------------------------------------------------------------------------------------


def test_members_receive_the_scan_and_others_do_not():
    truth = open_truth(40, 40)
    truth[20, 25:30] = 1
    s = Scanner(truth, n_maps=3)
    res = s.scan(20, 20, 10, members=[0, 2])
    assert np.all(s.maps[1] == UNKNOWN)
    np.testing.assert_array_equal(s.maps[0], s.maps[2])
    np.testing.assert_array_equal(s.global_map, s.maps[0])
    known = s.maps[0] != UNKNOWN
    np.testing.assert_array_equal(s.own, known.astype(np.uint8))
    n, n_obst = int(known.sum()), int(np.sum(s.maps[0] == OBSTACLE))
    assert n_obst > 0
    assert tuple(res) == (n, n_obst, n - n_obst, n_obst, 0)


def test_counts_are_taken_on_the_first_member_and_known_cells_are_kept():
    truth = open_truth(40, 40)
    s = Scanner(truth, n_maps=3)
    disk = disk_mask(40, 40, 20, 20, 8)
    # map 2 already knows the left half of the disk (one cell wrongly, as an obstacle); map 0 knows nothing
    s.maps[2][:, :20] = FREE
    s.maps[2][20, 15] = OBSTACLE
    res = s.scan(20, 20, 8, members=[2, 0])
    left = disk & (np.arange(40) < 20)[None, :]
    assert res[0] == int(disk.sum() - left.sum())  # new cells of map 2, the first member
    assert res[1] == 0
    assert s.maps[2][20, 15] == OBSTACLE  # a known cell is never overwritten
    assert np.all(s.maps[0][disk] == FREE) and np.all(s.maps[0][~disk] == UNKNOWN)
    # members [0, 2]: the counts follow map 0 now
    s2 = Scanner(truth, n_maps=3)
    s2.maps[2][:, :20] = FREE
    res2 = s2.scan(20, 20, 8, members=[0, 2])
    assert res2[0] == int(disk.sum())
    # the global map counts only what it did not know, whatever the members knew
    assert res[2] == res2[2] == int(disk.sum())


def test_global_map_counts_only_globally_new_cells():
    truth = open_truth(40, 40)
    truth[20, 26] = 1
    s = Scanner(truth, n_maps=2)
    s.global_map[:20, :] = FREE  # the server already knows the top half (stamp 0: an earlier step)
    s.global_map[20, 26] = OBSTACLE
    res = s.scan(20, 20, 8, members=[1], step_id=5)
    known = s.maps[1] != UNKNOWN
    top = known & (np.arange(40) < 20)[:, None]
    assert res[2] == int(np.sum(known & ~top & (truth == 0)))
    assert res[3] == 0  # the one wall cell in range was already on the global map
    assert res[4] == int(top.sum()) + 1  # known before this step, scanned again
    assert np.all(s.stamp[known] == 5) and np.all(s.stamp[~known] == 0)
    assert np.all(s.maps[0] == UNKNOWN)


def test_step_stamps_count_repeats_once_per_step():
    truth = open_truth(50, 50)
    truth[25, 30:33] = 1
    s = Scanner(truth)
    first = s.scan(25, 25, 10, step_id=1)
    n = first[0]
    assert first[4] == 0
    # same step, same place: nothing new, and cells first seen in this step are not repeats
    assert tuple(s.scan(25, 25, 10, step_id=1)) == (0, 0, 0, 0, 0)
    # a new step: every cell is known from before, so all are repeats and none is new
    assert tuple(s.scan(25, 25, 10, step_id=2)) == (0, 0, 0, 0, n)
    # ... counted once per step, however often it is scanned
    assert tuple(s.scan(25, 25, 10, step_id=2)) == (0, 0, 0, 0, 0)
    assert np.all(s.stamp[s.global_map != UNKNOWN] == 2)


def test_overlapping_scans_in_two_steps():
    h, w = 60, 60
    truth = open_truth(h, w)
    s = Scanner(truth)
    a = disk_mask(h, w, 30, 22, 10)
    b = disk_mask(h, w, 30, 32, 10)
    s.scan(30, 22, 10, step_id=1)
    res = s.scan(30, 32, 10, step_id=2)
    assert res == (int((b & ~a).sum()), 0, int((b & ~a).sum()), 0, int((a & b).sum()))
    # a third scan in step 2 over both: the overlap was already counted this step
    res = s.scan(30, 27, 5, step_id=2)
    assert res == (0, 0, 0, 0, 0)


def test_own_marks_only_this_robots_scans():
    truth = open_truth(40, 40)
    s = Scanner(truth, n_maps=2)
    own_a = np.zeros((40, 40), np.uint8)
    own_b = np.zeros((40, 40), np.uint8)
    s.scan(20, 12, 6, members=[0, 1], own=own_a)
    s.scan(20, 28, 6, members=[0, 1], own=own_b)
    np.testing.assert_array_equal(own_a, disk_mask(40, 40, 20, 12, 6))
    np.testing.assert_array_equal(own_b, disk_mask(40, 40, 20, 28, 6))
    np.testing.assert_array_equal(s.maps[0] != UNKNOWN, (own_a | own_b) != 0)


# --------------------------------------------------------------------------------------------------------
# the tick loop's scan
# --------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("radius", [1.5, 7.07, 20])
def test_marking_scan_equals_the_reference_scan(radius):
    """scan_marking writes the same maps, own marks and stamps and returns the same counts as scan_into,
    over a sequence of scans (half of them in one step) by changing networks, near the map's edges
    too; its tile flags cover every cell it changed."""
    rng = np.random.default_rng(int(radius * 10))
    truth = np.ascontiguousarray(random_map(3, size=70).occupied, dtype=np.uint8)
    h, w = truth.shape
    ref, new = Scanner(truth, n_maps=3), Scanner(truth, n_maps=3)
    own_ref, own_new = np.zeros((h, w), np.uint8), np.zeros((h, w), np.uint8)
    rays = flat_rays(radius, w)
    shift, margin = 3, 2
    n_tiles = (((h - 1) >> shift) + 1) * (((w - 1) >> shift) + 1)
    seen = np.zeros(len(rays.cells), np.uint8)
    visible = np.zeros(len(rays.nodes), np.uint8)
    free = np.flatnonzero(truth.ravel() == 0)
    cells = list(rng.choice(free, 30)) + [0, w - 1, (h - 1) * w]  # obstacle corners: only their own cell
    for k, q in enumerate(cells):
        row, col = divmod(int(q), w)
        members = np.sort(rng.choice(3, rng.integers(1, 4), replace=False)).astype(np.int64)
        step = 1 + k // 2
        before = [m.copy() for m in new.maps], new.global_map.copy()
        want = ref.scan(row, col, radius, members=members, step_id=step, own=own_ref)
        dirty = np.zeros((4, n_tiles), np.uint8)
        got = scan_marking(truth, row, col, rays.reach, rays.rows, rays.cols, rays.nodes, rays.parents,
                           rays.side_a, rays.side_b, rays.cell_of, rays.cells, visible, seen, new.maps,
                           members, own_new, new.global_map, new.stamp, step, dirty, shift, margin)
        assert tuple(got) == tuple(want)
        for a, b in ((ref.maps, new.maps), (ref.global_map, new.global_map), (own_ref, own_new),
                     (ref.stamp, new.stamp)):
            np.testing.assert_array_equal(a, b)
        pairs = zip([*before[0], before[1]], [*new.maps, new.global_map], strict=True)
        for slot, (old, now) in enumerate(pairs):
            rr, cc = np.nonzero(old != now)
            tiles = (rr >> shift) * (((w - 1) >> shift) + 1) + (cc >> shift)
            assert dirty[slot, tiles].all()
