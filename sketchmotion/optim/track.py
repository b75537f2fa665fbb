"""A fitter for large motions: follow the target clip frame by frame, stroke by stroke, then refine.

The joint fit (:func:`~sketchmotion.optim.loop.optimise` with target-video guidance) moves every
point by the gradient of an image loss; a stroke that moves far across others meets their ink on
the way and stays there (the wine glass's wave: 7.5–8 px RMS of a 256-px canvas). This fitter
first places every stroke by a search, not a gradient, then lets the image loss finish:

1. **Track** (coarse, :func:`track_strokes`): for frame 0 from the rest pose, then for each frame
   from the previous frame's placement, first the whole drawing, then every stroke from there gets
   the rigid motion (a rotation about its centroid and a shift) that puts its centre line on the
   frame's ink (:func:`place_strokes`): a
   grid over ``±max_degrees`` × ``±max_shift``, then a gradient polish of each stroke's best
   candidates. A candidate costs the mean distance of the stroke's samples (its ends included) to
   the middle lines of the ink (:func:`ink_field`) plus ``motion_weight`` × its RMS motion. The
   cost is per stroke, so a stroke only goes where its whole shape fits, never half onto a
   neighbour's ink. Two rules settle what a stroke's ink leaves open: it follows the motion its
   neighbours predict when that fits about as well (:func:`neighbour_motion`; a straight stroke
   whose ends meet other ink shows nothing of its motion along itself), and it stays where it was
   when its ink still is (a short stroke fits on any line nearby).
2. **Refine** (fine, :func:`track`): all frames on the target-video loss, ``OptimConfig.steps``
   Adam steps: first each stroke's rigid motion, then every point. LA + ARAP act on every stroke's
   shape in its own frame (:func:`stroke_shapes`), so they penalise how strokes deform, not how
   they move with respect to one another.

Every stroke of every tracked frame is a rigid motion of its rest shape, which is what
:func:`stroke_shapes` relies on. Units: points are canvas px (see :mod:`sketchmotion.conventions`);
fields are read in canvas px, and the settings are in px of a 128-px canvas (scaled with the
canvas), so they mean the same at every canvas and render size. Measured in ``bench/track.py``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import torch
import torch.nn.functional as F

from ..errors import ConfigError, InputError
from ..geometry.bezier import cubic_points
from ..render import coverage_to_rgb, gaussian_blur, rasterize, visible_widths
from ..svg.sketch import Sketch
from .config import OptimConfig
from .loop import OptimResult, Regularizer, StepInfo, _check_finite, _merge, optimise


@dataclass
class TrackConfig:
    """Settings of the track fitter: the frame-by-frame stroke search (coarse) and the refinement (fine)."""

    ink_threshold: float = 0.5
    """A target pixel is ink where its coverage (1 − mean RGB) is at least this."""
    max_degrees: float = 45.0
    """Largest rotation of a stroke between consecutive frames searched (degrees)."""
    degree_step: float = 3.0
    """Grid step of the rotation search (degrees)."""
    max_shift: float = 24.0
    """Largest shift of a stroke's centroid between consecutive frames searched, px of a 128-px canvas."""
    shift_step: float = 2.0
    """Grid step of the shift search, px of a 128-px canvas."""
    truncate: float = 8.0
    """Distances to ink are capped at this (px of a 128-px canvas), so a stroke part far from any
    ink (e.g. where the target is cropped) does not outweigh the rest."""
    outside: float = 2.0
    """Cost of a sample outside the frame, px of a 128-px canvas: between a sample on ink (below
    0.5) and the cap, so a stroke may reach beyond the frame as the target's does, while a stroke
    that leaves the frame costs more than one a grid step away from its ink."""
    motion_weight: float = 0.02
    """Cost per px of RMS sample motion (px of distance to ink per px moved): of placements that
    fit about equally, the smaller motion wins."""
    blur: float = 1.0
    """Blur (px of a 128-px frame) of the coverage whose peaks across a line are its middle (see :func:`ink_field`)."""
    neighbour_radius: float = 16.0
    """How far (px of a 128-px canvas) a stroke's motion predicts its neighbours' (0: never follow
    the neighbours, see ``neighbour_weight``)."""
    stay_distance: float = 1.0
    """A stroke stays (polished in place) when every one of its samples then lies within this
    distance of the middle of the ink, px of a 128-px canvas; only the others are searched for."""
    neighbour_weight: float = 0.1
    """Cost per px of distance from the motion the neighbours predict, when a stroke chooses
    between its first choice and that prediction (polished)."""
    neighbour_tolerance: float = 0.25
    """...but a stroke takes the prediction only where it fits the ink within this many px (of a
    128-px canvas) as well as the first choice: a large motion the ink shows clearly is not
    overruled by still neighbours."""
    candidates: int = 8
    """Best grid candidates per stroke that are polished by gradient steps."""
    polish_steps: int = 40
    """Gradient steps of the polish (on the turn and the shift of each candidate, px)."""
    polish_rate: float = 0.5
    """Polish step, px of a 128-px canvas per unit gradient of the cost (decays linearly to 0)."""
    samples_per_segment: int = 8
    """Points sampled per cubic segment along the centre line."""
    refine_lr: float = 0.1
    """Adam rate of the refinement, canvas px per step of a 128-px canvas (cosine-decayed to 0 in each stage)."""
    rigid_fraction: float = 0.5
    """Share of the refinement steps that move each stroke rigidly (the rest move every point)."""


# ---------------------------------------------------------------------------------------------
# pure functions


def ink_distance(frames: torch.Tensor, threshold: float = 0.5) -> torch.Tensor:
    """Exact Euclidean distance (px of the frames) from every pixel centre to the nearest ink pixel centre.

    Args:
        frames: ``(F, 3, H, W)`` RGB in [0, 1], ink over white.
        threshold: a pixel is ink where ``1 − mean(RGB) ≥ threshold``.

    Returns:
        ``(F, H, W)`` float32; ``H + W`` everywhere on a frame without ink. Not differentiable
        (a fixed field that costs are read from). Separable and brute force per line (O(H W (H + W))):
        first the vertical distance to ink in each column, then the 2-D distance along each row.
    """
    if frames.ndim != 4 or frames.shape[1] != 3:
        raise InputError(f"frames must be (F, 3, H, W), got {tuple(frames.shape)}")
    ink = (1.0 - frames.detach().float().mean(dim=1)) >= threshold  # (F, H, W)
    height, width = ink.shape[-2:]
    far = torch.tensor(float(height + width), device=frames.device)
    rows = torch.arange(height, dtype=torch.float32, device=frames.device)
    cols = torch.arange(width, dtype=torch.float32, device=frames.device)
    gap_y = (rows[:, None] - rows[None, :]).abs()[:, :, None]  # (H_out, H_in, 1)
    gap_x = (cols[:, None] - cols[None, :]).square()[None]  # (1, W_out, W_in)
    distances = []
    for frame_ink in ink:  # one frame at a time: the intermediate is (H, H, W)
        # column pass: g[y, x] = min over ink rows y' of |y − y'|
        vertical = torch.where(frame_ink[None], gap_y, far).amin(dim=1)  # (H, W)
        # row pass: d²[y, x] = min over x' of (x − x')² + g[y, x']²
        distances.append((gap_x + vertical.square()[:, None, :]).amin(dim=-1).sqrt().clamp_max(far))
    return torch.stack(distances)


def ink_field(frames: torch.Tensor, threshold: float = 0.5, sigma: float = 1.0) -> torch.Tensor:
    """Distance (px of the frame) from every pixel to the middle line of the nearest ink: ``(F, H, W)``.

    The middle lines are the ink pixels where the coverage, blurred by ``sigma`` px, peaks across
    the line: strictly above one neighbour and at least the other along one of the four directions
    (horizontal, vertical, two diagonals); along a line the blurred coverage is flat, so only the
    pixels across its middle pass. A stroke placed on its own line then reads about 0 over its whole
    length, its ends included, as it would in the middle of a longer line: nothing draws a short
    stroke onto more ink. (The distance to any ink, :func:`ink_distance`, is flat across the few px
    of a line's width and would let a stroke lie anywhere in it.) ``frames``: ``(F, 3, H, W)`` RGB
    in [0, 1], ink over white. Not differentiable.
    """
    coverage = (1.0 - frames.detach().float().mean(dim=1)).clamp(0.0, 1.0)  # (F, H, W)
    blurred = gaussian_blur(coverage, sigma)  # (F, H, W)
    padded = F.pad(blurred, (1, 1, 1, 1))
    height, width = blurred.shape[-2:]

    def neighbour(dy: int, dx: int) -> torch.Tensor:
        return padded[:, 1 + dy : 1 + dy + height, 1 + dx : 1 + dx + width]

    centre = blurred
    ridge = torch.zeros_like(centre, dtype=torch.bool)
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        before, after = neighbour(-dy, -dx), neighbour(dy, dx)
        ridge |= ((centre > before) & (centre >= after)) | ((centre >= before) & (centre > after))
    ridge &= coverage >= threshold
    middle = torch.where(ridge, 0.0, 1.0)[:, None].expand(-1, 3, -1, -1)  # middle lines as black ink over white
    return ink_distance(middle, 0.5)


def sample_strokes(points: torch.Tensor, sketch: Sketch, per_segment: int) -> torch.Tensor:
    """Points along the centre lines: ``points (..., P, 2)`` -> ``(..., S · per_segment, 2)`` canvas px.

    Sample ``s · per_segment + j`` lies on segment ``s`` at ``t = j / (per_segment − 1)``, so it
    belongs to stroke ``sketch.segment_stroke[s]``; both ends of every segment are samples (a
    stroke's ends pin where it lies along its own direction). Differentiable w.r.t. ``points``.
    """
    if per_segment < 2:
        raise InputError(f"samples per segment must be >= 2, got {per_segment}")
    t = torch.linspace(0.0, 1.0, per_segment, dtype=points.dtype, device=points.device)
    curves = cubic_points(points[..., sketch.segments.to(points.device), :], t)  # (..., S, n, 2)
    return curves.flatten(-3, -2)


def rotate(offsets: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Rotate ``offsets (..., 2)`` by ``angle`` (radians, broadcast to ``offsets[..., 0]``); y down, so positive turns clockwise on screen."""
    cos, sin = torch.cos(angle), torch.sin(angle)
    x, y = offsets[..., 0], offsets[..., 1]
    return torch.stack([x * cos - y * sin, x * sin + y * cos], dim=-1)


def rigid_motion(points: torch.Tensor, centroids: torch.Tensor, owner: torch.Tensor, angle: torch.Tensor, shift: torch.Tensor) -> torch.Tensor:
    """Move every stroke by its own rotation about its centroid and shift.

    Args:
        points: ``(N, 2)`` canvas px (samples or control points), or ``(..., N, 2)``.
        centroids: ``(K, 2)`` canvas px, the centre of rotation of every stroke, or ``(..., K, 2)``.
        owner: ``(N,)`` long, the stroke of every point.
        angle: ``(..., K)`` radians; shift: ``(..., K, 2)`` canvas px (any leading batch shape,
            e.g. candidates or frames, broadcast with those of ``points`` and ``centroids``).

    Returns:
        ``(..., N, 2)`` canvas px: ``c + R(θ)(x − c) + t`` with the owner's ``c, θ, t``.
        Differentiable w.r.t. ``angle``, ``shift`` and ``points``.
    """
    centre = centroids[..., owner, :]  # (..., N, 2)
    return centre + rotate(points - centre, angle[..., owner]) + shift[..., owner, :]


def read_distance(distance: torch.Tensor, points: torch.Tensor, canvas_size: int) -> torch.Tensor:
    """Bilinear read of a distance field at canvas-px points, in canvas px.

    Args:
        distance: ``(H, W)`` px of the field, ``H = W`` (pixel centres at ``j + 0.5``, see conventions).
        points: ``(..., 2)`` canvas px; outside the frame the border value is read.
        canvas_size: side of the canvas the points are in.

    Returns:
        ``(...)`` distances in canvas px; differentiable w.r.t. ``points``.
    """
    # the canvas and the frames are square: canvas px -> grid_sample's [-1, 1] is one scale
    grid = (points.reshape(1, -1, 1, 2) * (2.0 / canvas_size) - 1.0).to(distance.dtype)
    read = F.grid_sample(distance[None, None], grid, mode="bilinear", padding_mode="border", align_corners=False)
    return read.reshape(points.shape[:-1]) * (canvas_size / distance.shape[-1])


def ink_costs(
    field: torch.Tensor, moved: torch.Tensor, owner: torch.Tensor, num_strokes: int, canvas_size: int, truncate: float, outside: float,
) -> torch.Tensor:
    """How far every stroke's samples lie from the target's ink, under ``C`` candidate motions.

    A sample outside the frame costs ``outside`` (the target cannot show it, so it is not punished
    like a sample far from ink, but leaving the frame must cost more than a near miss on ink).

    Args:
        field: ``(H, W)`` the target frame's :func:`ink_field` (or :func:`ink_distance`), px of the frame.
        moved: ``(C, N, 2)`` canvas px, the samples under ``C`` candidate motions.
        owner: ``(N,)`` long stroke of every sample.
        truncate: cap of a sample's distance, canvas px.
        outside: the cost of a sample outside the frame, canvas px.

    Returns:
        ``(C, K)`` the mean over each stroke's samples, canvas px; differentiable w.r.t. ``moved``.
    """
    per_sample = read_distance(field, moved, canvas_size).clamp_max(truncate)  # (C, N)
    inside = ((moved >= 0) & (moved <= canvas_size)).all(dim=-1)
    per_sample = torch.where(inside, per_sample, outside)
    counts = torch.bincount(owner, minlength=num_strokes).clamp_min(1).to(per_sample)
    return per_sample.new_zeros(per_sample.shape[0], num_strokes).index_add_(1, owner, per_sample) / counts


def motion_size(angle: torch.Tensor, shift: torch.Tensor, radius: torch.Tensor) -> torch.Tensor:
    """RMS displacement (px) of a stroke's samples under a rotation about their centroid and a shift.

    ``angle (..., K)`` rad, ``shift (..., K, 2)`` px, ``radius (K,)`` px the samples' radius of
    gyration about their centroid -> ``(..., K)`` px: ``sqrt(|t|² + 2 (1 − cos θ) r²)`` (exact: the
    offsets from the centroid sum to zero, so the shift and the rotation's displacements are
    orthogonal on average).
    """
    return (shift.square().sum(-1) + 2.0 * (1.0 - torch.cos(angle)) * radius.square()).clamp_min(0.0).sqrt()


def stroke_shapes(offset: torch.Tensor, rest: torch.Tensor, angle: torch.Tensor, owner: torch.Tensor) -> torch.Tensor:
    """Every stroke's shape in its own frame: the rest pose plus the non-rigid part of the motion.

    Args:
        offset: ``(F, P, 2)`` canvas px, the fitted points minus the rest pose moved by each
            stroke's rigid motion.
        rest: ``(P, 2)`` canvas px, the rest pose.
        angle: ``(F, K)`` radians, every stroke's rotation in that rigid motion.
        owner: ``(P,)`` long, the stroke of every point.

    Returns:
        ``(F, P, 2)`` canvas px: ``rest + R(−θ_k) offset``. A stroke there is its fitted self moved
        rigidly back (the same lengths, the same ARAP energy of its own triangles); its placement
        relative to the other strokes is the rest pose's, so regularisers evaluated on it penalise
        how strokes deform, not how they move with respect to one another (the articulation the
        clip shows). Differentiable w.r.t. ``offset`` and ``angle``.
    """
    return rest + rotate(offset, -angle[..., owner])


# ---------------------------------------------------------------------------------------------
# the coarse stage: one frame


def place_strokes(
    points: torch.Tensor, field: torch.Tensor, sketch: Sketch, config: TrackConfig, whole: bool = False,
    guess: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The rigid motion of every stroke that best puts it on a target frame's ink.

    A grid of every rotation (``±max_degrees`` by ``degree_step``) and shift (``±max_shift`` by
    ``shift_step``) scores all strokes at once; each stroke's ``candidates`` best are polished by
    gradient descent and the cheapest wins.

    Args:
        points: ``(P, 2)`` canvas px, the start (the previous frame's placement, or the rest pose).
        field: ``(H, W)`` the target frame's :func:`ink_field`, px of the frame.
        sketch: its segments and strokes.
        config: search ranges, grid steps and cost weights (px of a 128-px canvas).
        whole: move the whole drawing as one stroke (then the rotation is ``(1,)``).
        guess: ``(P, 2)`` canvas px, the points moved by a guessed motion (the whole drawing's):
            a stroke whose ink is where the guess puts it stays there (before staying in place).

    Returns:
        ``(P, 2)`` canvas px: every stroke's control points moved by its chosen rotation about its
        centroid and shift; and the ``(K,)`` rotations (radians). Not differentiable (a search).
    """
    unit = sketch.canvas_size / 128.0
    segment_owner = torch.zeros_like(sketch.segment_stroke) if whole else sketch.segment_stroke
    owner = segment_owner.to(points.device).repeat_interleave(config.samples_per_segment)  # (N,)
    num_strokes = 1 if whole else sketch.num_strokes
    samples = sample_strokes(points.detach(), sketch, config.samples_per_segment)  # (N, 2)
    counts = torch.bincount(owner, minlength=num_strokes).clamp_min(1).to(samples)
    centroids = samples.new_zeros(num_strokes, 2).index_add_(0, owner, samples) / counts[:, None]  # (K, 2)
    centre = centroids[owner]  # (N, 2)
    gyration = (samples - centre).square().sum(-1)
    radius = (gyration.new_zeros(num_strokes).index_add_(0, owner, gyration) / counts).sqrt().clamp_min(unit)  # (K,)

    strokes = torch.arange(num_strokes, device=points.device)

    def on_ink(moved: torch.Tensor) -> torch.Tensor:
        return ink_costs(field, moved, owner, num_strokes, sketch.canvas_size, config.truncate * unit, config.outside * unit)

    with torch.no_grad():
        # one grid for every stroke: rotate once per angle, then add every shift
        angles = torch.deg2rad(_symmetric_range(config.max_degrees, config.degree_step)).to(samples)  # (A,)
        steps = _symmetric_range(config.max_shift, config.shift_step).to(samples) * unit
        shifts = torch.stack(torch.meshgrid(steps, steps, indexing="ij"), dim=-1).reshape(-1, 2)  # (S, 2)
        rotated = centre + rotate(samples - centre, angles[:, None])  # (A, N, 2)
        grid_ink = torch.stack([on_ink(turned[None] + shifts[:, None]) for turned in rotated])  # (A, S, K)

    def polish(angle: torch.Tensor, shift: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Gradient descent from ``(M, K)`` rotations and ``(M, K, 2)`` shifts on the distance to ink alone.

        On turns and shifts both in px (a turn of the stroke's radius of gyration): the field slopes
        by about 1 per px, so ``polish_rate`` px per unit gradient is stable, and where it is flat
        (along a straight stroke whose ends meet other ink) nothing moves; Adam would wander there.
        Returns the polished rotations, shifts and their ``(M, K)`` ink costs.
        """
        turn = (angle * radius).requires_grad_(True)
        shift = shift.clone().requires_grad_(True)
        for polish_step in range(config.polish_steps):
            cost = on_ink(rigid_motion(samples, centroids, owner, turn / radius, shift)).sum()
            grad_turn, grad_shift = torch.autograd.grad(cost, [turn, shift])
            rate = config.polish_rate * unit * (1.0 - polish_step / config.polish_steps)
            with torch.no_grad():
                turn -= rate * grad_turn
                shift -= rate * grad_shift
        with torch.no_grad():
            angle, shift = turn.detach() / radius, shift.detach()
            return angle, shift, on_ink(rigid_motion(samples, centroids, owner, angle, shift))

    # the grid's best by ink + motion_weight × motion, polished; the cheapest by the same cost wins
    with torch.no_grad():
        costs = (grid_ink + config.motion_weight * motion_size(angles[:, None, None], shifts[None, :, None], radius)).flatten(0, 1)
        index = costs.topk(min(config.candidates, costs.shape[0]), dim=0, largest=False).indices  # (M, K)
    angle, shift, ink = polish(angles[index // shifts.shape[0]], shifts[index % shifts.shape[0]])
    choice = (ink + config.motion_weight * motion_size(angle, shift, radius)).argmin(dim=0)  # (K,)
    angle, shift, ink = angle[choice, strokes], shift[choice, strokes], ink[choice, strokes]
    if config.neighbour_radius > 0 and num_strokes > 1:
        # then each stroke either keeps that choice or takes the motion its neighbours predict
        # (polished), whichever costs less by ink + neighbour_weight × the distance from the
        # prediction, provided the prediction fits the ink about as well: a stroke whose ink hardly
        # tells its motion (a straight one whose ends meet other ink) moves with its neighbours,
        # while one whose own ink says otherwise is not held back
        prior_angle, prior_shift = neighbour_motion(samples, owner, centroids, angle, shift, config.neighbour_radius * unit)
        follow_angle, follow_shift, follow_ink = (value[0] for value in polish(prior_angle[None], prior_shift[None]))
        weight = config.neighbour_weight
        keep_cost = ink + weight * motion_size(angle - prior_angle, shift - prior_shift, radius)
        follow_cost = follow_ink + weight * motion_size(follow_angle - prior_angle, follow_shift - prior_shift, radius)
        follow = (follow_cost < keep_cost) & (follow_ink <= ink + config.neighbour_tolerance * unit)
        angle = torch.where(follow, follow_angle, angle)
        shift = torch.where(follow[:, None], follow_shift, shift)
    # a stroke whose ink is still where it was (every sample within ``stay_distance`` of the
    # middle of the ink after a polish from no motion, its ends included; at least half of it
    # inside the frame, whose border hides the rest) stays: a short stroke fits on any line
    # nearby, and would hop onto one passing by
    def stays(start_angle: torch.Tensor, start_shift: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Polish from ``(K,)``, ``(K, 2)``; and ``(K,)`` bool: does every sample then lie on ink?"""
        stay_angle, stay_shift, _ = (value[0] for value in polish(start_angle[None], start_shift[None]))
        with torch.no_grad():
            stayed = rigid_motion(samples, centroids, owner, stay_angle, stay_shift)
            inside = ((stayed >= 0) & (stayed <= sketch.canvas_size)).all(dim=-1)
            distance = torch.where(inside, read_distance(field, stayed, sketch.canvas_size), 0.0)  # (N,): the frame hides the rest
            farthest = distance.new_zeros(num_strokes).scatter_reduce_(0, owner, distance, "amax")
            shown = distance.new_zeros(num_strokes).index_add_(0, owner, inside.to(distance)) / counts  # share inside the frame
        return stay_angle, stay_shift, (farthest <= config.stay_distance * unit) & (shown >= 0.5)

    starts = [(torch.zeros_like(angle), torch.zeros_like(shift))]
    if guess is not None:  # tried last, so it wins where both it and staying in place fit
        starts.append(rigid_fit(samples, sample_strokes(guess.detach(), sketch, config.samples_per_segment), owner, centroids))
    for start_angle, start_shift in starts:
        stay_angle, stay_shift, stay = stays(start_angle, start_shift)
        angle = torch.where(stay, stay_angle, angle)
        shift = torch.where(stay[:, None], stay_shift, shift)
    with torch.no_grad():
        point_owner = torch.zeros(sketch.num_points, dtype=torch.long) if whole else sketch.point_stroke
        return rigid_motion(points.detach(), centroids, point_owner.to(points.device), angle, shift), angle


def neighbour_motion(
    samples: torch.Tensor, owner: torch.Tensor, centroids: torch.Tensor, angle: torch.Tensor, shift: torch.Tensor, radius: float,
    sources: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The rigid motion of every stroke that the OTHER strokes' motions predict for it.

    Every sample's predicted displacement is the average of the other strokes' samples'
    displacements, weighted by ``exp(−d² / 2 radius²)`` of their distance ``d`` (and shrunk toward
    0 where no other stroke is near); each stroke's prediction is the rigid motion (rotation about
    its centroid, shift) closest to its samples' predicted displacements (2-D Procrustes).

    Args:
        samples: ``(N, 2)`` canvas px; owner: ``(N,)`` their strokes; centroids: ``(K, 2)``.
        angle, shift: ``(K,)`` rad and ``(K, 2)`` px, every stroke's own motion.
        radius: px, how far a neighbour's motion reaches.
        sources: ``(K,)`` bool, the strokes whose motions count (default all).

    Returns:
        ``(K,)`` rad and ``(K, 2)`` px. Not differentiable.
    """
    with torch.no_grad():
        num_strokes = centroids.shape[0]
        displacement = rigid_motion(samples, centroids, owner, angle, shift) - samples  # (N, 2)
        weight = torch.exp(-torch.cdist(samples, samples).square() / (2.0 * radius**2))  # (N, N)
        weight = weight * (owner[:, None] != owner[None, :])
        if sources is not None:
            weight = weight * sources[owner][None, :]
        predicted = samples + weight @ displacement / (weight.sum(-1, keepdim=True) + 1.0)  # +1: a lone stroke keeps still
        counts = torch.bincount(owner, minlength=num_strokes).clamp_min(1).to(samples)[:, None]
        return rigid_fit(samples, predicted, owner, centroids)


def rigid_fit(source: torch.Tensor, target: torch.Tensor, owner: torch.Tensor, centroids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Every stroke's rigid motion (rotation about its centroid, shift) closest to moving ``source`` onto ``target``.

    ``source``, ``target``: ``(N, 2)`` canvas px; ``owner``: ``(N,)``; ``centroids``: ``(K, 2)`` of
    the source samples -> ``(K,)`` rad and ``(K, 2)`` px (2-D Procrustes, least squares).
    """
    num_strokes = centroids.shape[0]
    counts = torch.bincount(owner, minlength=num_strokes).clamp_min(1).to(source)[:, None]
    mean = target.new_zeros(num_strokes, 2).index_add_(0, owner, target) / counts  # (K, 2)
    offsets, moved = source - centroids[owner], target - mean[owner]
    dot = offsets.new_zeros(num_strokes).index_add_(0, owner, (offsets * moved).sum(-1))
    cross = offsets.new_zeros(num_strokes).index_add_(0, owner, offsets[:, 0] * moved[:, 1] - offsets[:, 1] * moved[:, 0])
    return torch.atan2(cross, dot), mean - centroids


def _symmetric_range(limit: float, step: float) -> torch.Tensor:
    """``(-n·step, …, 0, …, n·step)`` with ``n = floor(limit / step)``; ``(0,)`` for a zero limit."""
    count = int(math.floor(limit / step + 1e-9)) if step > 0 else 0
    return torch.arange(-count, count + 1, dtype=torch.float32) * step


def track_strokes(sketch: Sketch, target_frames: torch.Tensor, config: TrackConfig | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """The coarse stage: every frame's stroke placement, each frame starting from the previous one.

    Args:
        sketch: the rest pose (frame 0 starts from it).
        target_frames: ``(F, 3, H, W)`` RGB in [0, 1], ink over white.

    Returns:
        ``(F, P, 2)`` canvas px, and ``(F, K)`` every stroke's rotation from the rest pose
        (radians): each frame's strokes are rigid motions of the rest pose's. Not differentiable.
    """
    config = config or TrackConfig()
    fields = ink_field(target_frames, config.ink_threshold, config.blur * target_frames.shape[-1] / 128.0)  # (F, H, W)
    placed = sketch.points.to(target_frames.device)
    turned = placed.new_zeros(sketch.num_strokes)
    frames, angles = [], []
    for frame_idx in range(fields.shape[0]):
        # coarse to fine: the whole drawing's motion first, a guess every stroke may keep
        guess, _ = place_strokes(placed, fields[frame_idx], sketch, config, whole=True)
        placed, turn = place_strokes(placed, fields[frame_idx], sketch, config, guess=guess)
        turned = turned + turn
        frames.append(placed)
        angles.append(turned)
    return torch.stack(frames), torch.stack(angles)


# ---------------------------------------------------------------------------------------------
# the whole fitter


def track(
    sketch: Sketch,
    guidance,
    regularizers: list[Regularizer],
    config: OptimConfig,
    track_config: TrackConfig | None = None,
    *,
    callback: Callable[[StepInfo], None] | None = None,
) -> OptimResult:
    """Fit the control points to a target clip: track every stroke frame by frame, then refine all frames.

    Args:
        sketch: rest pose, canvas px.
        guidance: a :class:`~sketchmotion.guidance.target.TargetVideoGuidance` (its ``target``
            frames ``(F, 3, H, W)`` are tracked; its loss drives the refinement).
        regularizers: LA / ARAP callables on ``(F, P, 2)`` canvas px.
        config: ``steps`` (refinement steps), ``render_size``, ``num_frames``, ``edge_end``.
        track_config: the coarse stage's settings.
        callback: called with a :class:`StepInfo` after every refinement step.

    Returns:
        :class:`OptimResult` with the refined ``(F, P, 2)`` points (canvas px, on the CPU); the
        history has one entry per refinement step, the tracking's seconds in the first.
    """
    track_config = track_config or TrackConfig()
    target = getattr(guidance, "target", None)
    if target is None or target.ndim != 4:
        raise ConfigError("the track fitter fits a target clip: use it with --target or --method video")
    started = time.perf_counter()
    tracked, tracked_angle = track_strokes(sketch, target, track_config)  # (F, P, 2), (F, K)
    tracked_seconds = time.perf_counter() - started
    device = target.device
    segments = sketch.segments.to(device)
    widths = visible_widths(sketch.segment_widths.to(device), config.render_size, sketch.canvas_size, config.min_width)
    owner = sketch.point_stroke.to(device)
    num_frames, num_strokes = tracked.shape[0], sketch.num_strokes
    counts = torch.bincount(owner, minlength=num_strokes).clamp_min(1).to(tracked)[:, None]
    centroids = tracked.new_zeros(num_frames, num_strokes, 2).index_add_(1, owner, tracked) / counts  # (F, K, 2)
    unit = sketch.canvas_size / 128.0
    rest = sketch.points.to(device)

    # the fine stage's parameters: first each stroke's rigid motion from its tracked pose (F, K),
    # (F, K, 2), then a free offset of every point (F, P, 2) on top
    angle = tracked.new_zeros(num_frames, num_strokes, requires_grad=True)
    shift = tracked.new_zeros(num_frames, num_strokes, 2, requires_grad=True)
    offset = torch.zeros_like(tracked, requires_grad=True)
    rigid_steps = int(round(config.steps * track_config.rigid_fraction))
    lr = track_config.refine_lr * unit
    radius = 20.0 * unit  # a turn of 1 rad moves a point at this distance by that many px
    optimizer = torch.optim.Adam([
        {"params": [angle], "lr": lr / radius, "base": lr / radius},
        {"params": [shift], "lr": lr, "base": lr},
        {"params": [offset], "lr": 0.0, "base": lr},
    ])
    history: list[dict[str, float]] = []
    for step in range(config.steps):
        step_started = time.perf_counter()
        rigid = step < rigid_steps
        stage_step, stage_steps = (step, rigid_steps) if rigid else (step - rigid_steps, config.steps - rigid_steps)
        decay = 0.5 * (1.0 + math.cos(math.pi * stage_step / max(stage_steps, 1)))
        for group in optimizer.param_groups:
            free = group["params"][0] is offset
            group["lr"] = group["base"] * decay if free != rigid else 0.0
        optimizer.zero_grad()
        points = rigid_motion(tracked, centroids, owner, angle, shift) + offset  # (F, P, 2)
        frames = coverage_to_rgb(rasterize(points, segments, widths, config.render_size, canvas_size=sketch.canvas_size, edge=config.edge_end))
        result = guidance(frames, step)
        terms = {"guidance": result.loss}
        if not rigid:
            terms.update(_merge(regularizers, stroke_shapes(offset, rest, tracked_angle + angle, owner), None))
        _check_finite(terms, step, None)
        sum(terms.values()).backward()
        optimizer.step()
        logged = {**result.terms, **{name: float(value.detach()) for name, value in terms.items() if name != "guidance"}}
        if step == 0:
            logged["track_seconds"] = tracked_seconds
        history.append({"step": step + 1, **logged})
        if callback is not None:
            callback(StepInfo(step + 1, config.steps, logged, lr * decay, lr * decay, time.perf_counter() - step_started))
    with torch.no_grad():
        points = rigid_motion(tracked, centroids, owner, angle, shift) + offset
    return OptimResult(points.detach().float().cpu(), history, config.steps)


def fit(sketch: Sketch, model: torch.nn.Module, guidance, regularizers: list[Regularizer], config: OptimConfig, **loop_options) -> OptimResult:
    """The fitter ``config.fitter`` names, with :func:`~sketchmotion.optim.loop.optimise`'s arguments.

    ``joint``: :func:`~sketchmotion.optim.loop.optimise` (``loop_options``: ``run_dir``, ``resume``,
    ``callback``, ``config_dict``). ``track``: :func:`track` on ``guidance``'s target; ``model`` is
    not used and no checkpoint is written (only ``callback`` of ``loop_options`` applies).

    Raises:
        ConfigError: ``track`` without target-video guidance.
    """
    if config.fitter != "track":
        return optimise(sketch, model, guidance, regularizers, config, **loop_options)
    return track(sketch, guidance, regularizers, config, callback=loop_options.get("callback"))
