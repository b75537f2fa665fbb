"""Guidance: what pulls the rendered frames toward the prompt.

:class:`SDSGuidance` distils a text-to-video diffusion model (Score Distillation Sampling, as in
LiveSketch); its weights load through :mod:`sketchmotion.guidance.loader`, the only module that
calls ``from_pretrained``. A guidance is called as ``guidance(frames (F, 3, H, W) in [0, 1], step,
*, guidance_scale=None, generator=None) -> GuidanceResult``. diffusers and transformers are
imported only when a model is loaded.
"""

from .base import GuidanceResult
from .loader import (
    DEFAULT_CLIP,
    DEFAULT_TEXT_TO_VIDEO,
    DEFAULT_XCLIP,
    ModelSource,
    TextToVideoComponents,
    default_dtype,
    load_clip,
    load_text_to_video,
    load_xclip,
    resolve_device,
    resolve_dtype,
    resolve_model_source,
)
from .sds import GuidanceConfig, SDSDraws, SDSGuidance

__all__ = [
    "DEFAULT_CLIP",
    "DEFAULT_TEXT_TO_VIDEO",
    "DEFAULT_XCLIP",
    "GuidanceConfig",
    "GuidanceResult",
    "ModelSource",
    "SDSDraws",
    "SDSGuidance",
    "TextToVideoComponents",
    "default_dtype",
    "load_clip",
    "load_text_to_video",
    "load_xclip",
    "resolve_device",
    "resolve_dtype",
    "resolve_model_source",
]
