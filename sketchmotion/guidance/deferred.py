"""A guidance built on its first use: what a run of no steps holds instead of a loaded prior.

A run whose optimisation makes no step (``--steps 0``, to write the still drawing through every
output) never calls its guidance, so loading the text-to-video model (importing diffusers and
transformers, reading its weights: most of such a run's time) would buy nothing. The pipeline
still resolves the model first -- the folder's layout and every part's files, a hub id in the
cache -- so a missing or incomplete model fails exactly as in a run that loads it; only the
weights are not read. :class:`DeferredGuidance` then stands in for the guidance: the first call
builds the real one, so a caller that does call it gets exactly the eager guidance's results.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import torch

from .base import Guidance, GuidanceResult, guide_at_scales


class DeferredGuidance:
    """A :class:`~.base.Guidance` whose real guidance ``build()`` makes on the first call.

    Args:
        build: returns the guidance (e.g. ``lambda: SDSGuidance.from_pretrained(...)``).
        model: the prior's record for the run's metadata until it is built (``{"model", "revision",
            "family"}``); once built, the built guidance's own ``model`` record.
    """

    def __init__(self, build: Callable[[], Guidance], model: dict[str, Any]) -> None:
        self._build = build
        self._guidance: Guidance | None = None
        self._model = dict(model)

    @property
    def built(self) -> bool:
        """Whether the real guidance exists (the prior was loaded)."""
        return self._guidance is not None

    @property
    def model(self) -> dict[str, Any]:
        """The prior's record (see the class docstring)."""
        if self._guidance is not None:
            return getattr(self._guidance, "model", self._model)
        return self._model

    def guidance(self) -> Guidance:
        """The real guidance, built now if it was not yet."""
        if self._guidance is None:
            self._guidance = self._build()
        return self._guidance

    def __call__(self, frames: torch.Tensor, step: int, *, guidance_scale: float | None = None,
                 generator: torch.Generator | None = None) -> GuidanceResult:
        """The real guidance's result for ``frames (F, 3, H, W)`` in [0, 1] (built first if needed)."""
        return self.guidance()(frames, step, guidance_scale=guidance_scale, generator=generator)

    def at_scales(self, frames: torch.Tensor, step: int, guidance_scales: Sequence[float], *,
                  generator: torch.Generator | None = None) -> list[GuidanceResult]:
        """As :func:`~.base.guide_at_scales` on the real guidance (one evaluation when it can)."""
        return guide_at_scales(self.guidance(), frames, step, guidance_scales, generator=generator)
