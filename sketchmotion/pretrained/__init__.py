"""Finding and loading pretrained weights: the text-to-video prior and the evaluation's CLIP / X-CLIP.

Below both :mod:`sketchmotion.guidance` and :mod:`sketchmotion.evaluation`, which import it and
nothing of each other. A model is named by a Hugging Face hub id or a local folder;
:func:`resolve_model_source` turns either into a complete local folder (:mod:`.source`, the only
network access, off in offline mode: :mod:`.environment`), checked against its layout
(:mod:`.layouts`), and the loaders read it part by part with ``local_files_only=True``
(:mod:`.loading`, the only ``from_pretrained`` calls). diffusers and transformers are imported
only when a model is loaded.

* :mod:`.text_to_video`: :func:`load_text_to_video` -> :class:`TextToVideoComponents`.
* :mod:`.clip`: :func:`load_clip`, :func:`load_xclip` -> ``(model, processor)``;
  :func:`load_eval_model` -> :class:`EvalModel` (with the :class:`ModelSource`).
* :mod:`.toy`: the shipped toy prior (``--model toy``), the toy judges (``--clip-model toy``,
  ``--xclip-model toy``) and the defaults a model folder records.
"""

from .clip import EvalModel, load_clip, load_eval_model, load_xclip
from .environment import hub_cache_dir, library_versions, offline_requested, probe_hub, quiet_progress_bars
from .layouts import (
    CLIP_LAYOUT,
    DEFAULT_CLIP,
    DEFAULT_TEXT_TO_VIDEO,
    DEFAULT_XCLIP,
    TEXT_TO_VIDEO_LAYOUT,
    XCLIP_LAYOUT,
    Layout,
    check_folder,
    folder_weights,
)
from .source import ModelSource, resolve_model_source, select_hub_files
from .text_to_video import TextToVideoComponents, load_text_to_video
from .toy import DEFAULTS_FILE, TOY_CLIP_DIR, TOY_JUDGE_DIRS, TOY_MODEL, TOY_MODEL_DIR, TOY_XCLIP_DIR, default_judges, model_defaults

__all__ = [
    "DEFAULTS_FILE",
    "TOY_CLIP_DIR",
    "TOY_JUDGE_DIRS",
    "TOY_MODEL",
    "TOY_MODEL_DIR",
    "TOY_XCLIP_DIR",
    "default_judges",
    "model_defaults",
    "CLIP_LAYOUT",
    "DEFAULT_CLIP",
    "DEFAULT_TEXT_TO_VIDEO",
    "DEFAULT_XCLIP",
    "EvalModel",
    "Layout",
    "ModelSource",
    "TEXT_TO_VIDEO_LAYOUT",
    "TextToVideoComponents",
    "XCLIP_LAYOUT",
    "check_folder",
    "folder_weights",
    "hub_cache_dir",
    "library_versions",
    "load_clip",
    "load_eval_model",
    "load_text_to_video",
    "load_xclip",
    "offline_requested",
    "probe_hub",
    "quiet_progress_bars",
    "resolve_model_source",
    "select_hub_files",
]
