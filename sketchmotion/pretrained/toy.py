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

import json
from pathlib import Path
from typing import Any

from ..errors import ConfigError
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


def model_defaults(folder: str | Path) -> dict[str, Any]:
    """The :data:`DEFAULTS_FILE` record of a model folder (``{}`` when it has none)."""
    path = Path(folder) / DEFAULTS_FILE
    if not path.is_file():
        return {}
    try:
        record = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ConfigError(f"cannot read {path}: {exc}") from None
    if not isinstance(record, dict):
        raise ConfigError(f"{path} must hold a JSON object")
    return record


def default_judges(model: str) -> tuple[str, str]:
    """``(clip, xclip)`` that score runs of the text-to-video ``model`` when none are named: the toy
    judges for the toy prior (the real CLIP / X-CLIP know nothing of its 64 px world), else the
    paper's models."""
    return (TOY_MODEL, TOY_MODEL) if str(model) == TOY_MODEL else (DEFAULT_CLIP, DEFAULT_XCLIP)
