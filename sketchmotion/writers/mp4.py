"""MP4 video: H.264 (libx264), yuv420p, exact frame rate, through the ffmpeg that imageio-ffmpeg ships.

yuv420p halves the chroma resolution, so both dimensions must be even: an odd width or height gets
one extra row or column of background at the bottom or right (never a rescale). The frame rate is
passed to ffmpeg as an exact fraction. One cycle of the playback order is written (a video player
loops it if asked); ``-movflags +faststart`` lets browsers start playing before the download ends.
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np

from ..animation import Animation
from ..errors import MissingDependencyError, WriterError
from ..io import atomic_path
from .frames import FrameCache
from .options import ExportOptions, playback_order

CRF = 18
"""x264 constant rate factor: 18 is visually lossless for line drawings and keeps files small."""


def pad_to_even(frames: np.ndarray, background: tuple[int, int, int]) -> np.ndarray:
    """``(N, H, W, 3)`` uint8 -> ``(N, H + H % 2, W + W % 2, 3)``, new pixels in ``background``."""
    num, height, width, _ = frames.shape
    if height % 2 == 0 and width % 2 == 0:
        return frames
    out = np.empty((num, height + height % 2, width + width % 2, 3), dtype=np.uint8)
    out[...] = np.asarray(background, dtype=np.uint8)
    out[:, :height, :width] = frames
    return out


def _encode(frames: np.ndarray, fps: Fraction, path: Path) -> None:
    try:
        import imageio_ffmpeg
    except ImportError:  # pragma: no cover - imageio-ffmpeg is a dependency
        raise MissingDependencyError("MP4 export needs imageio-ffmpeg: pip install imageio-ffmpeg") from None
    height, width = frames.shape[1:3]
    writer = imageio_ffmpeg.write_frames(
        str(path),
        (width, height),
        pix_fmt_in="rgb24",
        pix_fmt_out="yuv420p",
        fps=fps,
        codec="libx264",
        quality=None,
        macro_block_size=1,  # the frames are already even; never let imageio rescale them
        ffmpeg_log_level="error",
        output_params=["-crf", str(CRF), "-preset", "medium", "-movflags", "+faststart"],
    )
    writer.send(None)
    try:
        for frame in frames:
            writer.send(np.ascontiguousarray(frame))
    finally:
        writer.close()


def write(animation: Animation, path: Path, options: ExportOptions, frames: FrameCache) -> Path:
    """Write the MP4 (frames in playback order) to ``path`` atomically."""
    order = playback_order(animation.num_frames, options.playback)
    rgb = pad_to_even(frames.get(order), options.background_rgb)
    fps = Fraction(animation.fps).limit_denominator(1_000_000)
    with atomic_path(path, suffix=".mp4") as tmp:
        try:
            _encode(rgb, fps, tmp)
        except (OSError, RuntimeError) as exc:
            raise WriterError(f"ffmpeg failed writing {path}: {exc}") from None
    return path


def write_video_frames(path: str | Path, frames: np.ndarray, fps: float = 8.0) -> Path:
    """Write raw frames ``(N, H, W, 3)`` uint8 RGB as an H.264 MP4 at ``fps``, atomically (odd sizes padded white)."""
    path = Path(path)
    rgb = pad_to_even(np.ascontiguousarray(frames, dtype=np.uint8), (255, 255, 255))
    with atomic_path(path, suffix=".mp4") as tmp:
        try:
            _encode(rgb, Fraction(fps).limit_denominator(1_000_000), tmp)
        except (OSError, RuntimeError) as exc:
            raise WriterError(f"ffmpeg failed writing {path}: {exc}") from None
    return path
