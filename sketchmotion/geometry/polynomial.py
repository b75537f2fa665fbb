"""Vector polynomials in Bézier form: power-basis conversion and the minima of their norm.

Used to place quadrature break points where an integrand ``|Q(u)|`` dips towards zero (a cusp of a
curve's speed, a curve point that does not move between frames).
"""

from __future__ import annotations

import functools
import math

import torch


@functools.lru_cache(maxsize=8)
def _bernstein_to_power(degree: int) -> torch.Tensor:
    # B_j^n(u) = Σ_k C(n, k) C(k, j) (−1)^(k − j) u^k
    matrix = torch.zeros(degree + 1, degree + 1, dtype=torch.float64)
    for k in range(degree + 1):
        for j in range(k + 1):
            matrix[k, j] = math.comb(degree, k) * math.comb(k, j) * (-1) ** (k - j)
    return matrix


@functools.lru_cache(maxsize=8)
def _product_scatter(len_a: int, len_b: int) -> torch.Tensor:
    # one-hot (i, j, i + j): coefficients of a product of two power series
    scatter = torch.zeros(len_a, len_b, len_a + len_b - 1, dtype=torch.float64)
    for i in range(len_a):
        for j in range(len_b):
            scatter[i, j, i + j] = 1.0
    return scatter


def bezier_to_power(ctrl: torch.Tensor) -> torch.Tensor:
    """Power-basis coefficients of a Bézier polynomial.

    ``ctrl: (..., n + 1, D)`` control points -> ``(..., n + 1, D)`` coefficients of ``u⁰ … uⁿ``.
    """
    matrix = _bernstein_to_power(ctrl.shape[-2] - 1).to(ctrl)
    return torch.einsum("kj,...jd->...kd", matrix, ctrl)


def polyval(coefficients: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """Horner evaluation of scalar polynomials.

    ``coefficients: (..., n + 1)`` (``u⁰`` first), ``u: (..., N)`` or ``(N,)`` -> ``(..., N)``.
    (Vector polynomials are evaluated one component at a time: a contiguous node axis is several
    times faster than ``(..., N, 2)`` tensors.)
    """
    value = coefficients[..., -1:] * torch.ones_like(u)
    for k in range(coefficients.shape[-1] - 2, -1, -1):
        value = value * u + coefficients[..., k : k + 1]
    return value


def _norm_derivative_coefficients(ctrl: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Power coefficients of ``h = Q·Q′`` (half the derivative of ``|Q|²``) and of ``h′``."""
    power = bezier_to_power(ctrl)  # (..., n + 1, D)
    exponents = torch.arange(1, power.shape[-2], dtype=power.dtype, device=power.device)
    slope = power[..., 1:, :] * exponents[:, None]  # Q′, (..., n, D)
    scatter = _product_scatter(power.shape[-2], slope.shape[-2]).to(power)
    half = torch.einsum("...id,...jd,ijk->...k", power, slope, scatter)  # (..., 2n)
    second = half[..., 1:] * torch.arange(1, half.shape[-1], dtype=power.dtype, device=power.device)
    return half, second


def norm_minima(ctrl: torch.Tensor, count: int, grid: int = 16, newton_steps: int = 4, differentiable: bool = True) -> torch.Tensor:
    """Interior local minima of ``|Q(u)|`` on (0, 1) for a vector polynomial ``Q`` in Bézier form.

    ``|Q|²`` has derivative ``2 Q·Q′``; its − to + sign changes on a ``grid``-cell grid are
    bracketed, then refined by regula falsi and ``newton_steps`` Newton steps kept inside the cell
    (in float64, float32 on MPS). Minima closer together than one cell may be merged or missed (then ``|Q|`` barely
    varies there).

    Args:
        ctrl: ``(..., n + 1, D)`` Bézier control points of ``Q``.
        count: how many minima to return (the first ones along ``u``).
        differentiable: attach the implicit-function gradient ``du*/dctrl = −(∂h/∂ctrl)/(∂h/∂u)``
            of ``h(u*) = Q·Q′ = 0`` (through one final Newton step), so that a quadrature broken at
            these points has the exact gradient of its own value.

    Returns:
        ``(..., count)`` parameters in [0, 1], ascending among those found; missing ones are 0
        (and carry no gradient).
    """
    # float64 where the device has it (MPS does not)
    work = torch.float32 if ctrl.device.type == "mps" else torch.float64
    with torch.no_grad():
        half, second = _norm_derivative_coefficients(ctrl.detach().to(work))
        u = torch.linspace(0.0, 1.0, grid + 1, dtype=work, device=ctrl.device)
        values = polyval(half, u.expand(half.shape[:-1] + (grid + 1,)))
        rising = (values[..., :-1] < 0) & (values[..., 1:] >= 0)  # (..., grid)
        # the first ``count`` rising cells: highest score = smallest cell index
        score = rising.to(work) * (grid - torch.arange(grid, dtype=work, device=ctrl.device))
        best, cell = torch.topk(score, min(count, grid), dim=-1)
        found = best > 0
        lo = cell.to(work) / grid
        hi = lo + 1.0 / grid
        v_lo = torch.gather(values[..., :-1], -1, cell)
        v_hi = torch.gather(values[..., 1:], -1, cell)
        x = lo - v_lo * (hi - lo) / (v_hi - v_lo).clamp_min(1e-300)
        for _ in range(newton_steps):
            f, df = polyval(half, x), polyval(second, x)
            ok = df != 0
            step = torch.where(ok, f / torch.where(ok, df, torch.ones_like(df)), torch.zeros_like(f))
            x = torch.minimum(torch.maximum(x - step, lo), hi)
        x = torch.where(found, x, torch.zeros_like(x)).to(ctrl.dtype)
    if not (differentiable and ctrl.requires_grad):
        return x
    half, second = _norm_derivative_coefficients(ctrl)
    h = polyval(half, x)
    dh = polyval(second, x).detach()
    usable = found & (dh.abs() > 1e-12 * (half.detach().abs().amax(-1, keepdim=True) + 1e-300))
    step = h / torch.where(usable, dh, torch.ones_like(dh))
    return torch.where(usable, (x - step).clamp(0.0, 1.0), x)
