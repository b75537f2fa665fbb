"""Run folders: what ``animate`` writes, and the report drawn from it.

:mod:`.folder` (the file names, paths and readers, :class:`RunFolder`, :class:`RunStatus`) sits
low, below the optimiser and the evaluation, which both read runs through it. :mod:`.report`
(``losses.png``, ``motion.png``, ``filmstrip.png``) sits above the writers and the evaluation and is
imported as ``sketchmotion.runs.report``, never from here.
"""

from .folder import (
    ANIMATION_NAME,
    ATTEMPTS_NAME,
    CHECKPOINT_NAME,
    CONFIG_NAME,
    EVAL_NAME,
    FILMSTRIP_PICTURE,
    HISTORY_NAME,
    LOSSES_PICTURE,
    MOTION_PICTURE,
    PREVIEW_NAME,
    RUN_PICTURES,
    RunFolder,
    RunStatus,
    append_json_line,
    comparable_config,
    read_config_file,
    read_history_file,
)

__all__ = [
    "ANIMATION_NAME",
    "ATTEMPTS_NAME",
    "CHECKPOINT_NAME",
    "CONFIG_NAME",
    "EVAL_NAME",
    "FILMSTRIP_PICTURE",
    "HISTORY_NAME",
    "LOSSES_PICTURE",
    "MOTION_PICTURE",
    "PREVIEW_NAME",
    "RUN_PICTURES",
    "RunFolder",
    "RunStatus",
    "append_json_line",
    "comparable_config",
    "read_config_file",
    "read_history_file",
]
