"""Reading a GIF or video file: its frames as RGB over white, within a pixel budget.

One decoder for everything that reads a video (an ``eval`` result, a ``--target``): a GIF is read
by Pillow as RGBA, any other suffix by ffmpeg (``imageio_ffmpeg``) as RGB; transparency is
composited over white (rounded to the nearest level). The callers resize the frames to what they need.

The file is untrusted: its frame size -- a GIF's logical screen, a video stream's size -- comes
from the container's header and is checked against :data:`~sketchmotion.limits.MAX_VIDEO_FRAME_PIXELS`
before a frame is decoded, and frames are decoded one at a time, at most
:data:`~sketchmotion.limits.MAX_VIDEO_FRAMES` of them and :data:`~sketchmotion.limits.MAX_VIDEO_PIXELS`
pixels in all (:func:`check_video_budget`), into one array. A 407-byte GIF declaring a
9000 x 9000 screen is refused after reading its 13-byte header. Only regular files are read, and
ffmpeg is handed the absolute path with the demuxer of the file's suffix and the ``file``
protocol alone (no playlist or network input behind a video's name).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from .bounded_io import check_regular_file, open_regular_file
from .errors import InputError
from .limits import MAX_VIDEO_FILE_BYTES, MAX_VIDEO_FRAME_PIXELS, MAX_VIDEO_FRAMES, MAX_VIDEO_PIXELS

VIDEO_SUFFIXES = (".gif", ".mp4", ".webm", ".mov", ".mkv", ".avi")
"""Files read as videos (frames only: no control points)."""

_OVER_MAX_PIXELS = re.compile(r"Picture size (\d+)x(\d+) exceeds specified max pixel count")
"""ffmpeg's log line when ``-max_pixels`` refused a stream's frames."""
_DEMUXERS = {".mp4": "mp4", ".mov": "mov", ".webm": "matroska", ".mkv": "matroska", ".avi": "avi"}
"""The ffmpeg input format of each video suffix (no probing of the content for another format)."""


@dataclass(frozen=True)
class VideoInfo:
    """What a video file's header declares: ``frames`` (counted without keeping any), ``width`` and ``height`` px."""

    frames: int
    width: int
    height: int


def is_video(path: str | os.PathLike) -> bool:
    """Whether ``path`` has one of the :data:`VIDEO_SUFFIXES`."""
    return Path(path).suffix.lower() in VIDEO_SUFFIXES


def check_video_budget(frames: int, width: int, height: int, where: str, error: type[InputError] = InputError,
                       *, counted: bool = False) -> None:
    """Refuse (``error`` naming ``where`` and the limit) a clip of ``frames`` of ``width`` x ``height`` px
    beyond :data:`~sketchmotion.limits.MAX_VIDEO_FRAME_PIXELS`, :data:`~sketchmotion.limits.MAX_VIDEO_FRAMES`
    or :data:`~sketchmotion.limits.MAX_VIDEO_PIXELS`. ``counted``: ``frames`` are those decoded so
    far (the file has at least that many)."""
    if width < 1 or height < 1:
        raise error(f"{where} has frames of {width} x {height} px")
    if width * height > MAX_VIDEO_FRAME_PIXELS:
        raise error(f"{where} has frames of {width} x {height} px (the limit is {MAX_VIDEO_FRAME_PIXELS:,} pixels a frame)")
    at_least = "at least " if counted else ""
    if frames > MAX_VIDEO_FRAMES:
        raise error(f"{where} has {at_least}{frames} frames (the limit is {MAX_VIDEO_FRAMES})")
    if frames * width * height > MAX_VIDEO_PIXELS:
        raise error(f"{where} has {at_least}{frames} frames of {width} x {height} px (the limit is {MAX_VIDEO_PIXELS:,} pixels in all)")


def video_info(path: str | os.PathLike, what: str = "video") -> VideoInfo:
    """Frame count and size of a GIF or video (:class:`VideoInfo`), within the budget; decodes no pixel
    of a GIF (Pillow skips its image data), streams a video's frames through ffmpeg without keeping them
    (an MP4's declared length is unreliable) and stops at the frame cap."""
    path = Path(path)
    if path.suffix.lower() == ".gif":
        with _open_gif(path, what) as image:
            return VideoInfo(_gif_frames(image, path, what), *image.size)
    frames = _ffmpeg_frames(path, what)
    try:
        width, height = next(frames)
        count = 0
        for _ in frames:
            count += 1
            check_video_budget(count, width, height, f"{what} {path}", counted=True)
    finally:
        frames.close()
    if count == 0:
        raise InputError(f"{path} has no frames")
    return VideoInfo(count, width, height)


def read_video_frames(path: str | os.PathLike, what: str = "video") -> np.ndarray:
    """Frames of a GIF or video file as ``(N, H, W, 3)`` uint8 RGB, transparency composited over white.

    ``what`` names the file in the error (``"target video"``, ...). Raises :class:`InputError` when
    the file cannot be decoded, has no frames, or is over the budget (:func:`check_video_budget`).
    """
    path = Path(path)
    where = f"{what} {path}"
    if path.suffix.lower() == ".gif":
        with _open_gif(path, what) as image:
            count = _gif_frames(image, path, what)
            width, height = image.size
            out = np.empty((count, height, width, 3), dtype=np.uint8)
            try:
                for frame_idx in range(count):
                    image.seek(frame_idx)
                    out[frame_idx] = _over_white(np.asarray(image.convert("RGBA")))
            except Exception as exc:  # Pillow raises format-specific errors for damaged data
                raise InputError(f"cannot read {where}: {type(exc).__name__}: {_first_line(exc)}") from None
        return out
    frames = _ffmpeg_frames(path, what)
    try:
        width, height = next(frames)
        capacity = min(MAX_VIDEO_FRAMES + 1, MAX_VIDEO_PIXELS // (width * height) + 1)
        out = np.empty((capacity, height, width, 3), dtype=np.uint8)  # pages are committed only as frames arrive
        count = 0
        for data in frames:
            count += 1
            check_video_budget(count, width, height, where, counted=True)
            out[count - 1] = np.frombuffer(data, dtype=np.uint8).reshape(height, width, 3)
    finally:
        frames.close()
    if count == 0:
        raise InputError(f"{path} has no frames")
    return out[:count]


# ------------------------------------------------------------------------------------------ GIF
def _open_gif(path: Path, what: str):
    from PIL import Image

    handle = open_regular_file(path, what, MAX_VIDEO_FILE_BYTES)
    try:
        image = Image.open(handle, formats=["GIF"])  # reads the header only
    except Exception as exc:  # UnidentifiedImageError, a damaged header, ...
        handle.close()
        raise InputError(f"cannot read {what} {path}: {type(exc).__name__}: {_first_line(exc)}") from None
    width, height = image.size
    try:
        check_video_budget(1, width, height, f"{what} {path}")
    except InputError:
        image.close()
        handle.close()
        raise
    return _Closing(image, handle)


class _Closing:
    """The Pillow image of a GIF, closing it and its file on leaving."""

    def __init__(self, image, handle) -> None:
        self.image, self.handle = image, handle

    def __enter__(self):
        return self.image

    def __exit__(self, *exc) -> None:
        self.image.close()
        self.handle.close()


def _gif_frames(image, path: Path, what: str) -> int:
    try:
        count = int(getattr(image, "n_frames", 1))  # seeks without decoding any frame's pixels
    except Exception as exc:
        raise InputError(f"cannot read {what} {path}: {type(exc).__name__}: {_first_line(exc)}") from None
    check_video_budget(count, *image.size, f"{what} {path}")
    return count


def _over_white(rgba: np.ndarray) -> np.ndarray:
    """``(H, W, 4)`` uint8 RGBA -> ``(H, W, 3)`` uint8 RGB over white (rounded to the nearest level)."""
    rgb, alpha = rgba[..., :3].astype(np.float32), rgba[..., 3:].astype(np.float32) / 255.0
    return (rgb * alpha + 255.0 * (1.0 - alpha) + 0.5).astype(np.uint8)


# ------------------------------------------------------------------------------------------ ffmpeg
def _ffmpeg_frames(path: Path, what: str) -> Iterator:
    """Yield ``(width, height)`` from the stream's header (checked), then each frame as ``H*W*3`` RGB bytes."""
    check_regular_file(path, what, MAX_VIDEO_FILE_BYTES)
    suffix = path.suffix.lower()
    if suffix not in _DEMUXERS:
        raise InputError(f"unsupported {what} {path.name}: use one of {', '.join(VIDEO_SUFFIXES)}")
    try:
        import imageio_ffmpeg
    except ImportError as exc:  # a dependency of sketchmotion: only a broken install lacks it
        raise InputError(f"cannot read {what} {path}: imageio-ffmpeg is not installed (reinstall sketchmotion)") from exc
    # the decoder itself refuses frames over the budget before allocating them (ffmpeg needs ~256 MB to
    # open a 4096 x 4096 H.264 stream otherwise); only local files, read by the suffix's demuxer
    params = ["-max_pixels", str(MAX_VIDEO_FRAME_PIXELS), "-protocol_whitelist", "file", "-f", _DEMUXERS[suffix]]
    reader = imageio_ffmpeg.read_frames(str(path.resolve()), pix_fmt="rgb24", input_params=params)
    try:
        meta = next(reader)
        width, height = (int(side) for side in meta["size"])
    except Exception as exc:  # ffmpeg could not open it: IOError with its log, a header without a video stream
        reader.close()
        oversized = _OVER_MAX_PIXELS.search(str(exc))
        if oversized:
            check_video_budget(1, int(oversized[1]), int(oversized[2]), f"{what} {path}")
        raise InputError(f"cannot read {what} {path}: {type(exc).__name__}: {_first_line(exc)}") from None
    try:
        check_video_budget(1, width, height, f"{what} {path}")
    except InputError:
        reader.close()
        raise
    return _frames_after(reader, (width, height), path, what)


def _frames_after(reader: Iterator, size: tuple[int, int], path: Path, what: str) -> Iterator:
    yield size
    try:
        for data in reader:
            yield data
    except InputError:
        raise
    except Exception as exc:  # a frame ffmpeg could not decode
        raise InputError(f"cannot read {what} {path}: {type(exc).__name__}: {_first_line(exc)}") from None
    finally:
        reader.close()


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0][:300] if text else ""
