"""The names of the library's choices, with no heavy import (no torch, no numpy).

The CLI builds its ``--help`` from these tuples, so that printing help never imports torch,
diffusers or transformers. Each stage re-exports its own list from here
(``sketchmotion.optim.PASSES`` is :data:`PASSES`), and a test checks that the stages' objects
(the presets, the motion networks, the prior families) match these names one to one.
"""

from __future__ import annotations

PASSES = ("two", "fused", "single")
"""Values of ``OptimConfig.passes``."""
OPTIMIZERS = ("adam", "tensorwise-adam")
"""Values of ``OptimConfig.optimizer``."""
REGULARIZER_SCHEDULES = ("joint", "paper")
"""Values of ``OptimConfig.regularizer_schedule``."""
FITTERS = ("joint", "track")
"""Values of ``OptimConfig.fitter``."""
GLOBAL_INITS = ("rest", "register")
"""Values of ``OptimConfig.global_init``."""
MOTION_KINDS = ("livesketch", "field")
"""The motion networks (``--motion``)."""
FAMILIES = ("modelscope", "animatediff", "wan")
"""The prior families sketchmotion can load (``--prior-family``)."""
FITS = ("content", "viewbox")
"""How a drawing is placed in the canvas (``--fit``)."""
OBJECT_MODES = ("none", "groups", "auto")
"""How strokes are grouped into objects (``--objects``), besides a JSON file."""
VAE_CHUNK_MODES = ("auto", "all")
"""Values of ``--vae-chunk`` besides a frame count."""
INTERPOLATIONS = ("cubic", "linear")
"""How control points move between keyframes when outputs are resampled in time (``--interpolate``)."""
AUTOCASTS = ("auto", "bfloat16", "float16", "off")
"""Values of ``--autocast``."""

PRESET_DESCRIPTIONS: dict[str, str] = {
    "paper": "full method: LiveSketch SDS + Length-Area + ARAP (paper weights)",
    "livesketch": "LiveSketch baseline: SDS only, no LA, no ARAP",
    "no-la": "ablation: SDS + ARAP, without Length-Area",
    "no-arap": "ablation: SDS + Length-Area, without ARAP",
    "fast": "quick look: full method, 200 steps, single pass per step",
}
"""The named presets of ``--preset`` in the order the CLI lists them, with what each is
(their values live in ``sketchmotion.optim.config.PRESETS``)."""

ABLATION_PRESETS = ("livesketch", "no-la", "no-arap", "paper")
"""The paper's ablation (Table 2) and baseline (Table 1, LiveSketch row), in table order."""

OUTPUT_EXTENSIONS = (".gif", ".htm", ".html", ".lottie", ".lottie.json", ".mp4", ".png", ".svg")
"""The file extensions with a writer, sorted (``sketchmotion.writers.supported_extensions()``)."""

RUN_PICTURES = ("losses.png", "motion.png", "filmstrip.png")
"""The pictures every run folder holds (``sketchmotion.runs.folder``)."""
