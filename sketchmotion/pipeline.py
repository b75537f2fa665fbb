"""The animate pipeline: sketch in, run folder and outputs out. The CLI is a thin layer over this.

A run folder (:mod:`sketchmotion.runs.folder`: its file names and readers) holds ``config.json``
(the resolved :class:`RunConfig`), ``checkpoint.pt``, ``animation.npz`` (re-exportable with
``sketchmotion export``), ``history.json`` (loss terms per step), the run's pictures and the
requested outputs.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import torch

from .animation import Animation
from .device import resolve_device, resolve_dtype
from .errors import AnimationFileError, ConfigError, Interrupted
from .optim import OptimResult, RunConfig, StepInfo, fit, optimise
from .runs.folder import ANIMATION_NAME, CHECKPOINT_NAME, CONFIG_NAME, FILMSTRIP_PICTURE, HISTORY_NAME, RunFolder
from .optim.model_defaults import vocabulary_warning
from .svg.reader import load_sketch

__all__ = [  # the run folder's names are re-exported from sketchmotion.runs, Interrupted from errors
    "ANIMATION_NAME", "CHECKPOINT_NAME", "CONFIG_NAME", "HISTORY_NAME", "AnimateResult", "Interrupted", "animate",
    "build_guidance", "default_run_dir", "estimate_line", "load_run_config",
]


@dataclass
class AnimateResult:
    animation: Animation
    run_dir: Path
    outputs: list[Path]
    result: OptimResult


def default_run_dir(sketch_path: str | Path, root: str | Path = "runs") -> Path:
    """``runs/<sketch stem>``, with ``-2``, ``-3`` … appended when taken."""
    stem = Path(sketch_path).stem or "sketch"
    candidate = Path(root) / stem
    index = 2
    while candidate.exists():
        candidate = Path(root) / f"{stem}-{index}"
        index += 1
    return candidate


def build_guidance(config: RunConfig, sketch, device: torch.device, log: Callable[[str], None], components=None):
    """The guidance of a run: target-video guidance when ``config.target`` is set, else SDS.

    ``components``: already loaded :class:`~sketchmotion.pretrained.TextToVideoComponents` to
    build the SDS guidance from (``ablate`` loads the model once for all its runs); they must be on
    ``device``. Their text encoder is kept for the next prompt. None: load ``config.model``.
    """
    if config.target:
        from .guidance.target import TargetVideoGuidance
        from .render import coverage_to_rgb, rasterize, visible_widths

        def render(points, sk, size):
            widths = visible_widths(sk.segment_widths, size, sk.canvas_size, config.optim.min_width)
            return coverage_to_rgb(rasterize(points, sk.segments, widths, size, canvas_size=sk.canvas_size))

        return TargetVideoGuidance.from_file(
            config.target, sketch, num_frames=config.optim.num_frames, size=config.optim.render_size, device=device,
            render=render,
        )
    prompts = object_prompts(config, sketch)
    if not config.prompt and not prompts:
        raise ConfigError("a prompt is required (or --target for target-video guidance)")
    from .guidance import SDSGuidance

    if prompts:
        return _object_views(config, sketch, device, log, components, prompts)
    if components is not None:
        if components.device != device:
            raise ConfigError(f"the loaded model is on {components.device}, the run wants {device}")
        shared = dataclasses.replace(config.guidance, keep_text_encoder=True)  # the run's config is left as saved
        guidance = SDSGuidance(components, config.prompt, negative_prompt=config.negative_prompt, config=shared)
    else:
        dtype = resolve_dtype(config.dtype, device)
        guidance = SDSGuidance.from_pretrained(
            config.model,
            config.prompt,
            device=device,
            dtype=dtype,
            revision=config.revision,
            negative_prompt=config.negative_prompt,
            config=config.guidance,
            local_files_only=True if config.offline else None,
            family=config.prior_family,
        )
    line = estimate_line(config, sketch, device, denoiser_parameters(guidance))
    if line:
        log(line)
    return guidance


def deferred_guidance(config: RunConfig, sketch, device: torch.device, log: Callable[[str], None]):
    """The guidance of a run that makes no step: the model is found and checked as a loading run
    finds it (the folder's layout and every part's files, a hub id in the cache or fetched), but
    its weights are not read; the :class:`~sketchmotion.guidance.deferred.DeferredGuidance` builds
    the real guidance (:func:`build_guidance`) if it is ever called. ``config.prior_family`` is
    already resolved (:func:`resolve_prior_family`)."""
    from .guidance.deferred import DeferredGuidance
    from .pretrained.text_to_video import resolve_text_to_video

    source, family, _, _ = resolve_text_to_video(config.model, device, config.dtype, config.revision,
                                                 True if config.offline else None, config.prior_family)
    return DeferredGuidance(lambda: build_guidance(config, sketch, device, log),
                            {"model": source.model_id, "revision": source.revision, "family": family})


def _load_prior(config: RunConfig, device: torch.device, prompts: Sequence[str]):
    """``(components, embeddings, keep)``: the run's text-to-video components, loaded once and shared
    by all its guidances, and each of ``prompts``' embeddings (of ``[negative, prompt]``) when the
    prompt cache (:mod:`~sketchmotion.guidance.prompt_cache`) holds them, else None; the text
    encoder is read only when one of them is missing. ``keep(prompt, embeddings)`` stores a newly
    encoded prompt's embeddings."""
    from .guidance.prompt_cache import load_embeddings, prompt_key, save_embeddings
    from .pretrained.text_to_video import load_text_to_video, resolve_text_to_video

    source, family, torch_device, dtype = resolve_text_to_video(config.model, device, config.dtype, config.revision,
                                                                True if config.offline else None, config.prior_family)
    keys = {}
    if not config.guidance.keep_text_encoder:
        keys = {prompt: prompt_key(source, family, [config.negative_prompt, prompt], torch_device, dtype) for prompt in prompts}
    cached = {prompt: load_embeddings(keys.get(prompt), 2, dtype) for prompt in prompts}
    components = load_text_to_video(source, torch_device, dtype, text=any(value is None for value in cached.values()))

    def keep(prompt: str, embeddings: torch.Tensor) -> None:
        if cached.get(prompt) is None:
            save_embeddings(keys.get(prompt), embeddings)

    return components, cached, keep


def resolve_prior_family(config: RunConfig) -> str:
    """The run's prior family (``config.prior_family``, else detected from ``config.model``), after
    checking that the family takes ``optim.num_frames`` (a one-line error naming the nearest valid
    counts otherwise) -- all before any weight is read."""
    from .pretrained.families import DENOISER_PART, check_frame_count
    from .pretrained.text_to_video import choose_family

    family = choose_family(config.model, config.prior_family)
    max_frames = None
    if family == "animatediff":
        from .optim.model_defaults import model_folder

        folder = model_folder(config.model)
        unet_config = folder / DENOISER_PART[family] / "config.json" if folder is not None else None
        if unet_config is not None and unet_config.is_file():
            from .pretrained.layouts import read_model_json

            unet = read_model_json(unet_config, "UNet config")
            max_frames = unet.get("motion_max_seq_length", 32) if isinstance(unet, dict) else 32
            if isinstance(max_frames, bool) or not isinstance(max_frames, int) or max_frames < 1:
                raise ConfigError(f"{unet_config}: motion_max_seq_length must be an integer >= 1, got {str(max_frames)[:40]}")
        else:
            max_frames = 32
    check_frame_count(family, config.optim.num_frames, max_frames)
    return family


def object_prompts(config: RunConfig, sketch) -> dict[str, str]:
    """The run's prompt per object id: the objects file's ``prompts``, then ``config.object_prompts``.

    Raises:
        InputError: a prompt for an object the sketch does not have (naming the ones it has), or,
            without a scene prompt, an object left without one.
    """
    from .errors import InputError
    from .svg.objects import read_object_prompts

    prompts: dict[str, str] = {}
    if config.objects and config.objects not in ("none", "groups", "auto"):
        prompts.update(read_object_prompts(config.objects))
    prompts.update(config.object_prompts)
    if not prompts:
        return {}
    ids = [obj.id for obj in sketch.objects]
    unknown = [name for name in prompts if name not in ids]
    if unknown:
        raise InputError(f"no object {', '.join(repr(n) for n in unknown)} in the sketch; its objects are: {', '.join(ids)}")
    missing = [name for name in ids if name not in prompts]
    if missing and not config.prompt:
        raise InputError(
            f"object(s) {', '.join(missing)} have no prompt: give a scene prompt or --object {missing[0]}=PROMPT for each"
        )
    return prompts


OBJECT_WEIGHT = 1.0
"""Weight of each object's SDS term, and of the scene's: every view is a whole video to the prior,
so each term already sums its gradient over all latents and they add with equal weight."""


def _object_views(config: RunConfig, sketch, device: torch.device, log, components, prompts: dict[str, str]):
    """Compositional SDS: the whole sketch guided by the scene prompt (when given), and every object
    with a prompt, rendered alone, by its own; one :class:`SDSGuidance` (one text-encoder run) per
    distinct prompt, all on ONE loaded model."""
    from .guidance import SDSGuidance
    from .optim import GuidedView

    shared_model = components is not None
    distinct = list(dict.fromkeys(([config.prompt] if config.prompt else []) + list(prompts.values())))
    cached, keep_embeddings = {}, lambda prompt, embeddings: None
    if components is None:  # each prompt's embeddings from the cache when kept
        components, cached, keep_embeddings = _load_prior(config, device, distinct)
    elif components.device != device:
        raise ConfigError(f"the loaded model is on {components.device}, the run wants {device}")
    guidances = {}
    for index, prompt in enumerate(distinct):
        keep = shared_model or index < len(distinct) - 1  # the text encoder goes after the last prompt
        settings = dataclasses.replace(config.guidance, keep_text_encoder=keep or config.guidance.keep_text_encoder)
        guidances[prompt] = SDSGuidance(components, prompt, negative_prompt=config.negative_prompt, config=settings,
                                        text_embeddings=cached.get(prompt))
        keep_embeddings(prompt, guidances[prompt].text_embeddings)
    views = [GuidedView(guidances[config.prompt], None, None, OBJECT_WEIGHT)] if config.prompt else []
    for object_idx, obj in enumerate(sketch.objects):
        if obj.id in prompts:
            subset = torch.nonzero(sketch.segment_object == object_idx).flatten()
            views.append(GuidedView(guidances[prompts[obj.id]], obj.id, subset, OBJECT_WEIGHT))
    log("objects: " + "; ".join(f"{view.name or 'scene'} ← {view.guidance.prompt!r}" for view in views))
    line = estimate_line(config, sketch, device, denoiser_parameters(views[0].guidance) if views else None)
    if line:
        log(f"{line} (one view; this run guides {len(views)})")
    return views


def still_clip(sketch, num_frames: int, size: int, min_width: float = 1.0) -> torch.Tensor:
    """The sketch's rest pose in every frame: ``(F, 3, size, size)`` float32 in [0, 1] over white,
    strokes at least ``min_width`` px wide (:func:`~sketchmotion.render.visible_widths`)."""
    from .render import coverage_to_rgb, rasterize, visible_widths

    points = sketch.points[None].expand(num_frames, -1, -1)
    widths = visible_widths(sketch.segment_widths, size, sketch.canvas_size, min_width)
    return coverage_to_rgb(rasterize(points, sketch.segments, widths, size, canvas_size=sketch.canvas_size))


def generated_clip(config: RunConfig, sketch, device: torch.device, log: Callable[[str], None], components=None,
                   folder: RunFolder | None = None) -> torch.Tensor:
    """``--method video``'s clip ``(F, 3, S, S)`` float32 in [0, 1] (CPU): read from ``folder`` when
    it holds one (a resumed run never samples again), else sampled from the prior
    (:class:`~sketchmotion.guidance.generate.VideoGenerator`) from the still sketch at the model's
    frame size, seeded by ``optim.seed``."""
    if folder is not None and folder.generated_path.exists():
        frames = torch.from_numpy(folder.generated_clip())  # (F, H, W, 3) uint8, its size checked before it is read
        if frames.shape[0] != config.optim.num_frames:
            raise AnimationFileError(
                f"{folder.generated_path} has {frames.shape[0]} frames, the run {config.optim.num_frames}; delete it to sample again"
            )
        log(f"generated clip read from {folder.generated_path}")
        return frames.permute(0, 3, 1, 2).float() / 255.0
    if not config.prompt:
        raise ConfigError("--method video needs a prompt")
    from .guidance.generate import VideoGenerator

    cached, keep_embeddings = {}, lambda prompt, embeddings: None
    if components is None:  # the prompt's embeddings from the cache when kept
        components, cached, keep_embeddings = _load_prior(config, device, [config.prompt])
    generator_model = VideoGenerator(components, config.prompt, config.negative_prompt, config.generation,
                                     text_embeddings=cached.get(config.prompt))
    keep_embeddings(config.prompt, generator_model.text_embeddings)
    height, width = generator_model.frame_shape or (config.optim.render_size,) * 2
    started = time.perf_counter()
    clip = generator_model.sample(still_clip(sketch, config.optim.num_frames, min(height, width), config.optim.min_width).to(device),
                                  torch.Generator().manual_seed(config.optim.seed))
    log(f"generated a {clip.shape[0]}-frame clip at {width}x{height} px in {generator_model.unet_calls} guided "
        f"denoiser calls ({time.perf_counter() - started:.1f} s); fitting the strokes to it")
    return clip


def start_at_registered_motion(model, sketch, target: torch.Tensor, log: Callable[[str], None]) -> None:
    """Set ``model``'s global path to the whole-drawing similarity of every frame of ``target``
    (``(F, 3, S, S)`` in [0, 1]) found by :func:`~sketchmotion.optim.register.register_similarity`,
    and log what was found (the turn, scale and shift from the first frame to the last)."""
    from .optim.register import register_similarity

    started = time.perf_counter()
    found = register_similarity(sketch, target)
    model.set_global_motion(found.angle, found.scale, found.shift, found.centre)
    turn = math.degrees(float(found.angle[-1] - found.angle[0]))
    shift = (found.shift[-1] - found.shift[0]).tolist()
    log(f"registered the target: the whole drawing moves ({shift[0]:+.0f}, {shift[1]:+.0f}) px, turns {turn:+.0f}° and "
        f"scales x{float(found.scale[-1] / found.scale[0]):.2f} from the first frame to the last "
        f"({time.perf_counter() - started:.1f} s); the fit starts there")


def write_generated(folder: RunFolder, frames: torch.Tensor, fps: float) -> None:
    """The generated clip into the run folder: ``generated.npz`` (the fit's target, what a resume
    reads), ``generated.mp4`` and the filmstrip ``generated.png``; each written atomically."""
    import imageio.v3 as iio
    import numpy as np

    from .io import atomic_path
    from .writers.mp4 import write_video_frames

    rgb = (frames.clamp(0, 1).permute(0, 2, 3, 1) * 255.0 + 0.5).to(torch.uint8).numpy()
    with atomic_path(folder.generated_path, suffix=".npz") as tmp:
        np.savez_compressed(tmp, frames=rgb)
    write_video_frames(folder.generated_video_path, rgb, fps)
    strip = np.concatenate(list(rgb), axis=1)
    with atomic_path(folder.generated_picture_path, suffix=".png") as tmp:
        iio.imwrite(tmp, strip)


SMALL_PRIOR_PARAMETERS = 50_000_000
"""A denoiser with fewer weights than this gets no estimate line: it runs in seconds on any device
(the toy's 1.3 M-weight UNet: "~0.0014 s on H100"), and counting it on the meta device costs its
first run 2.7 s on our CPU. ModelScope's UNet has 1.41 B."""


def denoiser_parameters(guidance) -> int | None:
    """Weights of the denoiser a loaded guidance calls (None when it has none to count)."""
    unet = getattr(guidance, "unet", None)
    if unet is None or not hasattr(unet, "parameters"):
        return None
    return sum(parameter.numel() for parameter in unet.parameters())


def estimate_line(config: RunConfig, sketch, device: torch.device, prior_parameters: int | None = None) -> str | None:
    """The one-line cost estimate logged before the first step (:meth:`RunEstimate.one_line`), with
    the CPU warning appended when the run is on a CPU and a step would take over a minute.

    Called once the model is loaded, so the device's free memory already excludes its weights.
    None when the estimate cannot be computed (configs unknown offline, a model the meta device
    cannot build), and when the loaded denoiser has ``prior_parameters`` below
    :data:`SMALL_PRIOR_PARAMETERS`: the run goes on without it.
    """
    from .cost import available_memory
    from .errors import SketchMotionError
    from .estimate import estimate_run

    if prior_parameters is not None and prior_parameters < SMALL_PRIOR_PARAMETERS:
        return None
    try:
        estimate = estimate_run(config, sketch=sketch, device=device, free_memory=available_memory(device))
    except (SketchMotionError, NotImplementedError):  # NotImplementedError: an op without a meta-device kernel
        return None
    line = estimate.one_line()
    warning = estimate.cpu_warning() if device.type == "cpu" else None
    return f"{line}; {warning}" if warning else line


def animate(
    config: RunConfig,
    outputs: Sequence[str | Path] = (),
    run_dir: str | Path | None = None,
    resume: bool = False,
    progress: Callable[[StepInfo], None] | None = None,
    log: Callable[[str], None] = lambda message: None,
    export_size: int = 512,
    on_ready: Callable[[int], None] | None = None,
    components=None,
    export_fps: float | None = None,
    interpolate: str = "cubic",
) -> AnimateResult:
    """Run (or resume) one animation and write its run folder and ``outputs``.

    The run's frames (``animation.npz``) are at ``config.fps``; ``export_fps`` resamples the
    outputs to that rate (the run's frames are their keyframes, ``interpolate`` between them; see
    :func:`~sketchmotion.writers.write_outputs`), None writes the run's frames as they are.

    The sketch, the motion network and the guidance (the text-to-video model) are loaded first;
    only then is the run folder created, so a failed load leaves nothing behind. A run of no steps
    (``optim.steps == 0``, the joint fitter, SDS) checks the model's files but does not read its
    weights, nor build the regularisers (:func:`deferred_guidance`). ``on_ready(steps)``
    is called once loading is done, just before the first step (the CLI starts its bar there).
    ``components``: a text-to-video model already loaded (see :func:`build_guidance`).
    """
    from .losses import ARAPLoss, LengthAreaLoss
    from .motion import build_motion_model
    from .writers import write_outputs

    from .writers import check_outputs

    config.check()  # every setting's type and range (as a saved config.json's), before anything loads

    if not (isinstance(config.fps, (int, float)) and math.isfinite(config.fps) and config.fps > 0):
        raise ConfigError(f"fps must be a finite number > 0, got {config.fps!r}")  # before anything is loaded
    check_loop(config)
    from .writers.options import ExportOptions, output_frame_count

    ExportOptions(fps=export_fps, interpolate=interpolate)  # a bad --fps or --interpolate fails now, not after the run
    if export_fps is not None:
        output_frame_count(config.optim.num_frames, config.fps, export_fps)
    if config.prior_family is not None:
        from .pretrained.families import check_family

        check_family(config.prior_family)
    if outputs:
        check_outputs(list(outputs))  # a bad -o fails now, not after the whole run
    run_dir = Path(run_dir) if run_dir is not None else default_run_dir(config.sketch)
    # the sketch, target and objects file as absolute paths in config.json, the metadata and the checkpoint
    config = config.with_absolute_paths()
    folder = RunFolder(run_dir)
    if resume:
        folder.require_config()
    else:  # never into another program's folder: its config.json would be overwritten
        folder.require_run_folder("; choose another --run-dir")

    sketch = load_sketch(config.sketch, canvas_size=config.canvas_size, max_segment_length=config.max_segment_length, fit=config.fit)
    from .svg.objects import assign_objects

    sketch = assign_objects(sketch, config.objects or ("groups" if config.object_prompts else "none"))
    # every raster frame this run will render (its outputs, the run's filmstrip) fits in memory: a
    # drawing far taller than wide is refused now, not after the optimisation
    from .runs.report import FILMSTRIP_SIZE
    from .writers import check_raster_outputs

    check_raster_outputs(sketch, list(outputs), export_size)
    check_raster_outputs(sketch, [folder.picture_path(FILMSTRIP_PICTURE)], FILMSTRIP_SIZE)
    for warning in sketch.warnings:
        log(f"warning: {warning}")
    for prompt in dict.fromkeys([config.prompt, *config.object_prompts.values()]) if not config.target else ():
        vocabulary = vocabulary_warning(config.model, prompt) if prompt else None
        if vocabulary:
            log(f"warning: {vocabulary}")
    if not config.target:  # the family is recorded in config.json; a frame count it cannot take fails now
        config.prior_family = resolve_prior_family(config)
    device = resolve_device(config.device)
    torch.manual_seed(config.optim.seed)
    network = dataclasses.replace(config.motion, seed=config.optim.seed)  # the run's one seed initialises the network
    model = build_motion_model(config.motion_kind, sketch, config.optim.num_frames, network, periodic=config.loop).to(device)
    generated = None
    if config.method == "video":  # generate, then fit: the clip is the target
        from .guidance.augment import resize_frames
        from .guidance.target import TargetVideoGuidance

        generated = generated_clip(config, sketch, device, log, components=components, folder=folder if resume else None)
        guidance = TargetVideoGuidance(resize_frames(generated, config.optim.render_size)).to(device)
    elif (config.optim.steps == 0 and config.optim.fitter == "joint" and components is None and not config.target
          and not object_prompts(config, sketch)):
        guidance = deferred_guidance(config, sketch, device, log)  # no step calls the prior: its weights are not read
    else:
        guidance = build_guidance(config, sketch, device, log, components=components)
    from .guidance.target import TargetVideoGuidance

    if (isinstance(guidance, TargetVideoGuidance) and config.optim.global_init == "register" and config.optim.fitter == "joint"
            and not (resume and folder.has_checkpoint())):  # a target fit: start the global path at the clip's whole-drawing motion
        start_at_registered_motion(model, sketch, guidance.target, log)

    regularizers = []
    losses = config.losses
    no_steps = config.optim.steps == 0 and config.optim.fitter == "joint"  # no step evaluates them (the ARAP mesh: 0.6 s on the horse)
    if (losses.lambda_length > 0 or losses.lambda_area > 0) and not no_steps:
        regularizers.append(LengthAreaLoss(sketch, losses, periodic=config.loop).to(device))
    if losses.lambda_arap > 0 and not no_steps:
        regularizers.append(ARAPLoss(sketch, losses).to(device))

    run_dir.mkdir(parents=True, exist_ok=True)
    config.save(folder.config_path)  # with absolute paths (see above): a resume from elsewhere reads the same files
    if generated is not None and not folder.generated_path.exists():
        write_generated(folder, generated, config.fps)
    if on_ready is not None:
        on_ready(config.optim.steps)
    from .runs.folder import CheckpointWriter

    with CheckpointWriter() as checkpoints:  # the last checkpoint is written while the outputs are made
        started = time.perf_counter()
        result = (optimise if config.optim.fitter == "joint" else fit)(  # fit: the track fitter
            sketch,
            model,
            guidance,
            regularizers,
            config.optim,
            run_dir=run_dir,
            resume=resume and folder.has_checkpoint(),
            callback=progress,
            config_dict=config.to_dict(),
            checkpoints=checkpoints,
        )
        metadata = {
            "prompt": config.prompt,
            "preset": config.preset,
            "motion": config.motion_kind,
            "steps": result.step,
            "loop": config.loop,
            "seconds": round(time.perf_counter() - started, 3),
            "config": config.to_dict(),
        }
        if config.target:
            metadata["target"] = str(config.target)
        prior = getattr(guidance, "model", None)  # an SDS guidance: the model id, revision, family and classes
        if isinstance(prior, dict):
            metadata["prior"] = {key: prior[key] for key in ("model", "revision", "family", "classes") if key in prior}
        animation = Animation(sketch, result.points, fps=config.fps, metadata=metadata)
        animation.save(folder.animation_path)
        folder.write_history(result.history)
        if result.interrupted:
            raise Interrupted(
                f"interrupted at step {result.step}/{config.optim.steps}; saved {folder.animation_path}; "
                f"continue with: sketchmotion animate --resume {run_dir}"
            )
        from .runs.report import write_run_pictures

        write_run_pictures(run_dir)
        written = write_outputs(animation, list(outputs), size=export_size, fps=export_fps, interpolate=interpolate) if outputs else []
    return AnimateResult(animation, run_dir, written, result)


def check_loop(config: RunConfig) -> None:
    """Refuse a looping run the motion cannot loop: fewer than 3 frames, or the track fitter (which
    places the points frame by frame without the motion network)."""
    from .motion.base import LOOP_MIN_FRAMES

    if not isinstance(config.loop, bool):
        raise ConfigError(f"loop must be true or false, got {config.loop!r}")
    if not config.loop:
        return
    if config.optim.num_frames < LOOP_MIN_FRAMES:
        raise ConfigError(f"a looping motion needs at least {LOOP_MIN_FRAMES} frames, got {config.optim.num_frames}")
    if config.optim.fitter == "track":
        raise ConfigError("--loop shapes the motion network's output; the track fitter does not use it: use --fitter joint")


def load_run_config(run_dir: str | Path) -> RunConfig:
    """The resolved config of a run folder (:class:`InputError` when it has no ``config.json``)."""
    return RunConfig.load(RunFolder(run_dir).require_config())
