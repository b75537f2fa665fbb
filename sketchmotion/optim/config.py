"""Optimisation settings, the composed run configuration and the named presets.

Defaults follow LiveSketch and the paper: 1000 steps, 24 frames, 256 px render, local path lr 0.005
with guidance 30, global path lr 1e-4 with guidance 40 (both from one fused pass per step;
``passes="two"`` runs LiveSketch's two passes), Adam (0.9, 0.9, eps 1e-6), LiveSketch's
warm-up-then-exponential-decay schedule, λ_len 0.1, λ_area 1e-5, λ_arap 0.1.
"""

from __future__ import annotations

import copy
import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Mapping

from ..errors import ConfigError
from ..guidance import GuidanceConfig
from ..guidance.generate import GenerationConfig
from ..losses import LossConfig
from ..motion import MotionConfig

# The choices' names live in sketchmotion.names (torch-free, for the CLI's --help); re-exported here.
from ..names import FITTERS, GLOBAL_INITS, OPTIMIZERS, PASSES, PRESET_DESCRIPTIONS, REGULARIZER_SCHEDULES


@dataclass
class OptimConfig:
    """How the motion network is optimised."""

    steps: int = 1000
    """Optimisation steps (LiveSketch: 1000)."""
    num_frames: int = 24
    """Frames of the animation (ModelScope was trained on 16-24)."""
    render_size: int = 256
    """Side in px of the frames given to the guidance."""
    min_width: float = 1.0
    """Thinnest stroke the guidance sees, in px of its frames (:func:`~sketchmotion.render.visible_widths`):
    a thinner one is drawn this wide in every frame the prior is given, sampled from or compared
    with (a 1-px outline of a filled icon is 0.25 px of a 64-px frame). 0: the sketch's own widths
    (a run saved before this setting existed resumes with 0). Outputs keep the drawing's widths."""
    passes: Literal["two", "fused", "single"] = "fused"
    """``two``: a local pass (guidance ``guidance_scale_local``, local optimiser) and a global pass
    (``guidance_scale_global``, global optimiser) per step, as LiveSketch does; ``fused``: the two
    passes from ONE render, set of draws and guided UNet call (ε_u, ε_c give both scales): the
    local path gets the gradient at ``guidance_scale_local``, the global path at
    ``guidance_scale_global``, both from the same pose (0.62 of the FLOPs of ``two``; the
    default: through the toy prior it moves sketches as ``two`` does, ``bench/toy_prior.py --grid
    passes``); ``single``: one guidance call at ``guidance_scale_local`` updating both paths."""
    lr_local: float = 0.005
    """Base learning rate of the local path (and the shared backbone)."""
    lr_global: float = 1e-4
    """Base learning rate of the global path."""
    guidance_scale_local: float = 30.0
    """Classifier-free guidance scale of the local pass."""
    guidance_scale_global: float = 40.0
    """Classifier-free guidance scale of the global pass."""
    optimizer: Literal["adam", "tensorwise-adam"] = "adam"
    """``adam``: LiveSketch's. ``tensorwise-adam``: Adam with ONE second moment per parameter tensor
    (:class:`~sketchmotion.motion.TensorwiseAdam`), which keeps the relative sizes of the gradients
    inside a tensor; used for the LiveSketch network with target-video guidance."""
    adam_betas: tuple[float, float] = (0.9, 0.9)
    adam_eps: float = 1e-6
    lr_init: float = 0.002
    """LiveSketch schedule: log-linear decay from ``lr_init`` to ``lr_final`` (as a multiplier of the
    base rates, normalised by ``lr_init``), with a sine warm-up from ``lr_delay_mult`` over
    ``lr_delay_steps`` steps."""
    lr_final: float = 0.0008
    lr_delay_mult: float = 0.1
    lr_delay_steps: int = 100
    constant_lr: bool = False
    """Keep the base learning rates (no schedule)."""
    regularizer_schedule: Literal["joint", "paper"] = "joint"
    """``joint``: LA and ARAP are added to the loss of the same backward pass. ``paper``: after each
    guidance update a small refinement MLP maps the control points to refined ones, trained on
    LA + ARAP + a fidelity term to the guided result (the paper's two-stage description)."""
    fitter: Literal["joint", "track"] = "joint"
    """How a target clip (``--target``, ``--method video``) is fitted. ``joint``: the motion network,
    all frames at once, by the gradient of the target loss (the loop above). ``track``: follow the
    clip frame by frame from the rest pose, every stroke placed by a search for the rigid motion
    that puts it on the frame's ink, then ``steps`` steps of refinement of the points themselves
    (:mod:`sketchmotion.optim.track`): recovers large motions of one stroke across others, where
    the joint fit stalls (``bench/track.py``). Needs target-video guidance; writes no checkpoint
    (a resumed run fits again)."""
    global_init: Literal["rest", "register"] = "rest"
    """Where the joint fit of a target clip starts. ``rest``: the network's own start (the rest pose).
    ``register``: the whole drawing's similarity in every frame of the target, found by a search
    (:mod:`sketchmotion.optim.register`), is set as the global path's start
    (:meth:`~sketchmotion.motion.MotionModel.set_global_motion`), so a clip in which the drawing
    travels far or turns is followed from the first step; the default of target fits
    (:func:`apply_target_defaults`). Ignored by SDS and by the ``track`` fitter."""
    refine_steps: int = 1
    """Refinement-MLP updates per step (``paper`` schedule)."""
    refine_lr: float = 1e-3
    """Learning rate of the refinement MLP."""
    refine_fidelity: float = 1.0
    """Weight of the fidelity term ``Σ ‖refined − guided‖²`` over frames and points (px² of a 256-px
    canvas; summed like the LA and ARAP terms it balances)."""
    grad_clip: float | None = None
    """Clip the gradient norm of each optimiser (``None``: no clipping)."""
    edge_start: float = 1.0
    """Anti-aliasing band of the rasterizer (output px) at step 0; widened bands let image gradients
    reach strokes farther away early in optimisation."""
    edge_end: float = 1.0
    """Anti-aliasing band at the last step (linear in between)."""
    checkpoint_every: int = 50
    """Write a checkpoint every N steps (and always at the end)."""
    seed: int = 0
    """Seed of the network initialisation and of every random draw of the run."""

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first bad field."""
        checks = [
            (self.steps >= 0, "steps must be >= 0"),
            (self.num_frames >= 2, "frames must be >= 2"),
            (8 <= self.render_size <= 2048, "size must be between 8 and 2048"),
            (0 <= self.min_width <= 64, "min-width must be between 0 and 64"),
            (self.passes in PASSES, f"passes must be one of {', '.join(PASSES)}"),
            (self.optimizer in OPTIMIZERS, f"optimizer must be one of {', '.join(OPTIMIZERS)}"),
            (self.regularizer_schedule in REGULARIZER_SCHEDULES, f"regularizer schedule must be one of {', '.join(REGULARIZER_SCHEDULES)}"),
            (self.fitter in FITTERS, f"fitter must be one of {', '.join(FITTERS)}"),
            (self.global_init in GLOBAL_INITS, f"global-init must be one of {', '.join(GLOBAL_INITS)}"),
            (self.lr_local >= 0 and self.lr_global >= 0, "learning rates must be >= 0"),
            (self.checkpoint_every >= 1, "checkpoint-every must be >= 1"),
            (self.edge_start > 0 and self.edge_end > 0, "edge widths must be > 0"),
            (self.refine_steps >= 0, "refine-steps must be >= 0"),
            (len(self.adam_betas) == 2 and all(0 <= beta < 1 for beta in self.adam_betas), "adam betas must be in [0, 1)"),
            (self.adam_eps >= 0, "adam eps must be >= 0"),
        ]
        for ok, message in checks:
            if not ok:
                raise ConfigError(message)


@dataclass
class RunConfig:
    """Everything a run needs; written as ``config.json`` into every run folder."""

    sketch: str = ""
    """Path of the input SVG."""
    prompt: str = ""
    """Text prompt (empty with target-video guidance)."""
    negative_prompt: str = ""
    target: str | None = None
    """Target animation/video for target-video guidance (instead of the text-to-video prior)."""
    model: str = "ali-vilab/text-to-video-ms-1.7b"
    """Hub id or local folder of the text-to-video model."""
    prior_family: str | None = None
    """Family of the model (``modelscope``, ``animatediff``, ``wan``: :mod:`sketchmotion.pretrained.families`);
    None = detected from the folder / hub id when the run starts, and recorded in ``config.json``."""
    revision: str | None = None
    offline: bool = False
    """Never contact the hub: use only a local folder or the Hugging Face cache."""
    device: str = "auto"
    dtype: str = "auto"
    canvas_size: int = 256
    """Canvas the sketch is fitted into (losses are expressed in 256-px units whatever this is)."""
    fit: str = "content"
    """How the sketch is placed in the canvas: ``content`` (tight bounds, 5% margin) or ``viewbox``
    (the document's own frame); see :func:`sketchmotion.svg.load_sketch`."""
    max_segment_length: float | None = None
    objects: str | None = None
    """How strokes form objects (:func:`sketchmotion.svg.objects.assign_objects`): ``none`` (one
    object, LiveSketch's behaviour), ``groups`` (the SVG's named groups / top-level elements),
    ``auto`` (strokes that touch), or a JSON file; None = ``groups`` when ``object_prompts`` are
    given, else ``none``. Each object gets its own global motion and ARAP mesh."""
    object_prompts: dict[str, str] = field(default_factory=dict)
    """A prompt per object id (``--object ID=PROMPT``): that object, rendered alone, is guided by it
    (the whole drawing by ``prompt`` when one is given)."""
    fps: float = 8.0
    """Frame rate of the run's frames: frame ``f`` is shown from ``f / fps`` s, so the clip lasts
    ``F / fps`` s. Outputs may be resampled to another rate (``--fps``), keeping the duration."""
    loop: bool = False
    """A looping motion (``--loop``): the motion networks make frame ``F`` frame 0 again
    (``build_motion_model(..., periodic=True)``) and LA's consecutive terms include the closing
    step from the last frame to the first; exports resample it periodically. Needs 3 frames or
    more and the joint fitter."""
    method: Literal["sds", "video"] = "sds"
    """``sds``: Score Distillation through the prior (LiveSketch); ``video``: sample ONE clip from the
    prior conditioned on the still sketch (``generation``), then fit the strokes to it with
    target-video guidance + LA + ARAP."""
    motion_kind: Literal["livesketch", "field"] = "livesketch"
    preset: str = "paper"
    motion: MotionConfig = field(default_factory=MotionConfig)
    losses: LossConfig = field(default_factory=LossConfig)
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)
    generation: GenerationConfig = field(default_factory=GenerationConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "RunConfig":
        """The config of a ``to_dict()`` dict (a saved ``config.json``); keys it leaves out keep their defaults.

        Every value is checked against its field's type and range first
        (:func:`~sketchmotion.optim.config_check.check_config_data`: the CLI options' ranges), so a
        saved config can ask for nothing a command line could not.

        Raises:
            ConfigError: a key that is not a setting (naming every such key), a section that is not an
                object, or the first value of the wrong type or out of range (naming it).
        """
        if not isinstance(data, Mapping):
            raise ConfigError(f"a run config must be an object, got {type(data).__name__}")
        from .config_check import check_config_data

        unknown = [key for key in data if key not in _TOP_LEVEL and key not in _SECTIONS]
        for key, value in data.items():
            if key in _SECTIONS and not isinstance(value, Mapping):
                raise ConfigError(f"run config section {key!r} must be an object, got {type(value).__name__}")
            if key in _SECTIONS:
                unknown += [f"{key}.{name}" for name in value if name not in _field_names(_SECTIONS[key])]
        if unknown:
            raise ConfigError(f"unknown setting(s) {', '.join(unknown)} (made by another version of sketchmotion?)")
        if isinstance(data.get("optim"), Mapping) and "min_width" not in data["optim"]:
            data = {**data, "optim": {**data["optim"], "min_width": 0.0}}  # saved before the setting: drawn at its own widths
        data = check_config_data(data, _SECTIONS, cls)  # every value's type and range, before anything is built
        kwargs: dict[str, Any] = {}
        for key, value in data.items():
            kwargs[key] = _SECTIONS[key](**value) if key in _SECTIONS else value
        config = cls(**kwargs)
        config.optim.validate()
        return config

    def with_overrides(self, overrides: Mapping[str, Any] | None = None, /, **settings: Any) -> "RunConfig":
        """A copy with settings changed, the one way the CLI and ``ablate`` assemble a config.

        ``overrides`` (and keyword ``settings``) map a field name (``sketch``, ``model``, ...) or a
        dotted section field (``optim.steps``, ``losses.lambda_arap``, ``guidance.t_min``, ...) to
        its value; a None value keeps the current one. They apply in this order: top-level fields;
        then ``preset``, whose values (:data:`PRESETS`) the other settings override; then, when a
        ``target`` is given, :func:`apply_target_defaults` (as ``--target`` does); then the section
        fields. ``self`` is left unchanged.

        Raises:
            ConfigError: a name that is not a setting (naming every such name), an unknown preset.
        """
        given = {key: value for key, value in {**(overrides or {}), **settings}.items() if value is not None}
        unknown = [key for key in given if not _is_setting(key)]
        if unknown:
            raise ConfigError(f"unknown setting(s) {', '.join(unknown)}")
        config = copy.deepcopy(self)
        for key, value in given.items():
            if "." not in key and key != "preset":
                setattr(config, key, value)
        if "preset" in given:
            apply_preset(config, given["preset"])
        if given.get("target") or given.get("method") == "video":
            apply_target_defaults(config)  # --method video fits a clip: a target, like --target
        for key, value in given.items():
            if "." in key:
                section, name = key.split(".", 1)
                setattr(getattr(config, section), name, _from_json(value))
        return config

    def check(self) -> None:
        """Raise :class:`ConfigError` for the first setting of the wrong type or out of range: the
        checks a loaded ``config.json`` passes (:meth:`from_dict`), for a config built in code or
        from command-line options (``--seed 2**80`` is one line, not a crash in the first draw)."""
        type(self).from_dict(self.to_dict())

    def with_absolute_paths(self, base: str | Path | None = None) -> "RunConfig":
        """A copy whose file paths (``sketch``, ``target``, an objects file) are absolute: a relative
        one joined to ``base`` (None: the current folder), nothing else changed.

        ``animate`` saves ``config.json`` with absolute paths, so a run resumed from another folder
        reads the same files; :meth:`load` resolves the relative paths of a config written by hand
        against the run folder (never against the folder ``--resume`` happens to be run from).
        """
        from ..svg.objects import OBJECT_MODES

        root = Path(base) if base is not None else Path.cwd()

        def absolute(value: str) -> str:
            path = Path(value).expanduser()
            return str(path if path.is_absolute() else (root / path).absolute())

        config = copy.deepcopy(self)
        if config.sketch:
            config.sketch = absolute(config.sketch)
        if config.target:
            config.target = absolute(config.target)
        if config.objects and config.objects not in OBJECT_MODES:
            config.objects = absolute(config.objects)
        return config

    def save(self, path: str | Path) -> None:
        from ..io import atomic_write_text

        atomic_write_text(path, json.dumps(self.to_dict(), indent=2))

    @classmethod
    def load(cls, path: str | Path) -> "RunConfig":
        """Read a ``config.json`` (:func:`~sketchmotion.runs.read_config_file`); :class:`ConfigError` naming the file.

        Its relative file paths are relative to the folder that holds it (:meth:`with_absolute_paths`).
        """
        from ..runs.folder import read_config_file

        data = read_config_file(path)
        try:
            return cls.from_dict(data).with_absolute_paths(Path(path).parent)
        except (ConfigError, TypeError) as exc:
            raise ConfigError(f"cannot read run config {path}: {exc}") from None


_SECTIONS: dict[str, type] = {
    "motion": MotionConfig, "losses": LossConfig, "guidance": GuidanceConfig, "generation": GenerationConfig, "optim": OptimConfig,
}
"""The nested settings of a :class:`RunConfig`."""
_TOP_LEVEL = frozenset(f.name for f in dataclasses.fields(RunConfig)) - set(_SECTIONS)


def _field_names(cls: type) -> frozenset[str]:
    return frozenset(f.name for f in dataclasses.fields(cls))


def _is_setting(key: str) -> bool:
    section, _, name = key.partition(".")
    return name in _field_names(_SECTIONS[section]) if name and section in _SECTIONS else key in _TOP_LEVEL


def _from_json(value: Any) -> Any:
    """JSON arrays become tuples (the tuple-valued settings: Adam's betas, the target's blur levels)."""
    return tuple(value) if isinstance(value, list) else value


@dataclass(frozen=True)
class Preset:
    """A named set of settings: what it is, and the values it gives (dotted :class:`RunConfig` fields).

    Every preset sets the three loss weights: the :class:`~sketchmotion.losses.LossConfig`
    defaults (the paper's) unless ``values`` says otherwise.
    """

    description: str
    values: Mapping[str, Any] = field(default_factory=dict)

    def settings(self) -> dict[str, Any]:
        """Every value the preset sets, the loss weights included."""
        defaults = LossConfig()
        weights = {f"losses.{name}": getattr(defaults, name) for name in ("lambda_length", "lambda_area", "lambda_arap")}
        return {**weights, **self.values}


PRESETS: dict[str, Preset] = {
    "paper": Preset(PRESET_DESCRIPTIONS["paper"]),
    "livesketch": Preset(
        PRESET_DESCRIPTIONS["livesketch"],
        {"losses.lambda_length": 0.0, "losses.lambda_area": 0.0, "losses.lambda_arap": 0.0},
    ),
    "no-la": Preset(PRESET_DESCRIPTIONS["no-la"], {"losses.lambda_length": 0.0, "losses.lambda_area": 0.0}),
    "no-arap": Preset(PRESET_DESCRIPTIONS["no-arap"], {"losses.lambda_arap": 0.0}),
    "fast": Preset(PRESET_DESCRIPTIONS["fast"], {"optim.steps": 200, "optim.passes": "single"}),
}
"""The named presets of ``--preset``, in the order the CLI lists them."""


def apply_preset(config: RunConfig, preset: str) -> RunConfig:
    """Set the values of a named preset (see :data:`PRESETS`) on ``config`` and record its name."""
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; choose one of: {', '.join(PRESETS)}")
    config.preset = preset
    for key, value in PRESETS[preset].settings().items():
        section, name = key.split(".", 1)
        setattr(getattr(config, section), name, value)
    return config


def apply_target_defaults(config: RunConfig) -> RunConfig:
    """Optimiser settings for target-video guidance (a deterministic, exact prior).

    LiveSketch's rates are tuned for noisy SDS gradients: a global-path rate of 1e-4 moves the
    per-frame affine by a fraction of a pixel in a hundred steps. Against a known target the global
    path gets the local path's order of rate, the warm-up is short and one pass per step suffices
    (the two passes only differ by their guidance scale, which a target does not have), and the
    global path starts at the target's whole-drawing motion found by search (``global_init``).
    Measured with ``bench/recovery.py`` and ``bench/video_fit.py``.
    """
    optim = config.optim
    optim.passes = "single"
    optim.lr_global = 0.01
    optim.lr_delay_steps = 10
    optim.global_init = "register"
    if config.motion_kind == "livesketch":
        optim.optimizer = "tensorwise-adam"
        optim.lr_local = 0.01
    return config
