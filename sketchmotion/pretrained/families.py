"""Families of text-to-video priors: which classes make one, what a folder of it holds, and how to tell.

Three families, one per way a video diffusion model is put together in diffusers:

* ``modelscope``: ``UNet3DConditionModel`` + per-frame ``AutoencoderKL`` + CLIP text encoder, a
  DDPM noise process (ε prediction). ModelScope text-to-video and the ZeroScope v2 models.
* ``animatediff``: an SD-1.5 ``UNet2DConditionModel`` with a ``MotionAdapter`` = ``UNetMotionModel``,
  the SD-1.5 VAE (per frame) and CLIP text encoder, a DDPM noise process. The folder is what
  ``AnimateDiffPipeline.save_pretrained`` writes (``unet/`` holds a ``UNetMotionModel``, or a
  ``UNet2DConditionModel`` that is combined with ``motion_adapter/`` when loaded).
* ``wan``: ``WanTransformer3DModel`` + the causal 3-D ``AutoencoderKLWan`` (8x spatial, 4x temporal
  compression: ``(F - 1) // 4 + 1`` latent frames, latents normalised per channel) + UMT5 text
  encoder, flow matching (the model predicts the velocity ``ε - z``). Wan 2.1 T2V.

A folder's family is read from ``model_index.json`` (``_class_name``, or the class its ``unet`` /
``transformer`` entry names), else from the denoiser's own ``config.json``; a hub id is looked up in
:data:`KNOWN_MODELS` (or its cached ``model_index.json``); ``--prior-family`` overrides all of it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

from ..errors import ConfigError, InputError
from .layouts import _TOKENIZER_FILES, DEFAULT_TEXT_TO_VIDEO, TEXT_TO_VIDEO_LAYOUT, Layout, Part, read_model_json

from ..names import FAMILIES  # the prior families sketchmotion can load (--prior-family)

ANIMATEDIFF_LAYOUT = Layout(
    kind="AnimateDiff text-to-video model",
    parts=(
        Part("unet", "unet", (("config.json",),), weights="diffusers"),
        Part("motion_adapter", "motion_adapter", (("config.json",),), weights="diffusers"),
        Part("vae", "vae", (("config.json",),), weights="diffusers"),
        Part("text_encoder", "text_encoder", (("config.json",),), weights="transformers"),
        Part("tokenizer", "tokenizer", _TOKENIZER_FILES),
        Part("scheduler", "scheduler", (("scheduler_config.json",),)),
    ),
    default_id="a folder written by AnimateDiffPipeline.save_pretrained",
)
WAN_LAYOUT = Layout(
    kind="Wan text-to-video model",
    parts=(
        Part("transformer", "transformer", (("config.json",),), weights="diffusers"),
        Part("vae", "vae", (("config.json",),), weights="diffusers"),
        Part("text_encoder", "text_encoder", (("config.json",),), weights="transformers"),
        Part("tokenizer", "tokenizer", _TOKENIZER_FILES + (("spiece.model",),)),
        Part("scheduler", "scheduler", (("scheduler_config.json",),)),
    ),
    default_id="Wan-AI/Wan2.1-T2V-1.3B-Diffusers",
)

FAMILY_LAYOUTS: Mapping[str, Layout] = {"modelscope": TEXT_TO_VIDEO_LAYOUT, "animatediff": ANIMATEDIFF_LAYOUT, "wan": WAN_LAYOUT}
"""The folder layout of each family."""

DENOISER_PART: Mapping[str, str] = {"modelscope": "unet", "animatediff": "unet", "wan": "transformer"}
"""The part (subfolder) of each family that holds the denoising network."""

_PIPELINE_FAMILIES = {
    "TextToVideoSDPipeline": "modelscope", "VideoToVideoSDPipeline": "modelscope",
    "AnimateDiffPipeline": "animatediff", "AnimateDiffVideoToVideoPipeline": "animatediff",
    "WanPipeline": "wan", "WanVideoToVideoPipeline": "wan",
}
_DENOISER_FAMILIES = {
    "UNet3DConditionModel": "modelscope", "UNetMotionModel": "animatediff", "UNet2DConditionModel": "animatediff",
    "WanTransformer3DModel": "wan",
}


@dataclass(frozen=True)
class KnownModel:
    """A hub model sketchmotion knows: its family, native clip (frames, height, width px), size on disk
    (GB, the weights one run downloads at float16) and what it is."""

    family: str
    frames: int
    height: int
    width: int
    download_gb: float
    note: str


KNOWN_MODELS: Mapping[str, KnownModel] = {
    DEFAULT_TEXT_TO_VIDEO: KnownModel("modelscope", 16, 256, 256, 3.5, "ModelScope T2V 1.7 B (LiveSketch's prior; watermark)"),
    "cerspense/zeroscope_v2_576w": KnownModel("modelscope", 24, 320, 576, 3.5, "ZeroScope v2 576w (ModelScope fine-tune, no watermark)"),
    "cerspense/zeroscope_v2_XL": KnownModel("modelscope", 24, 576, 1024, 3.5, "ZeroScope v2 XL (1024x576 upscaler of 576w)"),
    "Wan-AI/Wan2.1-T2V-1.3B-Diffusers": KnownModel("wan", 81, 480, 832, 15.0, "Wan 2.1 T2V 1.3 B (flow matching, UMT5-XXL)"),
    "Wan-AI/Wan2.1-T2V-14B-Diffusers": KnownModel("wan", 81, 720, 1280, 35.0, "Wan 2.1 T2V 14 B"),
}
"""Hub ids whose family and native clip are known without reading the repository."""


def _read_json(path: Path) -> dict:
    record = read_model_json(path)  # bounded, regular files only
    return record if isinstance(record, dict) else {}


def detect_family(path: str | Path) -> str | None:
    """The family of the model folder ``path`` (None when nothing in it says).

    Order: ``model_index.json``'s ``_class_name``, then the class of its ``unet`` / ``transformer``
    entry, then ``unet/config.json`` or ``transformer/config.json``'s ``_class_name``.

    Raises:
        InputError: the folder names a pipeline or denoiser of no known family.
    """
    path = Path(path)
    index_file = path / "model_index.json"
    if index_file.is_file():
        index = _read_json(index_file)
        name = index.get("_class_name")
        if name in _PIPELINE_FAMILIES:
            return _PIPELINE_FAMILIES[name]
        for key in ("unet", "transformer"):
            entry = index.get(key)
            if isinstance(entry, list) and len(entry) == 2 and entry[1] is not None:
                if entry[1] in _DENOISER_FAMILIES:
                    return _DENOISER_FAMILIES[entry[1]]
                raise InputError(
                    f"{path} is not a text-to-video model sketchmotion can load: its model_index.json names {key} "
                    f"{entry[1]} (known: {', '.join(sorted(_DENOISER_FAMILIES))}); pass --model with one of the families "
                    f"{', '.join(FAMILIES)}"
                )
    for sub in ("unet", "transformer"):
        config = path / sub / "config.json"
        if config.is_file():
            name = _read_json(config).get("_class_name")
            if name in _DENOISER_FAMILIES:
                return _DENOISER_FAMILIES[name]
    return None


def check_family(family: str) -> str:
    """``family`` if it is one of :data:`FAMILIES`, else a :class:`ConfigError` naming them."""
    if family not in FAMILIES:
        raise ConfigError(f"unknown prior family {family!r}; choose one of {', '.join(FAMILIES)}")
    return family


def family_of_hub_id(model_id: str) -> str | None:
    """The family of a hub id from :data:`KNOWN_MODELS` (None for other ids)."""
    known = KNOWN_MODELS.get(model_id)
    return known.family if known else None


def native_clip(model_id: str) -> tuple[int, int, int] | None:
    """``(frames, height, width)`` of a known hub model (None for other ids)."""
    known = KNOWN_MODELS.get(model_id)
    return (known.frames, known.height, known.width) if known else None


def valid_frame_counts(family: str, num_frames: int, max_frames: int | None = None) -> list[int]:
    """The frame counts nearest ``num_frames`` that ``family`` takes (``[num_frames]`` when it is valid).

    Wan's causal VAE takes ``F = 4k + 1`` (the first frame alone, then groups of four); AnimateDiff's
    motion modules take at most ``max_frames`` (their positional table); ModelScope takes any count.
    """
    if family == "wan":
        if num_frames >= 1 and (num_frames - 1) % 4 == 0:
            return [num_frames]
        below = (num_frames - 1) // 4 * 4 + 1
        return sorted({max(1, below), below + 4})
    if max_frames is not None and num_frames > max_frames:
        return [max_frames]
    return [num_frames]


def check_frame_count(family: str, num_frames: int, max_frames: int | None = None) -> None:
    """Raise a one-line :class:`InputError` naming the nearest valid counts when ``family`` cannot take ``num_frames``."""
    valid = valid_frame_counts(family, num_frames, max_frames)
    if valid != [num_frames]:
        if family == "wan":
            why = "Wan's VAE needs 4k + 1 frames"
        else:
            why = f"this {family} model's motion modules take at most {max_frames} frames"
        raise InputError(f"--frames {num_frames}: {why}; use --frames {' or '.join(str(v) for v in valid)}")
