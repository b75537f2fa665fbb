"""The differentiable rasterizer: against the SVG renderer, against its dense reference, gradients."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from conftest import corpus_files, example_files
from sketchmotion.errors import InputError
from sketchmotion.render import Rasterizer, coverage_to_rgb, infer_segment_stroke, rasterize, rasterize_dense
from sketchmotion.svg.render import render_ink
from sketchmotion.svg.sketch import Sketch
from sketchmotion.svg.writer import sketch_to_svg


def _ink_agreement(reference: np.ndarray, ours: np.ndarray) -> tuple[float, float]:
    """(mean absolute difference, IoU of ink > 0.5)."""
    a, b = reference > 0.5, ours > 0.5
    return float(np.abs(reference - ours).mean()), float((a & b).sum() / max((a | b).sum(), 1))


def _scene(seed: int, num_strokes: int = 4, canvas: int = 64, frames: int = 2, dtype=torch.float32):
    """Random short one- and two-cubic strokes, some closed, some partly off the canvas."""
    gen = torch.Generator().manual_seed(seed)
    strokes, closed = [], []
    for stroke_idx in range(num_strokes):
        n = 1 + stroke_idx % 2
        start = torch.rand(2, generator=gen) * canvas * 1.1 - canvas * 0.05
        steps = torch.randn(3 * n, 2, generator=gen) * canvas * 0.12
        ctrl = torch.cat([start[None], start + steps.cumsum(0)])
        is_closed = stroke_idx == 3
        if is_closed:
            ctrl[-1] = ctrl[0]
        strokes.append(ctrl.numpy())
        closed.append(is_closed)
    widths = [1.0 + 1.5 * (k % 3) for k in range(num_strokes)]
    sketch = Sketch.from_strokes(strokes, canvas_size=canvas, widths=widths, closed=closed)
    points = sketch.points[None].repeat(frames, 1, 1) + torch.randn(frames, sketch.num_points, 2, generator=gen)
    return sketch, points.to(dtype)


# ---------------------------------------------------------------- against the SVG renderer
@pytest.mark.parametrize("path", example_files() + corpus_files(), ids=lambda p: p.name)
def test_matches_svg_renderer(path):
    from sketchmotion import load_sketch

    sketch = load_sketch(path)
    gen = torch.Generator().manual_seed(0)
    moved = sketch.points + 2.0 * torch.randn(sketch.points.shape, generator=gen)  # an animated frame
    # IoU of ink > 0.5 is ill-conditioned for lines about one pixel wide (a line between two pixel
    # rows puts ~0.5 in both, and resvg draws strokes up to 1 px as hairlines), so sketches with
    # such strokes at 256 px are also compared at 512 px for the IoU
    thinnest = float(sketch.stroke_widths.min()) * 256 / sketch.canvas_size
    iou_size = 256 if thinnest >= 1.5 else 512
    for points in (sketch.points, moved):
        svg = sketch_to_svg(sketch, points, coordinates="canvas")
        for size in sorted({256, iou_size}):
            reference = render_ink(svg, size)
            ours = Rasterizer(sketch, size).coverage(points)[0].numpy()
            mad, iou = _ink_agreement(reference, ours)
            assert mad <= 0.03, (size, mad)
            if size == iou_size:
                assert iou >= 0.90, (size, iou)


@pytest.mark.parametrize("size", [192, 320])
def test_matches_svg_renderer_at_other_sizes(two_stroke_sketch, size):
    reference = render_ink(sketch_to_svg(two_stroke_sketch, coordinates="canvas"), size)
    ours = Rasterizer(two_stroke_sketch, size).coverage(two_stroke_sketch.points)[0].numpy()
    mad, iou = _ink_agreement(reference, ours)
    assert mad <= 0.03 and iou >= 0.90, (mad, iou)


def test_zero_length_round_stroke_is_a_dot_like_svg():
    sketch = Sketch.from_strokes([[[30.0, 30.0]] * 4], canvas_size=64, widths=6.0)
    reference = render_ink(sketch_to_svg(sketch, coordinates="canvas"), 64)
    ours = rasterize(sketch.points[None], sketch.segments, sketch.segment_widths, 64, canvas_size=64)[0].numpy()
    assert reference.sum() > 20  # resvg draws round caps of a zero-length path
    assert abs(ours.sum() - reference.sum()) < 0.05 * reference.sum()
    assert _ink_agreement(reference, ours)[1] >= 0.9


# ---------------------------------------------------------------- geometry
@pytest.mark.parametrize("width", [1.0, 2.0, 3.0, 5.5])
@pytest.mark.parametrize("size", [128, 64])
def test_horizontal_line_has_its_width_in_every_column(width, size):
    points = torch.tensor([[[20.0, 60.3], [50.0, 60.3], [80.0, 60.3], [110.0, 60.3]]])
    coverage = rasterize(points, torch.tensor([[0, 1, 2, 3]]), width, size, canvas_size=128)[0]
    scale = size / 128
    columns = coverage.sum(dim=0)[int(30 * scale) : int(100 * scale)]  # away from the caps
    expected = width * scale
    assert torch.all((columns - expected).abs() <= 0.02 * expected), (columns.min(), columns.max(), expected)


def test_one_pixel_move_shifts_the_image():
    sketch, points = _scene(1, canvas=96, frames=1)
    points = points * 0.6 + 18  # keep the scene away from the borders
    args = (sketch.segments, sketch.segment_widths, 96)
    base = rasterize(points, *args, canvas_size=96)[0]
    right = rasterize(points + torch.tensor([1.0, 0.0]), *args, canvas_size=96)[0]
    down = rasterize(points + torch.tensor([0.0, 1.0]), *args, canvas_size=96)[0]
    assert base.sum() > 50
    assert torch.allclose(right[:, 1:], base[:, :-1], atol=1e-5) and right[:, 0].abs().max() == 0
    assert torch.allclose(down[1:], base[:-1], atol=1e-5) and down[0].abs().max() == 0
    assert not torch.allclose(right, base, atol=0.1)


def test_joints_are_not_inked_twice():
    # one straight stroke as one cubic, and as three cubics sharing their joints: same image
    one = Sketch.from_strokes([[[10, 30], [20, 30], [40, 30], [50, 30]]], canvas_size=64)
    line = [[10, 30], [13, 30], [20, 30], [23, 30], [27, 30], [30, 30], [33, 30], [40, 30], [43, 30], [50, 30]]
    three = Sketch.from_strokes([line], canvas_size=64)
    a = rasterize(one.points[None], one.segments, 3.0, 64, canvas_size=64)
    b = rasterize(three.points[None], three.segments, 3.0, 64, canvas_size=64)
    assert torch.allclose(a, b, atol=1e-4)
    # two separate strokes over the same pixels composite as 1 - (1 - a)(1 - b)
    two = Sketch.from_strokes([line[:4], [[15, 30], [20, 30], [25, 30], [30, 30]]], canvas_size=64)
    c = rasterize(two.points[None], two.segments, 3.0, 64, canvas_size=64)
    single = b[0, 31, 19]  # pixel centre (19.5, 31.5): in the edge band of both strokes
    assert 0 < single < 1 and torch.isclose(c[0, 31, 19], 1 - (1 - single) ** 2, atol=1e-5)


def test_polyline_is_within_tolerance_of_the_curve():
    sketch, points = _scene(11, num_strokes=5, frames=2)
    args = (sketch.segments, sketch.segment_widths, 128)
    fine = rasterize(points, *args, canvas_size=64, tolerance=1e-3)
    default = rasterize(points, *args, canvas_size=64)  # 0.05 px
    coarse = rasterize(points, *args, canvas_size=64, tolerance=1.0)
    # a 0.05-px chord error moves coverage by at most 0.05 / edge on a band pixel
    assert (default - fine).abs().max() <= 0.06 and (default - fine).abs().mean() < 1e-3
    assert (coarse - fine).abs().max() > 0.1  # the tolerance is what keeps it close


def test_empty_scenes_render_no_ink():
    segments = torch.tensor([[0, 1, 2, 3]])
    far = torch.tensor([[[-500.0, 10.0], [-400.0, 20.0], [-450.0, 30.0], [-300.0, 40.0]]])
    huge = torch.tensor([[[1e7, 1e7], [2e7, 1e7], [1e7, 3e7], [5e7, 1e7]]])
    line = torch.tensor([[[10.0, 10.0], [20.0, 20.0], [30.0, 10.0], [40.0, 20.0]]])
    for points, width in ((far, 3.0), (huge, 3.0), (line, 0.0)):
        points = points.clone().requires_grad_()
        coverage = rasterize(points, segments, width, 64, canvas_size=64)
        assert coverage.shape == (1, 64, 64) and coverage.abs().max() == 0
        coverage.sum().backward()
        assert points.grad is not None and points.grad.abs().max() == 0
    assert rasterize(line, segments, 1e-4, 64, canvas_size=64).max() < 1e-3
    assert rasterize(torch.zeros(0, 4, 2), segments, 3.0, 32).shape == (0, 32, 32)
    assert rasterize(torch.zeros(2, 0, 2), torch.zeros(0, 4, dtype=torch.long), 3.0, 32).abs().max() == 0


def test_non_finite_points_are_not_drawn():
    points = torch.tensor([[[10.0, 10.0], [20.0, 20.0], [30.0, 10.0], [40.0, 20.0]]]).repeat(1, 2, 1)
    points[0, 4:] = float("nan")
    coverage = rasterize(points, torch.tensor([[0, 1, 2, 3], [4, 5, 6, 7]]), 3.0, 64, canvas_size=64)
    assert torch.isfinite(coverage).all() and coverage.max() > 0.99


# ---------------------------------------------------------------- against the dense reference
@pytest.mark.parametrize("seed", range(4))
def test_culling_equals_dense_reference(seed):
    sketch, points = _scene(seed, num_strokes=5, frames=3)
    for size, edge, budget in ((64, 1.0, 1 << 21), (48, 2.5, 300)):  # a tiny budget forces chunks
        opacity = torch.linspace(0.5, 1.0, sketch.num_strokes)[sketch.segment_stroke]
        kwargs = dict(canvas_size=64, edge=edge, opacity=opacity)
        fast = rasterize(points, sketch.segments, sketch.segment_widths, size, pair_budget=budget, **kwargs)
        dense = rasterize_dense(points, sketch.segments, sketch.segment_widths, size, **kwargs)
        assert fast.max() > 0.5
        assert torch.allclose(fast, dense, atol=1e-5, rtol=0)


def test_gradients_equal_dense_reference():
    sketch, points = _scene(7, num_strokes=5, frames=2, dtype=torch.float64)
    weight = torch.rand(2, 40, 40, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    grads = []
    for fn in (rasterize, rasterize_dense):
        p = points.clone().requires_grad_()
        w = sketch.segment_widths.double().requires_grad_()
        (fn(p, sketch.segments, w, 40, canvas_size=64, edge=1.5) * weight).sum().backward()
        grads.append((p.grad, w.grad))
    assert grads[0][0].abs().max() > 0.1
    assert torch.allclose(grads[0][0], grads[1][0], atol=1e-9)
    assert torch.allclose(grads[0][1], grads[1][1], atol=1e-9)


# ---------------------------------------------------------------- gradients and batching
@pytest.mark.parametrize("edge, frames, fast_mode", [(1.0, 1, False), (2.0, 2, True)])
def test_gradcheck_float64(edge, frames, fast_mode):
    # the full Jacobian on one frame; a random projection of it (fast mode) on two frames
    sketch, points = _scene(3, num_strokes=4, canvas=24, frames=frames, dtype=torch.float64)
    points = points.clone().requires_grad_()
    widths = sketch.segment_widths.double().requires_grad_()
    opacity = torch.tensor([1.0, 0.7, 1.0, 0.9], dtype=torch.float64)[sketch.segment_stroke]

    def render(p, w):
        return rasterize(p, sketch.segments, w, 16, canvas_size=24, edge=edge, opacity=opacity)

    assert render(points, widths).max() > 0.5
    assert torch.autograd.gradcheck(render, (points, widths), eps=1e-6, atol=1e-5, fast_mode=fast_mode)


def test_batched_frames_equal_single_frames():
    sketch, points = _scene(5, num_strokes=5, frames=4)
    args = (sketch.segments, sketch.segment_widths, 64)
    batched = rasterize(points, *args, canvas_size=64)
    single = torch.cat([rasterize(points[f : f + 1], *args, canvas_size=64) for f in range(4)])
    assert torch.allclose(batched, single, atol=1e-6)


def test_wider_edge_reaches_farther():
    points = torch.tensor([[[10.0, 20.0], [20.0, 20.0], [30.0, 20.0], [40.0, 20.0]]], requires_grad=True)
    grads = []
    for edge in (1.0, 4.0):
        coverage = rasterize(points, torch.tensor([[0, 1, 2, 3]]), 2.0, 64, canvas_size=64, edge=edge)
        (g,) = torch.autograd.grad(coverage[0, 22, 25], points)  # pixel centre 2.5 px below the line
        grads.append(g.abs().sum())
    assert grads[0] == 0 and grads[1] > 0


# ---------------------------------------------------------------- module, dtype, inputs
def test_rasterizer_module_and_rgb(two_stroke_sketch):
    rasterizer = Rasterizer(two_stroke_sketch, 64, edge=1.5)
    frames = two_stroke_sketch.points[None].repeat(3, 1, 1).requires_grad_()
    rgb = rasterizer(frames)
    assert rgb.shape == (3, 3, 64, 64) and rgb.min() >= 0 and rgb.max() <= 1
    coverage = rasterizer.coverage(frames)
    assert torch.equal(rgb, coverage_to_rgb(coverage)) and torch.equal(rgb[:, 0], 1 - coverage)
    assert torch.equal(rasterizer(two_stroke_sketch.points), rgb[:1])
    rgb.mean().backward()
    assert frames.grad.abs().max() > 0
    assert rasterizer.double()(frames.detach().double()).dtype == torch.float64
    # strokes from shared joints agree with the sketch's own stroke table
    assert torch.equal(infer_segment_stroke(two_stroke_sketch.segments), two_stroke_sketch.segment_stroke)


def test_dtype_follows_points(two_stroke_sketch):
    pts = two_stroke_sketch.points[None].double()
    out = rasterize(pts, two_stroke_sketch.segments, two_stroke_sketch.segment_widths, 32)
    assert out.dtype == torch.float64 and out.shape == (1, 32, 32)


def test_bad_inputs_raise(two_stroke_sketch):
    s = two_stroke_sketch
    pts = s.points[None]
    with pytest.raises(InputError, match="points"):
        rasterize(s.points, s.segments, 3.0, 32)
    with pytest.raises(InputError, match="segments"):
        rasterize(pts, s.segments + 100, 3.0, 32)
    with pytest.raises(InputError, match="widths"):
        rasterize(pts, s.segments, torch.tensor([1.0, -1.0, 1.0]), 32)
    with pytest.raises(InputError, match="widths"):
        rasterize(pts, s.segments, torch.ones(2), 32)
    with pytest.raises(InputError, match="edge"):
        rasterize(pts, s.segments, 3.0, 32, edge=0.0)
    with pytest.raises(InputError, match="size"):
        rasterize(pts, s.segments, 3.0, 0)
    with pytest.raises(InputError, match="opacity"):
        rasterize(pts, s.segments, 3.0, 32, opacity=torch.full((3,), 2.0))
    with pytest.raises(InputError, match="tolerance"):
        rasterize(pts, s.segments, 3.0, 32, tolerance=0.0)
    with pytest.raises(InputError, match="coverage"):
        coverage_to_rgb(torch.zeros(32, 32))
