"""Guidance: what pulls the rendered frames toward the prompt.

:class:`SDSGuidance` distils a text-to-video diffusion model (Score Distillation Sampling, as in
LiveSketch); its weights load through :mod:`sketchmotion.pretrained` (re-exported here:
:func:`load_text_to_video`, :class:`TextToVideoComponents`, :data:`DEFAULT_TEXT_TO_VIDEO`). A
guidance (the :class:`Guidance` protocol) is called as ``guidance(frames (F, 3, H, W) in [0, 1],
step, *, guidance_scale=None, generator=None) -> GuidanceResult``; :func:`guide_at_scales` asks one
for several guidance scales at once (SDS forms them from one UNet call). diffusers and
transformers are imported only when a model is loaded.
"""

from ..pretrained import DEFAULT_TEXT_TO_VIDEO, TextToVideoComponents, load_text_to_video
from .base import Guidance, GuidanceResult, guide_at_scales
from .sds import GuidanceConfig, SDSDraws, SDSGuidance

__all__ = [
    "DEFAULT_TEXT_TO_VIDEO",
    "Guidance",
    "GuidanceConfig",
    "GuidanceResult",
    "SDSDraws",
    "SDSGuidance",
    "TextToVideoComponents",
    "guide_at_scales",
    "load_text_to_video",
]
