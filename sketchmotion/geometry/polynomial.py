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
    """Horner evaluation. ``coefficients: (..., n + 1)`` (``u⁰`` first), ``u: (..., N)`` -> ``(..., N)``."""
    value = coefficients[..., -1:].expand(coefficients.shape[:-1] + (u.shape[-1],))
    for k in range(coefficients.shape[-1] - 2, -1, -1):
        value = value * u + coefficients[..., k : k + 1]
    return value


def norm_minima(ctrl: torch.Tensor, count: int, grid: int = 32, newton_steps: int = 4) -> torch.Tensor:
    """Interior local minima of ``|Q(u)|`` on (0, 1) for a vector polynomial ``Q`` in Bézier form.

    ``|Q|²`` has derivative ``2 Q·Q′``; its − to + sign changes on a ``grid``-cell grid are
    bracketed, then refined by regula falsi and ``newton_steps`` Newton steps kept inside the cell.
    Minima closer together than one cell may be merged or missed (then ``|Q|`` barely varies there).

    Args:
        ctrl: ``(..., n + 1, D)`` Bézier control points of ``Q``.
        count: how many minima to return (the first ones along ``u``).

    Returns:
        ``(..., count)`` parameters in [0, 1], ascending among those found; missing ones are 0.
        Computed in float64 without gradient (they only place quadrature break points).
    """
    with torch.no_grad():
        power = bezier_to_power(ctrl.detach().to(torch.float64))  # (..., n + 1, D)
        exponents = torch.arange(1, power.shape[-2], dtype=torch.float64, device=power.device)
        slope = power[..., 1:, :] * exponents[:, None]  # Q′, (..., n, D)
        scatter = _product_scatter(power.shape[-2], slope.shape[-2]).to(power)
        half_derivative = torch.einsum("...id,...jd,ijk->...k", power, slope, scatter)  # Q·Q′, (..., 2n)
        second = half_derivative[..., 1:] * torch.arange(1, half_derivative.shape[-1], dtype=torch.float64, device=power.device)

        u = torch.linspace(0.0, 1.0, grid + 1, dtype=torch.float64, device=power.device)
        values = polyval(half_derivative, u.expand(half_derivative.shape[:-1] + (grid + 1,)))
        rising = (values[..., :-1] < 0) & (values[..., 1:] >= 0)  # (..., grid)
        # the first ``count`` rising cells: highest score = smallest cell index
        score = rising.to(torch.float64) * (grid - torch.arange(grid, dtype=torch.float64, device=power.device))
        best, cell = torch.topk(score, min(count, grid), dim=-1)
        lo = cell.to(torch.float64) / grid
        hi = lo + 1.0 / grid
        v_lo = torch.gather(values[..., :-1], -1, cell)
        v_hi = torch.gather(values[..., 1:], -1, cell)
        x = lo - v_lo * (hi - lo) / (v_hi - v_lo).clamp_min(1e-300)
        for _ in range(newton_steps):
            f, df = polyval(half_derivative, x), polyval(second, x)
            ok = df != 0
            step = torch.where(ok, f / torch.where(ok, df, torch.ones_like(df)), torch.zeros_like(f))
            x = torch.minimum(torch.maximum(x - step, lo), hi)
        return torch.where(best > 0, x, torch.zeros_like(x)).to(ctrl.dtype)
