"""The optimisation loop: one short function that reads top to bottom.

schedule -> render -> losses (a dict of named terms) -> backward -> clip -> step -> zero grad ->
log -> checkpoint. Per step: LiveSketch's two passes (local, then global, each its own draws and
guidance scale), a single pass, or the two passes fused into one (one render and guidance call
whose two scales give each path its gradient; see :func:`optimise`). Progress leaves through a callback, so the library never imports rich.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence

import torch

from ..conventions import REFERENCE_CANVAS
from ..errors import CheckpointError, NonFiniteLossError
from ..guidance.base import Guidance, guide_at_scales
from ..motion import PathOptimizers, adam
from ..render import coverage_to_rgb, rasterize, visible_widths
from ..runs.folder import CheckpointWriter, RunFolder, load_checkpoint
from ..svg.sketch import Sketch
from .config import OptimConfig
from .refine import RefinementMLP
from .schedule import livesketch_lr_factor

Regularizer = Callable[..., dict]
"""``(points (F, P, 2) canvas px, affine (F, 2, 3) | None) -> {name: weighted scalar}``."""


@dataclass
class StepInfo:
    """What the callback receives after every step."""

    step: int
    """Steps completed so far (1-based after the first step)."""
    total: int
    terms: dict[str, float]
    lr_local: float
    lr_global: float
    seconds: float
    """Wall time of this step."""


@dataclass
class OptimResult:
    """``points``: final ``(F, P, 2)`` canvas px; ``history``: one dict of terms per step."""

    points: torch.Tensor
    history: list[dict[str, float]] = field(default_factory=list)
    step: int = 0
    interrupted: bool = False


class _InterruptFlag:
    """Ctrl-C finishes the current step, then the loop checkpoints and stops. A second Ctrl-C aborts."""

    def __init__(self) -> None:
        self.requested = False

    @contextlib.contextmanager
    def installed(self):
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        previous = signal.getsignal(signal.SIGINT)

        def handler(signum, frame):
            if self.requested:
                raise KeyboardInterrupt
            self.requested = True

        signal.signal(signal.SIGINT, handler)
        try:
            yield self
        finally:
            signal.signal(signal.SIGINT, previous)


def _check_finite(terms: dict[str, torch.Tensor], step: int, run_dir: Path | None) -> None:
    for name, value in terms.items():
        if not torch.isfinite(value).all():
            kept = f"; the last good checkpoint is kept in {run_dir}" if run_dir else ""
            raise NonFiniteLossError(f"loss term '{name}' became {float(value.detach())} at step {step}{kept}")


def _merge(regularizers: Iterable[Regularizer], points: torch.Tensor, affine: torch.Tensor | None) -> dict[str, torch.Tensor]:
    terms: dict[str, torch.Tensor] = {}
    for reg in regularizers:
        terms.update(reg(points, affine))
    return terms


@dataclass
class GuidedView:
    """One guidance term of a step: a guidance applied to the frames of a part of the sketch.

    ``name``: None for the whole sketch (its terms are logged as ``sds``, ...), else the object's id
    (logged as ``sds_<id>``); ``segments``: ``(S_v,)`` long indices of the segments rendered for
    this view (None = all); ``weight``: factor of the view's guidance loss.
    """

    guidance: Guidance
    name: str | None = None
    segments: torch.Tensor | None = None
    weight: float = 1.0


def _no_steps(model: torch.nn.Module) -> OptimResult:
    """The result of a run of no steps: the network's first output, no history (the paper
    schedule's refinement MLP starts at the identity, so it would return the same points).

    No optimiser is made (torch's first one imports ``torch._dynamo``, 1.7 s on our CPU) and no
    checkpoint is written: a resumed 0-step run starts again from step 0 and gets the same frames.
    """
    with torch.no_grad():
        points = model().points
    return OptimResult(points.detach().float().cpu(), [], 0, interrupted=False)


def optimise(
    sketch: Sketch,
    model: torch.nn.Module,
    guidance: Guidance | Sequence[GuidedView],
    regularizers: list[Regularizer],
    config: OptimConfig,
    *,
    run_dir: Path | None = None,
    resume: bool = False,
    callback: Callable[[StepInfo], None] | None = None,
    config_dict: dict | None = None,
    checkpoints: CheckpointWriter | None = None,
) -> OptimResult:
    """Optimise ``model`` (a motion network) so its rendered frames satisfy ``guidance``.

    Args:
        sketch: rest pose; its ``canvas_size`` is the unit of the model's points.
        model: a :class:`~sketchmotion.motion.MotionModel` already on its device and dtype.
        guidance: scores frames ``(F, 3, H, W)`` in [0, 1]; returns ``.loss`` and ``.terms``. Or
            several :class:`GuidedView` (a prompt per object: each object rendered alone and
            guided by its prompt, plus the whole sketch by the scene prompt), whose weighted losses
            are summed; each view draws its own random numbers, in the order given.
        regularizers: LA / ARAP callables (empty for the ``livesketch`` preset).
        config: the optimisation settings.
        run_dir: where ``checkpoint.pt`` goes (every ``checkpoint_every`` steps and at the end).
        resume: continue from ``run_dir/checkpoint.pt`` bit-for-bit.
        callback: called with a :class:`StepInfo` after every step.
        config_dict: the resolved run config, stored inside checkpoints.
        checkpoints: the writer of the checkpoints, whose writes run in the background; the caller
            waits for the last one (:meth:`CheckpointWriter.wait`). None: a writer of its own, waited
            for before returning.
    """
    device = next(model.parameters()).device
    dtype = next(model.parameters()).dtype
    segments = sketch.segments.to(device)
    widths = visible_widths(sketch.segment_widths.to(device, dtype), config.render_size, sketch.canvas_size, config.min_width)
    unit = REFERENCE_CANVAS / sketch.canvas_size
    schedule_paper = config.regularizer_schedule == "paper" and bool(regularizers)

    if config.steps == 0:  # nothing to optimise: the network's first output, no optimiser and no checkpoint
        return _no_steps(model)

    # ---- optimisers (both paths, both zeroed before every pass), refinement MLP, random generator
    betas, eps = tuple(config.adam_betas), config.adam_eps
    optimizers = PathOptimizers(model, config.lr_local, config.lr_global, betas=betas, eps=eps, tensorwise=config.optimizer == "tensorwise-adam")
    opt_local, opt_global = optimizers.optimizers
    refiner = opt_refine = None
    if schedule_paper:
        harmonics = model.config.loop_harmonics if getattr(model, "periodic", False) else None  # a looped motion stays looped
        refiner = RefinementMLP(config.num_frames, sketch.canvas_size, loop_harmonics=harmonics).to(device, dtype)
        opt_refine = adam(refiner.parameters(), lr=config.refine_lr)
    generator = torch.Generator().manual_seed(config.seed)
    history: list[dict[str, float]] = []
    start_step = 0

    checkpoint_path = RunFolder(run_dir).checkpoint_path if run_dir is not None else None
    writer = checkpoints if checkpoints is not None else CheckpointWriter()
    if resume and checkpoint_path is not None and checkpoint_path.exists():
        state = load_checkpoint(checkpoint_path, map_location=device)  # weights only: tensors and plain values
        try:
            model.load_state_dict(state["model"])
            opt_local.load_state_dict(state["opt_local"])
            opt_global.load_state_dict(state["opt_global"])
            if refiner is not None and state.get("refiner") is not None:
                refiner.load_state_dict(state["refiner"])
                opt_refine.load_state_dict(state["opt_refine"])
            generator.set_state(state["generator"].cpu())
            torch.set_rng_state(state["torch_rng"].cpu())
        except (RuntimeError, KeyError, ValueError, TypeError, IndexError) as exc:  # another network's or a damaged state
            first = str(exc).strip().splitlines()[0][:200] if str(exc).strip() else type(exc).__name__
            raise CheckpointError(f"{checkpoint_path} does not fit this run ({first}); delete it to start from step 0") from None
        history = list(state["history"])
        start_step = int(state["step"])

    def save_checkpoint(step: int, last: bool = False) -> None:
        if checkpoint_path is None:
            return
        state = {
            "step": step,
            "model": model.state_dict(),
            "opt_local": opt_local.state_dict(),
            "opt_global": opt_global.state_dict(),
            "refiner": refiner.state_dict() if refiner is not None else None,
            "opt_refine": opt_refine.state_dict() if opt_refine is not None else None,
            "generator": generator.get_state(),
            "torch_rng": torch.get_rng_state(),
            "history": history,
            "config": config_dict,
        }
        writer.write(checkpoint_path, state, last=last)  # last: nothing updates the state again, no copy

    views = [GuidedView(guidance)] if not isinstance(guidance, (list, tuple)) else list(guidance)
    view_segments = [None if view.segments is None else view.segments.to(device) for view in views]

    def render(points: torch.Tensor, edge: float, subset: torch.Tensor | None = None) -> torch.Tensor:
        chosen, chosen_widths = (segments, widths) if subset is None else (segments[subset], widths[subset])
        coverage = rasterize(points, chosen, chosen_widths, config.render_size, canvas_size=sketch.canvas_size, edge=edge)
        return coverage_to_rgb(coverage)

    def guide(points: torch.Tensor, edge: float, step: int, scales: Sequence[float]) -> list[tuple[dict, dict]]:
        """For each guidance scale: (loss terms ``{"guidance" | "guidance_<object>": scalar}``, logged floats)."""
        per_scale: list[tuple[dict, dict]] = [({}, {}) for _ in scales]
        for view, subset in zip(views, view_segments):
            results = guide_at_scales(view.guidance, render(points, edge, subset), step, scales, generator=generator)
            suffix = "" if view.name is None else f"_{view.name}"
            for (terms, logged), result in zip(per_scale, results):
                terms[f"guidance{suffix}"] = result.loss if view.weight == 1.0 else view.weight * result.loss
                logged.update({f"{name}{suffix}": float(value) for name, value in result.terms.items()})
        return per_scale

    def clip(params) -> None:
        if config.grad_clip is not None:
            torch.nn.utils.clip_grad_norm_(list(params), config.grad_clip)

    passes = (
        [("local", config.guidance_scale_local, opt_local), ("global", config.guidance_scale_global, opt_global)]
        if config.passes == "two"
        else [("both", config.guidance_scale_local, None)]
    )
    path_params = [[p for group in optimizer.param_groups for p in group["params"]] for optimizer in (opt_local, opt_global)]

    def fused_pass(step: int, edge: float, logged: dict[str, float]) -> None:
        """ONE render, guidance call and graph; each path gets the gradient at its own scale."""
        out = model()
        scales = (config.guidance_scale_local, config.guidance_scale_global)
        guided = guide(out.points, edge, step, scales)
        regular = _merge(regularizers, out.points, out.affine) if regularizers and not schedule_paper else {}
        totals = []
        for (guidance_terms, guidance_logged), suffix in zip(guided, ("", "_global")):
            terms = {**guidance_terms, **regular}
            _check_finite(terms, step, run_dir)
            totals.append(sum(terms.values()))
            logged.update({f"{name}{suffix}": value for name, value in guidance_logged.items()})
        logged.update({name: float(value.detach()) for name, value in regular.items()})
        # Both gradients first (two vector-Jacobian products of one graph), then both updates: an
        # update in between would change parameters the second product still needs.
        gradients = [
            torch.autograd.grad(total, params, retain_graph=index == 0, allow_unused=True) if params else ()
            for index, (total, params) in enumerate(zip(totals, path_params))
        ]
        for params, grads, optimizer in zip(path_params, gradients, (opt_local, opt_global)):
            for param, grad in zip(params, grads):
                param.grad = grad
            clip(params)
            optimizer.step()

    interrupt = _InterruptFlag()
    step = start_step
    try:
        with interrupt.installed():
            while step < config.steps and not interrupt.requested:
                started = time.perf_counter()
                # ---- schedule
                factor = 1.0 if config.constant_lr else livesketch_lr_factor(
                    step, config.steps, config.lr_init, config.lr_final, config.lr_delay_mult, config.lr_delay_steps
                )
                optimizers.set_lr(config.lr_local * factor, config.lr_global * factor)
                progress = step / max(config.steps - 1, 1)
                edge = config.edge_start + (config.edge_end - config.edge_start) * progress
                logged: dict[str, float] = {}

                if config.passes == "fused":
                    optimizers.zero_grad()
                    fused_pass(step, edge, logged)
                else:
                    for pass_name, guidance_scale, optimizer in passes:
                        optimizers.zero_grad()
                        # ---- render and losses
                        out = model()
                        (terms, guided_logged), = guide(out.points, edge, step, [guidance_scale])
                        if regularizers and not schedule_paper:
                            terms.update(_merge(regularizers, out.points, out.affine))
                        _check_finite(terms, step, run_dir)
                        # ---- backward, clip, step
                        sum(terms.values()).backward()
                        if optimizer is None:
                            clip(model.parameters())
                            optimizers.step()
                        else:
                            clip(path_params[0 if optimizer is opt_local else 1])
                            optimizer.step()
                        suffix = "" if pass_name in ("local", "both") else "_global"
                        for name, value in terms.items():
                            if not name.startswith("guidance"):
                                logged[f"{name}{suffix}"] = float(value.detach())
                        logged.update({f"{name}{suffix}": value for name, value in guided_logged.items()})
                optimizers.zero_grad()

                # ---- the paper's second stage: refine the guided points on LA + ARAP + fidelity
                if schedule_paper:
                    with torch.no_grad():
                        guided_out = model()
                    for _ in range(config.refine_steps):
                        opt_refine.zero_grad(set_to_none=True)
                        refined = refiner(guided_out.points)
                        terms = _merge(regularizers, refined, guided_out.affine)
                        terms["fidelity"] = config.refine_fidelity * ((refined - guided_out.points) * unit).pow(2).sum()
                        _check_finite(terms, step, run_dir)
                        sum(terms.values()).backward()
                        opt_refine.step()
                    opt_refine.zero_grad(set_to_none=True)
                    logged.update({name: float(value.detach()) for name, value in terms.items()})

                # ---- log, checkpoint
                step += 1
                history.append({"step": step, **logged})
                if callback is not None:
                    callback(StepInfo(step, config.steps, logged, config.lr_local * factor, config.lr_global * factor, time.perf_counter() - started))
                if step % config.checkpoint_every == 0 or step == config.steps or interrupt.requested:
                    save_checkpoint(step, last=step == config.steps or interrupt.requested)
    except BaseException:
        if checkpoints is None:  # the last good checkpoint reaches the disk before the error leaves
            with contextlib.suppress(Exception):
                writer.wait()
        raise

    with torch.no_grad():
        points = model().points
        if refiner is not None:
            points = refiner(points)
    if step == start_step and checkpoint_path is not None and not checkpoint_path.exists():
        save_checkpoint(step)
    if checkpoints is None:
        writer.wait()
    return OptimResult(points.detach().float().cpu(), history, step, interrupted=interrupt.requested and step < config.steps)

