"""A separable Gaussian blur of coverage images: what the fitters' searches read ink through."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F


def gaussian_blur(images: torch.Tensor, sigma: float) -> torch.Tensor:
    """``images (N, H, W)`` float -> the same shape, blurred by a Gaussian of ``sigma`` px.

    Separable (a row pass, then a column pass) with a kernel of radius ``ceil(3 σ)``, normalised to
    sum 1; zero outside the image (ink near the border fades). ``sigma <= 0`` returns ``images``.
    Differentiable; dtype and device follow ``images``.
    """
    if sigma <= 0:
        return images
    radius = max(1, int(math.ceil(3.0 * sigma)))
    offsets = torch.arange(-radius, radius + 1, dtype=images.dtype, device=images.device)
    kernel = torch.exp(-0.5 * (offsets / sigma).square())
    kernel = kernel / kernel.sum()
    rows = F.conv2d(images[:, None], kernel.view(1, 1, 1, -1), padding=(0, radius))
    return F.conv2d(rows, kernel.view(1, 1, -1, 1), padding=(radius, 0))[:, 0]
