"""Target-video guidance: pull the rendered frames toward a known animation.

A prior whose answer is known. The loss compares ink images on a blurred pyramid: the finest level
keeps the result sharp, the coarse levels (Gaussian blur of many pixels) give every stroke a
gradient toward its target even when it is displaced far beyond the one-pixel anti-aliasing band.

The pyramid is evaluated in the frequency domain. Blurring is linear, so every level's distance is
``‖G_σ * (x − y)‖²``, and by Parseval's theorem the weighted sum over all levels is ONE spectrum of
the difference image weighted by ``Σ_l w_l |Ĝ_σl(k)|² / n_l``: a single FFT of the (zero-padded)
frames replaces six convolutions whose largest kernel is 97 px wide (forward and backward, 8 frames
at 128 px: 4.3 ms instead of 106 ms, ``bench/target.py``). The padding (4 σ_max on each side) makes the
convolution linear, not circular: ink blurred across the frame border is counted, not wrapped.

The guidance receives frames as tensors and never imports the rasterizer: the caller renders an
``Animation`` target to frames (see :func:`load_target_frames`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import torch
import torch.nn.functional as F

from ..errors import InputError
from ..video_io import is_video, read_video_frames, video_info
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
    """Overall factor: the loss is ``scale · Σ_l w_l · Σ_pixels (G_l * x − G_l * y)² / mean((G_l * y)²)``.

    The squared difference is SUMMED over frames and pixels, like the regularisers (sums over
    strokes, edges and frames, in px of a 256-px canvas) and like SDS (a sum over latents), so the
    paper's λ weigh the image term the same way whatever the frame count and size; the division by
    the target's mean energy (per frame pixel) makes each level scale-free."""


class PyramidSpectrum:
    """The blurred-pyramid distance of ink videos of one size, as a weighted spectral norm.

    Args:
        height, width: frame size in px.
        config: blur levels (``sigmas`` in px of a 128-px frame, scaled by ``width / 128``) and weights.

    ``transform(ink (F, 1, H, W)) -> (F, Hp, Wp//2 + 1)`` complex: the spectrum of the zero-padded
    ink; ``level_energy(spectrum)`` -> ``(L,)`` Σ over frames and pixels of ``(G_l * ink)²``;
    ``weights(norms)`` -> the ``(Hp, Wp//2 + 1)`` spectral weight such that
    ``Σ weight · |X − Y|²`` equals ``Σ_l w_l Σ_pixels (G_l * (x − y))² / norms_l``.
    """

    def __init__(self, height: int, width: int, config: TargetConfig) -> None:
        self.config = config
        self.size_scale = width / 128.0
        sigma_max = max(config.sigmas) * self.size_scale
        pad = 2 * int(math.ceil(4.0 * sigma_max))
        self.height, self.width = height, width
        self.padded = (height + pad, width + pad)
        weights = config.level_weights or (1.0,) * len(config.sigmas)
        if len(weights) != len(config.sigmas):
            raise InputError(f"{len(weights)} level weights for {len(config.sigmas)} levels")
        self.level_weights = torch.tensor(weights, dtype=torch.float32)
        hp, wp = self.padded
        fy = torch.fft.fftfreq(hp, dtype=torch.float64)[:, None]
        fx = torch.fft.rfftfreq(wp, dtype=torch.float64)[None, :]
        radius2 = fy.square() + fx.square()  # (Hp, Wp//2+1) cycles² / px²
        sigmas = torch.tensor(config.sigmas, dtype=torch.float64) * self.size_scale
        # |Ĝ_σ(f)|² of a unit-mass Gaussian: exp(-4π²σ²|f|²)
        self.responses = torch.exp(-4.0 * math.pi**2 * sigmas[:, None, None].square() * radius2).float()  # (L, Hp, Wr)
        # rfft keeps one of each conjugate pair: interior columns stand for two bins of the full spectrum
        count = torch.ones(wp // 2 + 1)
        count[1 : (wp - 1) // 2 + 1] = 2.0
        self.parseval = (count / (hp * wp))[None, :]  # Σ_pixels |x|² = Σ parseval · |X|²

    def to(self, device: torch.device | str) -> "PyramidSpectrum":
        self.level_weights = self.level_weights.to(device)
        self.responses = self.responses.to(device)
        self.parseval = self.parseval.to(device)
        return self

    def transform(self, ink: torch.Tensor) -> torch.Tensor:
        """``ink (F, 1, H, W)`` -> complex spectrum ``(F, Hp, Wp//2+1)`` of the zero-padded frames (float32)."""
        if ink.shape[-2:] != (self.height, self.width):
            raise InputError(f"frames of {tuple(ink.shape[-2:])} px do not match the target's {(self.height, self.width)}")
        hp, wp = self.padded
        padded = F.pad(ink[:, 0].float(), (0, wp - self.width, 0, hp - self.height))
        return torch.fft.rfft2(padded)

    def level_energy(self, spectrum: torch.Tensor) -> torch.Tensor:
        """``(L,)``: Σ over frames and pixels of each blurred level's square."""
        power = _power(spectrum).sum(0) * self.parseval  # (Hp, Wr)
        return (self.responses * power).sum(dim=(1, 2))

    def weights(self, norms: torch.Tensor) -> torch.Tensor:
        """``(Hp, Wp//2+1)`` spectral weight of the level sum ``Σ_l w_l ‖G_l * d‖² / norms_l``."""
        per_level = (self.level_weights / norms)[:, None, None]
        return (per_level * self.responses).sum(0) * self.parseval


def _power(spectrum: torch.Tensor) -> torch.Tensor:
    """``|z|²`` of a complex tensor, differentiable everywhere (also at 0)."""
    return torch.view_as_real(spectrum).square().sum(-1)


def _prepare_target(target_ink: torch.Tensor, config: TargetConfig) -> tuple[PyramidSpectrum, torch.Tensor, torch.Tensor]:
    """``(spectrum, target spectrum, spectral weight · scale)`` of a target ink video ``(F, 1, H, W)``."""
    spectrum = PyramidSpectrum(target_ink.shape[-2], target_ink.shape[-1], config).to(target_ink.device)
    target = spectrum.transform(target_ink.detach())
    norms = (spectrum.level_energy(target) / target_ink[:, 0].numel()).clamp_min(1e-8)
    return spectrum, target, spectrum.weights(norms) * config.scale


def pyramid_loss(ink: torch.Tensor, target_ink: torch.Tensor, config: TargetConfig | None = None) -> torch.Tensor:
    """Blurred-pyramid distance of two ink videos (see :class:`TargetConfig`).

    Args:
        ink, target_ink: ``(F, 1, H, W)`` ink coverage in [0, 1] (1 = ink).
        config: blur levels and weights.

    Returns:
        A scalar, differentiable w.r.t. ``ink``.
    """
    spectrum, target, weight = _prepare_target(target_ink, config or TargetConfig())
    return (weight * _power(spectrum.transform(ink) - target)).sum()


class TargetVideoGuidance:
    """Guidance toward target frames ``(F, 3, H, W)`` in [0, 1] (ink over white).

    Same interface as :class:`~sketchmotion.guidance.SDSGuidance`: ``guidance(frames, step)`` returns
    a :class:`GuidanceResult` whose ``loss`` is the pyramid distance (here a true loss, not a
    surrogate) and ``terms["target"]`` its value. The target's spectrum and the spectral weight are
    computed once.
    """

    def __init__(self, target_frames: torch.Tensor, config: TargetConfig | None = None) -> None:
        if target_frames.ndim != 4 or target_frames.shape[1] != 3:
            raise InputError(f"target frames must be (F, 3, H, W), got {tuple(target_frames.shape)}")
        self.config = config or TargetConfig()
        self.target = target_frames.detach().float()
        self._prepare()

    def _prepare(self) -> None:
        target_ink = 1.0 - self.target.mean(dim=1, keepdim=True)
        self._spectrum, self._target_spectrum, self._weight = _prepare_target(target_ink, self.config)

    @property
    def num_frames(self) -> int:
        return int(self.target.shape[0])

    def to(self, device: torch.device | str) -> "TargetVideoGuidance":
        self.target = self.target.to(device)
        self._prepare()
        return self

    def __call__(self, frames: torch.Tensor, step: int, *, guidance_scale: float | None = None, generator: torch.Generator | None = None) -> GuidanceResult:
        if frames.shape != self.target.shape:
            raise InputError(f"frames {tuple(frames.shape)} do not match the target {tuple(self.target.shape)}")
        ink = 1.0 - frames.mean(dim=1, keepdim=True)
        difference = self._spectrum.transform(ink) - self._target_spectrum
        loss = (self._weight * _power(difference)).sum()
        return GuidanceResult(loss=loss, terms={"target": float(loss.detach())})

    def at_scales(
        self, frames: torch.Tensor, step: int, guidance_scales, *, generator: torch.Generator | None = None
    ) -> list[GuidanceResult]:
        """A target has no guidance scale: ONE evaluation serves every scale (the fused pass)."""
        result = self(frames, step, generator=generator)
        return [result for _ in guidance_scales]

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


def target_frame_count(path: str | Path) -> int:
    """Frames of a target: an animation ``.npz`` or a GIF/MP4 (so ``--frames`` can default to it)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"target not found: {path}")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        from ..animation import Animation

        return Animation.load(path).num_frames
    if is_video(path):
        # a GIF's from its blocks, a video's by streaming it (an MP4's declared length is unreliable); no frame kept
        return video_info(path, "target video").frames
    raise InputError(f"unsupported target {path.name}: use an animation .npz, .gif or .mp4")


def load_target_frames(path: str | Path, sketch, num_frames: int, size: int, render: Callable[..., torch.Tensor] | None = None) -> torch.Tensor:
    """Target frames ``(F, 3, size, size)`` in [0, 1].

    An ``.npz`` animation is rendered with ``render(points (F, P, 2), sketch, size) -> (F, 3, H, W)``
    (the pipeline passes the rasterizer the optimiser uses, so a perfect match gives loss 0; the
    guidance itself never imports the rasterizer); it must have the sketch's topology. A GIF/MP4 is
    decoded by :func:`~sketchmotion.video_io.read_video_frames` (RGB over white), resized to
    ``size`` and must have ``num_frames`` frames.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"target not found: {path}")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        from ..animation import Animation

        target = Animation.load(path)
        if not target.sketch.same_topology(sketch):
            raise InputError(
                f"target animation {path.name} is of another drawing ({target.sketch.num_points} points, the input "
                f"has {sketch.num_points}); the target loss compares images, so it would pull the input toward that "
                f"drawing's shape: give an animation of the same drawing (or a GIF/MP4 of it)"
            )
        if target.num_frames != num_frames:
            raise InputError(f"target has {target.num_frames} frames; pass --frames {target.num_frames}")
        points = target.points * (sketch.canvas_size / target.sketch.canvas_size)
        if render is None:
            raise InputError("an animation target needs a renderer (render=...) to turn its points into frames")
        with torch.no_grad():
            return render(points, sketch, size).float()
    if is_video(path):
        video = read_video_frames(path, "target video")  # (N, H, W, 3) uint8 over white, within the pixel budget
        if video.shape[0] != num_frames:
            raise InputError(f"target video has {video.shape[0]} frames; pass --frames {video.shape[0]}")
        resized = []
        for frame in video:  # one frame in float32 at a time: memory stays that of the uint8 clip
            image = torch.from_numpy(frame.astype(np.float32) / 255.0).permute(2, 0, 1)[None]
            if image.shape[-1] != size or image.shape[-2] != size:
                image = F.interpolate(image, size=(size, size), mode="area" if image.shape[-1] > size else "bilinear")
            resized.append(image[0])
        return torch.stack(resized).clamp(0, 1)
    raise InputError(f"unsupported target {path.name}: use an animation .npz, .gif or .mp4")
