"""Episode videos: BGR frames in, an animated GIF (Pillow) or an MP4 (imageio-ffmpeg) out.

Generic on purpose: `write_video` takes any equal-sized BGR uint8 frames (the grid world's
`render.render_frame`, a physics renderer's images). `FrameRecorder` keeps the frames of a run whose
updates come at irregular simulated times (the event-driven world jumps from decision to decision)
and gives them back on a uniform time axis of at most ``max_frames`` frames.

GIF needs only Pillow; MP4 needs the optional ``imageio-ffmpeg`` (``pip install "tbde[video]"``).
"""

from __future__ import annotations

import importlib.util
import math
import pathlib
from collections.abc import Sequence

import numpy as np

from tbde.config import ConfigError, need

VIDEO_SUFFIXES = (".gif", ".mp4")


def check_video_path(path, field: str = "video") -> pathlib.Path:
    """`path` as a Path if it can be written: a .gif, or a .mp4 with imageio-ffmpeg installed.

    Raises ConfigError (a ValueError) naming `field` otherwise; cheap, so callers check before a run.
    """
    p = pathlib.Path(str(path))
    need(p.suffix.lower() in VIDEO_SUFFIXES, field, f"a path ending in {' or '.join(VIDEO_SUFFIXES)}",
         str(path))
    if p.suffix.lower() == ".mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        raise ConfigError(f"{field}={str(path)!r}: MP4 output needs imageio-ffmpeg, which is not installed: "
                          f'pip install "tbde[video]", or give {field} a .gif path')
    return p


def _check_frames(frames: Sequence[np.ndarray]) -> tuple[int, ...]:
    if len(frames) == 0:
        raise ValueError("write_video: no frames")
    shape = None
    for k, f in enumerate(frames):
        f = np.asarray(f)
        if f.dtype != np.uint8 or f.ndim != 3 or f.shape[2] != 3:
            raise ValueError(f"write_video: frame {k} must be BGR uint8 (H, W, 3), got {f.dtype} {f.shape}")
        if shape is None:
            shape = f.shape
        elif f.shape != shape:
            raise ValueError(f"write_video: every frame must have the shape of frame 0 {shape}, "
                             f"frame {k} has {f.shape}")
    return shape


def _runs(frames: Sequence[np.ndarray]) -> list[tuple[np.ndarray, int]]:
    """Consecutive equal frames collapsed: [(frame, repeats), ...]."""
    out: list[tuple[np.ndarray, int]] = []
    for f in frames:
        if out and (f is out[-1][0] or np.array_equal(f, out[-1][0])):
            out[-1] = (out[-1][0], out[-1][1] + 1)
        else:
            out.append((f, 1))
    return out


def _write_gif(frames: Sequence[np.ndarray], path: pathlib.Path, fps: int) -> None:
    import imageio.v3 as iio

    runs = _runs(frames)
    # GIF delays are in centiseconds: round the run boundaries, not each run, so the total stays right.
    ends = np.cumsum([n for _, n in runs])
    cs = np.round(ends * 100.0 / fps).astype(int)
    durations = [int(max(2, d)) * 10 for d in np.diff(cs, prepend=0)]  # ms; viewers slow < 20 ms
    rgb = [np.ascontiguousarray(f[..., ::-1]) for f, _ in runs]
    iio.imwrite(path, rgb, plugin="pillow", extension=".gif", duration=durations, loop=0, optimize=True)


def _write_mp4(frames: Sequence[np.ndarray], path: pathlib.Path, fps: int) -> None:
    import imageio.v2 as iio2

    h, w = frames[0].shape[:2]
    ph, pw = h + h % 2, w + w % 2  # yuv420p wants even sides: pad with the last row / column
    with iio2.get_writer(path, format="FFMPEG", mode="I", fps=fps, codec="libx264", quality=7,
                         pixelformat="yuv420p", macro_block_size=1) as writer:
        for f in frames:
            rgb = f[..., ::-1]
            if (ph, pw) != (h, w):
                rgb = np.pad(rgb, ((0, ph - h), (0, pw - w), (0, 0)), mode="edge")
            writer.append_data(np.ascontiguousarray(rgb))


def write_video(frames: Sequence[np.ndarray], path, fps: int, field: str = "video") -> pathlib.Path:
    """Write BGR uint8 (H, W, 3) frames, all of one shape, as a video at `fps` frames per second.

    The suffix of `path` picks the format: .gif (Pillow: runs of equal frames become one longer
    frame, so a held picture costs nothing; loops forever) or .mp4 (H.264, needs imageio-ffmpeg).
    `field` names the setting the path came from in error messages. Returns the path written.
    """
    path = check_video_path(path, field)
    if isinstance(fps, bool) or not isinstance(fps, int | np.integer) or fps < 1:
        raise ValueError(f"write_video: fps must be an int >= 1, got {fps!r}")
    _check_frames(frames)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".gif":
        _write_gif(frames, path, int(fps))
    else:
        _write_mp4(frames, path, int(fps))
    return path


class FrameRecorder:
    """Frames added at irregular, non-decreasing simulated times, kept on a uniform time axis.

    Video frame k shows the latest frame added at or before ``k * interval_s`` (the first frame for
    times before it), and the last frame added closes the video. When that would take more than
    `max_frames` frames the interval doubles (every other kept frame is dropped), so any run gives at
    most `max_frames` frames, at ``interval_s * 2**m`` simulated seconds each. Only references are
    kept: memory grows with the distinct frames, at most `max_frames` of them.
    """

    def __init__(self, interval_s: float, max_frames: int = 200):
        if not (isinstance(interval_s, int | float) and math.isfinite(interval_s) and interval_s > 0):
            raise ValueError(f"FrameRecorder: interval_s must be > 0, got {interval_s!r}")
        if isinstance(max_frames, bool) or not isinstance(max_frames, int) or max_frames < 2:
            raise ValueError(f"FrameRecorder: max_frames must be an int >= 2, got {max_frames!r}")
        self.interval_s = float(interval_s)
        self.max_frames = max_frames
        self._slots: list[np.ndarray] = []  # slot k: the frame shown at k * interval_s
        self._last: tuple[float, np.ndarray] | None = None
        self.added = 0

    def add(self, time_s: float, frame: np.ndarray) -> None:
        """Record `frame`, the picture at simulated `time_s` (not before the previous one's)."""
        if self._last is not None and time_s < self._last[0]:
            raise ValueError(f"FrameRecorder.add: time_s {time_s} is before the previous {self._last[0]}")
        shown = frame if self._last is None else self._last[1]
        while len(self._slots) * self.interval_s < time_s - 1e-9:
            self._slots.append(shown)
            if len(self._slots) >= self.max_frames:  # one place left for the closing frame
                self._slots = self._slots[::2]
                self.interval_s *= 2
        self._last = (float(time_s), frame)
        self.added += 1

    def frames(self) -> list[np.ndarray]:
        """The video's frames so far (the last frame added at the end); empty before any `add`."""
        if self._last is None:
            return []
        return [*self._slots, self._last[1]]
