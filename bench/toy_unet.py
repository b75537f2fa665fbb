"""The toy UNet's guidance call on a CPU at its fastest? Channels-last, SDPA and ``torch.compile``, measured in one run.

    .venv/bin/python bench/toy_unet.py [--calls 20] [--threads 1] [--skip compile]

One SDS guidance call of the shipped toy prior as a run makes it: the classifier-free pair (batch
2) of 8 frames at 64 px (latents 4 x 8 x 8), forward and the vector-Jacobian product back to the
latents. Each variant is the same weights prepared by
:func:`sketchmotion.guidance.speed.prepare_for_speed` (what ``--channels-last`` / ``--compile`` do),
timed in CPU seconds (``time.process_time``: other load does not count), the median of
``--calls`` after 3 warm-up calls (compile's first calls build the graph: they are reported
apart). The variants' outputs are compared with the default's (max abs difference of the noise
prediction and the latent gradient): a speed-up that changes the numbers would change the method.
"""

from __future__ import annotations

import argparse
import copy
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import torch  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sketchmotion.guidance.speed import prepare_for_speed  # noqa: E402
from sketchmotion.pretrained import TOY_MODEL, load_text_to_video  # noqa: E402


def call(unet, latents: torch.Tensor, text: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(noise prediction (2, C, F, h, w), gradient of latents)`` of one guidance call."""
    latents = latents.detach().clone().requires_grad_(True)
    noise = unet(torch.cat([latents, latents]), torch.tensor([500, 500]), encoder_hidden_states=text).sample
    noise.pow(2).sum().backward()
    return noise.detach(), latents.grad


def timed(unet, latents, text, calls: int, warmup: int = 3) -> tuple[float, float, tuple[torch.Tensor, torch.Tensor]]:
    """``(median CPU s per call, CPU s of the warm-up calls, outputs)``."""
    start = time.process_time()
    for _ in range(warmup):
        out = call(unet, latents, text)
    first = time.process_time() - start
    times = []
    for _ in range(calls):
        start = time.process_time()
        out = call(unet, latents, text)
        times.append(time.process_time() - start)
    return statistics.median(times), first, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--calls", type=int, default=20)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--skip", default="", help="comma-separated variants to leave out (sdpa, channels-last, compile)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    skip = {name.strip() for name in args.skip.split(",") if name.strip()}
    components = load_text_to_video(TOY_MODEL, device="cpu")
    base = components.unet
    config = base.config
    generator = torch.Generator().manual_seed(0)
    latents = torch.randn(1, int(config.in_channels), 8, int(config.sample_size), int(config.sample_size), generator=generator)
    text = torch.randn(2, 8, int(config.cross_attention_dim), generator=generator)
    variants = {"as loaded": lambda unet: None,
                "sdpa": lambda unet: prepare_for_speed(unet, components.vae),
                "channels-last": lambda unet: prepare_for_speed(unet, components.vae, channels_last=True),
                "compile": lambda unet: prepare_for_speed(unet, copy.deepcopy(components.vae), compile=True)}
    rows, reference = [], None
    for name, prepare in variants.items():
        if name in skip:
            continue
        unet = copy.deepcopy(base)
        prepare(unet)
        try:
            seconds, first, out = timed(unet, latents, text, args.calls)
        except Exception as error:  # e.g. no C compiler for inductor: say so, measure the rest
            rows.append((name, float("nan"), float("nan"), f"failed: {type(error).__name__}: {str(error).splitlines()[0][:80]}"))
            continue
        if reference is None:
            reference = (seconds, out)
        diff = max(float((a - b).abs().max()) for a, b in zip(out, reference[1]))
        rows.append((name, seconds, first, f"max |Δ| {diff:.1e}"))
        print(f"{name}: {seconds * 1e3:.1f} ms CPU per call (warm-up {first:.1f} s), {rows[-1][3]}", flush=True)
    base_seconds = reference[0] if reference else float("nan")
    print("\n| variant | CPU ms per call | × as loaded | 3 warm-up calls (CPU s) | outputs |")
    print("|---|---|---|---|---|")
    for name, seconds, first, note in rows:
        print(f"| {name} | {seconds * 1e3:.1f} | {seconds / base_seconds:.2f} | {first:.1f} | {note} |")


if __name__ == "__main__":
    main()
