"""Reading a GIF or video file: its frames as RGB over white.

One decoder for everything that reads a video (an ``eval`` result, a ``--target``): a GIF is read
by imageio's pillow plugin as RGBA, any other suffix by its ffmpeg plugin; transparency is
composited over white (rounded to the nearest level) and grey frames become RGB. The callers
resize the frames to what they need.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .errors import InputError

VIDEO_SUFFIXES = (".gif", ".mp4", ".webm", ".mov", ".mkv", ".avi")
"""Files read as videos (frames only: no control points)."""


def is_video(path: str | os.PathLike) -> bool:
    """Whether ``path`` has one of the :data:`VIDEO_SUFFIXES`."""
    return Path(path).suffix.lower() in VIDEO_SUFFIXES


def read_video_frames(path: str | os.PathLike, what: str = "video") -> np.ndarray:
    """Frames of a GIF or video file as ``(N, H, W, 3)`` uint8 RGB, transparency composited over white.

    ``what`` names the file in the error (``"target video"``, ...). Raises :class:`InputError` when
    the file cannot be decoded or has no frames.
    """
    import imageio.v3 as iio

    path = Path(path)
    try:
        if path.suffix.lower() == ".gif":
            frames = np.asarray(iio.imread(path, index=None, mode="RGBA"))
        else:
            frames = np.asarray(iio.imread(path, index=None, plugin="FFMPEG"))
    except Exception as exc:  # imageio raises plugin-specific errors for unreadable files
        first_line = str(exc).splitlines()[0] if str(exc) else ""
        raise InputError(f"cannot read {what} {path}: {type(exc).__name__}: {first_line}") from None
    if frames.ndim == 3:  # one frame (both plugins give every frame its channel axis)
        frames = frames[None]
    if frames.ndim != 4 or frames.shape[0] == 0:
        raise InputError(f"{path} has no frames")
    if frames.shape[-1] == 4:
        rgb, alpha = frames[..., :3].astype(np.float32), frames[..., 3:].astype(np.float32) / 255.0
        frames = (rgb * alpha + 255.0 * (1.0 - alpha) + 0.5).astype(np.uint8)
    elif frames.shape[-1] == 1:
        frames = np.repeat(frames, 3, axis=-1)
    return np.ascontiguousarray(frames[..., :3].astype(np.uint8))
