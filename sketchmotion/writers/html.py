"""HTML preview: one self-contained page with a player, the input sketch and the run's metrics.

The page references nothing outside itself (inline SVG, CSS and script; a Content-Security-Policy
of ``default-src 'none'`` makes the browser refuse any request), so it opens from disk, from a
mail attachment or offline.

- The animation is the animated SVG of :func:`~sketchmotion.writers.animated_svg.animated_svg`
  inlined. Without script it plays by itself (SMIL). With script, a small player takes over: it
  removes the SMIL ``<animate>`` elements and sets each stroke's ``d`` from the per-frame path
  data embedded as JSON (``<script type="application/json" id="sm-data">``), so play/pause, the
  frame slider (``#sm-frame``, frame ``0 … F-1``) and the frame rate (``#sm-fps``) act on exactly
  the frames the other outputs hold, frame ``f`` showing the pose of frame ``f`` of the animation.
  Playback follows ``options.playback`` (loop or ping-pong), one frame every ``1 / fps`` s; it
  starts playing unless the viewer asks for reduced motion. Keys: space plays/pauses, the arrow
  keys step one frame. ``window.sketchmotion`` (``show(f)``, ``play()``, ``pause()``, ``frame()``,
  ``fps()``) lets scripts and tests drive it.
- Beside it, the input sketch (the rest pose) as a static inline SVG, at the same size.
- Below, the prompt and what the animation's metadata holds: preset, motion model, steps,
  seconds, target, evaluation metrics (``metadata["metrics"]``, nested dicts flattened), and the
  resolved configuration in a collapsed block. Missing entries are simply not shown.

Every text taken from the animation is HTML-escaped; the JSON block escapes ``<``, ``>`` and ``&``
so no prompt can end the script element.
"""

from __future__ import annotations

import html
import json
import math
import re
from pathlib import Path
from typing import Any, Iterable

from ..animation import Animation
from ..io import atomic_write_text
from ..svg.writer import sketch_to_svg, stroke_path_data
from .animated_svg import animated_svg, source_frame_points
from .frames import FrameCache
from .options import ExportOptions, playback_order

DATA_ID = "sm-data"
"""``id`` of the JSON block holding ``fps``, ``order``, ``strokes`` and ``frames`` (``F`` lists of path data)."""

MAX_DISPLAY_WIDTH = 640
"""Largest width in CSS px of each picture on the page (``options.size`` is used when smaller)."""

_RUN_KEYS = (
    ("preset", "preset"),
    ("motion", "motion model"),
    ("steps", "steps"),
    ("seconds", "seconds"),
    ("target", "target"),
    ("seed", "seed"),
    ("model", "model"),
)
_XMLNS = re.compile(r'\s+xmlns(?::[\w-]+)?="[^"]*"')


def _text(value: Any) -> str:
    return html.escape(str(value), quote=True)


def _format_value(value: Any) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f"{value:.4g}" if math.isfinite(value) else str(value)
    if isinstance(value, (list, tuple)):
        numbers = [v for v in value if isinstance(v, (int, float)) and not isinstance(v, bool)]
        if len(numbers) == len(value) and len(value) > 8:
            return f"{len(value)} values, {min(numbers):.4g} … {max(numbers):.4g}"
        return ", ".join(_format_value(v) for v in value)
    return str(value)


def flatten_metrics(metrics: Any, prefix: str = "") -> list[tuple[str, str]]:
    """``(name, text)`` rows of a (nested) metrics dict: ``{"a": {"b": 1}}`` -> ``[("a.b", "1")]``."""
    if not isinstance(metrics, dict):
        return [(prefix or "value", _format_value(metrics))] if metrics is not None else []
    rows: list[tuple[str, str]] = []
    for key, value in metrics.items():
        name = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, dict):
            rows.extend(flatten_metrics(value, name))
        elif value is not None:
            rows.append((name, _format_value(value)))
    return rows


def _inline_svg(svg_text: str, css_class: str, label: str) -> str:
    """An SVG document made fit for inlining into HTML: no XML namespace declarations (HTML's parser
    puts ``<svg>`` in the SVG namespace itself, and the page then holds no URL at all)."""
    start = svg_text.index("<svg")  # after any XML declaration, which HTML must not hold
    head_end = svg_text.index(">", start)
    head = _XMLNS.sub("", svg_text[start:head_end])
    return f'{head} class="{css_class}" role="img" aria-label="{_text(label)}"{svg_text[head_end:]}'


def _script_json(data: Any) -> str:
    text = json.dumps(data, ensure_ascii=False, separators=(",", ":"))
    return text.replace("&", "\\u0026").replace("<", "\\u003c").replace(">", "\\u003e")


def _table(rows: Iterable[tuple[str, str]]) -> str:
    body = "".join(f"<tr><th>{_text(name)}</th><td>{_text(value)}</td></tr>" for name, value in rows)
    return f"<table>{body}</table>" if body else ""


def preview_data(animation: Animation, options: ExportOptions) -> dict[str, Any]:
    """What the player script reads: ``fps``, playback ``order``, stroke ``ids``, ``frames`` (``F`` x ``K`` path data)."""
    sketch = animation.sketch
    points = source_frame_points(animation)
    frames = [[stroke_path_data(sketch, points[frame_idx], stroke_idx) for stroke_idx in range(sketch.num_strokes)] for frame_idx in range(animation.num_frames)]
    return {
        "fps": animation.fps,
        "order": playback_order(animation.num_frames, options.playback),
        "strokes": [f"stroke-{stroke_idx}" for stroke_idx in range(sketch.num_strokes)],
        "frames": frames,
    }


def _run_section(animation: Animation, options: ExportOptions) -> str:
    meta = animation.metadata
    sketch = animation.sketch
    facts = [
        ("frames", str(animation.num_frames)),
        ("frame rate", f"{animation.fps:g} fps"),
        ("duration", f"{animation.duration:.2f} s per pass"),
        ("playback", options.playback),
        ("strokes", str(sketch.num_strokes)),
        ("control points", str(sketch.num_points)),
    ]
    facts += [(label, _format_value(meta[key])) for key, label in _RUN_KEYS if meta.get(key) is not None]
    known = {"prompt", "config", "metrics", *(key for key, _ in _RUN_KEYS)}
    extra = {key: value for key, value in meta.items() if key not in known}
    facts += [(key, _format_value(value)) for key, value in extra.items() if isinstance(value, (str, int, float, bool))]
    parts = ['<section id="sm-run"><h2>Run</h2>', _table(facts)]
    metrics = flatten_metrics(meta.get("metrics"))
    if metrics:
        parts.append('<h2>Metrics</h2><div id="sm-metrics">' + _table(metrics) + "</div>")
    details = {key: value for key, value in extra.items() if not isinstance(value, (str, int, float, bool))}
    if meta.get("config") is not None:
        details = {"config": meta["config"], **details}
    for key, value in details.items():
        pretty = json.dumps(value, indent=2, ensure_ascii=False, default=str)
        parts.append(f"<details><summary>{_text(key)}</summary><pre>{_text(pretty)}</pre></details>")
    parts.append("</section>")
    return "".join(parts)


_CSS = """
:root { color-scheme: light; --ink: #1d1d1f; --muted: #6e6e73; --rule: #d2d2d7; --accent: #0a66c2; }
* { box-sizing: border-box; }
body { margin: 0; padding: 24px; font: 15px/20px system-ui, -apple-system, "Segoe UI", Roboto, sans-serif;
       color: var(--ink); background: #f5f5f7; }
header h1 { margin: 0 0 4px; font-size: 22px; line-height: 28px; font-weight: 600; }
header p { margin: 0 0 16px; color: var(--muted); }
.pictures { display: flex; flex-wrap: wrap; gap: 16px; align-items: flex-start; }
figure { margin: 0; }
figcaption { margin-top: 6px; color: var(--muted); font-size: 13px; }
.frame { display: block; padding: 0; background: #fff; border: 1px solid var(--rule); border-radius: 6px;
         overflow: hidden; max-width: 100%; }
.stage { display: block; max-width: 100%; }
.controls { display: flex; flex-wrap: wrap; align-items: center; gap: 12px; margin: 16px 0; }
.controls button { min-width: 76px; padding: 6px 12px; font: inherit; border: 1px solid var(--rule);
                   border-radius: 6px; background: #fff; cursor: pointer; }
.controls input[type=range] { flex: 1 1 240px; accent-color: var(--accent); }
.controls input[type=number] { width: 72px; font: inherit; padding: 4px; }
.controls output { min-width: 150px; font-variant-numeric: tabular-nums; color: var(--muted); }
section h2 { font-size: 16px; margin: 20px 0 6px; }
table { border-collapse: collapse; background: #fff; border: 1px solid var(--rule); }
th, td { padding: 4px 12px; border-bottom: 1px solid var(--rule); text-align: left; vertical-align: top; }
th { font-weight: 500; color: var(--muted); }
td { font-variant-numeric: tabular-nums; }
details { margin-top: 10px; }
pre { background: #fff; border: 1px solid var(--rule); padding: 8px; overflow: auto; max-height: 360px; font-size: 12px; }
"""

_SCRIPT = """
(() => {
  "use strict";
  const data = JSON.parse(document.getElementById("sm-data").textContent);
  const svg = document.getElementById("sm-animation");
  // The player drives the frames: SMIL would override the d attributes it sets.
  svg.querySelectorAll("animate").forEach((node) => node.remove());
  const paths = data.strokes.map((id) => svg.querySelector("#" + id));
  const slider = document.getElementById("sm-frame");
  const label = document.getElementById("sm-frame-label");
  const button = document.getElementById("sm-play");
  const fpsInput = document.getElementById("sm-fps");
  const numFrames = data.frames.length;
  let fps = data.fps, position = 0, frame = 0, playing = false, clock = null;

  function show(frameIdx) {
    frame = Math.min(numFrames - 1, Math.max(0, Math.round(frameIdx)));
    const pathData = data.frames[frame];
    paths.forEach((path, strokeIdx) => path.setAttribute("d", pathData[strokeIdx]));
    slider.value = String(frame);
    label.textContent = "frame " + (frame + 1) + " / " + numFrames + " \\u00b7 " + (frame / fps).toFixed(2) + " s";
  }
  function setPlaying(on) {
    playing = on && numFrames > 1;
    clock = null;
    button.textContent = playing ? "Pause" : "Play";
    button.setAttribute("aria-pressed", String(playing));
  }
  function tick(now) {
    if (playing) {
      if (clock === null) clock = now;
      const steps = Math.floor((now - clock) * fps / 1000);
      if (steps > 0) {
        clock += steps * 1000 / fps;
        position = (position + steps) % data.order.length;
        show(data.order[position]);
      }
    }
    requestAnimationFrame(tick);
  }
  function seek(frameIdx) {
    setPlaying(false);
    show(frameIdx);
    position = Math.max(0, data.order.indexOf(frame));
  }
  button.addEventListener("click", () => setPlaying(!playing));
  slider.addEventListener("input", () => seek(Number(slider.value)));
  fpsInput.addEventListener("input", () => {
    const value = Number(fpsInput.value);
    if (Number.isFinite(value) && value > 0) { fps = Math.min(240, value); clock = null; show(frame); }
  });
  document.addEventListener("keydown", (event) => {
    if (event.target instanceof HTMLInputElement && event.target.type === "number") return;
    if (event.key === " ") { event.preventDefault(); setPlaying(!playing); }
    else if (event.key === "ArrowRight") { event.preventDefault(); seek((frame + 1) % numFrames); }
    else if (event.key === "ArrowLeft") { event.preventDefault(); seek((frame - 1 + numFrames) % numFrames); }
  });
  window.sketchmotion = { show: seek, play: () => setPlaying(true), pause: () => setPlaying(false),
                          frame: () => frame, numFrames, fps: () => fps };
  show(0);
  setPlaying(!window.matchMedia("(prefers-reduced-motion: reduce)").matches);
  requestAnimationFrame(tick);
})();
"""


def preview_html(animation: Animation, options: ExportOptions | None = None) -> str:
    """The HTML preview page as text (see the module docstring)."""
    options = options or ExportOptions()
    sketch = animation.sketch
    num_frames = animation.num_frames
    _, _, vb_width, vb_height = sketch.mapping.view_box
    width = min(options.size, MAX_DISPLAY_WIDTH)
    height = max(1, round(width * vb_height / vb_width)) if vb_width > 0 else width
    size_css = f"width:{width}px;height:{height}px"
    prompt = animation.metadata.get("prompt")
    title = str(prompt) if prompt else "sketchmotion animation"

    player_svg = _inline_svg(animated_svg(animation, options), "stage", f"animation: {title}")
    player_svg = player_svg.replace("<svg ", f'<svg id="sm-animation" style="{size_css}" ', 1)
    # the input sketch is the rest pose: the sketch's own points, as the tool read them
    input_svg = _inline_svg(sketch_to_svg(sketch, sketch.points, coordinates="source"), "stage", "input sketch")
    input_svg = input_svg.replace("<svg ", f'<svg id="sm-input" style="{size_css}" ', 1)
    fps_text = f"{animation.fps:g}"
    return "".join(
        [
            "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n",
            # Nothing may be fetched: the page is complete by itself.
            "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; style-src 'unsafe-inline'; "
            "script-src 'unsafe-inline'; img-src data:\">\n",
            '<meta name="viewport" content="width=device-width, initial-scale=1">\n',
            '<meta name="generator" content="sketchmotion">\n',
            f"<title>{_text(title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n",
            f'<header><h1 id="sm-prompt">{_text(title)}</h1>',
            f"<p>{num_frames} frames at {fps_text} fps · {sketch.num_strokes} strokes</p></header>\n",
            '<div class="pictures">',
            f'<figure><div class="frame">{player_svg}</div><figcaption>animation</figcaption></figure>',
            f'<figure><div class="frame">{input_svg}</div><figcaption>input sketch</figcaption></figure>',
            "</div>\n",
            '<div class="controls">',
            '<button id="sm-play" type="button" aria-pressed="false">Play</button>',
            f'<input id="sm-frame" type="range" min="0" max="{num_frames - 1}" step="1" value="0" aria-label="frame">',
            f'<output id="sm-frame-label" for="sm-frame">frame 1 / {num_frames}</output>',
            f'<label>fps <input id="sm-fps" type="number" min="0.1" max="240" step="any" value="{fps_text}"></label>',
            "</div>\n",
            _run_section(animation, options),
            f'\n<script type="application/json" id="{DATA_ID}">{_script_json(preview_data(animation, options))}</script>\n',
            f"<script>{_SCRIPT}</script>\n</body>\n</html>\n",
        ]
    )


def write(animation: Animation, path: Path, options: ExportOptions, frames: FrameCache) -> Path:
    """Write the HTML preview to ``path`` atomically (``frames`` is unused: nothing is rendered)."""
    atomic_write_text(path, preview_html(animation, options))
    return path
