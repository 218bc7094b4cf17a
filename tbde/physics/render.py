"""Pictures of a physics episode: a video frame of the team's map with robots, goals and contacts, and the
Figure 10-like path plot (paths, green starts, blue goals)."""

from __future__ import annotations

import math

import cv2
import numpy as np

from tbde.physics.harness import PhysicsEpisode
from tbde.world.palette import ROBOT_COLOURS


def _px(episode: PhysicsEpisode, xy, scale: int) -> tuple[int, int]:
    """OpenCV (x, y) pixel of a point in metres (image row 0 = the map's top)."""
    return (int(round(xy[0] / episode.res * scale)), int(round((episode.h - xy[1] / episode.res) * scale)))


def team_map_image(episode: PhysicsEpisode, scale: int) -> np.ndarray:
    """BGR: what the team knows (free white, walls black, unknown grey); walls never seen dark grey."""
    cfg = episode.config.physics.mapping
    team = episode.team_map()
    img = np.full(team.shape, 170, dtype=np.uint8)
    img[episode.grid.occupied] = 110
    img[team <= cfg.l_free] = 255
    img[team >= cfg.l_occupied] = 0
    img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)


def render_frame(episode: PhysicsEpisode, scale: int = 2) -> np.ndarray:
    """One video frame: trails, robots (disk + heading), goals (cross), networks (magenta), a caption."""
    img = team_map_image(episode, scale)
    poses = episode.true_poses()
    radius = max(2, int(round(episode.config.physics.robot.radius_m / episode.res * scale)))
    for members in episode.networks:
        for a, b in zip(members[:-1], members[1:], strict=True):
            cv2.line(img, _px(episode, poses[a], scale), _px(episode, poses[b], scale), (200, 0, 200), 1)
    for i in range(episode.n):
        colour = ROBOT_COLOURS[i % len(ROBOT_COLOURS)]
        trail = np.array([_px(episode, p, scale) for p in episode.trails[i][::5]], dtype=np.int32)
        if len(trail) > 1:
            cv2.polylines(img, [trail.reshape(-1, 1, 2)], False, colour, 1)
        centre = _px(episode, poses[i], scale)
        cv2.circle(img, centre, radius, colour, -1)
        tip = (
            centre[0] + int(round(2 * radius * math.cos(poses[i, 2]))),
            centre[1] - int(round(2 * radius * math.sin(poses[i, 2]))),
        )
        cv2.line(img, centre, tip, (0, 0, 0), 1)
        if np.isfinite(episode.goal[i]).all():
            g = _px(episode, episode.goal[i], scale)
            cv2.drawMarker(img, g, colour, cv2.MARKER_CROSS, 4 * radius, 2)
    caption = np.full((22, img.shape[1], 3), 255, dtype=np.uint8)
    text = (
        f"t {episode.t:5.1f} s   coverage {100 * episode.coverage():5.1f} %   collisions "
        f"{episode.counts['wall'] + episode.counts['robot']}"
    )
    cv2.putText(caption, text, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([img, caption], axis=0)


def path_plot(episode: PhysicsEpisode, metrics, ax) -> None:
    """Figure 10 of the paper on a matplotlib axis: the map, each robot's path, starts green, goals blue."""
    ax.imshow(
        np.where(episode.grid.occupied, 0.2, 1.0),
        cmap="gray",
        vmin=0,
        vmax=1,
        extent=(0, episode.w * episode.res, 0, episode.h * episode.res),
        origin="upper",
    )
    for i, trail in enumerate(metrics.trajectories):
        b, g, r = ROBOT_COLOURS[i % len(ROBOT_COLOURS)]
        ax.plot(trail[:, 0], trail[:, 1], color=(r / 255, g / 255, b / 255), lw=1.2, label=f"robot {i}")
        ax.plot(trail[0, 0], trail[0, 1], "o", color="limegreen", ms=7, mec="k", mew=0.5)
    goals = np.array([(x, y) for _, _, x, y in metrics.goals]) if metrics.goals else np.zeros((0, 2))
    if len(goals):
        ax.plot(goals[:, 0], goals[:, 1], ".", color="royalblue", ms=5)
    ax.set_xlim(0, episode.w * episode.res)
    ax.set_ylim(0, episode.h * episode.res)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
