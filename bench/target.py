"""Cost of the target-video loss: one FFT (``sketchmotion.guidance.target``) against blurring each level.

    .venv/bin/python bench/target.py [--threads 2] [--repeats 10]

The blurred-pyramid distance ``Σ_l Σ_pixels (G_l * (x − y))² / n_l`` over σ = 0, 1, 2, 4, 8, 16 px
(of a 128-px frame) is computed two ways, forward + backward w.r.t. the rendered ink: the
library's single spectrum of the zero-padded difference, and the direct route, a separable Gaussian
blur per level (kornia, kernels of ±3σ, zero border) on the same padded frames. Both give the same
value (the relative difference is printed; levels below 1 px differ slightly because a sampled
Gaussian is not a band-limited one). Times: best of ``--repeats`` after warm-up, ms.
"""

from __future__ import annotations

import argparse
import math
import time

import torch
import torch.nn.functional as F
from kornia.filters import gaussian_blur2d

from sketchmotion.guidance.target import TargetConfig, TargetVideoGuidance


def direct_loss(ink: torch.Tensor, target: torch.Tensor, config: TargetConfig, padded: bool = True) -> torch.Tensor:
    """The pyramid distance by blurring every level: on zero-padded frames (the definition), or
    unpadded with a zero border (sketchmotion's first implementation, which drops the ink blurred
    across the frame border)."""
    scale = ink.shape[-1] / 128.0
    pad = 2 * math.ceil(4 * max(config.sigmas) * scale) if padded else 0
    x, y = F.pad(ink, (0, pad, 0, pad)), F.pad(target, (0, pad, 0, pad))
    total = ink.new_zeros(())
    for sigma in config.sigmas:
        s = sigma * scale
        bx, by = x, y
        if s > 0:
            k = 2 * math.ceil(3 * s) + 1
            bx, by = gaussian_blur2d(x, (k, k), (s, s), border_type="constant"), gaussian_blur2d(y, (k, k), (s, s), border_type="constant")
        total = total + (bx - by).pow(2).sum() / (by.pow(2).sum() / target.numel())
    return total


def best_ms(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        fn()
        times.append(time.perf_counter() - started)
    return 1000 * min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=10)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; forward + backward, best of {args.repeats}")
    print("| frames | size | one FFT | blur per level, padded | speed-up | relative difference | blur per level, unpadded (before) | speed-up |")
    print("|---|---|---|---|---|---|---|---|")
    for frames, size in ((8, 128), (24, 128), (24, 256)):
        generator = torch.Generator().manual_seed(0)
        target = (torch.rand(frames, 1, size, size, generator=generator) > 0.95).float()
        ink = (torch.rand(frames, 1, size, size, generator=generator) > 0.95).float().requires_grad_(True)
        config = TargetConfig()
        guidance = TargetVideoGuidance(1.0 - target.expand(-1, 3, -1, -1), config)
        frames_rgb = lambda: 1.0 - ink.expand(-1, 3, -1, -1)  # noqa: E731

        def spectral():
            ink.grad = None
            guidance(frames_rgb(), 0).loss.backward()

        def direct():
            ink.grad = None
            direct_loss(ink, target, config).backward()

        def unpadded():
            ink.grad = None
            direct_loss(ink, target, config, padded=False).backward()

        fast, slow = best_ms(spectral, args.repeats), best_ms(direct, max(2, args.repeats // 3))
        before = best_ms(unpadded, max(2, args.repeats // 3))
        with torch.no_grad():
            a, b = float(guidance(frames_rgb(), 0).loss), float(direct_loss(ink, target, config))
        print(f"| {frames} | {size} | {fast:.1f} ms | {slow:.0f} ms | {slow / fast:.0f}× | {abs(a - b) / b:.1e} | "
              f"{before:.0f} ms | {before / fast:.0f}× |", flush=True)


if __name__ == "__main__":
    main()
