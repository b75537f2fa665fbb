"""The animation model: a sketch plus per-frame control points, saved losslessly as one ``.npz``."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .errors import AnimationFileError
from .io import atomic_path
from .svg.sketch import Sketch

FORMAT = "sketchmotion.animation"
FORMAT_VERSION = 1


class Animation:
    """A sketch animated over ``F`` frames.

    Attributes:
        sketch: the input :class:`~sketchmotion.svg.sketch.Sketch` (rest pose, topology, styles).
        points: ``(F, P, 2)`` float32, canvas px, the control points of every frame.
        fps: frames per second of playback.
        metadata: JSON-serialisable dict (prompt, config, metrics, ...).
    """

    def __init__(self, sketch: Sketch, points: torch.Tensor | np.ndarray, fps: float = 8.0, metadata: dict[str, Any] | None = None) -> None:
        points = torch.as_tensor(points).detach().to("cpu", torch.float32)
        if points.ndim == 2:
            points = points[None]
        if points.ndim != 3 or points.shape[1:] != sketch.points.shape:
            raise ValueError(f"points must be (F, {sketch.num_points}, 2), got {tuple(points.shape)}")
        if points.shape[0] < 1:
            raise ValueError("an animation needs at least one frame")
        if not torch.isfinite(points).all():
            raise ValueError("animation points contain NaN or infinite values")
        if not (fps > 0 and np.isfinite(fps)):
            raise ValueError(f"fps must be positive, got {fps}")
        self.sketch = sketch
        self.points = points.contiguous()
        self.fps = float(fps)
        self.metadata = dict(metadata or {})

    @property
    def num_frames(self) -> int:
        """``F``."""
        return int(self.points.shape[0])

    @property
    def duration(self) -> float:
        """Seconds for one pass through the frames."""
        return self.num_frames / self.fps

    @property
    def loop(self) -> bool:
        """Whether the motion loops (a ``--loop`` run: ``metadata["loop"]``): frame ``F`` would be frame 0."""
        return self.metadata.get("loop") is True

    def resampled(self, fps: float, interpolate: str = "cubic") -> "Animation":
        """The same clip at ``fps``: this animation's frames are keyframes, the control points are
        resampled in time between them (:func:`~sketchmotion.geometry.timing.resample_keyframes`,
        ``interpolate`` ``"cubic"`` or ``"linear"``, periodic when :attr:`loop`).

        Keeps the duration (``F · fps / self.fps`` frames, rounded) and frame 0 (the keyframe itself);
        returns ``self`` when ``fps`` is this animation's rate. The metadata gains ``"keyframes"``:
        ``{"frames", "fps", "interpolate"}`` of the source.
        """
        from .geometry.timing import resample_keyframes, resample_times

        if fps == self.fps:
            return self
        times = resample_times(self.num_frames, self.fps, fps)
        points = resample_keyframes(self.points.double(), times, interpolate, periodic=self.loop).float()
        metadata = {**self.metadata, "keyframes": {"frames": self.num_frames, "fps": self.fps, "interpolate": interpolate}}
        return Animation(self.sketch, points, fps, metadata)

    def frame_sketch(self, frame_idx: int) -> Sketch:
        """The sketch posed as frame ``frame_idx``."""
        return self.sketch.with_points(self.points[frame_idx])

    @classmethod
    def static(cls, sketch: Sketch, num_frames: int, fps: float = 8.0) -> "Animation":
        """Every frame equal to the rest pose."""
        return cls(sketch, sketch.points[None].repeat(num_frames, 1, 1), fps)

    def save(self, path: str | Path) -> Path:
        """Write one ``.npz``: ``points`` (F, P, 2) float32 plus a JSON header (sketch, fps, metadata)."""
        path = Path(path)
        header = {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "fps": self.fps,
            "sketch": self.sketch.to_dict(),
            "metadata": self.metadata,
        }
        with atomic_path(path, suffix=".npz") as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, points=self.points.numpy(), header=np.array(json.dumps(header)))
        return path

    @classmethod
    def load(cls, path: str | Path) -> "Animation":
        """Read a file written by :meth:`save`; raises :class:`AnimationFileError` otherwise."""
        path = Path(path)
        if not path.is_file():
            raise AnimationFileError(f"animation file not found: {path}")
        try:
            with np.load(path, allow_pickle=False) as data:
                points = data["points"]
                header = json.loads(str(data["header"]))
        except (OSError, ValueError, KeyError, zipfile.BadZipFile, json.JSONDecodeError) as exc:
            raise AnimationFileError(f"{path} is not a sketchmotion animation file ({exc.__class__.__name__})") from None
        if header.get("format") != FORMAT:
            raise AnimationFileError(f"{path} is not a sketchmotion animation file")
        if int(header.get("version", 0)) > FORMAT_VERSION:
            raise AnimationFileError(f"{path} was written by a newer sketchmotion (format {header['version']})")
        sketch = Sketch.from_dict(header["sketch"])
        try:
            return cls(sketch, torch.from_numpy(points), header["fps"], header.get("metadata"))
        except ValueError as exc:
            raise AnimationFileError(f"{path}: {exc}") from None

    def __repr__(self) -> str:
        return f"Animation(frames={self.num_frames}, fps={self.fps:g}, sketch={self.sketch!r})"
