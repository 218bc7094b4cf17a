"""`tbde-explore`: one exploration episode with any method (Hydra entry point, ``tbde/configs/explore.yaml``).

Prints the episode's metrics as JSON and writes, under ``out``, the final map with every
robot's path (final_map.png), the metrics (metrics.json) and the progress curve (progress.csv);
with ``video=<path>.gif`` (or ``.mp4``) also an animation of the episode (`render.render_frame`
at every decision and at the end, on a uniform time axis of at most VIDEO_MAX_FRAMES frames).
"""

from __future__ import annotations

import json
import math
import pathlib
import sys
import time

import hydra
import numpy as np
from omegaconf import DictConfig, OmegaConf

from tbde.cli.command import check_writable, interrupted, owned_folder, refuse
from tbde.cli.configs import CONFIG_DIR
from tbde.evaluation.config import ExploreConfig
from tbde.evaluation.render import render_episode, render_frame, save_png
from tbde.evaluation.video import FrameRecorder, check_video_path, write_video
from tbde.methods import make_method
from tbde.methods.config import method_params
from tbde.methods.episode import run_episode
from tbde.world import ExplorationWorld, load_map, random_map

#: the most frames of a video; a longer episode plays faster than real time (by a power of two)
VIDEO_MAX_FRAMES = 200


def explore(cfg: ExploreConfig) -> dict:
    """Run the episode and write its files; returns the metrics summary."""
    name, params = method_params(cfg.method)
    if cfg.checkpoint:
        params["checkpoint"] = cfg.checkpoint
    method = make_method(name, **params)
    grid = (load_map(cfg.map, cfg.resolution) if cfg.map
            else random_map(cfg.map_seed, size=cfg.map_size, **({} if cfg.resolution is None
                                                                 else {"resolution": cfg.resolution})))
    method.check_task(cfg.env.n_robots, grid.shape)
    world = ExplorationWorld(grid, cfg.env, seed=cfg.seed)
    video = check_video_path(cfg.video) if cfg.video else None
    recorder = FrameRecorder(1.0 / cfg.video_fps, VIDEO_MAX_FRAMES)
    render_s = 0.0

    def record(w: ExplorationWorld, goals) -> None:
        nonlocal render_s
        t = time.perf_counter()
        recorder.add(w.time_s, render_frame(w, goals))
        render_s += time.perf_counter() - t

    t0 = time.perf_counter()
    metrics = run_episode(world, method, on_step=record if video else None)
    wall = time.perf_counter() - t0 - render_s  # the episode's time, without drawing its frames
    out = pathlib.Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    save_png(render_episode(world), out / "final_map.png")
    if video:
        frames = recorder.frames()
        write_video(frames + [frames[-1]] * cfg.video_fps, video, cfg.video_fps)  # end on a 1 s hold
    c = cfg.env
    summary = {"map": grid.name, "method": name, "robots": c.n_robots,
               "comm_range_m": None if math.isinf(c.comm_range_m) else c.comm_range_m,
               "sensor_range_m": c.sensor_range_m, "pipeline": c.frontier_pipeline,
               **metrics.summary(), "wall_s": round(wall, 3)}
    if video:
        summary["video"] = str(video)
    (out / "metrics.json").write_text(json.dumps(summary, indent=2) + "\n")
    np.savetxt(out / "progress.csv", np.stack([metrics.progress_t, metrics.progress_coverage], axis=1),
               delimiter=",", header="time_s,explored_fraction", comments="", fmt="%.4f")
    return summary


@hydra.main(config_path=CONFIG_DIR, config_name="explore", version_base="1.3")
def main(cfg: DictConfig) -> None:
    try:
        typed: ExploreConfig = OmegaConf.to_object(cfg)
        out = check_writable(pathlib.Path(typed.out))
        with owned_folder(out):
            summary = explore(typed)
    except KeyboardInterrupt:
        interrupted("tbde-explore", None, "")
    except (ValueError, OSError) as err:  # ConfigError, MapError, PlacementError, CheckpointError
        refuse("tbde-explore", err)
    print(json.dumps(summary))
    extra = f" and {summary['video']}" if "video" in summary else ""
    print(f"wrote {cfg.out}/final_map.png, metrics.json, progress.csv{extra}", file=sys.stderr)


if __name__ == "__main__":
    main()
