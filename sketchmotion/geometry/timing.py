"""Time: keyframes resampled to another frame rate, and periodic (looping) motion.

Pure functions on tensors whose first axis is frames (``points: (F, *, D)``, e.g. ``(F, P, 2)``
canvas px). Time is measured in **keyframe units**: keyframe ``f`` sits at time ``f``; an
animation of ``F`` keyframes at ``fps_in`` shows keyframe ``f`` from ``f / fps_in`` s to
``(f + 1) / fps_in`` s, so its clip lasts ``F / fps_in`` s. A periodic (looping) motion has period
``F``: time ``F`` is keyframe 0 again.

* :func:`resample_times`: the times of the frames of the same clip at another rate;
* :func:`resample_keyframes`: the points at those times, linear or a C1 cubic (Catmull-Rom)
  through the keyframes, periodic or held at the ends (a fixed matrix, :func:`resampling_matrix`,
  times the keyframes);
* :func:`periodic_projection`: the ``(F, F)`` projection of a per-frame sequence onto the
  trigonometric polynomials of a degree in the phase ``2π f / F`` (what ``--loop`` builds into
  the motion networks).
"""

from __future__ import annotations

import math

import torch

from .. import names as _names
from ..errors import ConfigError

INTERPOLATIONS = _names.INTERPOLATIONS
"""Values of ``method`` of :func:`resample_keyframes` (``--interpolate``)."""


def resampled_frame_count(num_frames: int, fps_in: float, fps_out: float) -> int:
    """``N = max(1, ⌊num_frames · fps_out / fps_in + ½⌋)``: the frames of the same clip at ``fps_out``."""
    return max(1, math.floor(num_frames * fps_out / fps_in + 0.5))


def resample_times(num_frames: int, fps_in: float, fps_out: float) -> torch.Tensor:
    """``(N,)`` float64 times (keyframe units) of the frames of ``num_frames`` keyframes at ``fps_in``
    replayed at ``fps_out`` over the same duration: ``t_j = j · fps_in / fps_out`` for
    ``j < N`` (:func:`resampled_frame_count`).

    Output frame ``j`` is shown from ``j / fps_out`` s, so the clip lasts ``N / fps_out`` s, within
    half an output frame of ``num_frames / fps_in`` s. Keyframe ``f`` is met exactly (as the float
    ``f``) by every ``j`` with ``j · fps_in = f · fps_out``.
    """
    if not (num_frames >= 1 and fps_in > 0 and fps_out > 0 and math.isfinite(fps_in) and math.isfinite(fps_out)):
        raise ConfigError(f"resampling needs frames >= 1 and finite rates > 0, got {num_frames}, {fps_in}, {fps_out}")
    count = resampled_frame_count(num_frames, fps_in, fps_out)
    # (j · fps_in) / fps_out, not j · (fps_in / fps_out): integer quotients come out exact
    return torch.arange(count, dtype=torch.float64) * fps_in / fps_out


def keyframe_tangents(points: torch.Tensor, periodic: bool = False) -> torch.Tensor:
    """Catmull-Rom tangents ``m_f = (p_{f+1} − p_{f−1}) / 2`` per keyframe (units of points per keyframe).

    ``points: (F, *)``, ``F >= 2``. Periodic: indices wrap. Otherwise the ends take one-sided
    differences ``p_1 − p_0`` and ``p_{F−1} − p_{F−2}``. Returns ``(F, *)``, differentiable.
    """
    if periodic:
        return (torch.roll(points, -1, dims=0) - torch.roll(points, 1, dims=0)) / 2
    inner = (points[2:] - points[:-2]) / 2
    return torch.cat([points[1:2] - points[:1], inner, points[-1:] - points[-2:-1]], dim=0)


def resample_keyframes(points: torch.Tensor, times: torch.Tensor, method: str = "cubic", periodic: bool = False) -> torch.Tensor:
    """The keyframes' motion at ``times``: ``(N, *)`` for ``points (F, *)`` (e.g. ``(F, P, 2)`` px).

    Args:
        points: ``(F, *)`` keyframes, frames first (any float dtype; the result has it).
        times: ``(N,)`` keyframe units (:func:`resample_times`).
        method: ``"linear"`` (straight lines between keyframes: C0) or ``"cubic"`` (cubic Hermite
            with :func:`keyframe_tangents`, i.e. uniform Catmull-Rom: C1).
        periodic: the motion repeats every ``F``: times wrap modulo ``F`` and the piece from
            keyframe ``F − 1`` to ``F`` ends on keyframe 0 (C1 across it with ``cubic``). Otherwise
            times are held to ``[0, F − 1]``: the curve is C1 on that interval and stays at the
            last keyframe after it (the last keyframe's own display time).

    Both methods are linear in the keyframes: the result is ``resampling_matrix(...) @ points``,
    one ``(N, F)`` by ``(F, P·2)`` product. Every keyframe is hit exactly: at ``t = f`` the matrix
    row is ``e_f`` (weights exactly 1 and 0), so the result is ``points[f]`` bit for bit.
    Differentiable w.r.t. ``points``.
    """
    if points.ndim < 1 or points.shape[0] < 1:
        raise ConfigError(f"points need a frames axis with at least one keyframe, got {tuple(points.shape)}")
    weights = resampling_matrix(points.shape[0], times, method, periodic).to(points.device, points.dtype)
    flat = points.reshape(points.shape[0], -1)
    return (weights @ flat).view(weights.shape[0], *points.shape[1:])


def resampling_matrix(num_frames: int, times: torch.Tensor, method: str = "cubic", periodic: bool = False) -> torch.Tensor:
    """``(N, F)`` float64 ``W`` with ``resample_keyframes(points, times, ...) = W @ points`` (see there).

    Per time ``t`` in the piece from keyframe ``i`` to ``j = i + 1`` (``j = 0`` closing a loop),
    ``s = t − i``: linear ``(1 − s) p_i + s p_j``; cubic Hermite
    ``h00 p_i + h10 m_i + h01 p_j + h11 m_j`` with ``m = T p`` (:func:`keyframe_tangents` as a matrix).
    """
    if method not in INTERPOLATIONS:
        raise ConfigError(f"interpolation must be one of {', '.join(INTERPOLATIONS)}, got {method!r}")
    times = torch.as_tensor(times, dtype=torch.float64).reshape(-1)
    if not torch.isfinite(times).all():
        raise ConfigError("resampling times must be finite")
    count = times.numel()
    if num_frames == 1:
        return torch.ones(count, 1, dtype=torch.float64)
    if periodic:
        local = torch.remainder(times, num_frames)
        start = local.floor().long().clamp(0, num_frames - 1)  # remainder may round up to F itself
        end = (start + 1) % num_frames
    else:
        local = times.clamp(0, num_frames - 1)
        start = local.floor().long().clamp(max=num_frames - 2)  # t = F − 1 is the end of the last piece
        end = start + 1
    s = (local - start.to(torch.float64)).clamp(0, 1)
    rows = torch.arange(count)
    weights = torch.zeros(count, num_frames, dtype=torch.float64)
    if method == "linear":
        weights.index_put_((rows, start), 1 - s, accumulate=True)
        weights.index_put_((rows, end), s, accumulate=True)
        return weights
    s2, s3 = s * s, s * s * s
    weights.index_put_((rows, start), 2 * s3 - 3 * s2 + 1, accumulate=True)  # h00
    weights.index_put_((rows, end), -2 * s3 + 3 * s2, accumulate=True)  # h01
    on_tangents = torch.zeros(count, num_frames, dtype=torch.float64)
    on_tangents.index_put_((rows, start), s3 - 2 * s2 + s, accumulate=True)  # h10
    on_tangents.index_put_((rows, end), s3 - s2, accumulate=True)  # h11
    tangents = keyframe_tangents(torch.eye(num_frames, dtype=torch.float64), periodic)  # T: m = T p
    return weights + on_tangents @ tangents


def periodic_degree(num_frames: int, harmonics: int) -> int:
    """The degree a periodic motion of ``F = num_frames`` frames keeps: ``min(harmonics, max(1, F // 4))``.

    Its fastest harmonic then spans at least 4 frames (one, the slowest, for ``F < 8``): near the
    alternating ``(−1)^f`` harmonic a sequence is a zigzag, not a motion, and a sequence short of
    only that one (degree ``(F − 1) // 2``) fits a motion that will not loop with a zigzag.
    """
    return max(1, min(int(harmonics), int(num_frames) // 4))


def periodic_projection(num_frames: int, harmonics: int) -> torch.Tensor:
    """``(F, F)`` float64 orthogonal projection onto the trigonometric polynomials of degree
    ``K = periodic_degree(F, harmonics)`` in the phase ``θ_f = 2π f / F``.

    ``Π[g, f] = (1 + 2 Σ_{m=1..K} cos(m (θ_g − θ_f))) / F`` (the Dirichlet kernel): circulant, so
    it commutes with a cyclic shift of the frames, and symmetric idempotent. ``Π @ values`` for
    ``values: (F, ...)`` is the sampled ``c + Σ_m a_m cos(m θ) + b_m sin(m θ)`` nearest to
    ``values``: a smooth function of the phase whose value at ``θ = 2π`` (frame ``F``) is frame 0's,
    so the step from the last frame to the first is like every other step.
    """
    degree = periodic_degree(num_frames, harmonics)
    frames = torch.arange(num_frames, dtype=torch.float64)
    delta = 2 * math.pi * (frames[:, None] - frames[None, :]) / num_frames  # θ_g − θ_f
    orders = torch.arange(1, degree + 1, dtype=torch.float64)
    return (1 + 2 * torch.cos(delta[..., None] * orders).sum(-1)) / num_frames
