"""The refinement MLP of the paper's two-stage schedule.

After each guidance update the control points of every frame are mapped to refined ones by a small
per-point MLP trained on LA + ARAP plus a fidelity term that keeps it close to the guided result.
Its size does not depend on the number of points or frames.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from ..geometry.timing import periodic_projection


class RefinementMLP(nn.Module):
    """``refined = points + mlp(features(points, frame))``, initialised to the identity.

    Args:
        num_frames: ``F``.
        canvas_size: canvas side in px (inputs are normalised by it).
        hidden: width of the hidden layers.
        frequencies: sinusoidal frequencies of the frame-index encoding.
        loop_harmonics: a looping motion (``--loop``; None: not looped): the encoding reads the
            phase ``2π f / F`` (``2^k`` cycles per clip), the same at frame ``F`` as at frame 0, and
            the offsets are kept on the periodic motions of this degree, like the motion network's
            (:func:`~sketchmotion.geometry.timing.periodic_projection`).
    """

    def __init__(self, num_frames: int, canvas_size: int, hidden: int = 64, frequencies: int = 4,
                 loop_harmonics: int | None = None) -> None:
        super().__init__()
        self.num_frames = num_frames
        self.periodic = loop_harmonics is not None
        if self.periodic:
            self.register_buffer("loop_projection", periodic_projection(num_frames, loop_harmonics).float(), persistent=False)
        self.canvas_size = float(canvas_size)
        self.frequencies = frequencies
        in_dim = 2 + 2 * frequencies
        self.net = nn.Sequential(
            nn.Linear(in_dim, hidden), nn.LeakyReLU(), nn.Linear(hidden, hidden), nn.LeakyReLU(), nn.Linear(hidden, 2)
        )
        nn.init.zeros_(self.net[-1].weight)
        nn.init.zeros_(self.net[-1].bias)

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        """``points: (F, P, 2)`` canvas px -> refined ``(F, P, 2)`` canvas px."""
        num_frames, num_points, _ = points.shape
        xy = points / self.canvas_size * 2.0 - 1.0
        if self.periodic:  # f / F with 2π 2^k: frame F would be frame 0
            phase = torch.arange(num_frames, device=points.device, dtype=points.dtype) / num_frames
            freqs = 2.0 ** torch.arange(self.frequencies, device=points.device, dtype=points.dtype) * (2 * math.pi)
        else:
            phase = torch.linspace(0.0, 1.0, num_frames, device=points.device, dtype=points.dtype)
            freqs = 2.0 ** torch.arange(self.frequencies, device=points.device, dtype=points.dtype) * math.pi
        angles = phase[:, None] * freqs[None]
        frame_feat = torch.cat([angles.sin(), angles.cos()], dim=-1)[:, None].expand(num_frames, num_points, -1)
        offset = self.net(torch.cat([xy, frame_feat], dim=-1)) * (self.canvas_size / 2.0)
        if self.periodic:
            offset = (self.loop_projection.to(offset) @ offset.reshape(num_frames, -1)).view_as(offset)
        return points + offset
