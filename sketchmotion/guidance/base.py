"""What every guidance is and returns: the :class:`Guidance` protocol and :class:`GuidanceResult`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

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
