"""Tests for tbde.world.maps: GridMap validation, paper section 5.1 random maps, ROS map loading/saving."""

import math
import pathlib

import cv2
import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from tbde.world.map_files import load_map, save_map
from tbde.world.maps import GridMap, MapError, default_n_obstacles, random_map


def _wall_cells(size: int) -> int:
    return 4 * size - 4


def _components(occupied: np.ndarray) -> list[tuple[int, int, int, int, int]]:
    """(x, y, w, h, area) of each 8-connected obstacle blob inside the wall."""
    inner = np.ascontiguousarray(occupied[1:-1, 1:-1]).astype(np.uint8)
    n, _, stats, _ = cv2.connectedComponentsWithStats(inner, connectivity=8)
    return [tuple(int(v) for v in stats[i]) for i in range(1, n)]


# --------------------------------------------------------------------------------------------------------
# random_map
# --------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("size", [222, 100, 16])
def test_random_map_shape_dtype_wall(size):
    g = random_map(7, size=size)  # seed 7 leaves free cells even at size 16
    occ = g.occupied
    assert g.shape == (size, size) and occ.shape == (size, size)
    assert occ.dtype == np.bool_
    assert occ.flags.c_contiguous and not occ.flags.writeable
    assert occ[0, :].all() and occ[-1, :].all() and occ[:, 0].all() and occ[:, -1].all()
    assert not occ[1:-1, 1:-1].all()
    assert g.name == f"random-{size}-seed7"
    assert g.resolution == 0.1
    assert g.size_m == pytest.approx((size * 0.1, size * 0.1))


def test_random_map_deterministic_and_seed_dependent():
    a, b = random_map(123), random_map(123)
    assert a.occupied is not b.occupied
    assert np.array_equal(a.occupied, b.occupied)
    maps = [random_map(s).occupied for s in range(8)]
    for i in range(len(maps)):
        for j in range(i + 1, len(maps)):
            assert not np.array_equal(maps[i], maps[j]), (i, j)


def test_random_map_occupied_fraction_band():
    # Expected covered area per obstacle without overlap (continuous shapes):
    #   circle r ~ U(5, 15): pi * E[r^2] = pi * (5^2 + 5*15 + 15^2) / 3 = 340.3 cells
    #   square s ~ U(10, 30): E[s^2] = (10^2 + 10*30 + 30^2) / 3 = 433.3 cells
    # so 10 obstacles cover E ~= 3868 cells; per-map std ~= sqrt(10 * 46000) ~= 680 cells.
    # Rasterisation includes boundary pixels (about half a perimeter, <= +40 cells per obstacle) and
    # overlaps / the wall only remove area (allow 15 %). Mean over 40 maps has std ~= 680 / sqrt(40)
    # ~= 108; allow 4 std either side.
    size, n_maps = 222, 40
    total = size * size
    e_area = 10 * 0.5 * (math.pi * (25 + 75 + 225) / 3 + (100 + 300 + 900) / 3)
    lo = (_wall_cells(size) + 0.85 * e_area - 4 * 108) / total  # ~0.077
    hi = (_wall_cells(size) + e_area + 10 * 40 + 4 * 108) / total  # ~0.113
    fracs = np.array([random_map(s).occupied.mean() for s in range(n_maps)])
    # Hard per-map bounds: at least some obstacle, at most 10 full 30-side squares (+ boundary) + wall.
    assert (fracs > (_wall_cells(size) + 20) / total).all()
    assert (fracs < (_wall_cells(size) + 10 * 1000) / total).all()
    assert lo < fracs.mean() < hi, (lo, fracs.mean(), hi)


def test_random_map_no_obstacles_is_only_wall():
    g = random_map(5, size=50, n_obstacles=0)
    assert int(g.occupied.sum()) == _wall_cells(50)
    assert g.free[1:-1, 1:-1].all()
    assert g.n_free == 48 * 48


def test_random_map_fully_covered_raises_clear_error():
    # one 14 x 14 interior, one obstacle of up to 30 cells: seed 1 buries everything
    with pytest.raises(MapError, match=r"size=16, n_obstacles=1\): obstacles cover every cell"):
        random_map(1, size=16)
    assert random_map(1, size=16, n_obstacles=0).n_free == 14 * 14


def test_default_obstacle_count_scales_with_area():
    assert default_n_obstacles(222) == 10
    assert default_n_obstacles(444) == 40
    assert default_n_obstacles(16) == 1  # round(0.05) = 0, but at least one obstacle
    # the default is really what random_map uses
    assert np.array_equal(random_map(3, size=444).occupied, random_map(3, size=444, n_obstacles=40).occupied)
    assert not np.array_equal(
        random_map(3, size=444).occupied, random_map(3, size=444, n_obstacles=10).occupied
    )
    assert np.array_equal(random_map(3).occupied, random_map(3, n_obstacles=10).occupied)


def test_circles_and_rotated_squares_both_appear():
    # One obstacle per map, fixed sizes: a circle of radius 10 covers ~pi * 10.5^2 ~= 346 cells, a square
    # of side 12 ~= 13^2 = 169 cells whatever its rotation; the two classes cannot be confused.
    circles, square_boxes = 0, []
    for seed in range(30):
        g = random_map(seed, size=200, n_obstacles=1, circle_radius=(10, 10), square_side=(12, 12))
        (blob,) = _components(g.occupied)
        x, y, w, h, area = blob
        if x == 0 or y == 0 or x + w == 198 or y + h == 198:
            continue  # may be clipped by the wall
        if 300 <= area <= 380:
            circles += 1
            assert 20 <= w <= 22 and 20 <= h <= 22
        else:
            assert 130 <= area <= 200, area
            square_boxes.append(max(w, h))
    assert circles >= 5 and len(square_boxes) >= 5
    # Rotation: an axis-aligned side-12 square spans ~13 cells, a 45-degree one ~12 * sqrt(2) + 1 ~= 18.
    assert min(square_boxes) <= 14 and max(square_boxes) >= 16


@pytest.mark.parametrize("n", [4, 9, 16])
def test_stratified_placement_covers_every_stratum(n):
    # With n = k^2 every stratum holds exactly one (tiny) obstacle whose centre cell lies inside it.
    k = math.isqrt(n)
    size = 120
    stride = (size - 2) / k
    for seed in range(5):
        occ = random_map(seed, size=size, n_obstacles=n, circle_radius=(2, 2), square_side=(3, 3)).occupied
        for i in range(k):
            for j in range(k):
                r0, r1 = 1 + math.floor(i * stride), 1 + math.ceil((i + 1) * stride)
                c0, c1 = 1 + math.floor(j * stride), 1 + math.ceil((j + 1) * stride)
                assert occ[r0:r1, c0:c1][: size - 1 - r0, : size - 1 - c0].any(), (seed, i, j)
        # tiny obstacles are far apart, so nothing beyond n blobs can exist
        assert len(_components(occ)) <= n


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"seed": -1}, "seed"),
        ({"seed": 1.5}, "seed"),
        ({"size": 15}, "size"),
        ({"size": 100.0}, "size"),
        ({"size": True}, "size"),
        ({"n_obstacles": -1}, "n_obstacles"),
        ({"n_obstacles": 2.5}, "n_obstacles"),
        ({"circle_radius": (0, 5)}, "circle_radius"),
        ({"circle_radius": (6, 5)}, "circle_radius"),
        ({"circle_radius": (float("nan"), 5)}, "circle_radius"),
        ({"circle_radius": 5}, "circle_radius"),
        ({"square_side": (30, 10)}, "square_side"),
        ({"square_side": (-1, 10)}, "square_side"),
        ({"resolution": 0}, "resolution"),
        ({"resolution": -0.1}, "resolution"),
        ({"resolution": float("inf")}, "resolution"),
    ],
)
def test_random_map_bad_arguments(kwargs, name):
    args = {"seed": 0, **kwargs}
    with pytest.raises(MapError, match=name):
        random_map(**args)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**32),
    size=st.integers(16, 90),
    n=st.one_of(st.none(), st.integers(0, 40)),
)
def test_random_map_invariants_property(seed, size, n):
    try:
        a = random_map(seed, size=size, n_obstacles=n)
    except MapError as e:
        # Only crowded maps can be buried: one rasterised obstacle covers at most (30 + 2)^2 = 1024 cells,
        # so burying the (size - 2)^2 interior needs n * 1024 >= (size - 2)^2. The failure is deterministic.
        n_eff = default_n_obstacles(size) if n is None else n
        assert "cover every cell" in str(e) and n_eff * 1024 >= (size - 2) ** 2
        with pytest.raises(MapError, match="cover every cell"):
            random_map(seed, size=size, n_obstacles=n)
        return
    b = random_map(seed, size=size, n_obstacles=n)
    assert np.array_equal(a.occupied, b.occupied)
    occ = a.occupied
    assert occ.shape == (size, size) and occ.dtype == np.bool_
    assert occ[[0, -1], :].all() and occ[:, [0, -1]].all()
    assert a.n_free == int((~occ).sum()) >= 1


# --------------------------------------------------------------------------------------------------------
# load_map / save_map: images
# --------------------------------------------------------------------------------------------------------

# 3 x 4 gray levels around map_server's thresholds (p = (255 - x) / 255, free if p < 0.196 -> x >= 206)
LEVELS = np.array([[0, 128, 205, 206], [254, 255, 50, 49], [127, 160, 255, 255]], dtype=np.uint8)
FREE_DEFAULT = LEVELS >= 206
FREE_NEGATE = LEVELS <= 49  # p = x / 255 < 0.196 -> x <= 49
FREE_HALF = LEVELS >= 128  # p = (255 - x) / 255 < 0.5 -> x >= 128


def _write(path: pathlib.Path, img: np.ndarray) -> pathlib.Path:
    assert cv2.imwrite(str(path), img)
    return path


@pytest.mark.parametrize("ext", [".png", ".pgm", ".bmp"])
def test_load_image_thresholds(tmp_path, ext):
    p = _write(tmp_path / f"levels{ext}", LEVELS)
    g = load_map(p)
    assert np.array_equal(g.free, FREE_DEFAULT)  # 128 and 205 are "unknown" -> obstacle
    assert g.name == "levels" and g.resolution == 0.1 and g.origin == (0.0, 0.0, 0.0)
    assert np.array_equal(load_map(p, negate=True).free, FREE_NEGATE)
    assert np.array_equal(load_map(p, free_thresh=0.5).free, FREE_HALF)
    # strict comparisons as in map_server: p == free_thresh is not free (205 -> p = 50/255 exactly)
    assert np.array_equal(load_map(p, free_thresh=50 / 255).free, FREE_DEFAULT)
    assert np.array_equal(load_map(p, free_thresh=50 / 255 + 1e-12).free, LEVELS >= 205)
    assert load_map(str(p), resolution=0.05).resolution == 0.05


def test_load_image_alpha_transparent_is_obstacle(tmp_path):
    bgra = np.full((4, 5, 4), 255, dtype=np.uint8)
    bgra[1, 1, 3] = 0  # fully transparent
    bgra[2, 3, 3] = 1  # nearly transparent: still free
    bgra[3, 0, :3] = 0  # opaque black
    g = load_map(_write(tmp_path / "alpha.png", bgra))
    expected = np.zeros((4, 5), dtype=bool)
    expected[1, 1] = expected[3, 0] = True
    assert np.array_equal(g.occupied, expected)


def test_load_colour_image(tmp_path):
    bgr = np.full((3, 4, 3), 255, dtype=np.uint8)
    bgr[0, 0] = (0, 0, 0)  # black
    bgr[0, 1] = (255, 0, 0)  # pure blue: gray 29 -> occupied
    bgr[0, 2] = (255, 255, 0)  # cyan: gray 179 -> unknown -> obstacle
    bgr[1, 1] = (220, 230, 240)  # light: gray ~234 -> free
    g = load_map(_write(tmp_path / "colour.png", bgr))
    expected = np.zeros((3, 4), dtype=bool)
    expected[0, :3] = True
    assert np.array_equal(g.occupied, expected)


def test_load_16bit_image(tmp_path):
    img16 = LEVELS.astype(np.uint16) * 257  # exact 8 -> 16 bit expansion
    img16[0, 3] -= 100  # 206 * 257 - 100 still rounds to 206 (free), not truncated to 205
    p = _write(tmp_path / "deep.png", img16)
    assert cv2.imread(str(p), cv2.IMREAD_UNCHANGED).dtype == np.uint16
    assert np.array_equal(load_map(p).free, FREE_DEFAULT)
    # 50 * 257 - 128 rounds to 50 (p = 50/255 > 0.196 with negate -> obstacle); truncating x >> 8 would
    # give 49 (free).
    neg16 = np.full((3, 3), 49 * 257, dtype=np.uint16)
    neg16[1, 1] = 50 * 257 - 128
    neg = load_map(_write(tmp_path / "neg16.png", neg16), negate=True)
    assert neg.occupied.sum() == 1 and neg.occupied[1, 1]
    colour16 = np.repeat(img16[:, :, None], 3, axis=2)
    assert np.array_equal(load_map(_write(tmp_path / "deepc.png", colour16)).free, FREE_DEFAULT)


@pytest.mark.parametrize("ext", [".png", ".pgm"])
def test_save_image_round_trip(tmp_path, ext):
    g = random_map(11, size=40)
    out = save_map(g, tmp_path / f"m{ext}")
    assert out == tmp_path / f"m{ext}"
    img = cv2.imread(str(out), cv2.IMREAD_UNCHANGED)
    assert img.dtype == np.uint8 and set(np.unique(img)) <= {0, 255}
    assert np.array_equal(img == 0, g.occupied)
    assert np.array_equal(load_map(out).occupied, g.occupied)


# --------------------------------------------------------------------------------------------------------
# load_map / save_map: ROS yaml
# --------------------------------------------------------------------------------------------------------


def _ros_yaml(path: pathlib.Path, **overrides) -> pathlib.Path:
    doc = {
        "image": "levels.pgm",
        "resolution": 0.05,
        "origin": [-1.0, 2.5, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    doc.update(overrides)
    doc = {k: v for k, v in doc.items() if v is not ...}  # `...` deletes a key
    path.write_text(yaml.safe_dump(doc))
    return path


def test_yaml_round_trip_via_save_map(tmp_path):
    g = GridMap(random_map(2, size=60).occupied, resolution=0.05, name="x", origin=(-1.5, 2.25, 0.1))
    p = save_map(g, tmp_path / "office.yaml")
    assert p == tmp_path / "office.yaml" and (tmp_path / "office.png").is_file()
    doc = yaml.safe_load(p.read_text())
    assert doc["image"] == "office.png" and doc["negate"] == 0
    assert doc["occupied_thresh"] == 0.65 and doc["free_thresh"] == 0.196
    h = load_map(p)
    assert np.array_equal(h.occupied, g.occupied)
    assert h.resolution == g.resolution and h.origin == g.origin and h.name == "office"
    assert load_map(p, resolution=0.05).resolution == 0.05  # agreeing argument is fine


def test_yaml_relative_and_absolute_image(tmp_path, monkeypatch):
    (tmp_path / "img").mkdir()
    _write(tmp_path / "img" / "levels.pgm", LEVELS)
    rel = _ros_yaml(tmp_path / "rel.yml", image="img/levels.pgm")
    absolute = _ros_yaml(tmp_path / "abs.yaml", image=str(tmp_path / "img" / "levels.pgm"))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # relative means relative to the yaml, not the cwd
    for p in (rel, absolute):
        g = load_map(p)
        assert np.array_equal(g.free, FREE_DEFAULT)
        assert g.resolution == 0.05 and g.origin == (-1.0, 2.5, 0.0) and g.name == p.stem


def test_yaml_values_win_over_keywords(tmp_path):
    _write(tmp_path / "levels.pgm", LEVELS)
    p = _ros_yaml(tmp_path / "m.yaml", negate=1, mode="scale")
    g = load_map(p, negate=False, free_thresh=0.5, occupied_thresh=0.9)
    assert np.array_equal(g.free, FREE_NEGATE)
    p2 = _ros_yaml(tmp_path / "m2.yaml", free_thresh=0.5, mode="trinary")
    assert np.array_equal(load_map(p2, free_thresh=0.1).free, FREE_HALF)


# --------------------------------------------------------------------------------------------------------
# error cases
# --------------------------------------------------------------------------------------------------------


def test_missing_file(tmp_path):
    p = tmp_path / "nope.png"
    with pytest.raises(MapError, match="nope.png"):
        load_map(p)
    with pytest.raises(MapError, match="nope.yaml"):
        load_map(tmp_path / "nope.yaml")


def test_text_file_named_png(tmp_path):
    p = tmp_path / "fake.png"
    p.write_text("this is not an image\n")
    with pytest.raises(MapError, match="fake.png"):
        load_map(p)


def test_empty_file(tmp_path):
    p = tmp_path / "empty.png"
    p.write_bytes(b"")
    with pytest.raises(MapError, match="empty.png"):
        load_map(p)


def test_all_black_image_has_no_free_cell(tmp_path):
    p = _write(tmp_path / "black.png", np.zeros((5, 5), dtype=np.uint8))
    with pytest.raises(MapError, match="no free cell") as ei:
        load_map(p)
    assert "black.png" in str(ei.value)


def test_tiny_image_rejected(tmp_path):
    p = _write(tmp_path / "tiny.png", np.full((2, 5), 255, dtype=np.uint8))
    with pytest.raises(MapError, match="tiny.png"):
        load_map(p)


@pytest.mark.parametrize("key", ["image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh"])
def test_yaml_missing_key(tmp_path, key):
    _write(tmp_path / "levels.pgm", LEVELS)
    p = _ros_yaml(tmp_path / "broken.yaml", **{key: ...})
    with pytest.raises(MapError, match=key) as ei:
        load_map(p)
    assert "broken.yaml" in str(ei.value)


@pytest.mark.parametrize(
    "overrides, key",
    [
        ({"free_thresh": 0.7}, "free_thresh"),  # >= occupied_thresh
        ({"free_thresh": 0.65}, "free_thresh"),
        ({"occupied_thresh": 1.5}, "occupied_thresh"),
        ({"free_thresh": -0.1}, "free_thresh"),
        ({"free_thresh": "low"}, "free_thresh"),
        ({"mode": "raw"}, "mode"),
        ({"mode": "fancy"}, "mode"),
        ({"resolution": 0}, "resolution"),
        ({"resolution": "fine"}, "resolution"),
        ({"origin": [0.0, 0.0]}, "origin"),
        ({"negate": 2}, "negate"),
        ({"image": 5}, "image"),
        ({"image": "missing.pgm"}, "missing.pgm"),
    ],
)
def test_yaml_bad_values(tmp_path, overrides, key):
    _write(tmp_path / "levels.pgm", LEVELS)
    p = _ros_yaml(tmp_path / "bad.yaml", **overrides)
    with pytest.raises(MapError, match=key) as ei:
        load_map(p)
    assert "bad.yaml" in str(ei.value)


def test_yaml_not_a_mapping_or_unparsable(tmp_path):
    p = tmp_path / "list.yaml"
    p.write_text("- 1\n- 2\n")
    with pytest.raises(MapError, match="list.yaml"):
        load_map(p)
    q = tmp_path / "junk.yaml"
    q.write_text("image: [unclosed\n")
    with pytest.raises(MapError, match="junk.yaml"):
        load_map(q)


def test_yaml_resolution_mismatch(tmp_path):
    _write(tmp_path / "levels.pgm", LEVELS)
    p = _ros_yaml(tmp_path / "m.yaml")
    with pytest.raises(MapError, match="resolution") as ei:
        load_map(p, resolution=0.1)
    assert "m.yaml" in str(ei.value)


@pytest.mark.parametrize(
    "kwargs, key",
    [
        ({"free_thresh": 0.7}, "free_thresh"),
        ({"occupied_thresh": 2.0}, "occupied_thresh"),
        ({"resolution": 0.0}, "resolution"),
        ({"resolution": float("nan")}, "resolution"),
    ],
)
def test_image_bad_keywords(tmp_path, kwargs, key):
    p = _write(tmp_path / "levels.png", LEVELS)
    with pytest.raises(MapError, match=key) as ei:
        load_map(p, **kwargs)
    assert "levels.png" in str(ei.value)


def test_save_map_bad_extension(tmp_path):
    with pytest.raises(MapError, match="extension"):
        save_map(random_map(0, size=20), tmp_path / "m.jpg")


# --------------------------------------------------------------------------------------------------------
# GridMap
# --------------------------------------------------------------------------------------------------------


def test_gridmap_properties_and_read_only():
    src = np.zeros((4, 6), dtype=np.uint8)
    src[0, :] = 1
    g = GridMap(src, resolution=0.25, name="t")
    assert g.occupied.dtype == np.bool_ and g.occupied.flags.c_contiguous
    assert g.shape == (4, 6) and g.n_free == 18 and g.size_m == (1.0, 1.5)
    assert np.array_equal(g.free, src == 0)
    with pytest.raises(ValueError):
        g.occupied[1, 1] = True
    with pytest.raises(ValueError):
        g.free[1, 1] = False
    src[2, 2] = 1  # the caller's array is not an alias of the ground truth
    assert not g.occupied[2, 2]
    assert src.flags.writeable
    # non-contiguous input becomes C-contiguous
    assert GridMap(np.zeros((6, 8), dtype=bool)[::2, ::2]).occupied.flags.c_contiguous


@pytest.mark.parametrize(
    "occupied, kwargs, match",
    [
        (np.zeros(5, dtype=bool), {}, "2-D"),
        (np.zeros((3, 3, 1), dtype=bool), {}, "2-D"),
        (np.zeros((2, 5), dtype=bool), {}, "3 x 3"),
        (np.full((4, 4), 0.5), {}, "dtype"),
        (np.zeros((4, 4), dtype=np.float32), {}, "dtype"),
        (np.full((4, 4), 2, dtype=np.int32), {}, "0 or 1"),
        (np.zeros((4, 4), dtype=bool), {"resolution": 0}, "resolution"),
        (np.zeros((4, 4), dtype=bool), {"resolution": float("nan")}, "resolution"),
        (np.zeros((4, 4), dtype=bool), {"origin": (0.0, 0.0)}, "origin"),
        (np.ones((4, 4), dtype=bool), {"name": "solid"}, "map 'solid' has no free cell"),
    ],
)
def test_gridmap_validation(occupied, kwargs, match):
    with pytest.raises(MapError, match=match):
        GridMap(occupied, **kwargs)


def test_map_error_is_value_error():
    assert issubclass(MapError, ValueError)
