"""The toy models shipped inside the package, and the defaults a model folder records.

``--model toy`` (a reserved name: a folder called ``toy`` must be given as ``./toy``) is a real
ModelScope-layout model of ~1.3 M UNet parameters trained on synthetic clips of sketches moving
in the toy vocabulary's ways (:mod:`sketchmotion.toy_prior`); it knows only that vocabulary and
exists so that the pipeline can be seen and tested working from text on a CPU. A model folder may
hold :data:`DEFAULTS_FILE`: its native clip (``num_frames``, ``size``), the run settings it needs
(``optim``, ``guidance``, ``motion``, ``losses`` field values) and its ``vocabulary``.

``--clip-model toy`` and ``--xclip-model toy`` are the toy world's judges (:mod:`sketchmotion.toy_judges`):
a tiny ``CLIPModel`` and ``XCLIPModel`` in the real layouts, trained on the toy world's clips from
their own seeds, never on the prior's outputs, so that ``eval`` and ``ablate`` of toy runs mean
something (:data:`TOY_JUDGE_DIRS`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from ..bounded_io import read_json
from ..errors import ConfigError
from ..limits import (
    MAX_CANVAS, MAX_MODEL_CONFIG_BYTES, MAX_MODEL_FRAME_SIZE, MAX_MODEL_NUM_FRAMES, MIN_CANVAS, MIN_FRAMES, MIN_RENDER_SIZE,
)
from .layouts import DEFAULT_CLIP, DEFAULT_XCLIP

TOY_MODEL = "toy"
"""The reserved ``--model`` name of the shipped toy prior."""
TOY_MODEL_DIR = Path(__file__).resolve().parent / "toy_model"
"""Where the toy prior's weights ship (package data)."""
TOY_CLIP_DIR = Path(__file__).resolve().parent / "toy_clip"
"""Where the toy CLIP ships (``--clip-model toy``)."""
TOY_XCLIP_DIR = Path(__file__).resolve().parent / "toy_xclip"
"""Where the toy X-CLIP ships (``--xclip-model toy``)."""
TOY_DIRS = {"text-to-video model": TOY_MODEL_DIR, "CLIP model": TOY_CLIP_DIR, "X-CLIP model": TOY_XCLIP_DIR}
"""The shipped folder :data:`TOY_MODEL` names, by the kind of model asked for (a layout's ``kind``)."""
TOY_JUDGE_DIRS = {"clip": TOY_CLIP_DIR, "xclip": TOY_XCLIP_DIR}
"""The toy judges' folders by evaluation-model name."""
DEFAULTS_FILE = "sketchmotion.json"
"""The file of a model folder that records its native clip, run settings and vocabulary."""


_SETTINGS_SECTIONS = ("optim", "guidance", "motion", "losses")
"""The run-config sections a :data:`DEFAULTS_FILE` may give values of."""


def model_defaults(folder: str | Path) -> dict[str, Any]:
    """The :data:`DEFAULTS_FILE` record of a model folder (``{}`` when it has none), its top level checked.

    A bounded regular file (:data:`~sketchmotion.limits.MAX_MODEL_CONFIG_BYTES`) holding an object:
    ``num_frames`` an integer in ``[MIN_FRAMES, MAX_MODEL_NUM_FRAMES]``, ``size`` in
    ``[MIN_RENDER_SIZE, MAX_MODEL_FRAME_SIZE]``, ``canvas_size`` in ``[MIN_CANVAS, MAX_CANVAS]``,
    ``loss_weight_scale`` a finite number >= 0, ``vocabulary`` a list of texts, ``motion_kind`` a
    text, each of :data:`_SETTINGS_SECTIONS` an object (its values are checked as a run config's
    when applied: :func:`~sketchmotion.optim.model_defaults.apply_model_defaults`).

    Raises:
        ConfigError: naming the file and the first bad value.
    """
    path = Path(folder) / DEFAULTS_FILE
    if not path.exists():
        return {}
    record = read_json(path, "model settings file", MAX_MODEL_CONFIG_BYTES, ConfigError)
    if not isinstance(record, dict):
        raise ConfigError(f"{path} must hold a JSON object")
    for key, (low, high) in {"num_frames": (MIN_FRAMES, MAX_MODEL_NUM_FRAMES), "size": (MIN_RENDER_SIZE, MAX_MODEL_FRAME_SIZE),
                             "canvas_size": (MIN_CANVAS, MAX_CANVAS)}.items():
        value = record.get(key, low)
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise ConfigError(f"{path}: {key} must be an integer in [{low}, {high}], got {str(value)[:40]}")
    scale = record.get("loss_weight_scale", 1.0)
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not (math.isfinite(scale) and scale >= 0):
        raise ConfigError(f"{path}: loss_weight_scale must be a finite number >= 0, got {str(scale)[:40]}")
    vocabulary = record.get("vocabulary", [])
    if not isinstance(vocabulary, list) or not all(isinstance(entry, str) for entry in vocabulary):
        raise ConfigError(f"{path}: vocabulary must be a list of texts")
    if not isinstance(record.get("motion_kind", ""), str):
        raise ConfigError(f"{path}: motion_kind must be a text")
    for section in _SETTINGS_SECTIONS:
        if not isinstance(record.get(section, {}), dict):
            raise ConfigError(f"{path}: {section} must be an object of run settings")
    return record


def default_judges(model: str) -> tuple[str, str]:
    """``(clip, xclip)`` that score runs of the text-to-video ``model`` when none are named: the toy
    judges for the toy prior (the real CLIP / X-CLIP know nothing of its 64 px world), else the
    paper's models."""
    return (TOY_MODEL, TOY_MODEL) if str(model) == TOY_MODEL else (DEFAULT_CLIP, DEFAULT_XCLIP)
