"""Seconds per step and peak memory of the real prior's architecture on a GPU, without a download.

    .venv/bin/python bench/gpu.py [--steps 6] [--frames 24] [--size 256] [--dtypes bfloat16,float16]
                                  [--cases paper,fast,fused] [--smoke] [--json out.json]

The ModelScope UNet3D and VAE are built from the configs shipped in the package
(``sketchmotion/pretrained/configs/modelscope``) with RANDOM weights: the cost of a step does not
depend on the weights' values (the text encoder is a 2-layer stand-in of the real width; it runs
once per run and is released). Every case is a real ``animate`` run through the pipeline on
``examples/horse.svg``: ``paper`` (LiveSketch's two passes per step + LA + ARAP), ``fast``
(one pass), ``fused`` (both passes from one UNet call), each in every ``--dtypes``, with the
run's ``vae_chunk="auto"`` plan. Reported: mean seconds per step after the first (the
warm-up), peak allocated memory (``torch.cuda.max_memory_allocated``) and the minutes a
1000-step animation would take at that speed.

Without CUDA (or with ``--smoke``) it runs at a smoke size on the tiny test model (8 frames,
64 px, 2 steps, float32 and bfloat16 on the CPU) so the command itself stays tested; those
timings mean nothing for a GPU.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sketchmotion.estimate import MODELSCOPE_CONFIGS  # noqa: E402
from sketchmotion.optim.config import RunConfig  # noqa: E402
from sketchmotion.pipeline import animate  # noqa: E402
from sketchmotion.pretrained import TextToVideoComponents, load_text_to_video  # noqa: E402

CONFIGS = MODELSCOPE_CONFIGS
CASES = {
    "paper": {"preset": "paper"},
    "fast": {"preset": "fast"},
    "fused": {"preset": "paper", "optim.passes": "fused"},
}
"""Bench cases: the RunConfig settings of each."""


def random_modelscope(device: torch.device, dtype: torch.dtype) -> TextToVideoComponents:
    """The default prior's UNet3D and VAE from the shipped configs, random weights, on ``device``."""
    from diffusers import AutoencoderKL, DDIMScheduler, UNet3DConditionModel
    from transformers import CLIPTextConfig, CLIPTextModel

    from sketchmotion.testing import tiny_tokenizer

    def config(part: str, name: str = "config.json") -> dict:
        return json.loads((CONFIGS / part / name).read_text())

    unet = UNet3DConditionModel.from_config(config("unet")).to(device, dtype).eval().requires_grad_(False)
    vae = AutoencoderKL.from_config(config("vae")).to(device, dtype).eval().requires_grad_(False)
    width = int(unet.config.cross_attention_dim)
    tokenizer = tiny_tokenizer()
    text = CLIPTextModel(CLIPTextConfig(
        vocab_size=len(tokenizer), hidden_size=width, intermediate_size=4 * width, num_hidden_layers=2,
        num_attention_heads=16, max_position_embeddings=tokenizer.model_max_length,
    )).to(device, dtype).eval().requires_grad_(False)
    scheduler = DDIMScheduler.from_config(config("scheduler", "scheduler_config.json"))
    return TextToVideoComponents(unet, vae, text, tokenizer, scheduler, model_id="random ModelScope architecture",
                                 revision=None, device=device, dtype=dtype)


def run_case(components, case: str, steps: int, frames: int, size: int, dtype: str, device: torch.device) -> dict:
    settings = {"sketch": str(ROOT / "examples" / "horse.svg"), "prompt": "a galloping horse", "device": device.type,
                "dtype": dtype, "optim.steps": steps, "optim.num_frames": frames, "optim.render_size": size,
                "optim.checkpoint_every": 10**6, **CASES[case]}
    config = RunConfig().with_overrides(settings)
    seconds: list[float] = []
    if device.type == "cuda":
        torch.cuda.synchronize()
        torch.cuda.reset_peak_memory_stats()

    def on_step(info) -> None:
        seconds.append(info.seconds)

    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        result = animate(config, run_dir=Path(folder) / "run", components=components, progress=on_step)
    if device.type == "cuda":
        torch.cuda.synchronize()
    wall = time.perf_counter() - start
    timed = seconds[1:] or seconds
    per_step = statistics.fmean(timed)
    peak = torch.cuda.max_memory_allocated() if device.type == "cuda" else None
    return dict(case=case, dtype=dtype, steps=len(seconds), seconds_per_step=per_step, wall=wall,
                minutes_per_1000=per_step * 1000 / 60, peak_bytes=peak, steps_done=result.result.step)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=6, help="steps per case (the first is a warm-up)")
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--dtypes", default=None, help="default bfloat16,float16 (smoke: float32,bfloat16)")
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument("--smoke", action="store_true", help="tiny model, 8 frames, 64 px (also without CUDA)")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    smoke = args.smoke or not torch.cuda.is_available()
    device = torch.device("cuda" if torch.cuda.is_available() and not smoke else "cpu")
    frames, size, steps = (8, 64, 2) if smoke else (args.frames, args.size, args.steps)
    dtypes = (args.dtypes or ("float32,bfloat16" if smoke else "bfloat16,float16")).split(",")
    cases = args.cases.split(",")
    if smoke:
        from sketchmotion.testing import make_tiny_text_to_video

        folder = Path(tempfile.mkdtemp()) / "tiny"
        make_tiny_text_to_video(folder)
    print(f"device: {torch.cuda.get_device_name() if device.type == 'cuda' else 'cpu (smoke size: timings are not GPU timings)'}; "
          f"{frames} frames, {size} px, {steps} steps per case", flush=True)
    print("| case | dtype | s / step | min / 1000 steps | peak memory |\n|---|---|---|---|---|", flush=True)
    rows = []
    for dtype in dtypes:
        torch_dtype = getattr(torch, dtype)
        components = load_text_to_video(folder, device, torch_dtype) if smoke else random_modelscope(device, torch_dtype)
        for case in cases:
            row = run_case(components, case, steps, frames, size, dtype, device)
            rows.append(row)
            peak = f"{row['peak_bytes'] / 2**30:.1f} GiB" if row["peak_bytes"] is not None else "n/a (cpu)"
            print(f"| {case} | {dtype} | {row['seconds_per_step']:.3f} | {row['minutes_per_1000']:.1f} | {peak} |", flush=True)
        del components
        if device.type == "cuda":
            torch.cuda.empty_cache()
    if args.json:
        args.json.write_text(json.dumps({"device": str(device), "frames": frames, "size": size, "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
