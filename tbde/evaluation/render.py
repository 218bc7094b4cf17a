"""Pictures of an exploration episode: the explored map with every robot's path (OpenCV only)."""

from __future__ import annotations

import pathlib

import cv2
import numpy as np

from tbde.world.cells import FREE, OBSTACLE
from tbde.world.world import ExplorationWorld

# BGR colours, one per robot (up to 8), chosen to stay apart on white and grey.
ROBOT_COLOURS = [(200, 80, 0), (0, 90, 230), (40, 160, 40), (160, 40, 160),
                 (0, 170, 200), (120, 90, 40), (90, 0, 190), (200, 150, 0)]


def map_image(world: ExplorationWorld, known: np.ndarray | None = None) -> np.ndarray:
    """BGR uint8 (H, W, 3): explored free white, seen obstacles black, unknown grey,
    obstacles never seen dark grey (from the ground truth, so gaps in coverage show)."""
    known = world.global_map if known is None else known
    img = np.full(known.shape, 170, dtype=np.uint8)
    img[world.grid.occupied] = 110
    img[known == FREE] = 255
    img[known == OBSTACLE] = 0
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)


def render_episode(world: ExplorationWorld, scale: int = 3) -> np.ndarray:
    """The global map at the end (or now) with each robot's trajectory, start (ring) and position (dot)."""
    img = cv2.resize(map_image(world), None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    half = scale // 2
    for i in range(world.n):
        colour = ROBOT_COLOURS[i % len(ROBOT_COLOURS)]
        traj = world.trajectory(i)[:, ::-1] * scale + half  # (x, y) for OpenCV
        cv2.polylines(img, [traj.astype(np.int32).reshape(-1, 1, 2)], False, colour, max(1, scale // 2),
                      cv2.LINE_AA)
        cv2.circle(img, tuple(int(v) for v in traj[0]), 3 * scale, colour, max(1, scale // 2), cv2.LINE_AA)
        cv2.circle(img, tuple(int(v) for v in traj[-1]), 2 * scale, colour, -1, cv2.LINE_AA)
    return img


def save_png(img: np.ndarray, path) -> pathlib.Path:
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), img):
        raise OSError(f"could not write {path}")
    return path
