"""What every guidance returns."""

from __future__ import annotations

from dataclasses import dataclass, field

import torch


@dataclass
class GuidanceResult:
    """``loss``: a scalar whose gradient w.r.t. the frames is the guidance gradient (for SDS a
    surrogate whose value is not meaningful); ``terms``: named floats for logging."""

    loss: torch.Tensor
    terms: dict[str, float] = field(default_factory=dict)
