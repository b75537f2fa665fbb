"""The configs of a text-to-video model's parts, read without weights: what the estimate counts.

:func:`model_configs` finds them offline: shipped with the package for the default model and its
relatives (:data:`MODELSCOPE_CONFIGS`, :data:`SHIPPED_CONFIGS`), the toy prior's folder for
``toy``, a local folder's own for ``--model PATH``, else the Hugging Face cache's copy (never the
network).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from ..bounded_io import read_json
from ..errors import ConfigError, InputError, MissingDependencyError
from ..limits import MAX_MODEL_CONFIG_BYTES
from ..pretrained.layouts import DEFAULT_TEXT_TO_VIDEO, RENAMED_HUB_IDS
from ..pretrained.toy import TOY_MODEL, TOY_MODEL_DIR

__all__ = ["MODELSCOPE_CONFIGS", "SHIPPED_CONFIGS", "WAN_CONFIGS", "ModelConfigs", "model_configs"]

_CONFIGS = Path(__file__).resolve().parent.parent / "pretrained" / "configs"
MODELSCOPE_CONFIGS = _CONFIGS / "modelscope"
"""The configs of ``ali-vilab/text-to-video-ms-1.7b`` shipped with the package (unet, vae,
text_encoder, scheduler): its cost is known offline, before anything is downloaded."""
WAN_CONFIGS = _CONFIGS / "wan2.1-t2v-1.3b"
"""The configs of ``Wan-AI/Wan2.1-T2V-1.3B-Diffusers`` shipped with the package (transformer, vae, text_encoder)."""
SHIPPED_CONFIGS = {
    DEFAULT_TEXT_TO_VIDEO: MODELSCOPE_CONFIGS,
    "cerspense/zeroscope_v2_576w": MODELSCOPE_CONFIGS,  # ModelScope's architecture, fine-tuned at 576 x 320
    "cerspense/zeroscope_v2_XL": MODELSCOPE_CONFIGS,
    "Wan-AI/Wan2.1-T2V-1.3B-Diffusers": WAN_CONFIGS,
}
"""Hub ids whose configs ship with sketchmotion (their native frame sizes: :data:`~sketchmotion.pretrained.families.KNOWN_MODELS`)."""


@dataclass(frozen=True)
class ModelConfigs:
    """The configs of a text-to-video model's parts, read without weights.

    ``unet``, ``vae``, ``text_encoder``: the parts' ``config.json`` as dicts (``unet``: the
    denoiser, a UNet or Wan's transformer); ``max_tokens``: the tokenizer's ``model_max_length``
    (else the text encoder's positions); ``source``: where they were read (for messages);
    ``family``: :data:`~sketchmotion.pretrained.families.FAMILIES`; ``native``: the model's own
    ``(height, width)`` when known (hub table, ``sketchmotion.json``).
    """

    model: str
    source: str
    unet: Mapping[str, Any]
    vae: Mapping[str, Any]
    text_encoder: Mapping[str, Any]
    max_tokens: int
    family: str = "modelscope"
    native: tuple[int, int] | None = None

    @property
    def vae_factor(self) -> int:
        """Pixels per latent cell: 2^(VAE blocks - 1) (8 for ModelScope), Wan's ``scale_factor_spatial`` (8)."""
        if self.family == "wan":
            return int(self.vae.get("scale_factor_spatial") or 8)
        return 2 ** (len(self.vae.get("block_out_channels", (64,))) - 1)

    @property
    def native_frame_shape(self) -> tuple[int, int] | None:
        """``(height, width)`` px of the model's frames: known, else the UNet's ``sample_size`` x the VAE factor."""
        if self.native:
            return self.native
        sample = self.unet.get("sample_size")
        if isinstance(sample, (list, tuple)):
            sample = sample[0]
        return (int(sample) * self.vae_factor,) * 2 if sample else None

    @property
    def native_frame_size(self) -> int | None:
        """The native frame side, px (256 for ModelScope; the height of a non-square model); None if unknown."""
        shape = self.native_frame_shape
        return shape[0] if shape else None


def _read_json(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise ConfigError(f"cannot estimate: {path} is missing (a text-to-video model folder has unet/, vae/ and text_encoder/ configs)")
    data = read_json(path, "model config", MAX_MODEL_CONFIG_BYTES, ConfigError)  # bounded, regular files only
    if not isinstance(data, dict):
        raise ConfigError(f"{path} must hold a JSON object")
    return data


def _max_tokens(folder: Path, text_encoder: Mapping[str, Any]) -> int:
    tokenizer = folder / "tokenizer" / "tokenizer_config.json"
    if tokenizer.is_file():
        length = _read_json(tokenizer).get("model_max_length")
        if isinstance(length, (int, float)) and 0 < length < 100_000:  # transformers' "no limit" is ~1e30
            return int(length)
    return int(text_encoder.get("max_position_embeddings", 77))


def _folder_configs(model: str, folder: Path, source: str, family: str | None = None) -> ModelConfigs:
    from ..pretrained.families import DENOISER_PART, detect_family, native_clip
    from ..pretrained.toy import model_defaults

    try:
        family = family or detect_family(folder) or "modelscope"
    except InputError as exc:
        raise ConfigError(f"cannot estimate {model}: {exc}") from None
    unet = _read_json(folder / DENOISER_PART[family] / "config.json")
    vae, text_encoder = _read_json(folder / "vae" / "config.json"), _read_json(folder / "text_encoder" / "config.json")
    native = None
    known = native_clip(model)
    recorded = model_defaults(folder)
    if known:
        native = (known[1], known[2])
    elif recorded.get("frame_size"):
        value = recorded["frame_size"]
        native = (int(value[0]), int(value[-1])) if isinstance(value, (list, tuple)) else (int(value),) * 2
    elif family == "wan" and recorded.get("size"):
        native = (int(recorded["size"]),) * 2
    max_tokens = _max_tokens(folder, text_encoder)
    if family == "wan":
        max_tokens = min(max_tokens, 512)
    return ModelConfigs(model, source, unet, vae, text_encoder, max_tokens, family, native)


def model_configs(model: str, revision: str | None = None) -> ModelConfigs:
    """The configs of ``model``: the shipped ones for the default model (and its old name),
    the toy prior's folder for ``toy``, a local folder's own, else the Hugging Face cache's copy
    (never the network).

    Raises:
        ConfigError: the configs are unknown offline (a hub id that is not cached), or a folder
            lacks ``unet/config.json``, ``vae/config.json`` or ``text_encoder/config.json``.
    """
    name = str(model).strip()
    canonical = RENAMED_HUB_IDS.get(name.lower(), name)
    if canonical in SHIPPED_CONFIGS:
        return _folder_configs(canonical, SHIPPED_CONFIGS[canonical], "configs shipped with sketchmotion")
    if name == TOY_MODEL:
        return _folder_configs(TOY_MODEL, TOY_MODEL_DIR, "the shipped toy prior")
    folder = Path(name).expanduser()
    if folder.is_dir():
        return _folder_configs(name, folder, f"folder {folder}")
    from ..errors import ModelNotFoundError
    from ..pretrained.source import resolve_model_source

    from ..pretrained.families import FAMILY_LAYOUTS
    from ..pretrained.text_to_video import choose_family

    try:
        source = resolve_model_source(name, revision, local_files_only=True, layout=FAMILY_LAYOUTS[choose_family(name)])
    except (ModelNotFoundError, MissingDependencyError) as exc:
        raise ConfigError(
            f"cannot estimate {name}: its configs are unknown offline ({exc}); pass --model PATH to a folder "
            "with its unet/, vae/ and text_encoder/ configs"
        ) from None
    return _folder_configs(name, source.path, f"the Hugging Face cache ({source.path})")

