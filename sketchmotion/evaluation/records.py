"""The records of an evaluation and how they are read and written.

:class:`Evaluation` is the score of one result (what :func:`~.evaluate.score` returns); its field
names are the keys of ``sketchmotion eval --json`` and of every ``results.jsonl`` line, so
:meth:`Evaluation.to_dict` writes the same JSON as before it was typed. :class:`ManifestEntry` and
:func:`read_manifest` read the manifests of ``eval --manifest`` and ``ablate``; :func:`to_json` is
the strict JSON (no NaN) every evaluation file is written with.
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..bounded_io import parse_json, read_text
from ..errors import InputError
from ..limits import MAX_MANIFEST_BYTES, MAX_SEED
from .motion_metrics import MOTION_METRIC_KEYS

CONSISTENCY = "sketch_to_video_consistency"
ALIGNMENT = "text_to_video_alignment"
MOTION = "motion"


def table_metrics(consistency: float | None, alignment: float | None, motion: Mapping[str, Any] | None) -> dict[str, float | None]:
    """``{metric: value}`` of the table: the two model scores, then the scalars of a motion-metrics dict."""
    values: dict[str, float | None] = {CONSISTENCY: consistency, ALIGNMENT: alignment}
    for key in MOTION_METRIC_KEYS:
        values[key] = (motion or {}).get(key)
    return values


@dataclass
class FrameSample:
    """The frames a result was scored on: how many, their size and background, X-CLIP's picks."""

    count: int
    size: int
    background: str = "white"
    xclip_indices: list[int] = field(default_factory=list)


@dataclass
class Evaluation:
    """Every metric of one result. A metric that could not be computed is None, its reason in ``skipped``.

    ``kind``: ``"run"``, ``"animation"`` or ``"video"``; ``method``: the preset recorded in the
    result (or the manifest's method); ``motion``: the :func:`~.motion_metrics.motion_metrics`
    dict (sketchmotion results only); ``models``: ids, revisions, folders and library versions
    (None where a batch records them once).
    """

    result: str
    kind: str
    sketch: str | None
    prompt: str | None
    method: str | None
    sketch_to_video_consistency: float | None
    text_to_video_alignment: float | None
    motion: dict[str, Any] | None
    skipped: dict[str, str]
    frames: FrameSample
    models: dict[str, Any] | None = None

    def metrics(self) -> dict[str, float | None]:
        """The table's numbers: the two model scores and the motion scalars (None when skipped)."""
        return table_metrics(self.sketch_to_video_consistency, self.text_to_video_alignment, self.motion)

    def model_name(self, which: str) -> str:
        """The id or folder of model ``which`` (``"clip"``, ``"xclip"``) as recorded, ``""`` if unknown."""
        entry = (self.models or {}).get(which)
        return str(entry.get("model", "")) if isinstance(entry, Mapping) else ""

    def to_dict(self) -> dict[str, Any]:
        """The JSON of ``eval --json`` (``models`` left out when None)."""
        data = dataclasses.asdict(self)
        if self.models is None:
            data.pop("models")
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "Evaluation":
        """Read back :meth:`to_dict` (extra keys, such as a results row's, are ignored)."""
        frames = data.get("frames") or {}
        return cls(
            result=str(data.get("result", "")),
            kind=str(data.get("kind", "")),
            sketch=data.get("sketch"),
            prompt=data.get("prompt"),
            method=data.get("method"),
            sketch_to_video_consistency=data.get(CONSISTENCY),
            text_to_video_alignment=data.get(ALIGNMENT),
            motion=data.get(MOTION),
            skipped=dict(data.get("skipped") or {}),
            frames=FrameSample(**frames),
            models=data.get("models"),
        )


# ----------------------------------------------------------------------------------------------
# Manifests


@dataclass
class ManifestEntry:
    """One line of a manifest; paths are resolved against the manifest's folder."""

    result: Path | None
    sketch: Path | None
    prompt: str | None
    method: str | None
    line: int
    name: str | None = None
    seed: int | None = None
    """``batch`` / ``ablate``: this line's seed (None: the command's ``--seed``)."""


def read_manifest(path: str | os.PathLike, *, require: Sequence[str] = ("result",)) -> list[ManifestEntry]:
    """Read a manifest: JSON Lines (any suffix but ``.json``) of ``{"result", "sketch", "prompt",
    "method", "name", "seed"}`` (every key optional unless in ``require``), or a ``.json`` file holding
    one object ``{sketch path: prompt}`` like ``examples/prompts.json``.

    Blank lines and lines starting with ``#`` are ignored. Relative paths are relative to the
    manifest's folder. ``name`` (optional) names the run folder ``batch`` / ``ablate`` write
    (default: the sketch's file stem); ``seed`` (optional, an integer >= 0) is the seed of that
    line's runs. Files named by ``result`` and ``sketch`` must exist. Raises :class:`InputError`
    naming the line.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"manifest not found: {path}")
    text = read_text(path, "manifest", MAX_MANIFEST_BYTES)  # a regular file: a FIFO is refused, not waited on
    base = path.parent
    records: list[tuple[int, Any]] = []
    if path.suffix.lower() == ".json":  # {sketch path: prompt}, like examples/prompts.json
        mapping = parse_json(text, str(path))
        if not isinstance(mapping, dict) or not all(isinstance(value, str) for value in mapping.values()):
            raise InputError(f"{path}: a .json manifest must be an object {{sketch path: prompt}}; use .jsonl for lines")
        records = [(index + 1, {"sketch": key, "prompt": value}) for index, (key, value) in enumerate(mapping.items())]
    else:
        for number, line in enumerate(text.splitlines(), start=1):
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            try:
                records.append((number, json.loads(line)))
            except json.JSONDecodeError as exc:
                raise InputError(f"{path}:{number}: not a JSON line ({exc.msg})") from None
            except (ValueError, RecursionError) as exc:  # a number of over 4300 digits, nesting too deep
                raise InputError(f"{path}:{number}: not a usable JSON line ({type(exc).__name__})") from None
    entries = []
    for number, record in records:
        if not isinstance(record, dict):
            raise InputError(f"{path}:{number}: expected a JSON object with result, sketch, prompt, method")
        missing = [key for key in require if not record.get(key)]
        if missing:
            raise InputError(f"{path}:{number}: missing {', '.join(missing)}")
        for key in ("result", "sketch", "prompt", "method", "name"):
            if record.get(key) is not None and not isinstance(record[key], str):
                raise InputError(f"{path}:{number}: {key} must be a string")
        seed = record.get("seed")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED):
            raise InputError(f"{path}:{number}: seed must be an integer in [0, {MAX_SEED}]")
        resolved: dict[str, Path | None] = {}
        for key in ("result", "sketch"):
            value = record.get(key)
            if value:
                target = Path(value).expanduser()
                target = target if target.is_absolute() else base / target
                if not target.exists():
                    raise InputError(f"{path}:{number}: {key} not found: {target}")
                resolved[key] = target
            else:
                resolved[key] = None
        entries.append(ManifestEntry(resolved["result"], resolved["sketch"], record.get("prompt") or None,
                                     record.get("method") or None, number, record.get("name") or None, seed))
    if not entries:
        raise InputError(f"manifest {path} lists nothing")
    return entries


# ----------------------------------------------------------------------------------------------
# JSON


def to_json(data: Any, indent: int | None = 2) -> str:
    """Strict JSON (no NaN) of an evaluation or a table and a final newline; ``indent`` None gives one
    line (a JSON Lines record). Records with a ``to_dict()`` (:class:`Evaluation`), other
    dataclasses, paths, enums of strings and numpy scalars are converted."""

    def default(value: Any) -> Any:
        if isinstance(value, Path):
            return str(value)
        if hasattr(value, "to_dict") and callable(value.to_dict):
            return value.to_dict()
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            return dataclasses.asdict(value)
        if isinstance(value, np.generic):
            return value.item()
        raise TypeError(f"cannot write {type(value).__name__} as JSON")

    return json.dumps(data, indent=indent, ensure_ascii=False, allow_nan=False, default=default) + "\n"
