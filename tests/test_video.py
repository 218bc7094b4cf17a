"""Episode videos: the writer (GIF, MP4, its errors), the frame recorder's time axis, the frames of a
grid-world episode (map, trails, goals, contact) and ``tbde-explore video=``."""

from __future__ import annotations

import importlib.util
import json
import math

import imageio.v3 as iio
import numpy as np
import pytest

from tbde.evaluation.config import ExploreConfig
from tbde.evaluation.render import (
    CAPTION_H,
    CONTACT_COLOUR,
    ROBOT_COLOURS,
    _px,
    current_goals,
    frame_scale,
    in_contact,
    render_frame,
)
from tbde.evaluation.video import FrameRecorder, _runs, write_video
from tbde.methods import NearestFrontier
from tbde.methods.episode import run_episode
from tbde.world import ConfigError, ExplorationWorld, WorldConfig, random_map

HAS_FFMPEG = importlib.util.find_spec("imageio_ffmpeg") is not None
SIZE = 64


def _frames(n=4, shape=(20, 30)):
    rng = np.random.default_rng(0)
    return [rng.integers(0, 4, (*shape, 3), dtype=np.uint8) * 60 for _ in range(n)]


# one xdist worker runs this module (its module fixture is built once); make test-fast skips it
pytestmark = [pytest.mark.xdist_group("video"), pytest.mark.slow]  # renders frames and encodes GIFs


@pytest.fixture(scope="module")
def grid():
    return random_map(3, size=SIZE)


def _world(grid, **cfg):
    config = WorldConfig(**{"sensor_range_m": 1.5, "min_frontier_size": 3, **cfg})
    return ExplorationWorld(grid, config, seed=1)


@pytest.fixture(scope="module")
def recorded(grid):
    """A recorded episode on a 64 x 64 map: (world, recorder, [(frame, goals drawn)], metrics)."""
    world = _world(grid)
    recorder = FrameRecorder(0.1, max_frames=60)
    shots = []

    def record(w, goals):
        frame = render_frame(w, goals)
        shots.append((frame, current_goals(w, goals)))
        recorder.add(w.time_s, frame)

    metrics = run_episode(world, NearestFrontier(), on_step=record)
    return world, recorder, shots, metrics


# ------------------------------------------------------------------------------------- writer
def test_gif_round_trip_is_exact_and_merges_held_frames(tmp_path):
    a, b, c = _frames(3)
    path = write_video([a, a, b, c, c, c], tmp_path / "sub" / "x.gif", fps=10)
    back = iio.imread(path, index=None)
    assert back.shape == (3, 20, 30, 3)
    for got, want in zip(back, [a, b, c], strict=True):
        assert np.array_equal(got, want[..., ::-1])  # BGR in, RGB in the file
    durations = [iio.immeta(path, index=i)["duration"] for i in range(3)]
    assert durations == [200, 100, 300]


def test_writer_errors_name_the_field(tmp_path):
    frames = _frames(2)
    with pytest.raises(ValueError, match=r"video must be a path ending in \.gif or \.mp4"):
        write_video(frames, tmp_path / "x.avi", fps=10)
    with pytest.raises(ValueError, match="sim.video"):
        write_video(frames, tmp_path / "x.webm", fps=10, field="sim.video")
    with pytest.raises(ValueError, match="shape of frame 0"):
        write_video([frames[0], frames[1][:10]], tmp_path / "x.gif", fps=10)
    with pytest.raises(ValueError, match="BGR uint8"):
        write_video([frames[0].astype(np.float32)], tmp_path / "x.gif", fps=10)
    with pytest.raises(ValueError, match="no frames"):
        write_video([], tmp_path / "x.gif", fps=10)
    with pytest.raises(ValueError, match="fps"):
        write_video(frames, tmp_path / "x.gif", fps=0)
    assert not list(tmp_path.iterdir())


@pytest.mark.skipif(HAS_FFMPEG, reason="imageio-ffmpeg is installed")
def test_mp4_without_imageio_ffmpeg_says_how_to_get_it(tmp_path):
    with pytest.raises(ValueError, match=r'video=.*pip install "tbde\[video\]", or give video a \.gif'):
        write_video(_frames(2), tmp_path / "x.mp4", fps=10)
    with pytest.raises(ConfigError, match="video"):
        ExploreConfig(video=str(tmp_path / "x.mp4"))


@pytest.mark.skipif(not HAS_FFMPEG, reason="MP4 needs imageio-ffmpeg (tbde[video])")
def test_mp4_of_odd_sized_frames(tmp_path):
    path = write_video(_frames(5, shape=(21, 33)), tmp_path / "x.mp4", fps=5)
    back = iio.imread(path, index=None, plugin="FFMPEG")
    assert back.shape == (5, 22, 34, 3)


def test_explore_config_checks_the_video_fields():
    assert ExploreConfig().video is None and ExploreConfig().video_fps == 10
    assert ExploreConfig(video="runs/e.GIF").video == "runs/e.GIF"
    with pytest.raises(ConfigError, match="video must be"):
        ExploreConfig(video="runs/e.png")
    for bad in (0, 51, 2.5, True):
        with pytest.raises(ConfigError, match="video_fps must be"):
            ExploreConfig(video_fps=bad)


# ----------------------------------------------------------------------------------- recorder
def test_recorder_shows_the_latest_frame_at_or_before_each_tick():
    rec = FrameRecorder(1.0, max_frames=100)
    a, b, c, d = (np.full((2, 2, 3), v, np.uint8) for v in (1, 2, 3, 4))
    for t, f in ((0.0, a), (0.5, b), (2.0, c), (2.0, d)):  # equal times: the later replaces
        rec.add(t, f)
    # t = 0, 1 (b: latest at or before 1), 2 (d) ... then d closes the video
    assert [int(f[0, 0, 0]) for f in rec.frames()] == [1, 2, 4]
    rec.add(4.5, a)
    assert [int(f[0, 0, 0]) for f in rec.frames()] == [1, 2, 4, 4, 4, 1]
    with pytest.raises(ValueError, match="before"):
        rec.add(1.0, a)
    assert FrameRecorder(1.0).frames() == []


def test_recorder_thins_to_max_frames_at_a_doubled_interval():
    rec = FrameRecorder(0.1, max_frames=50)
    frames = [np.full((1, 1, 3), k % 256, np.uint8) for k in range(1000)]
    times = np.cumsum(np.random.default_rng(0).uniform(0.0, 0.3, 1000))
    for t, f in zip(times, frames, strict=True):
        rec.add(float(t), f)
    out = rec.frames()
    assert len(out) <= 50 and out[-1] is frames[-1]
    ratio = rec.interval_s / 0.1
    assert ratio == 2 ** round(math.log2(ratio)) and len(out) > 25
    for k, f in enumerate(out[:-1]):  # slot k: the latest frame at or before k * interval
        latest = max(int(np.searchsorted(times, k * rec.interval_s + 1e-9, side="right")) - 1, 0)
        assert f is frames[latest]


# ------------------------------------------------------------------------------------ episode
@pytest.mark.slow
def test_recording_leaves_the_episode_unchanged(grid, recorded):
    world, _, shots, metrics = recorded
    plain = run_episode(_world(grid), NearestFrontier())
    assert metrics.summary() == plain.summary()
    assert np.array_equal(metrics.progress_coverage, plain.progress_coverage)
    assert 2 < len(shots) <= metrics.decisions + 1  # a frame per decision (of one or more robots), the end


@pytest.mark.slow
def test_episode_gif_shows_the_exploration(tmp_path, recorded):
    world, recorder, shots, metrics = recorded
    scale = frame_scale((SIZE, SIZE))
    shape = (SIZE * scale + CAPTION_H, SIZE * scale, 3)
    frames = recorder.frames()
    assert len(frames) <= 60 and all(f.shape == shape for f in frames)
    path = write_video(frames, tmp_path / "episode.gif", fps=10)
    back = iio.imread(path, index=None)
    runs = _runs(frames)
    assert len(back) == len(runs) > 1 and back.shape[1:] == shape
    for got, (want, _) in zip(back, runs, strict=True):
        assert np.array_equal(got, want[..., ::-1])
    # The map got explored: more white (known free) at the end.
    white = [(f[: SIZE * scale] == 255).all(axis=2).sum() for f in (back[0], back[-1])]
    assert white[1] > white[0]
    assert not np.array_equal(back[0], back[-1])


def test_frames_draw_goals_trails_and_contact(grid, recorded):
    world, _, shots, _ = recorded
    scale = frame_scale((SIZE, SIZE))
    drawn = 0
    for frame, goals in shots:
        for i in range(world.n):
            if goals[i, 0] >= 0:
                x, y = _px(goals[i], scale)
                drawn += tuple(int(v) for v in frame[y, x]) == ROBOT_COLOURS[i]
    assert drawn > 0  # some robot's goal cross sits on its goal in its colour
    last = shots[-1][0][: SIZE * scale]
    for i in range(world.n):  # each trail (and dot) in its colour
        assert (last == ROBOT_COLOURS[i]).all(axis=2).sum() > 10 * scale
    # Contact: always with unlimited range, never with 0 m; the line is drawn only then.
    for comm, pairs in ((math.inf, [(0, 1)]), (0.0, [])):
        w = _world(grid, comm_range_m=comm, start_spread_m=None)
        w.reset()
        w.step(NearestFrontier().goals(w))
        assert in_contact(w) == pairs
        assert (render_frame(w) == CONTACT_COLOUR).all(axis=2).any() == bool(pairs)


def test_explore_writes_the_video(tmp_path, compose_cfg):
    from tbde.cli.explore import VIDEO_MAX_FRAMES, explore

    video = tmp_path / "v" / "episode.gif"
    small = ("map_size=64", "env.sensor_range_m=3")
    summary = explore(compose_cfg("explore", f"out={tmp_path / 'out'}", *small, f"video={video}",
                                  "video_fps=5"))
    assert summary["video"] == str(video) and video.is_file()
    assert json.loads((tmp_path / "out" / "metrics.json").read_text())["video"] == str(video)
    back = iio.imread(video, index=None)
    assert 1 < len(back) <= VIDEO_MAX_FRAMES and back.shape[1:] == (448 + CAPTION_H, 448, 3)
    plain = explore(compose_cfg("explore", f"out={tmp_path / 'plain'}", *small))
    assert "video" not in plain
    assert {k: v for k, v in summary.items() if k not in ("video", "wall_s")} == \
        {k: v for k, v in plain.items() if k != "wall_s"}
