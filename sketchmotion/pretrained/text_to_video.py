"""Loading a text-to-video model (the prior of the SDS guidance), part by part, for each family.

The families (:mod:`.families`): ``modelscope`` (UNet3D + per-frame VAE + CLIP text), ``animatediff``
(SD-1.5 UNet + motion adapter = ``UNetMotionModel``, per-frame VAE, CLIP text) and ``wan``
(``WanTransformer3DModel`` + causal 3-D VAE + UMT5 text, flow matching)."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from ..device import resolve_device, resolve_dtype
from .environment import library_versions
from .families import DENOISER_PART, FAMILY_LAYOUTS, check_family, detect_family, family_of_hub_id
from .layouts import DEFAULT_TEXT_TO_VIDEO, choose_variant, read_model_json
from .loading import diffusers_kwargs, freeze, load_part, require
from .toy import TOY_MODEL, model_defaults
from .source import ModelSource, resolve_model_source


@dataclass
class TextToVideoComponents:
    """The separately loaded parts of a text-to-video model (diffusers style), of one ``family``.

    ``unet``: the denoising network, taking latents ``(B, C, f, h, w)``: ``UNet3DConditionModel``
    (modelscope), ``UNetMotionModel`` (animatediff) or ``WanTransformer3DModel`` (wan); ``vae``:
    ``AutoencoderKL`` (per frame, ``(F, 3, H, W)`` in [-1, 1]) or ``AutoencoderKLWan`` (the clip,
    ``(1, 3, F, H, W)``); ``text_encoder``: ``CLIPTextModel`` or ``UMT5EncoderModel`` (None once
    released, see :class:`~sketchmotion.guidance.sds.SDSGuidance`); ``tokenizer``; ``scheduler``:
    ``DDPMScheduler`` (its ``alphas_cumprod`` define the noise levels) or, for flow matching, the
    folder's own flow scheduler. All models are in eval mode with ``requires_grad`` off, on
    ``device`` in ``dtype``.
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
    family: str = "modelscope"
    """The prior family (:data:`~.families.FAMILIES`)."""

    def describe(self) -> dict[str, Any]:
        """JSON-ready identification for run configs and reports."""
        return {
            "model": self.model_id,
            "revision": self.revision,
            "family": self.family,
            "classes": {
                name: type(module).__name__
                for name, module in (("unet", self.unet), ("vae", self.vae), ("text_encoder", self.text_encoder),
                                     ("tokenizer", self.tokenizer), ("scheduler", self.scheduler))
                if module is not None
            },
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


def choose_family(model: str | os.PathLike, family: str | None = None) -> str:
    """The family to load ``model`` (hub id or folder) as: ``family`` when given, else detected
    from the folder (:func:`~.families.detect_family`), else known for the hub id, else ``modelscope``."""
    if family is not None:
        return check_family(family)
    name = os.fspath(model).strip()
    if name == TOY_MODEL:
        return "modelscope"
    path = Path(name).expanduser()
    if path.is_dir():
        return detect_family(path) or "modelscope"
    return family_of_hub_id(name) or _cached_hub_family(name) or "modelscope"


def _cached_hub_family(model_id: str) -> str | None:
    """The family named by a hub model's ``model_index.json`` when the cache holds it (no network)."""
    try:
        from huggingface_hub import try_to_load_from_cache

        from .environment import hub_cache_dir

        cached = try_to_load_from_cache(model_id, "model_index.json", cache_dir=hub_cache_dir())
    except (ImportError, OSError, ValueError):
        return None
    if not isinstance(cached, str):
        return None
    try:
        return detect_family(Path(cached).parent)
    except Exception:  # an unreadable cached index only means "unknown": the layout check reports it
        return None


def resolve_text_to_video(
    model: str | os.PathLike, device: str | torch.device = "auto", dtype: str | torch.dtype | None = None,
    revision: str | None = None, local_files_only: bool | None = None, family: str | None = None,
) -> tuple[ModelSource, str, torch.device, torch.dtype]:
    """``(source, family, device, dtype)`` of a text-to-video model before any weight is read: the
    complete local folder (:func:`~.source.resolve_model_source` with the family's layout, fp16
    weights preferred for a float16 dtype), the family (:func:`choose_family`), the device and dtype."""
    torch_device = resolve_device(device)
    torch_dtype = resolve_dtype(dtype, torch_device)
    family = choose_family(model, family)
    source = resolve_model_source(model, revision, local_files_only, layout=FAMILY_LAYOUTS[family],
                                  prefer_fp16=torch_dtype == torch.float16)
    return source, family, torch_device, torch_dtype


def load_text_to_video(
    model: str | os.PathLike | ModelSource = DEFAULT_TEXT_TO_VIDEO,
    device: str | torch.device = "auto",
    dtype: str | torch.dtype | None = None,
    revision: str | None = None,
    variant: str | None = "auto",
    *,
    local_files_only: bool | None = None,
    family: str | None = None,
    text: bool = True,
) -> TextToVideoComponents:
    """Load the denoiser, VAE, text encoder, tokenizer and scheduler of a text-to-video model one by one.

    ``model``: hub id, folder or an already resolved :class:`ModelSource`. ``family``: one of
    :data:`~.families.FAMILIES`, or None to detect it (:func:`choose_family`). ``dtype``: None/"auto"
    = float16 on CUDA, float32 elsewhere. ``variant``: "auto" (fp16 weights for a float16 dtype
    when present), "fp16" (required) or None (full-precision weights required). ``text=False``
    leaves the text encoder and tokenizer unread (both None): for a guidance whose prompt
    embeddings are already known (:mod:`sketchmotion.guidance.prompt_cache`). No pipeline class
    is used (ModelScope's ``TextToVideoSDPipeline`` is deprecated).
    """
    if isinstance(model, ModelSource):
        torch_device = resolve_device(device)
        torch_dtype = resolve_dtype(dtype, torch_device)
        source = model
        family = next((name for name, layout in FAMILY_LAYOUTS.items() if layout is source.layout), "modelscope")
    else:
        source, family, torch_device, torch_dtype = resolve_text_to_video(model, device, dtype, revision, local_files_only, family)
    diffusers = require("diffusers")
    transformers = require("transformers") if text else None
    denoiser_part = DENOISER_PART[family]
    variants = {}
    for part in source.layout.parts:
        if part.weights:
            variants[part.name] = choose_variant(source.variants(part.name), torch_dtype, variant)
    extra = diffusers_kwargs()

    def diffusers_part(part: str, cls: Any) -> Any:
        # a model that keeps some modules in float32 (Wan's transformer) needs diffusers' default loading
        kwargs = {} if getattr(cls, "_keep_in_fp32_modules", None) else extra
        return load_part(source, part, cls, dtype=torch_dtype, variant=variants[part], **kwargs)

    if family == "modelscope":
        unet = diffusers_part("unet", diffusers.UNet3DConditionModel)
    elif family == "animatediff":
        unet = _load_motion_unet(source, diffusers, diffusers_part)
    else:
        unet = diffusers_part("transformer", diffusers.WanTransformer3DModel)
    text_encoder = tokenizer = None
    if family == "wan":
        vae = diffusers_part("vae", diffusers.AutoencoderKLWan)
        if text:
            text_encoder = load_part(source, "text_encoder", transformers.UMT5EncoderModel, dtype=torch_dtype,
                                     variant=variants["text_encoder"])
            tokenizer = load_part(source, "tokenizer", transformers.AutoTokenizer)
        scheduler = load_part(source, "scheduler", _flow_scheduler_class(source, diffusers))
    else:
        vae = diffusers_part("vae", diffusers.AutoencoderKL)
        if text:
            text_encoder = load_part(
                source, "text_encoder", transformers.CLIPTextModel, dtype=torch_dtype, variant=variants["text_encoder"]
            )
            tokenizer = load_part(source, "tokenizer", transformers.CLIPTokenizer)
        scheduler = load_part(source, "scheduler", diffusers.DDPMScheduler)
    if denoiser_part != "unet":
        variants["unet"] = variants.pop(denoiser_part)
    return TextToVideoComponents(
        unet=freeze(unet, torch_device),
        vae=freeze(vae, torch_device),
        text_encoder=freeze(text_encoder, torch_device) if text_encoder is not None else None,
        tokenizer=tokenizer,
        scheduler=scheduler,
        model_id=source.model_id,
        revision=source.revision,
        path=source.path,
        device=torch_device,
        dtype=torch_dtype,
        variants=variants,
        defaults=model_defaults(source.path),
        family=family,
    )


def _load_motion_unet(source: ModelSource, diffusers: Any, diffusers_part: Any) -> Any:
    """AnimateDiff's ``UNetMotionModel``: saved whole in ``unet/``, or an SD-1.5 ``UNet2DConditionModel``
    there combined with ``motion_adapter/`` (``UNetMotionModel.from_unet2d``)."""
    config = read_model_json(source.path / "unet" / "config.json", "UNet config")
    if isinstance(config, dict) and config.get("_class_name") == "UNet2DConditionModel":
        unet2d = diffusers_part("unet", diffusers.UNet2DConditionModel)
        adapter = diffusers_part("motion_adapter", diffusers.MotionAdapter)
        return diffusers.UNetMotionModel.from_unet2d(unet2d, adapter).to(unet2d.dtype)
    return diffusers_part("unet", diffusers.UNetMotionModel)


_FLOW_SCHEDULERS = ("FlowMatchEulerDiscreteScheduler", "UniPCMultistepScheduler", "DPMSolverMultistepScheduler")


def _flow_scheduler_class(source: ModelSource, diffusers: Any) -> Any:
    """The flow-matching scheduler class the folder's ``scheduler_config.json`` names (Wan ships UniPC
    with flow sigmas), or ``FlowMatchEulerDiscreteScheduler``."""
    config = read_model_json(source.path / "scheduler" / "scheduler_config.json", "scheduler config")
    name = config.get("_class_name") if isinstance(config, dict) else None
    return getattr(diffusers, name if name in _FLOW_SCHEDULERS else "FlowMatchEulerDiscreteScheduler")
