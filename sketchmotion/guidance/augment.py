"""The random augmentation of an SDS step (step 1 in :mod:`.sds`): one perspective distortion
followed by a resized crop, drawn as a ``(3, 3)`` homography and applied to every frame alike
(white fill); the plain resize used without augmentation; and the uniform / normal draws on the
caller's generator (which :class:`~.sds.SDSGuidance` also uses for its noise).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F


def _rand(shape: tuple[int, ...], generator: torch.Generator | None) -> torch.Tensor:
    """``U[0, 1)`` float32 on the generator's device (CPU without one)."""
    device = generator.device if generator is not None else torch.device("cpu")
    return torch.rand(shape, generator=generator, device=device)


def _randn(shape: tuple[int, ...], generator: torch.Generator | None) -> torch.Tensor:
    device = generator.device if generator is not None else torch.device("cpu")
    return torch.randn(shape, generator=generator, device=device)


def _translation(dx: float, dy: float) -> torch.Tensor:
    return torch.tensor([[1.0, 0.0, dx], [0.0, 1.0, dy], [0.0, 0.0, 1.0]], dtype=torch.float64)


def sample_augmentation(
    height: int,
    width: int,
    size: int | tuple[int, int],
    *,
    perspective: float = 0.5,
    crop_scale: tuple[float, float] = (0.4, 1.0),
    crop_ratio: tuple[float, float] = (1.0, 1.0),
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Draw one random perspective distortion followed by a resized crop, as a ``(3, 3)`` homography.

    The matrix maps input pixels of a ``height x width`` frame to pixels of the ``size x size``
    (or ``size = (out_height, out_width)``; the crop's aspect ratio is then ``crop_ratio`` times
    ``out_width / out_height``, so nothing is stretched)
    output in kornia's convention (pixel centres at integers), for
    :func:`kornia.geometry.transform.warp_perspective`. Perspective: each corner moves inward by
    ``U[0, perspective * side / 2)`` along x and y. Crop: area fraction ``U[crop_scale]``, log
    aspect ratio ``U[log crop_ratio]``, position uniform inside the (distorted) frame, then
    resized to ``size``. Draws 12 uniforms from ``generator``. Returns float32 (CPU).
    """
    from kornia.geometry.transform import get_perspective_transform

    draws = _rand((12,), generator).double().cpu()
    corners = torch.tensor([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]], dtype=torch.float64)
    inward = torch.tensor([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]], dtype=torch.float64)
    reach = torch.tensor([perspective * width / 2, perspective * height / 2], dtype=torch.float64)
    moved = corners + inward * draws[:8].view(4, 2) * reach
    # Pixel-edge coordinates here (the frame spans [0, W] x [0, H]); converted below.
    persp = get_perspective_transform(corners[None], moved[None])[0].double()

    area = (crop_scale[0] + (crop_scale[1] - crop_scale[0]) * draws[8]) * width * height
    out_h, out_w = (size, size) if isinstance(size, int) else (int(size[0]), int(size[1]))
    log_lo, log_hi = math.log(crop_ratio[0]), math.log(crop_ratio[1])
    ratio = torch.exp(log_lo + (log_hi - log_lo) * draws[9]) * (out_w / out_h)
    crop_w = torch.clamp((area * ratio).sqrt(), max=width)
    crop_h = torch.clamp((area / ratio).sqrt(), max=height)
    x0 = (width - crop_w) * draws[10]
    y0 = (height - crop_h) * draws[11]
    scale_x, scale_y = float(out_w / crop_w), float(out_h / crop_h)
    crop = torch.tensor(
        [[scale_x, 0.0, -float(x0) * scale_x], [0.0, scale_y, -float(y0) * scale_y], [0.0, 0.0, 1.0]],
        dtype=torch.float64,
    )
    # Edge coordinates e relate to kornia's centre coordinates c by e = c + 0.5.
    matrix = _translation(-0.5, -0.5) @ crop @ persp @ _translation(0.5, 0.5)
    return (matrix / matrix[2, 2]).float()


def augment_frames(frames: torch.Tensor, matrix: torch.Tensor, size: int | tuple[int, int]) -> torch.Tensor:
    """Warp every frame ``(F, 3, H, W)`` by the same homography ``matrix (3, 3)`` to ``(F, 3, size, size)``
    (``size = (height, width)``: to ``(F, 3, height, width)``).

    Bilinear, white outside the frame; differentiable w.r.t. ``frames``.
    """
    from kornia.geometry.transform import warp_perspective

    count = frames.shape[0]
    batch = matrix.to(device=frames.device, dtype=frames.dtype).expand(count, 3, 3)
    white = torch.ones(frames.shape[1], device=frames.device, dtype=frames.dtype)
    shape = (size, size) if isinstance(size, int) else (int(size[0]), int(size[1]))
    return warp_perspective(frames, batch, shape, padding_mode="fill", fill_value=white, align_corners=True)


def resize_frames(frames: torch.Tensor, size: int | tuple[int, int]) -> torch.Tensor:
    """``(F, 3, H, W)`` -> ``(F, 3, size, size)`` or ``(F, 3, *size)`` for ``size = (height, width)``
    (bilinear, antialiased when shrinking); identity if equal."""
    shape = (size, size) if isinstance(size, int) else (int(size[0]), int(size[1]))
    if tuple(frames.shape[-2:]) == shape:
        return frames
    return F.interpolate(frames, size=shape, mode="bilinear", align_corners=False, antialias=True)
