"""The coarse stage of a target fit: the whole drawing's similarity in every frame, by search.

The joint fit (:func:`~sketchmotion.optim.loop.optimise` with target-video guidance) starts from
the rest pose and moves the global path by the gradient of the image loss, at the learning-rate
schedule's pace: a clip in which the whole drawing travels a third of the canvas or turns 40°
(what the toy prior's "moving left" and "spinning clockwise" clips do) is followed only part of
the way in tens of steps, and the local path bends the strokes toward the rest (``bench/video_fit.py``).
This stage finds, for every target frame, the similarity (turn, scale, shift) of the rest drawing
that best covers its ink, by search rather than by gradient, so the fit starts there
(:meth:`~sketchmotion.motion.MotionModel.set_global_motion`) and only refines:

1. the rest drawing is rendered (the real rasterizer, no gradient) turned and scaled about its
   centre by every candidate of a grid (``±max_degrees`` × ``±max_log_scale``), at ``size`` px;
2. for each candidate and target frame, the best shift is read off the cross-correlation, computed
   with FFTs, of the (lightly blurred) candidate and frame ink: the in-frame squared distance
   ``Σ_frame (c(p − t) − y(p))²`` for every shift ``t`` at once (the candidate's energy inside the
   frame is a correlation with the frame's mask, so ink leaving the frame costs nothing);
3. the candidate and shift of least distance win: in the first frame outright, in each later one
   with a cost for moving away from the previous frame's choice (``continuity``), so that of
   covers that fit about as well (a blurry frame, a drawing half out of the frame) the one
   nearest the previous frame wins; a frame with (almost) no ink keeps the previous placement.

Units: angles in radians (+ = clockwise on screen, y down, as :func:`~sketchmotion.geometry.affine.rotation_matrices`),
scale a factor, shifts in canvas px (see :mod:`sketchmotion.conventions`). Cost: ``K`` candidate
renders at ``size`` px plus ``(F + 2) K`` FFTs of ``(2 size)²``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from ..errors import InputError
from ..geometry.affine import rotation_matrices
from ..render import gaussian_blur, rasterize
from ..svg.sketch import Sketch

@dataclass
class RegisterConfig:
    """The search grid of :func:`register_similarity`."""

    max_degrees: float = 60.0
    """Largest turn searched, each way (degrees)."""
    degree_step: float = 5.0
    """Grid step of the turn (degrees)."""
    max_log_scale: float = 0.6
    """Largest ``|log scale|`` searched (0.6: from ×0.55 to ×1.82)."""
    scale_steps: int = 13
    """Scales on the grid (odd: the rest scale is one of them)."""
    size: int = 64
    """Frame side (px) the search runs at; larger targets are area-downsampled to it."""
    blur: float = 1.0
    """Gaussian blur of both inks (px of a ``size``-px frame), so a candidate one grid step off still overlaps."""
    continuity: float = 0.1
    """Each frame after the first starts from the previous frame's choice: its cost (the squared ink
    distance over the frame's ink energy: 0 = a perfect cover, 1 = nothing placed) gets
    ``continuity × ((Δθ / turn_unit)² + (Δ log s / log_scale_unit)² + (|Δt| / (shift_unit · size))²)``,
    so of covers that fit about as well the one nearest the previous frame wins (0: frames independent)."""
    min_ink: float = 0.05
    """A frame whose ink energy is below this share of the rest drawing's has nothing to register
    (a blank or washed-out frame): it keeps the previous frame's placement (the first: the rest pose)."""
    turn_unit: float = 30.0
    """Degrees of turn between consecutive frames that cost ``continuity``."""
    log_scale_unit: float = 0.3
    """Change of log scale between consecutive frames that costs ``continuity``."""
    shift_unit: float = 0.25
    """Shift between consecutive frames that costs ``continuity``, as a fraction of the frame side."""


@dataclass(frozen=True)
class Similarity:
    """A similarity per frame about a centre: ``x′ = c + s R(θ)(x − c) + t``.

    ``angle``: ``(F,)`` radians (+ = clockwise on screen); ``scale``: ``(F,)``; ``shift``:
    ``(F, 2)`` canvas px; ``centre``: ``(2,)`` canvas px; ``cost``: ``(F,)`` each frame's chosen
    cost (in-frame squared ink distance over the frame's ink energy, plus the continuity term).
    """

    angle: torch.Tensor
    scale: torch.Tensor
    shift: torch.Tensor
    centre: torch.Tensor
    cost: torch.Tensor

    def apply(self, points: torch.Tensor) -> torch.Tensor:
        """``points (P, 2)`` canvas px -> ``(F, P, 2)``: every frame's similarity applied."""
        linear = rotation_matrices(self.angle.to(points)) * self.scale.to(points)[:, None, None]  # (F, 2, 2)
        centre = self.centre.to(points)
        return centre + (points - centre) @ linear.transpose(-1, -2) + self.shift.to(points)[:, None, :]


def _ink(frames: torch.Tensor, size: int) -> torch.Tensor:
    """``(F, 3, H, W)`` RGB in [0, 1] -> ``(F, size, size)`` ink coverage (area-downsampled when larger)."""
    ink = 1.0 - frames.float().mean(dim=1, keepdim=True)
    if ink.shape[-1] > size:
        ink = F.interpolate(ink, size=(size, size), mode="area")
    elif ink.shape[-1] < size:
        ink = F.interpolate(ink, size=(size, size), mode="bilinear", align_corners=False)
    return ink[:, 0].clamp(0.0, 1.0)


def candidate_grid(config: RegisterConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """The searched ``(angles (K,) radians, scales (K,))``, angle-major; identity included."""
    turns = max(0, int(math.floor(config.max_degrees / config.degree_step + 1e-9)))
    degrees = torch.arange(-turns, turns + 1, dtype=torch.float64) * config.degree_step
    steps = max(1, config.scale_steps)
    logs = torch.linspace(-config.max_log_scale, config.max_log_scale, steps, dtype=torch.float64) if steps > 1 else torch.zeros(1, dtype=torch.float64)
    angle, log_scale = torch.meshgrid(torch.deg2rad(degrees), logs, indexing="ij")
    return angle.flatten().float(), log_scale.exp().flatten().float()


def register_similarity(sketch: Sketch, target: torch.Tensor, config: RegisterConfig | None = None) -> Similarity:
    """The whole drawing's similarity in every frame of ``target`` (module docstring).

    Args:
        sketch: the rest drawing (its points are canvas px).
        target: ``(F, 3, H, W)`` RGB in [0, 1], ink over white, square frames of the whole canvas.
        config: the search grid.

    Returns:
        :class:`Similarity` about the sketch's centre of mass, on the CPU.
    """
    config = config or RegisterConfig()
    if target.ndim != 4 or target.shape[1] != 3 or target.shape[-1] != target.shape[-2]:
        raise InputError(f"the target must be square (F, 3, S, S) frames, got {tuple(target.shape)}")
    size = int(config.size)
    rest = sketch.points.detach().float().cpu()
    centre = rest.mean(0)
    angles, scales = candidate_grid(config)
    linear = rotation_matrices(angles) * scales[:, None, None]  # (K, 2, 2)
    candidates = centre + (rest - centre) @ linear.transpose(-1, -2)  # (K, P, 2)
    with torch.no_grad():
        drawn = rasterize(candidates, sketch.segments, sketch.segment_widths.float(), size, canvas_size=sketch.canvas_size)
        drawn = gaussian_blur(drawn.float().clamp(0.0, 1.0), config.blur)  # (K, S, S)
        frames = gaussian_blur(_ink(target.detach().cpu(), size), config.blur)  # (F, S, S)
        pad = 2 * size  # linear (not circular) correlation: shifts of up to a whole frame each way
        spectrum = lambda images: torch.fft.rfft2(images, s=(pad, pad))  # noqa: E731
        candidate_f, frame_f = spectrum(drawn), spectrum(frames)
        mask_f = spectrum(torch.ones(1, size, size))
        # correlation(t) = Σ_q a(q) b(q + t) = irfft(conj(A) B)(t), t taken mod pad
        inside = torch.fft.irfft2(spectrum(drawn * drawn).conj() * mask_f, s=(pad, pad))  # (K, pad, pad): Σ_frame c(p − t)²
        conj = candidate_f.conj()
        offsets = torch.arange(pad, dtype=torch.float32)
        offsets = torch.where(offsets >= pad // 2, offsets - pad, offsets)  # shift of each index, px in [-size, size)
        log_scales = scales.log()
        identity = int(((angles == 0) & (scales == 1)).nonzero()[0])
        rest_energy = float((drawn[identity] * drawn[identity]).sum())
        best, least = [], []
        for index in range(frames.shape[0]):  # one frame at a time: (K, pad, pad) floats in memory
            energy = (frames[index] * frames[index]).sum()
            if float(energy) < config.min_ink * rest_energy:  # (almost) no ink: nothing to register, keep the previous placement
                best.append(best[-1] if best else identity * pad * pad)
                least.append(least[-1] if least else 1.0)
                continue
            cross = torch.fft.irfft2(conj * frame_f[index], s=(pad, pad))
            cost = (inside - 2.0 * cross + energy) / energy.clamp_min(1e-6)  # 0 = a perfect cover, 1 = no ink placed
            if best and config.continuity > 0:  # from the previous frame's choice
                k0, y0, x0 = best[-1] // (pad * pad), (best[-1] // pad) % pad, best[-1] % pad
                turn = ((angles - angles[k0]) / math.radians(config.turn_unit)) ** 2 + ((log_scales - log_scales[k0]) / config.log_scale_unit) ** 2
                unit_px = config.shift_unit * size
                move = ((offsets - offsets[y0]) / unit_px)[:, None] ** 2 + ((offsets - offsets[x0]) / unit_px)[None, :] ** 2
                cost = cost + config.continuity * (turn[:, None, None] + move[None])
            cost = cost.flatten()
            best.append(int(cost.argmin()))
            least.append(float(cost[best[-1]]))
        best = torch.tensor(best)
    k, flat = best // (pad * pad), best % (pad * pad)
    shift_px = torch.stack([offsets[flat % pad], offsets[flat // pad]], dim=-1)
    unit = sketch.canvas_size / size
    return Similarity(angle=angles[k], scale=scales[k], shift=shift_px * unit, centre=centre, cost=torch.tensor(least))
