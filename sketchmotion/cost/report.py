"""The estimate's record and its words: :class:`RunEstimate`, and FLOPs, bytes and seconds as text."""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from typing import Any

__all__ = ["RunEstimate", "format_bytes", "format_flops", "format_seconds"]


@dataclass
class RunEstimate:
    """The cost of one run (see :func:`estimate_run`). FLOPs are counts, memory bytes, times seconds.

    ``flops_per_step``: by part for the run's VAE mode; ``flops_by_mode``: the same for both
    modes (``one_graph``, ``chunked``); ``memory``: weights per part in ``dtype`` (``resident`` =
    unet + vae: the text encoder is released after the prompt is encoded), the motion network's
    float32 state, and per mode the VAE graph, the UNet call's activations and the ``peak``
    (resident weights + motion state + the mode's activation peak); ``gpus``: per named GPU the
    mode ``vae_chunk`` gives there (``auto``: from its memory), the peak, whether it fits and
    the seconds per animation at ``utilisation``; ``seconds``: those seconds by GPU name.
    """

    model: str
    model_source: str
    dtype: str
    unet_dtype: str
    steps: int
    passes: str
    num_frames: int
    render_size: int
    frame_size: int
    latent_size: int
    tokens: int
    vae_setting: str
    vae_mode: str
    vae_chunk: int | None
    utilisation: float
    parameters: dict[str, int]
    unet_call: int
    flops_per_step: dict[str, int]
    flops_by_mode: dict[str, dict[str, int]]
    flops_per_animation: int
    prompt_encoding: int
    memory: dict[str, Any]
    gpus: dict[str, dict[str, Any]]
    seconds: dict[str, float]
    cpu_seconds_per_step: float
    regularizers: list[str] = field(default_factory=list)
    family: str = "modelscope"
    """The prior family counted (:data:`~sketchmotion.pretrained.families.FAMILIES`)."""
    frame_shape: list[int] = field(default_factory=list)
    """``[height, width]`` px of the frames given to the VAE (``frame_size`` is the height)."""
    method: str = "sds"
    generation: dict[str, int] = field(default_factory=dict)
    """``--method video``: the one-off sampling (``unet_calls``, ``unet``, ``vae_encode``, ``total``
    FLOPs; the VAE decode of the clip is not counted); ``flops_per_step`` is then the fit's step."""

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (keys as the attributes)."""
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        """:meth:`to_dict` as indented JSON text."""
        return json.dumps(self.to_dict(), indent=2)

    def one_line(self) -> str:
        """``estimate: 34.4 TFLOP/step, 34 PFLOP for 1000 steps; ~1.5 min on H100, ~4.6 min on A100
        (40 % util.); peak ~13 GB fp16`` (plain text, no markup)."""
        total = self.flops_per_step["total"]
        times = ", ".join(f"~{format_seconds(self.seconds[name])} on {name}" for name in ("H100", "A100") if name in self.seconds)
        return (
            f"estimate: {format_flops(total)}/step, {format_flops(self.flops_per_animation, digits=2)} for {self.steps} steps; "
            f"{times} ({self.utilisation * 100:g} % util.); peak ~{format_bytes(self.memory['peak'])} {short_dtype(self.dtype)}"
        )

    def cpu_warning(self) -> str | None:
        """``on cpu this needs ~N min per step, ~D days for S steps; ...`` when a step would take
        more than a minute on a CPU like the project's (:data:`~sketchmotion.cost.CPU_MEASURED_FLOPS_PER_SECOND`), else None."""
        per_step = self.cpu_seconds_per_step
        if per_step <= 60:
            return None
        total = per_step * self.steps
        return (
            f"on cpu this needs ~{per_step / 60:.0f} min per step, ~{format_seconds(total)} for {self.steps} steps; "
            "use a GPU (--device cuda) or fewer steps"
        )


def short_dtype(name: str) -> str:
    """``fp16``, ``bf16``, ``fp32`` for a torch dtype's name (others unchanged)."""
    return {"float16": "fp16", "bfloat16": "bf16", "float32": "fp32"}.get(name, name)



def format_flops(flops: float, digits: int = 3) -> str:
    """``34.4 TFLOP``, ``12 GFLOP``, ``34 PFLOP``: ``digits`` significant digits, SI prefixes."""
    for prefix, scale in (("E", 1e18), ("P", 1e15), ("T", 1e12), ("G", 1e9), ("M", 1e6), ("k", 1e3)):
        if abs(flops) >= scale:
            return f"{_significant(flops / scale, digits)} {prefix}FLOP"
    return f"{_significant(flops, digits)} FLOP"


def format_seconds(value: float) -> str:
    """``0.4 s``, ``12 s``, ``1.5 min``, ``2.3 h``, ``14 days``."""
    if value < 60:
        return f"{_significant(value, 2)} s"
    if value < 3600:
        return f"{_significant(value / 60, 2)} min"
    if value < 86400 * 2:
        return f"{_significant(value / 3600, 2)} h"
    return f"{_significant(value / 86400, 2)} days"


def format_bytes(value: float) -> str:
    """``13 GB``, ``850 MB`` (decimal units, two significant digits)."""
    for prefix, scale in (("T", 1e12), ("G", 1e9), ("M", 1e6), ("k", 1e3)):
        if abs(value) >= scale:
            return f"{_significant(value / scale, 2)} {prefix}B"
    return f"{int(value)} B"


def _significant(value: float, digits: int) -> str:
    if value == 0 or not math.isfinite(value):
        return f"{value:g}"
    magnitude = math.floor(math.log10(abs(value)))
    decimals = max(0, digits - 1 - magnitude)
    return f"{round(value, decimals):.{decimals}f}"
