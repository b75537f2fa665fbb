"""What every guidance is and returns: the :class:`Guidance` protocol and :class:`GuidanceResult`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, Sequence

import torch


@dataclass
class GuidanceResult:
    """``loss``: a scalar whose gradient w.r.t. the frames is the guidance gradient, and whose value
    is the guidance's monitoring number: for SDS the residual ``mean (ε̂ - ε)²`` (``terms["sds"]``;
    its gradient is the SDS gradient, not the residual's), for a target video the pyramid distance
    (a true loss); ``terms``: named floats for logging."""

    loss: torch.Tensor
    terms: dict[str, float] = field(default_factory=dict)


class Guidance(Protocol):
    """Anything that scores rendered frames: SDS through a text-to-video model, a target video, ..."""

    def __call__(self, frames: torch.Tensor, step: int, *, guidance_scale: float | None = None, generator: torch.Generator | None = None) -> GuidanceResult: ...


def guide_at_scales(
    guidance: Guidance, frames: torch.Tensor, step: int, guidance_scales: Sequence[float], *,
    generator: torch.Generator | None = None,
) -> list[GuidanceResult]:
    """One guidance evaluation of ``frames (F, 3, H, W)`` for several classifier-free guidance scales.

    A guidance with an ``at_scales`` method forms every scale from one evaluation (SDS: one set of
    random draws and one UNet call; a target video, which has no scale: one evaluation); any other
    guidance is called once per scale with ``guidance_scale``.
    """
    at_scales = getattr(guidance, "at_scales", None)
    if at_scales is not None:
        return at_scales(frames, step, list(guidance_scales), generator=generator)
    return [guidance(frames, step, guidance_scale=scale, generator=generator) for scale in guidance_scales]
