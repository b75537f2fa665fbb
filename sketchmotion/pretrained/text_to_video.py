"""Loading a ModelScope-style text-to-video model (the prior of the SDS guidance), part by part."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from ..device import resolve_device, resolve_dtype
from .environment import library_versions
from .layouts import DEFAULT_TEXT_TO_VIDEO, TEXT_TO_VIDEO_LAYOUT, choose_variant
from .loading import diffusers_kwargs, freeze, load_part, require
from .toy import model_defaults
from .source import ModelSource, resolve_model_source


@dataclass
class TextToVideoComponents:
    """The separately loaded parts of a ModelScope-style text-to-video model (diffusers style).

    ``unet``: ``UNet3DConditionModel`` taking latents ``(B, C, F, h, w)``; ``vae``:
    ``AutoencoderKL`` (frames ``(F, 3, H, W)`` in [-1, 1]); ``text_encoder``: ``CLIPTextModel``
    (None once released, see :class:`~sketchmotion.guidance.sds.SDSGuidance`); ``tokenizer``;
    ``scheduler``: ``DDPMScheduler`` (its ``alphas_cumprod`` define the noise levels).
    All models are in eval mode with ``requires_grad`` off, on ``device`` in ``dtype``.
    """

    unet: Any
    vae: Any
    text_encoder: Any
    tokenizer: Any
    scheduler: Any
    model_id: str
    revision: str | None
    path: Path | None = None
    device: torch.device = field(default_factory=lambda: torch.device("cpu"))
    dtype: torch.dtype = torch.float32
    variants: dict[str, str | None] = field(default_factory=dict)
    defaults: dict[str, Any] = field(default_factory=dict)
    """The folder's recorded native clip, run settings and vocabulary (:func:`~.toy.model_defaults`)."""

    def describe(self) -> dict[str, Any]:
        """JSON-ready identification for run configs and reports."""
        return {
            "model": self.model_id,
            "revision": self.revision,
            "path": str(self.path) if self.path else None,
            "device": str(self.device),
            "dtype": str(self.dtype).removeprefix("torch."),
            "variants": dict(self.variants),
            "parameters": {
                name: sum(p.numel() for p in module.parameters())
                for name, module in (("unet", self.unet), ("vae", self.vae), ("text_encoder", self.text_encoder))
                if module is not None
            },
            "versions": library_versions(),
        }


def load_text_to_video(
    model: str | os.PathLike | ModelSource = DEFAULT_TEXT_TO_VIDEO,
    device: str | torch.device = "auto",
    dtype: str | torch.dtype | None = None,
    revision: str | None = None,
    variant: str | None = "auto",
    *,
    local_files_only: bool | None = None,
) -> TextToVideoComponents:
    """Load UNet3DConditionModel, AutoencoderKL, CLIPTextModel, CLIPTokenizer and DDPMScheduler one by one.

    ``model``: hub id, folder or an already resolved :class:`ModelSource`. ``dtype``: None/"auto"
    = float16 on CUDA, float32 elsewhere. ``variant``: "auto" (fp16 weights for a float16 dtype
    when present), "fp16" (required) or None (full-precision weights required). The deprecated
    ``TextToVideoSDPipeline`` is not used.
    """
    torch_device = resolve_device(device)
    torch_dtype = resolve_dtype(dtype, torch_device)
    if isinstance(model, ModelSource):
        source = model
    else:
        source = resolve_model_source(
            model, revision, local_files_only, layout=TEXT_TO_VIDEO_LAYOUT, prefer_fp16=torch_dtype == torch.float16
        )
    diffusers = require("diffusers")
    transformers = require("transformers")
    variants = {}
    for part in ("unet", "vae", "text_encoder"):
        variants[part] = choose_variant(source.variants(part), torch_dtype, variant)
    extra = diffusers_kwargs()
    unet = load_part(source, "unet", diffusers.UNet3DConditionModel, dtype=torch_dtype, variant=variants["unet"], **extra)
    vae = load_part(source, "vae", diffusers.AutoencoderKL, dtype=torch_dtype, variant=variants["vae"], **extra)
    text_encoder = load_part(
        source, "text_encoder", transformers.CLIPTextModel, dtype=torch_dtype, variant=variants["text_encoder"]
    )
    tokenizer = load_part(source, "tokenizer", transformers.CLIPTokenizer)
    scheduler = load_part(source, "scheduler", diffusers.DDPMScheduler)
    return TextToVideoComponents(
        unet=freeze(unet, torch_device),
        vae=freeze(vae, torch_device),
        text_encoder=freeze(text_encoder, torch_device),
        tokenizer=tokenizer,
        scheduler=scheduler,
        model_id=source.model_id,
        revision=source.revision,
        path=source.path,
        device=torch_device,
        dtype=torch_dtype,
        variants=variants,
        defaults=model_defaults(source.path),
    )

