"""Typed errors. The library raises these; only the CLI turns them into a red line and an exit code.

Exit codes used by the CLI: :class:`InputError` and subclasses -> 2 (bad input from the user),
:class:`Interrupted` -> 130 (Ctrl-C, as shells report SIGINT), anything else derived from
:class:`SketchMotionError` -> 1 (a failure while doing the work).
"""

from __future__ import annotations


class SketchMotionError(Exception):
    """Base class of every error sketchmotion raises on purpose."""


class InputError(SketchMotionError):
    """The user gave something we cannot use (file, option value, ...). CLI exit code 2."""


class SVGError(InputError):
    """An SVG file is missing, unreadable, malformed, hostile or has nothing drawable."""


class AnimationFileError(InputError):
    """An animation file (``.npz``) is missing or not one that :meth:`Animation.save` wrote."""


class CheckpointError(InputError):
    """A run folder's ``checkpoint.pt`` cannot be read safely (it holds more than tensors, numbers and
    plain containers: an old or foreign checkpoint) or does not fit the run resumed from it."""


class ConfigError(InputError):
    """An option or configuration value is out of range or inconsistent."""


class OutputPathError(InputError):
    """An output path cannot be written where it points (a parent is a file, no permission, ...). CLI exit code 2."""


class ModelNotFoundError(InputError):
    """Model weights are not available locally (offline, not cached, or an incomplete folder)."""


class MissingDependencyError(SketchMotionError):
    """An optional dependency is not installed; the message names the extra to install."""


class Interrupted(SketchMotionError):
    """The run was interrupted (Ctrl-C); a checkpoint and the latest animation were saved. CLI exit code 130."""


class NonFiniteLossError(SketchMotionError):
    """A loss became NaN or infinite during optimisation; the last good checkpoint is kept."""


class WriterError(SketchMotionError):
    """An output file could not be written."""
