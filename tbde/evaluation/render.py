"""Pictures of an exploration episode: the explored map with every robot's path (OpenCV only)."""

from __future__ import annotations

import pathlib

import cv2
import numpy as np

from tbde.world.cells import FREE, OBSTACLE
from tbde.world.palette import ROBOT_COLOURS
from tbde.world.world import ExplorationWorld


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


# ------------------------------------------------------------------------------- video frames
CONTACT_COLOUR = (255, 0, 255)  # BGR magenta: the line between two robots in contact now
CAPTION_H = 22  # px: the strip under the map with the time and coverage


def frame_scale(shape: tuple[int, int], target_px: int = 444) -> int:
    """The integer scale that brings a map of `shape` cells to about `target_px` on its long side."""
    return max(1, round(target_px / max(shape)))


def _px(rc, scale: int) -> tuple[int, int]:
    """(x, y) pixel of the centre of cell (row, col) (fractional cells allowed) at `scale`."""
    return int(round(rc[1] * scale + scale / 2 - 0.5)), int(round(rc[0] * scale + scale / 2 - 0.5))


def _dashed_line(img: np.ndarray, a, b, colour, dash: int) -> None:
    a, b = np.asarray(a, float), np.asarray(b, float)
    length = float(np.hypot(*(b - a)))
    for s in np.arange(0.0, length, 2 * dash):
        p = a + (b - a) * (s / length)
        q = a + (b - a) * (min(s + dash, length) / length)
        cv2.line(img, tuple(int(round(v)) for v in p), tuple(int(round(v)) for v in q), colour, 1)


def in_contact(world: ExplorationWorld) -> list[tuple[int, int]]:
    """Pairs (i, j), i < j, of robots that hear each other now (a teammate age of 0 either way)."""
    ages = np.stack([world.teammates(i)["age_s"] for i in range(world.n)])
    n = world.n
    return [(i, j) for i in range(n) for j in range(i + 1, n) if ages[i, j] == 0 or ages[j, i] == 0]


def current_goals(world: ExplorationWorld, chosen=None) -> np.ndarray:
    """int64 (n, 2): each robot's goal (row, col), -1 for none, with `chosen` (goals for the asking
    robots as ``world.step`` takes them: {robot: cell index or (row, col)} or a sequence aligned with
    ``world.asking``) in place of the cleared goals of the robots that are asking."""
    goals = world.goals().copy()
    if chosen is None:
        return goals
    items = chosen.items() if isinstance(chosen, dict) else zip(world.asking, chosen, strict=False)
    for robot, cell in items:
        goals[int(robot)] = divmod(int(cell), world.w) if np.ndim(cell) == 0 else [int(v) for v in cell]
    return goals


def render_frame(world: ExplorationWorld, goals=None, scale: int | None = None) -> np.ndarray:
    """One video frame of a running episode, BGR uint8 (H * scale + CAPTION_H, W * scale, 3).

    The explored global map (`map_image`), each robot's trail so far, its position (dot), its
    current goal (a cross in its colour, with a dashed line from the robot), a magenta line between
    every two robots in contact now, and a caption with the time, coverage and the robots' colours.
    `goals`: the goals just chosen for the asking robots (see `current_goals`), None for none.
    Drawn without anti-aliasing, so a frame holds a few exact colours (small, faithful GIFs).
    `scale` (px per cell): None for `frame_scale` (a 222 x 222 map gives 444 px). Reads the world only.
    """
    scale = frame_scale(world.global_map.shape) if scale is None else int(scale)
    img = cv2.resize(map_image(world), None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    lw = max(1, scale // 2)
    pos, goals = world.positions(), current_goals(world, goals)
    colours = [ROBOT_COLOURS[i % len(ROBOT_COLOURS)] for i in range(world.n)]
    for i in range(world.n):
        traj = world.trajectory(i)
        keep = np.ones(len(traj), bool)
        keep[1:] = np.any(traj[1:] != traj[:-1], axis=1)
        pts = np.array([_px(rc, scale) for rc in traj[keep]] + [_px(pos[i], scale)], dtype=np.int32)
        cv2.polylines(img, [pts.reshape(-1, 1, 2)], False, colours[i], lw, cv2.LINE_8)
    for i in range(world.n):
        if goals[i, 0] >= 0:
            _dashed_line(img, _px(pos[i], scale), _px(goals[i], scale), colours[i], dash=max(3, 2 * scale))
    for i, j in in_contact(world):
        cv2.line(img, _px(pos[i], scale), _px(pos[j], scale), CONTACT_COLOUR, lw + 1, cv2.LINE_8)
    for i in range(world.n):
        if goals[i, 0] >= 0:
            cv2.drawMarker(img, _px(goals[i], scale), colours[i], cv2.MARKER_TILTED_CROSS,
                           max(7, 3 * scale + 1), lw + 1, cv2.LINE_8)
    for i in range(world.n):
        centre = _px(pos[i], scale)
        cv2.circle(img, centre, max(3, 2 * scale), colours[i], -1, cv2.LINE_8)
        cv2.circle(img, centre, max(3, 2 * scale), (0, 0, 0), 1, cv2.LINE_8)
    return np.vstack([img, _caption(world, img.shape[1], colours)])


def _caption(world: ExplorationWorld, width: int, colours) -> np.ndarray:
    strip = np.full((CAPTION_H, width, 3), 255, dtype=np.uint8)
    text = f"t {world.time_s:6.1f} s   coverage {100 * world.coverage():5.1f}%"
    font, size = cv2.FONT_HERSHEY_SIMPLEX, 0.45
    legend_w = 14 * world.n
    while size > 0.25 and cv2.getTextSize(text, font, size, 1)[0][0] > width - legend_w - 8:
        size -= 0.05
    cv2.putText(strip, text, (4, CAPTION_H - 7), font, size, (0, 0, 0), 1, cv2.LINE_AA)
    strip = (np.round(strip / 63.75) * 63.75).astype(np.uint8)  # 5 greys: the frame keeps < 256 colours
    for i, colour in enumerate(colours):  # the robots' colours, numbered, at the right
        x = width - legend_w + 14 * i
        if x > 0:
            cv2.putText(strip, str(i), (x, CAPTION_H - 7), font, 0.45, colour, 2, cv2.LINE_8)
    return strip
