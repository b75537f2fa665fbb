"""Target-video guidance: pull the rendered frames toward a known animation.

A prior whose answer is known. The loss compares ink images on a blurred pyramid: the finest level
keeps the result sharp, the coarse levels (Gaussian blur of many pixels) give every stroke a
gradient toward its target even when it is displaced far beyond the one-pixel anti-aliasing band.
The guidance receives frames as tensors and never imports the rasterizer: the caller renders an
``Animation`` target to frames (see :func:`load_target_frames`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import torch
import torch.nn.functional as F

from ..errors import InputError
from .base import GuidanceResult


@dataclass
class TargetConfig:
    """Settings of the target-video loss."""

    sigmas: tuple[float, ...] = (0.0, 1.0, 2.0, 4.0, 8.0, 16.0)
    """Gaussian blur of each pyramid level, in px of a 128-px frame (scaled with the frame size);
    0 is the unblurred image."""
    level_weights: tuple[float, ...] | None = None
    """Weight of each level (default: all 1)."""
    scale: float = 1.0
    """Overall factor: the loss is ``scale · Σ_l w_l · Σ_pixels (B_l x − B_l y)² / mean((B_l y)²)``.

    The squared difference is SUMMED over frames and pixels, like the regularisers (sums over
    strokes, edges and frames, in px of a 256-px canvas) and like SDS (a sum over latents), so the
    paper's λ weigh the image term the same way whatever the frame count and size; the division by
    the target's mean energy makes each level scale-free."""


def _blur(ink: torch.Tensor, sigma: float) -> torch.Tensor:
    if sigma <= 0:
        return ink
    from kornia.filters import gaussian_blur2d

    radius = max(1, int(3.0 * sigma + 0.5))
    return gaussian_blur2d(ink, (2 * radius + 1, 2 * radius + 1), (sigma, sigma), border_type="constant")


def pyramid_loss(ink: torch.Tensor, target_ink: torch.Tensor, config: TargetConfig, target_levels=None) -> torch.Tensor:
    """Blurred-pyramid distance of two ink videos.

    Args:
        ink, target_ink: ``(F, 1, H, W)`` ink coverage in [0, 1] (1 = ink).
        config: blur levels and weights.
        target_levels: optional precomputed ``[B_l target_ink]``.

    Returns:
        A scalar, differentiable w.r.t. ``ink``.
    """
    size_scale = ink.shape[-1] / 128.0
    weights = config.level_weights or (1.0,) * len(config.sigmas)
    total = ink.new_zeros(())
    for level, (sigma, weight) in enumerate(zip(config.sigmas, weights)):
        blurred = _blur(ink, sigma * size_scale)
        target = target_levels[level] if target_levels is not None else _blur(target_ink, sigma * size_scale)
        norm = target.pow(2).mean().clamp_min(1e-8)
        total = total + weight * (blurred - target).pow(2).sum() / norm
    return total * config.scale


class TargetVideoGuidance:
    """Guidance toward target frames ``(F, 3, H, W)`` in [0, 1] (ink over white).

    Same interface as :class:`~sketchmotion.guidance.SDSGuidance`: ``guidance(frames, step)`` returns
    a :class:`GuidanceResult` whose ``loss`` is the pyramid distance (here a true loss, not a
    surrogate) and ``terms["target"]`` its value.
    """

    def __init__(self, target_frames: torch.Tensor, config: TargetConfig | None = None) -> None:
        if target_frames.ndim != 4 or target_frames.shape[1] != 3:
            raise InputError(f"target frames must be (F, 3, H, W), got {tuple(target_frames.shape)}")
        self.config = config or TargetConfig()
        self.target = target_frames.detach().float()
        target_ink = 1.0 - self.target.mean(dim=1, keepdim=True)
        scale = target_ink.shape[-1] / 128.0
        self._levels = [_blur(target_ink, s * scale) for s in self.config.sigmas]

    @property
    def num_frames(self) -> int:
        return int(self.target.shape[0])

    def to(self, device: torch.device | str) -> "TargetVideoGuidance":
        self.target = self.target.to(device)
        self._levels = [level.to(device) for level in self._levels]
        return self

    def __call__(self, frames: torch.Tensor, step: int, *, guidance_scale: float | None = None, generator: torch.Generator | None = None) -> GuidanceResult:
        if frames.shape != self.target.shape:
            raise InputError(f"frames {tuple(frames.shape)} do not match the target {tuple(self.target.shape)}")
        ink = 1.0 - frames.mean(dim=1, keepdim=True)
        levels = [level.to(frames.dtype) for level in self._levels]
        loss = pyramid_loss(ink, None, self.config, target_levels=levels)
        return GuidanceResult(loss=loss, terms={"target": float(loss.detach())})

    @classmethod
    def from_file(
        cls,
        path: str | Path,
        sketch,
        num_frames: int,
        size: int,
        device: torch.device | str = "cpu",
        render: Callable[..., torch.Tensor] | None = None,
        config: TargetConfig | None = None,
    ) -> "TargetVideoGuidance":
        """Target from an animation file of the same sketch (``.npz``) or a GIF/MP4 with ``num_frames`` frames."""
        frames = load_target_frames(path, sketch, num_frames, size, render=render)
        return cls(frames, config).to(device)


def load_target_frames(path: str | Path, sketch, num_frames: int, size: int, render: Callable[..., torch.Tensor] | None = None) -> torch.Tensor:
    """Target frames ``(F, 3, size, size)`` in [0, 1].

    An ``.npz`` animation is rendered with ``render(points (F, P, 2), sketch, size) -> (F, 3, H, W)``
    (the pipeline passes the rasterizer the optimiser uses, so a perfect match gives loss 0; the
    guidance itself never imports the rasterizer); it must have the sketch's topology. A GIF/MP4 is read, converted to RGB, resized to ``size`` and must have
    ``num_frames`` frames.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"target not found: {path}")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        from ..animation import Animation

        target = Animation.load(path)
        if target.sketch.num_points != sketch.num_points or not torch.equal(target.sketch.segments, sketch.segments):
            raise InputError(
                f"target animation {path.name} is of another sketch ({target.sketch.num_points} points, "
                f"the input has {sketch.num_points}); retarget a GIF/MP4 instead"
            )
        if target.num_frames != num_frames:
            raise InputError(f"target has {target.num_frames} frames; pass --frames {target.num_frames}")
        points = target.points * (sketch.canvas_size / target.sketch.canvas_size)
        if render is None:
            raise InputError("an animation target needs a renderer (render=...) to turn its points into frames")
        with torch.no_grad():
            return render(points, sketch, size).float()
    if suffix in (".gif", ".mp4", ".webm", ".mov", ".avi"):
        import imageio.v3 as iio

        try:
            video = iio.imread(path, index=None)
        except Exception as exc:
            raise InputError(f"cannot read target video {path}: {exc}") from None
        video = np.asarray(video)
        if video.ndim == 3:
            video = video[..., None]
        if video.shape[-1] == 1:
            video = np.repeat(video, 3, axis=-1)
        if video.shape[-1] == 4:
            alpha = video[..., 3:].astype(np.float32) / 255.0
            video = (video[..., :3] * alpha + 255.0 * (1 - alpha)).astype(np.uint8)
        if video.shape[0] != num_frames:
            raise InputError(f"target video has {video.shape[0]} frames; pass --frames {video.shape[0]}")
        frames = torch.from_numpy(video[..., :3].astype(np.float32) / 255.0).permute(0, 3, 1, 2)
        if frames.shape[-1] != size or frames.shape[-2] != size:
            frames = F.interpolate(frames, size=(size, size), mode="area" if frames.shape[-1] > size else "bilinear")
        return frames.clamp(0, 1)
    raise InputError(f"unsupported target {path.name}: use an animation .npz, .gif or .mp4")
