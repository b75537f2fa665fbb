"""Run settings a model folder asks for (its native clip, guidance and optimiser values).

A small prior such as the shipped toy (``--model toy``) was trained on one clip size and needs
its own guidance scale, learning rates and step count; it records them in its folder
(:data:`~sketchmotion.pretrained.toy.DEFAULTS_FILE`). :func:`apply_model_defaults` applies them to
a run config wherever the user set nothing (and the chosen preset set nothing), so that
``animate --model toy`` works with no other option, and says what it applied.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Iterable

from ..errors import ConfigError
from ..pretrained.toy import DEFAULTS_FILE, TOY_MODEL, TOY_MODEL_DIR, model_defaults
from .config import _SECTIONS as _SECTION_CLASSES, PRESETS, RunConfig
from .config_check import check_config_data

_SECTIONS = ("optim", "guidance", "motion", "losses")


def model_folder(model: str) -> Path | None:
    """The local folder of ``model`` (the toy name or an existing folder), else None (a hub id)."""
    if model == TOY_MODEL:
        return TOY_MODEL_DIR
    path = Path(model).expanduser()
    return path if path.is_dir() else None


def _record(model: str) -> dict[str, Any]:
    """The folder's :data:`~sketchmotion.pretrained.toy.DEFAULTS_FILE` record, its run settings
    type- and range-checked as a ``config.json``'s (:mod:`.config_check`); ``{}`` for a hub id."""
    folder = model_folder(model)
    if folder is None:
        return {}
    record = model_defaults(folder)
    sections = {section: record[section] for section in _SECTIONS if section in record}
    unknown = [f"{section}.{name}" for section, values in sections.items() for name in values
               if name not in {f.name for f in dataclasses.fields(_SECTION_CLASSES[section])}]
    if unknown:
        raise ConfigError(f"{folder / DEFAULTS_FILE}: unknown setting(s) {', '.join(unknown)}")
    try:
        check_config_data(sections, _SECTION_CLASSES, RunConfig)
    except ConfigError as exc:
        raise ConfigError(f"{folder / DEFAULTS_FILE}: {exc}") from None
    return record


def model_settings(model: str, record: dict[str, Any] | None = None) -> dict[str, Any]:
    """The dotted run settings (``optim.steps`` ...) a model folder records; ``{}`` for none or a hub id."""
    record = _record(model) if record is None else record
    settings: dict[str, Any] = {}
    if "num_frames" in record:
        settings["optim.num_frames"] = record["num_frames"]
    if "size" in record:
        settings["optim.render_size"] = record["size"]
    for section in _SECTIONS:
        for name, value in (record.get(section) or {}).items():
            settings[f"{section}.{name}"] = value
    for key in ("motion_kind", "canvas_size"):
        if key in record:
            settings[key] = record[key]
    return settings


_LOSS_WEIGHTS = ("losses.lambda_length", "losses.lambda_area", "losses.lambda_arap")


def model_vocabulary(model: str) -> list[str]:
    """The prompts a model folder says it knows (``[]`` when it does not say)."""
    return list(_record(model).get("vocabulary") or [])


def apply_model_defaults(
    config: RunConfig, given: Iterable[str] = (), preset_chosen: bool = False
) -> tuple[RunConfig, dict[str, Any]]:
    """``config`` with the model folder's settings wherever nothing else decided them.

    ``given``: the dotted names the user set (they win); ``preset_chosen``: the user named the
    preset, so the values it sets win too. A record's ``loss_weight_scale`` multiplies the LA and
    ARAP weights the preset chose (those the user gave are kept as given): the paper's λ balance
    the SDS gradient of ModelScope's latents, and a smaller prior's gradient is smaller. A run that
    fits a clip (``--method video``, ``--target``) is weighed by the image loss, not by the prior's
    gradient, and keeps the preset's λ. Returns ``(new config, the settings applied)``.
    """
    given = set(given)
    preset_values = set(PRESETS[config.preset].settings()) if preset_chosen and config.preset in PRESETS else set()
    record = _record(config.model)
    applied = {key: value for key, value in model_settings(config.model, record).items()
               if key not in given and key not in preset_values}
    scale = record.get("loss_weight_scale")
    guided_by_sds = config.method == "sds" and not config.target  # a fitted clip is weighed by the image loss, not the prior
    if scale is not None and guided_by_sds:  # the preset's λ, rescaled to this prior's SDS gradient size (not the user's λ)
        for key in _LOSS_WEIGHTS:
            if key not in given:
                section, name = key.split(".")
                applied[key] = getattr(getattr(config, section), name) * float(scale)
    return (config.with_overrides(applied) if applied else config), applied


def vocabulary_warning(model: str, prompt: str) -> str | None:
    """A one-line warning when ``prompt`` has words outside the model folder's vocabulary, else None."""
    vocabulary = model_vocabulary(model)
    if not vocabulary or not prompt:
        return None
    import re

    known = {word for entry in vocabulary for word in entry.lower().split()}
    unknown = list(dict.fromkeys(word for word in re.findall(r"[a-z]+", prompt.lower()) if word not in known))
    if not unknown:
        return None
    name = "the toy prior" if model == TOY_MODEL else f"the model {model}"
    return (f"{name} knows only these prompts: {', '.join(repr(v) for v in vocabulary)}; "
            f"{', '.join(repr(w) for w in unknown)} {'is' if len(unknown) == 1 else 'are'} outside its vocabulary")


def describe_applied(model: str, applied: dict[str, Any]) -> str:
    """One short line summing up what :func:`apply_model_defaults` applied (all of it is in config.json)."""
    name = "the toy prior's" if model == TOY_MODEL else f"{model}'s"
    parts = []
    if "optim.num_frames" in applied or "optim.render_size" in applied:
        parts.append(f"{applied.get('optim.num_frames', '?')} frames at {applied.get('optim.render_size', '?')} px")
    if "optim.steps" in applied:
        parts.append(f"{applied['optim.steps']} steps")
    if "guidance.guidance_scale" in applied:
        parts.append(f"guidance {applied['guidance.guidance_scale']:g}")
    shown = {"optim.num_frames", "optim.render_size", "optim.steps", "guidance.guidance_scale"}
    rest = len([key for key in applied if key not in shown])
    if rest:
        parts.append(f"{rest} more")
    return f"using {name} own settings: {', '.join(parts)} (in config.json; any option you give wins)"
