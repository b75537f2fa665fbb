"""What a batch runs: its settings, and one :class:`BatchRun` per (sketch, prompt, preset, seed).

The manifest is the eval manifest's format (:func:`~sketchmotion.evaluation.records.read_manifest`):
JSON Lines of ``{"sketch", "prompt"}`` with an optional ``"name"`` (the run folder's name, default
the sketch's file stem) and ``"seed"`` (default the batch's ``seed``; a line with a seed and no name
is named ``<stem>-seed<seed>``), or a ``.json`` object ``{sketch path: prompt}``. Every line runs
once per preset, into ``DIR/<preset>/<name>/``.

A name is one folder name (:func:`check_run_name`): never a path, so no run is written outside
``DIR/<preset>/``, and two lines share a folder only when their names are equal, which is refused.
"""

from __future__ import annotations

import unicodedata
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from ..errors import ConfigError, InputError, OutputPathError
from ..pretrained import DEFAULT_TEXT_TO_VIDEO, default_judges
from ..runs.folder import RunFolder, RunStatus

__all__ = ["BatchRun", "BatchSettings", "check_run_name", "plan_runs", "run_config", "run_name", "run_state"]

from ..limits import MAX_RUN_NAME_BYTES  # noqa: F401  (the budget lives with the others)


@dataclass
class BatchSettings:
    """Settings shared by every run of a batch (the presets set the loss weights).

    ``steps`` None keeps each preset's default (1000); ``num_frames`` / ``render_size`` None take the
    model folder's own (``--model toy``: 8 frames at 64 px), else 24 and 256. ``overrides`` are
    further :class:`~sketchmotion.optim.RunConfig` settings by name (``optim.checkpoint_every``,
    ``losses.lambda_arap``, ``optim.passes``, ...), as ``sketchmotion animate``'s options set them.
    """

    presets: Sequence[str] = ("paper",)
    steps: int | None = None
    num_frames: int | None = None
    render_size: int | None = None
    model: str = DEFAULT_TEXT_TO_VIDEO
    revision: str | None = None
    device: str = "auto"
    dtype: str = "auto"
    motion_kind: str = "livesketch"
    regularizer_schedule: str = "joint"
    optimizer: str = "adam"
    """``adam`` (LiveSketch's) or ``tensorwise-adam``, see :class:`~sketchmotion.optim.OptimConfig`."""
    fit: str = "content"
    """How each sketch is placed in the canvas (``content`` or ``viewbox``)."""
    seed: int = 0
    """The seed of every run whose manifest line gives none."""
    canvas_size: int = 256
    fps: float = 8.0
    overrides: Mapping[str, Any] = field(default_factory=dict)
    evaluate: bool = False
    """Score every finished run (CLIP, X-CLIP, motion metrics) into its ``eval.json`` and its results row."""
    clip_model: str | None = None
    xclip_model: str | None = None
    """The judges of ``evaluate``; None: :func:`~sketchmotion.pretrained.default_judges` of ``model``
    (the toy judges for ``model="toy"``, else the paper's CLIP / X-CLIP), set when the settings are made."""
    local_files_only: bool | None = None
    preview: bool = True
    """Write ``animation.svg`` (animated SVG) into each run folder to look at the result."""
    keep_checkpoints: bool = True
    """Keep each finished run's ``checkpoint.pt`` (what ``animate --resume RUN --steps N`` continues
    from). False deletes it once the run is done (a skipped run's too): a LiveSketch checkpoint holds
    the network and both Adam moments, ~200 MB for a 64-point drawing at 8 frames, so a 288-run
    ablation keeps ~58 GB. Finished runs are recognised by ``animation.npz``, not by the checkpoint."""

    def __post_init__(self) -> None:
        clip, xclip = default_judges(self.model)
        self.clip_model = self.clip_model or clip
        self.xclip_model = self.xclip_model or xclip


@dataclass
class BatchRun:
    """One run of a batch: a manifest line with one preset, its folder and its resolved config."""

    index: int
    total: int
    preset: str
    name: str
    sketch: Path
    prompt: str
    seed: int
    run_dir: Path
    out_dir: Path
    config: Any = field(repr=False)
    """The run's :class:`~sketchmotion.optim.RunConfig`."""

    @property
    def label(self) -> str:
        """``preset/name``: how progress and errors name the run."""
        return f"{self.preset}/{self.name}"

    @property
    def steps(self) -> int:
        return self.config.optim.steps


def run_name(entry) -> str:
    """The run folder's name of a manifest line: its ``name``, else the sketch's stem (``-seed<k>`` with a seed)."""
    if entry.name:
        return entry.name
    seed = getattr(entry, "seed", None)
    return entry.sketch.stem if seed is None else f"{entry.sketch.stem}-seed{seed}"


def check_run_name(name: str, line: int) -> str:
    """``name`` if it is one folder name, else :class:`InputError` naming manifest line ``line``.

    Refused: an empty name, ``.`` and ``..``, any ``/`` or ``\\`` (so no absolute path, no ``./h``
    beside ``h``: one spelling per folder), control characters, more than
    :data:`MAX_RUN_NAME_BYTES` bytes.
    """
    if not isinstance(name, str) or not name.strip():
        raise InputError(f"manifest line {line}: the run name is empty; give a \"name\"")
    problem = None
    if name in (".", ".."):
        problem = "is not a folder name"
    elif "/" in name or "\\" in name:
        problem = "must be one folder name, without '/' or '\\'"
    elif any(unicodedata.category(char) == "Cc" for char in name):
        problem = "holds a control character"
    elif len(name.encode("utf-8", "surrogatepass")) > MAX_RUN_NAME_BYTES:
        problem = f"is longer than {MAX_RUN_NAME_BYTES} bytes"
    if problem is not None:
        shown = name if len(name) <= 60 else name[:57] + "..."
        raise InputError(f"manifest line {line}: run name {shown!r} {problem}; give another \"name\"")
    return name


def _folder_key(name: str) -> str:
    # names that one file system may store as one folder (macOS and Windows ignore case, macOS
    # normalises Unicode): such names are one run, whatever file system this batch runs on
    return unicodedata.normalize("NFC", name).casefold()


def run_config(entry, preset: str, settings: BatchSettings):
    """The :class:`~sketchmotion.optim.RunConfig` of one run (absolute sketch path)."""
    from ..optim import RunConfig
    from ..optim.model_defaults import apply_model_defaults

    seed = getattr(entry, "seed", None)
    seed = settings.seed if seed is None else seed
    given = {
        "optim.steps": settings.steps, "optim.num_frames": settings.num_frames, "optim.render_size": settings.render_size,
        "motion_kind": settings.motion_kind, "optim.regularizer_schedule": settings.regularizer_schedule,
        "optim.optimizer": settings.optimizer, "optim.seed": seed, "fps": settings.fps, **dict(settings.overrides),
    }
    config = RunConfig().with_overrides({
        "sketch": str(Path(entry.sketch).resolve()),
        "prompt": entry.prompt or "",
        "model": settings.model,
        "revision": settings.revision,
        "device": settings.device,
        "dtype": settings.dtype,
        "canvas_size": settings.canvas_size,
        "fps": settings.fps,
        "motion_kind": settings.motion_kind,
        "fit": settings.fit,
        "preset": preset,
        "optim.num_frames": settings.num_frames,
        "optim.render_size": settings.render_size,
        "optim.seed": seed,
        "optim.regularizer_schedule": settings.regularizer_schedule,
        "optim.optimizer": settings.optimizer,
        "optim.steps": settings.steps,  # None keeps the preset's
        **dict(settings.overrides),
    })
    # a model folder's own settings (--model toy) where the batch left them unset
    config = apply_model_defaults(config, given=[key for key, value in given.items() if value is not None], preset_chosen=True)[0]
    # the prior family, as animate() resolves and records it: part of the run's identity (skip / resume
    # compare it), decided once here so that every worker loads the same family
    from ..pipeline import resolve_prior_family

    config.prior_family = resolve_prior_family(config)
    return config


def run_state(run_dir: Path, config) -> RunStatus:
    """How a run of ``config`` goes on in ``run_dir`` (see :meth:`~sketchmotion.runs.RunFolder.status_for`)."""
    return RunFolder(run_dir).status_for(config.to_dict(), config.optim.steps)


def plan_runs(entries: Sequence[Any], out_dir: Path, settings: BatchSettings) -> list[BatchRun]:
    """Every (preset, manifest line) run in table order, with its folder; checks presets, names and configs first.

    Raises:
        ConfigError: no preset, an unknown one, a setting out of range.
        InputError: a line without sketch or prompt, a name that is not one folder name
            (:func:`check_run_name`), two lines that make the same run folder, a run folder that
            exists and is not one of ours (:meth:`~sketchmotion.runs.RunFolder.require_run_folder`) or
            is a symbolic link (as is ``DIR/<preset>``).
    """
    from ..optim import PRESETS

    presets = list(dict.fromkeys(settings.presets))
    if not presets:
        raise ConfigError("no presets given")
    unknown = [preset for preset in presets if preset not in PRESETS]
    if unknown:
        raise ConfigError(f"unknown preset(s) {', '.join(unknown)}; choose from: {', '.join(PRESETS)}")
    names: dict[str, tuple[int, str]] = {}
    for entry in entries:
        if entry.sketch is None:
            raise InputError(f"manifest line {entry.line}: missing sketch")
        if not entry.prompt:
            raise InputError(f"manifest line {entry.line}: missing prompt")
        name = check_run_name(run_name(entry), entry.line)
        key = _folder_key(name)
        if key in names:
            other_line, other = names[key]
            same = f"named {name!r}" if other == name else f"named {other!r} and {name!r} (one folder where case is ignored)"
            raise InputError(f"manifest lines {other_line} and {entry.line} both make runs {same}; give one another \"name\"")
        names[key] = (entry.line, name)
    out_dir = Path(out_dir)
    total = len(presets) * len(entries)
    runs: list[BatchRun] = []
    for preset in presets:
        for entry in entries:
            config = run_config(entry, preset, settings)
            config.optim.validate()  # a bad step count or size fails before any run starts
            name = run_name(entry)
            runs.append(BatchRun(len(runs), total, preset, name, Path(entry.sketch), entry.prompt or "", config.optim.seed,
                                 out_dir / preset / name, out_dir, config))
    for run in runs:  # a folder of another program's under DIR/<preset>/ is never written into
        for part in (run.run_dir.parent, run.run_dir):
            if part.is_symlink():  # writes would land wherever the link points, outside DIR
                raise OutputPathError(f"{part} is a symbolic link; a batch writes only inside {out_dir} (manifest run {run.label})")
        RunFolder(run.run_dir).require_run_folder(f" (manifest run {run.label}; give the line another \"name\" or --out)")
    return runs
