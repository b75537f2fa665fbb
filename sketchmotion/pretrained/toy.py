"""The toy text-to-video prior shipped inside the package, and the defaults a model folder records.

``--model toy`` (a reserved name: a folder called ``toy`` must be given as ``./toy``) is a real
ModelScope-layout model of ~1.3 M UNet parameters trained on synthetic clips of sketches moving
in eight whole-drawing ways (:mod:`sketchmotion.toy_prior`); it knows only that vocabulary and
exists so that the pipeline can be seen and tested working from text on a CPU. A model folder may
hold :data:`DEFAULTS_FILE`: its native clip (``num_frames``, ``size``), the run settings it needs
(``optim``, ``guidance``, ``motion``, ``losses`` field values) and its ``vocabulary``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ..errors import ConfigError

TOY_MODEL = "toy"
"""The reserved ``--model`` name of the shipped toy prior."""
TOY_MODEL_DIR = Path(__file__).resolve().parent / "toy_model"
"""Where the toy prior's weights ship (package data)."""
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
