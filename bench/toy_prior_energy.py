"""Does the toy prior pull a still drawing toward each motion? Its conditional noise error along a motion's path.

    .venv/bin/python bench/toy_prior_energy.py [--drawings heart.svg,fish_scaled1.svg,house-door-fill.svg]
        [--prompts "moving right,swaying,waving,flapping,bouncing"] [--threads 1]

SDS moves a drawing along the prior's preference: downhill in the conditional noise error of the
prompt. For held-out drawings of every style, each prompt's own motion is applied at
``alpha`` x its training amplitude's midpoint (``alpha`` 0 = the still drawing SDS starts from, 1 =
a training clip), the clips are encoded by the toy VAE and noised at t = 200, 400, 600, 800 with
one seeded draw shared by all prompts (:func:`sketchmotion.toy_prior.check.prompt_errors`), and
the table prints, per alpha:

* ``own - uncond``: the prompt's noise MSE minus the empty prompt's (negative: the prompt explains
  the clip better than no prompt);
* ``own - best other``: minus the best other vocabulary prompt's (negative: the prompt wins the
  denoising classification).

A prompt whose error falls steeply from alpha 0 to 1 gives SDS a strong pull from the still
drawing; a flat or non-monotonic one gives it little to follow.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sketchmotion.pretrained import TOY_MODEL, load_text_to_video  # noqa: E402
from sketchmotion.toy_prior.check import encode_clips, prompt_errors  # noqa: E402
from sketchmotion.toy_prior.data import _range, load_shapes, motion_clip, place, render_clip  # noqa: E402
from sketchmotion.toy_prior.vocabulary import PROMPTS, motion_of  # noqa: E402

CORPUS = ROOT.parent / "shared" / "sketches"
FOLDERS = (ROOT / "examples", CORPUS / "livesketch", CORPUS / "heroicons-outline", CORPUS / "bootstrap-icons")
ALPHAS = (0.0, 0.1, 0.25, 0.5, 1.0)
TIMESTEPS = (200, 400, 600, 800)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--drawings", default="heart.svg,fish_scaled1.svg,house-door-fill.svg")
    parser.add_argument("--prompts", default="moving right,swaying,waving,flapping,bouncing")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--model", default=TOY_MODEL, help="the prior: 'toy' (shipped) or a toy-layout folder (a candidate)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    components = load_text_to_video(args.model, device="cpu")
    shapes = {shape.name: shape for shape in load_shapes([f for f in FOLDERS if f.is_dir()], held_out=True)}
    prompts = list(PROMPTS) + [""]
    chosen = [p.strip() for p in args.prompts.split(",") if p.strip()]
    alphas = "| " + " | ".join(f"{a:g}" for a in ALPHAS)
    print(f"| drawing | prompt | measure {alphas} | fall 0 → 1 |")
    print("|---|---|---" + "|---" * len(ALPHAS) + "|---|")
    falls: dict[str, list[float]] = {}
    for name in [n.strip() for n in args.drawings.split(",") if n.strip()]:
        if name not in shapes:
            raise SystemExit(f"{name}: not a held-out drawing found under {', '.join(map(str, FOLDERS))}")
        shape = shapes[name]
        placed, _, widths = place(shape, torch.Generator().manual_seed(0))
        for prompt in chosen:
            motion = motion_of(prompt)
            mid = float(_midpoint(motion))
            coverage = torch.stack([
                render_clip(motion_clip(motion, placed[None], torch.tensor([_scaled(motion, mid, alpha)]), 8)[0], shape.segments, widths, 64)
                for alpha in ALPHAS])
            mean, _ = encode_clips(components.vae, (coverage.clamp(0, 1) * 255).round().to(torch.uint8))
            latents = mean * components.vae.config.scaling_factor
            errors = prompt_errors(components.unet, components.text_encoder, components.tokenizer,
                                   components.scheduler.alphas_cumprod, latents, prompts=prompts, timesteps=TIMESTEPS)
            own_index = PROMPTS.index(prompt)
            own, uncond = errors[:, own_index], errors[:, -1]
            others = torch.cat([errors[:, :own_index], errors[:, own_index + 1:-1]], dim=1).min(dim=1).values
            for label, values in (("own − uncond", own - uncond), ("own − best other", own - others)):
                cells = " | ".join(f"{1e3 * v:+.1f}" for v in values.tolist())
                print(f"| {name} | {prompt} | {label} (×1e-3) | {cells} | {1e3 * float(values[0] - values[-1]):+.1f} |", flush=True)
            falls.setdefault(prompt, []).append(float((own - uncond)[0] - (own - uncond)[-1]))
    print("\nmean fall of own − uncond from the still drawing to a training clip (×1e-3): "
          + ", ".join(f"{p} {1e3 * sum(v) / len(v):+.1f}" for p, v in falls.items()))


def _scaled(motion, amount: float, alpha: float) -> float:
    """``alpha`` of the way from no motion to ``amount`` (a scale factor: ``amount ** alpha``)."""
    return amount ** alpha if motion.kind == "scale" else alpha * amount


def _midpoint(motion) -> float:
    """The middle of ``motion``'s training amplitudes (px, radians or a scale factor's log)."""
    low, high = _range(motion)
    return (low + high) / 2


if __name__ == "__main__":
    main()
