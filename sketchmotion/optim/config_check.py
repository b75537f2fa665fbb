"""Checking a saved ``config.json`` before it becomes a :class:`~sketchmotion.optim.RunConfig`.

A run folder is shared data: its ``config.json`` decides how much memory and time ``--resume``
commits (``num_frames`` 100000 or ``motion.hidden`` 200000 would pass 5 GB) and what the run
reads. :func:`check_config_data` takes the parsed JSON object and returns it with every field of
every section checked against its declared type (the dataclass annotations: ``int``, ``float``,
``bool``, ``str``, ``Literal``, ``X | None``, ``tuple[...]``, ``dict[str, str]``) and, for the
numbers, the range of :data:`RANGES` -- the CLI options' own (:mod:`sketchmotion.limits`). A bool
is not an integer, an integer is a number, floats are finite. The first bad field is one
:class:`~sketchmotion.errors.ConfigError` line naming it (CLI exit code 2).
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from typing import Any, Literal, Mapping, Union

from ..errors import ConfigError
from ..limits import (
    MAX_CANVAS, MAX_FRAMES, MAX_MOTION_HIDDEN, MAX_REFINE_STEPS, MAX_RENDER_SIZE, MAX_SAMPLE_STEPS, MAX_SEED, MAX_TIMESTEP,
    MIN_CANVAS, MIN_FPS, MIN_FRAMES, MIN_RENDER_SIZE,
)

_NON_NEGATIVE = (0, None)
RANGES: Mapping[str, tuple[float | None, float | None]] = {
    "canvas_size": (MIN_CANVAS, MAX_CANVAS),
    "fps": (MIN_FPS, None),
    "max_segment_length": (1, None),
    "optim.steps": _NON_NEGATIVE,
    "optim.num_frames": (MIN_FRAMES, MAX_FRAMES),
    "optim.render_size": (MIN_RENDER_SIZE, MAX_RENDER_SIZE),
    "optim.min_width": (0.0, 64.0),
    "optim.seed": (0, MAX_SEED),
    "optim.checkpoint_every": (1, None),
    "optim.lr_local": _NON_NEGATIVE,
    "optim.lr_global": _NON_NEGATIVE,
    "optim.guidance_scale_local": _NON_NEGATIVE,
    "optim.guidance_scale_global": _NON_NEGATIVE,
    "optim.adam_betas": (0, 1),
    "optim.adam_eps": _NON_NEGATIVE,
    "optim.lr_init": _NON_NEGATIVE,
    "optim.lr_final": _NON_NEGATIVE,
    "optim.lr_delay_mult": _NON_NEGATIVE,
    "optim.lr_delay_steps": _NON_NEGATIVE,
    "optim.refine_steps": (0, MAX_REFINE_STEPS),
    "optim.refine_lr": _NON_NEGATIVE,
    "optim.refine_fidelity": _NON_NEGATIVE,
    "optim.grad_clip": _NON_NEGATIVE,
    "optim.edge_start": _NON_NEGATIVE,
    "optim.edge_end": _NON_NEGATIVE,
    "motion.hidden": (2, MAX_MOTION_HIDDEN),
    "motion.seed": (0, MAX_SEED),
    "motion.max_parameters": (1, None),
    "losses.lambda_length": _NON_NEGATIVE,
    "losses.lambda_area": _NON_NEGATIVE,
    "losses.lambda_arap": _NON_NEGATIVE,
    "losses.reference_canvas": (1, MAX_CANVAS),
    "guidance.guidance_scale": _NON_NEGATIVE,
    "guidance.t_min": (0, MAX_TIMESTEP - 1),
    "guidance.t_max": (1, MAX_TIMESTEP),
    "guidance.render_size": (MIN_RENDER_SIZE, MAX_RENDER_SIZE),
    "guidance.vae_chunk": (1, MAX_FRAMES),
    "guidance.encode_chunk": (1, MAX_FRAMES),
    "guidance.crop_scale": (0, 1),
    "guidance.crop_ratio": (0, 100),
    "generation.strength": (0.01, 1.0),
    "generation.steps": (1, MAX_SAMPLE_STEPS),
    "generation.guidance_scale": _NON_NEGATIVE,
}
"""``[low, high]`` (None: unbounded) of the numeric settings, by dotted name; a tuple's bounds
apply to each of its numbers. The CLI options' ranges where there is an option."""


def check_config_data(data: Mapping[str, Any], sections: Mapping[str, type], top_level: type) -> dict[str, Any]:
    """``data`` (a parsed ``config.json``) with every known field type- and range-checked and
    converted (JSON arrays to tuples, integers of float fields to floats).

    ``sections``: section name -> dataclass (``{"optim": OptimConfig, ...}``); ``top_level``: the
    dataclass of the top-level fields (:class:`~sketchmotion.optim.RunConfig`). Unknown keys and
    sections that are not objects are left to the caller (which names them all at once).

    Raises:
        ConfigError: the first field of the wrong type or out of range, named ``section.field``.
    """
    checked: dict[str, Any] = {}
    top_hints = _hints(top_level)
    for key, value in data.items():
        if key in sections and isinstance(value, Mapping):
            hints = _hints(sections[key])
            checked[key] = {name: _checked(item, hints[name], f"{key}.{name}") if name in hints else item
                            for name, item in value.items()}
        elif key in top_hints and key not in sections:
            checked[key] = _checked(value, top_hints[key], key)
        else:
            checked[key] = value
    return checked


def _hints(cls: type) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def _checked(value: Any, hint: Any, name: str) -> Any:
    parsed = _parse(value, hint, name)
    bounds = RANGES.get(name)
    if bounds is not None:
        for number in _numbers(parsed):
            low, high = bounds
            if (low is not None and number < low) or (high is not None and number > high):
                span = f"in [{low}, {high}]" if high is not None else f">= {low}"
                raise ConfigError(f"{name} must be {span}, got {_shown(number)}")
    return parsed


def _numbers(value: Any) -> list[float]:
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return []
    if isinstance(value, (int, float)):
        return [value]
    if isinstance(value, tuple):
        return [number for item in value for number in _numbers(item)]
    return []


def _parse(value: Any, hint: Any, name: str) -> Any:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any:
        return value
    if origin in (Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        for option in (arg for arg in args if arg is not type(None)):
            try:
                return _parse(value, option, name)
            except ConfigError:
                continue
        raise ConfigError(f"{name} must be {_describe(hint)}, got {_shown(value)}")
    if origin is Literal:
        if isinstance(value, str) and value in args:
            return value
        raise ConfigError(f"{name} must be one of {', '.join(map(str, args))}, got {_shown(value)}")
    if hint is bool:
        if isinstance(value, bool):
            return value
    elif hint is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif hint is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            try:
                number = float(value)
            except OverflowError:
                number = math.inf
            if math.isfinite(number):
                return number
    elif hint is str:
        if isinstance(value, str):
            return value
    elif origin is tuple:
        if isinstance(value, (list, tuple)):
            items = args[:1] * len(value) if len(args) == 2 and args[1] is Ellipsis else args
            if len(items) == len(value):
                return tuple(_parse(item, item_hint, name) for item, item_hint in zip(value, items))
    elif origin is dict:
        if isinstance(value, dict):
            key_hint, value_hint = args
            return {_parse(key, key_hint, name): _parse(item, value_hint, name) for key, item in value.items()}
    else:
        raise TypeError(f"config_check: no rule for {hint!r} ({name})")  # a new field type: a programming error
    raise ConfigError(f"{name} must be {_describe(hint)}, got {_shown(value)}")


def _describe(hint: Any) -> str:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (Union, types.UnionType):
        return " or ".join("null" if arg is type(None) else _describe(arg) for arg in args)
    if origin is Literal:
        return "one of " + ", ".join(map(str, args))
    if origin is tuple:
        return f"a list of {len(args)} " + ("numbers" if all(arg in (int, float) for arg in args) else "values")
    if origin is dict:
        return "an object of texts"
    return {bool: "true or false", int: "an integer", float: "a finite number", str: "a text"}.get(hint, str(hint))


def _shown(value: Any) -> str:
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 10**12:
        return f"an integer of {len(str(abs(value)))} digits"
    text = repr(value)
    return text if len(text) <= 40 else text[:39] + "…"
