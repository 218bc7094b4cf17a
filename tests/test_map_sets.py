"""The public map sets as map sources (issue 23): DungeonMaps-style images with their start region, as
marmotlab's explorers read them, and HouseExpo floor plans rasterized with their doorways open."""

from __future__ import annotations

import dataclasses
import json

import cv2
import numpy as np
import pytest

from tbde.world import ConfigError, ExplorationWorld, GridMap, MapError, PlacementError, WorldConfig, load_map

# DungeonMaps grey levels (MARVEL / DARE / IR2 test sets): walls, free space, the start square
WALL, FREE, START = 127, 195, 208
# ARiADNE's colour files (BGR as OpenCV writes them): the same classes, the start square yellow
WALL_BGR, FREE_BGR, START_BGR = (127, 127, 127), (194, 195, 195), (0, 216, 255)


def dungeon_image(size: int = 40) -> np.ndarray:
    img = np.full((size, size), FREE, np.uint8)
    img[:2, :] = img[-2:, :] = img[:, :2] = img[:, -2:] = WALL
    img[10:30, 20:22] = WALL  # an inner wall
    img[24:28, 6:10] = START  # 4 x 4 pixels, at even offsets: 2 x 2 cells once pooled
    return img


@pytest.fixture
def dungeon_png(tmp_path):
    path = tmp_path / "img_1.png"
    assert cv2.imwrite(str(path), dungeon_image())
    return path


def in_cells(flat: np.ndarray, w: int, cells: np.ndarray) -> np.ndarray:
    region = {(int(r), int(c)) for r, c in cells}
    return np.array([(int(f) // w, int(f) % w) in region for f in flat])


# ----------------------------------------------------------------------------------------- DungeonMaps
def test_dungeon_pixels_classes_and_start_region(dungeon_png):
    img = dungeon_image()
    grid = load_map(dungeon_png, format="dungeon", pool=1)  # ARiADNE / IR2: one cell a pixel
    assert grid.shape == (40, 40) and grid.resolution == pytest.approx(0.2)
    np.testing.assert_array_equal(grid.occupied, img == WALL)
    np.testing.assert_array_equal(grid.start_cells, np.argwhere(img == START))  # row-major, as np.nonzero
    assert not grid.occupied[tuple(grid.start_cells.T)].any()  # the start square is free
    assert tuple(grid.start_cells[0]) == (24, 6) and len(grid.start_cells) == 16


def test_dungeon_pooled_as_marvel_reads_it(tmp_path):
    img = np.pad(dungeon_image(), ((0, 1), (0, 1)), constant_values=FREE)  # 41 x 41: a ragged edge
    path = tmp_path / "ragged.png"
    cv2.imwrite(str(path), img)
    grid = load_map(path, format="dungeon")  # default: 2 x 2 min-pooled into 0.4 m cells
    assert grid.shape == (21, 21) and grid.resolution == pytest.approx(0.4)
    assert grid.occupied[-1].all() and grid.occupied[:, -1].all()  # padded with 0: an obstacle
    assert grid.occupied[5:15, 10].all()  # the inner wall survives the minimum
    np.testing.assert_array_equal(grid.start_cells, [[12, 3], [12, 4], [13, 3], [13, 4]])
    assert load_map(path, format="dungeon", resolution=0.5).resolution == 0.5


def test_dungeon_colour_file_as_ariadne_reads_it(tmp_path):
    grey = dungeon_image()
    bgra = np.zeros((*grey.shape, 4), np.uint8)
    bgra[..., 3] = 255
    for level, colour in ((WALL, WALL_BGR), (FREE, FREE_BGR), (START, START_BGR)):
        bgra[grey == level, :3] = colour
    path = tmp_path / "img_2.png"
    cv2.imwrite(str(path), bgra)
    grid = load_map(path, format="dungeon", pool=1)
    np.testing.assert_array_equal(grid.occupied, grey == WALL)
    np.testing.assert_array_equal(grid.start_cells, np.argwhere(grey == START))


def test_format_is_explicit(dungeon_png, tmp_path):
    plain = load_map(dungeon_png)  # auto: a plain image, map_server's thresholds, no start region
    assert plain.start_cells is None and plain.occupied[10, 10]  # 195 is not map_server's free
    allowed = r"\['auto', 'ros', 'image', 'dungeon', 'houseexpo'\]"
    with pytest.raises(MapError, match=rf"format must be one of {allowed}, got 'png'"):
        load_map(dungeon_png, format="png")
    with pytest.raises(MapError, match="pool .* format='dungeon' only"):
        load_map(dungeon_png, pool=2)
    with pytest.raises(MapError, match="pool for .*img_1.png must be an int in 1..64"):
        load_map(dungeon_png, format="dungeon", pool=0)
    (tmp_path / "text.png").write_text("not an image")
    with pytest.raises(MapError, match="not a readable image: .*text.png"):
        load_map(tmp_path / "text.png", format="dungeon")


def test_grid_map_start_cells_checked_and_kept():
    occupied = np.zeros((5, 6), bool)
    grid = GridMap(occupied, start_cells=[[1, 2], [3, 4]])
    assert grid.start_cells.dtype == np.int64 and not grid.start_cells.flags.writeable
    np.testing.assert_array_equal(dataclasses.replace(grid, name="copy").start_cells, [[1, 2], [3, 4]])
    assert GridMap(occupied).start_cells is None
    with pytest.raises(MapError, match=r"start_cells holds \(5, 0\), outside the 5 x 6 grid"):
        GridMap(occupied, start_cells=[[5, 0]])
    with pytest.raises(MapError, match=r"start_cells must be a \(k, 2\) integer array"):
        GridMap(occupied, start_cells=[[1.5, 2.0]])


# ------------------------------------------------------------------------------ starting in the region
def starts(grid: GridMap, seed: int, **config) -> np.ndarray:
    world = ExplorationWorld(grid, WorldConfig(n_robots=config.pop("n_robots", 3), **config), seed=seed)
    world.reset(seed=seed)
    return world._start.copy()


def test_robots_start_in_the_region_only_when_asked(dungeon_png):
    grid = load_map(dungeon_png, format="dungeon", pool=1)
    w = grid.shape[1]
    for seed in range(4):
        cells = starts(grid, seed, start="map")
        assert len(set(cells.tolist())) == 3 and in_cells(cells, w, grid.start_cells).all()
        np.testing.assert_array_equal(cells, starts(grid, seed, start="map"))  # the seed decides
    # the default is today's draw, the start region ignored
    assert not all(in_cells(starts(grid, seed), w, grid.start_cells).all() for seed in range(4))
    np.testing.assert_array_equal(starts(grid, 7), starts(dataclasses.replace(grid, start_cells=None), 7))


def test_a_region_too_small_takes_the_nearest_cells():
    occupied = np.zeros((20, 20), bool)
    occupied[[0, -1], :] = occupied[:, [0, -1]] = True
    grid = GridMap(occupied, resolution=0.1, start_cells=[[10, 10]])
    cells = starts(grid, 0, start="map")
    # the region's cell, then the nearest ones a robot fits in (distance 1; ties in row-major order)
    assert {divmod(int(f), 20) for f in cells} == {(10, 10), (9, 10), (10, 9)}


def test_start_map_needs_a_start_region():
    with pytest.raises(PlacementError, match="start='map' asks for the map's start region.*start='random'"):
        starts(GridMap(np.zeros((20, 20), bool)), 0, start="map")
    with pytest.raises(ConfigError, match=r"start must be one of \['random', 'map'\], got 'region'"):
        WorldConfig(start="region")


# ------------------------------------------------------------------------------------------- HouseExpo
def write_plan(folder, name: str, verts, **extra) -> object:
    path = folder / name
    path.write_text(json.dumps({"id": name, "verts": verts, "room_category": {}, **extra}))
    return path


def two_rooms(low: float, high: float) -> list[list[float]]:
    """Two 2 m rooms either side of a 0.2 m wall, joined by an opening from y=low to y=high (metres)."""
    return [[0, 0], [2, 0], [2, low], [2.2, low], [2.2, 0], [4.2, 0], [4.2, 2], [2.2, 2], [2.2, high],
            [2, high], [2, 2], [0, 2]]


def n_free_regions(grid: GridMap) -> int:
    return cv2.connectedComponents(grid.free.astype(np.uint8), connectivity=4)[0] - 1


def test_houseexpo_doorway_stays_open(tmp_path):
    grid = load_map(write_plan(tmp_path, "door.json", two_rooms(0.9, 1.2)))  # 0.3 m at 0.1 m cells
    assert grid.resolution == 0.1 and grid.shape == (23, 45) and grid.start_cells is None
    assert n_free_regions(grid) == 1  # the rooms are joined
    assert grid.free[11:13, 21:24].all() and grid.occupied[[10, 13], 21:24].all()  # 2 cells across
    for low in (0.9, 0.95, 1.01):  # a 2-cell opening anywhere on the grid keeps a free cell across
        assert n_free_regions(load_map(write_plan(tmp_path, "narrow.json", two_rooms(low, low + 0.2)))) == 1
    # an interior wall of no thickness (a notch in and back out of the outline) is a 1-cell wall
    def partition(gap_m: float) -> GridMap:
        slit = [[0, 0], [2, 0], [2, 2], [1, 2], [1, gap_m], [1, 2], [0, 2]]
        return load_map(write_plan(tmp_path, "slit.json", slit))

    assert partition(0.5).occupied[6:21, 11].all() and n_free_regions(partition(0.5)) == 1
    assert n_free_regions(partition(0.0)) == 2  # down to the floor: two rooms


def test_houseexpo_cells(tmp_path):
    ell = [[0, 0], [3, 0], [3, 1], [1, 1], [1, 3], [0, 3]]  # an L: the notch is outside
    path = write_plan(tmp_path, "ell.json", ell, bbox={"min": [0, 0], "max": [3, 3]})
    grid = load_map(path, resolution=0.2)
    assert grid.shape == (18, 18) and grid.name == "ell"
    occ = grid.occupied
    assert occ[[0, -1]].all() and occ[:, [0, -1]].all()  # the padding border
    assert occ[1, 1:17].all() and occ[1:17, 1].all()  # the outline is a wall
    assert not occ[2:6, 2:16].any() and not occ[2:16, 2:6].any()  # inside the L
    assert occ[7:, 7:].all()  # the notch
    assert n_free_regions(grid) == 1


@pytest.mark.parametrize("doc, message", [
    ({"id": "x"}, "missing key 'verts'"),
    ({"verts": [[0, 0], [1, 1]]}, "key 'verts' .* at least 3 .* got 2"),
    ({"verts": [[0, 0], [1, 0], [1, float("nan")]]}, "key 'verts' .* vertex 2 must be \\[x, y\\], 2 finite"),
    ({"verts": [[0, 0], [1, 0], ["1", 1]]}, "key 'verts' .* vertex 2"),
    ({"verts": [[0, 0], [1000, 0], [1000, 1]]}, "key 'verts' .* spans 13 x 10003 cells .* at most 4000"),
    ([[0, 0], [1, 0], [1, 1]], "must be an object with key 'verts'"),
])
def test_houseexpo_bad_input_names_file_and_key(tmp_path, doc, message):
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(MapError, match=message) as err:
        load_map(path)
    assert "plan.json" in str(err.value)


def test_houseexpo_not_json(tmp_path):
    (tmp_path / "plan.json").write_text("{'verts': __import__('os')}")
    with pytest.raises(MapError, match="cannot parse HouseExpo json .*plan.json"):
        load_map(tmp_path / "plan.json")


# ----------------------------------------------------------------------------------------- folder_maps
def test_folder_maps_lists_the_sets(tmp_path, dungeon_png):
    from tbde.evaluation.sweep import Sweep, SweepError, folder_maps  # here: it imports torch (the methods)

    write_plan(tmp_path, "house.json", two_rooms(0.9, 1.2))
    auto = folder_maps(tmp_path)
    assert auto.ids == ("house.json", "img_1.png") and auto.map_format == "auto"
    dungeon = folder_maps(f"dungeon:{tmp_path}")
    assert dungeon.ids == ("img_1.png",) and dungeon.folder == str(tmp_path)
    assert dungeon.load("img_1.png").start_cells is not None
    assert folder_maps(tmp_path, map_format="houseexpo").ids == ("house.json",)
    with pytest.raises(SweepError, match="map_format must be one of"):
        folder_maps(tmp_path, map_format="bogus")
    sweep = dict(methods=("nearest_frontier",), team_sizes=(2,), comm_ranges_m=(5.0,), runs=1)
    identity = Sweep(maps=dungeon, world=WorldConfig(start="map"), **sweep).identity()
    assert identity["maps"]["format"] == "dungeon" and identity["world"]["start"] == "map"
    plain = Sweep(maps=auto, **sweep).identity()
    assert "format" not in plain["maps"] and "start" not in plain["world"]  # earlier sweeps still resume


def test_map_pool_reads_dungeon_pixels_and_nothing_else(tmp_path, dungeon_png, compose_cfg):
    from tbde.cli.evaluate import build_sweep
    from tbde.evaluation.sweep import Sweep, SweepError, folder_maps, map_source

    pixels = map_source(f"dungeon:{tmp_path}", 1, 0, pool=1)  # ARiADNE's pixels: 0.2 m cells
    grid = pixels.load("img_1.png")
    assert grid.shape == (40, 40) and grid.resolution == pytest.approx(0.2) and len(grid.start_cells) == 16
    assert folder_maps(f"dungeon:{tmp_path}").load("img_1.png").shape == (20, 20)  # default: 2 x 2 pooled
    sweep = dict(methods=("nearest_frontier",), team_sizes=(1,), comm_ranges_m=(5.0,), runs=1)
    assert Sweep(maps=pixels, **sweep).identity()["maps"]["pool"] == 1  # a folder at another pool: refused
    assert "pool" not in Sweep(maps=folder_maps(f"dungeon:{tmp_path}"), **sweep).identity()["maps"]
    for maps in ("random", "office", "family:maze", str(tmp_path), f"houseexpo:{tmp_path}"):
        with pytest.raises(SweepError, match="map_pool=1 is for DungeonMaps images"):
            map_source(maps, 1, 0, pool=1)
    cfg = compose_cfg("eval", f"maps=dungeon:{tmp_path}", "map_pool=1", "methods=[nearest_frontier]",
                      "team_sizes=[1]")
    assert build_sweep(cfg).maps.load("img_1.png").shape == (40, 40)
    for bad in ("0", "65"):
        with pytest.raises(ConfigError, match="map_pool must be null or an integer in 1..64"):
            compose_cfg("eval", f"maps=dungeon:{tmp_path}", f"map_pool={bad}")
    with pytest.raises(Exception, match="map_pool"):  # the schema's type check (OmegaConf) names it too
        compose_cfg("eval", f"maps=dungeon:{tmp_path}", "map_pool=true")
    sim = compose_cfg("sim", f"maps=dungeon:{tmp_path}", "map_pool=1")
    assert sim.map_pool == 1
