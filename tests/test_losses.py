"""Length-Area and ARAP regularisers against analytic answers, svgpathtools, and gradcheck."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from sketchmotion.errors import ConfigError, InputError
from sketchmotion.geometry.affine import apply_affine, compose_affine, polar_decompose, rotation_matrices
from sketchmotion.geometry.arclength import cubic_arc_length, speed_minima
from sketchmotion.geometry.mesh import delaunay_triangles
from sketchmotion.geometry.procrustes import procrustes_rotation, procrustes_similarity
from sketchmotion.geometry.swept import cubic_swept_area_linear
from sketchmotion.losses import ARAPLoss, LengthAreaLoss, LossConfig, arap_energy, stroke_lengths, swept_area
from sketchmotion.svg.sketch import Sketch

F64 = torch.float64


def _line(start, end, segments: int = 1) -> np.ndarray:
    """Control points ``(3n + 1, 2)`` of a straight stroke with evenly spaced control points."""
    t = np.linspace(0.0, 1.0, 3 * segments + 1)[:, None]
    return (1 - t) * np.asarray(start, float) + t * np.asarray(end, float)


def _random_sketch(num_strokes: int = 6, segments: int = 2, seed: int = 0, canvas_size: int = 256) -> Sketch:
    rng = np.random.default_rng(seed)
    strokes = [rng.uniform(0.1, 0.9, size=(3 * segments + 1, 2)) * canvas_size for _ in range(num_strokes)]
    return Sketch.from_strokes(strokes, canvas_size=canvas_size)


def _rigid(points: torch.Tensor, theta: float, shift=(0.0, 0.0), scale: float = 1.0) -> torch.Tensor:
    centre = points.mean(0)
    rot = rotation_matrices(torch.tensor(theta, dtype=points.dtype))
    return (points - centre) @ rot.T * scale + centre + torch.tensor(shift, dtype=points.dtype)


# ================================================================ arc length
def _svgpathtools_length(ctrl: np.ndarray) -> float:
    from svgpathtools import CubicBezier

    return CubicBezier(*[complex(x, y) for x, y in ctrl]).length(error=1e-12, min_depth=8)


def test_arc_length_matches_svgpathtools_on_random_cubics():
    rng = np.random.default_rng(0)
    ctrl = rng.uniform(0, 256, size=(400, 4, 2))  # many loops, cusps and near-cusps
    ours = cubic_arc_length(torch.tensor(ctrl)).numpy()
    reference = np.array([_svgpathtools_length(c) for c in ctrl])
    assert np.max(np.abs(ours - reference) / reference) < 1e-5


def test_arc_length_matches_svgpathtools_on_the_corpus(corpus):
    from svgpathtools import CubicBezier, svg2paths

    segments = []
    for path_file in corpus:
        paths, _ = svg2paths(str(path_file))
        segments += [[(z.real, z.imag) for z in (s.start, s.control1, s.control2, s.end)] for p in paths for s in p if isinstance(s, CubicBezier)]
    ctrl = np.asarray(segments, dtype=float)
    ours = cubic_arc_length(torch.tensor(ctrl)).numpy()
    reference = np.array([_svgpathtools_length(c) for c in ctrl])
    keep = reference > 1e-9
    assert np.max(np.abs(ours - reference)[keep] / reference[keep]) < 1e-5


def test_a_fixed_rule_is_not_enough_near_cusps():
    # a cusp at u0 = 0.3 (f′(u0) = 0); cutting there is what makes the default accurate
    u0 = 0.3
    d0, d1 = np.array([60.0, 20.0]), np.array([-30.0, 50.0])
    d2 = -((1 - u0) ** 2 * d0 + 2 * u0 * (1 - u0) * d1) / u0**2
    p0 = np.array([10.0, 10.0])
    ctrl = torch.tensor(np.stack([p0, p0 + d0, p0 + d0 + d1, p0 + d0 + d1 + d2]), dtype=F64)
    reference = _svgpathtools_length(ctrl.numpy())
    assert speed_minima(ctrl).max() == pytest.approx(u0, abs=1e-9)
    fixed = cubic_arc_length(ctrl, split_at_cusps=False).item()
    broken = cubic_arc_length(ctrl).item()
    assert abs(broken - reference) / reference < 1e-8
    assert abs(fixed - reference) / reference > 1e-5


def test_stroke_lengths_of_lines_and_shapes():
    sketch = Sketch.from_strokes([_line((10, 20), (110, 20), 3), _line((0, 0), (30, 40), 1)])
    lengths = stroke_lengths(sketch.points[None].double(), sketch)
    assert lengths.shape == (1, 2)
    assert torch.allclose(lengths[0], torch.tensor([100.0, 50.0], dtype=F64), rtol=1e-9)
    assert stroke_lengths(sketch.points, sketch).shape == (2,)
    # a closed circle-ish stroke of 4 segments: close to 2πr
    k = 4 / 3 * math.tan(math.pi / 8)
    r = 50.0
    circle = []
    for quarter in range(4):
        a0, a1 = quarter * math.pi / 2, (quarter + 1) * math.pi / 2
        p0 = np.array([math.cos(a0), math.sin(a0)])
        p3 = np.array([math.cos(a1), math.sin(a1)])
        t0, t3 = np.array([-p0[1], p0[0]]), np.array([-p3[1], p3[0]])
        pts = [p0, p0 + k * t0, p3 - k * t3] if quarter < 3 else [p0, p0 + k * t0, p3 - k * t3, p3]
        circle += [100 + r * p for p in pts]
    closed = Sketch.from_strokes([np.array(circle + [circle[0]])[: 13]], closed=True)
    assert stroke_lengths(closed.points.double(), closed).item() == pytest.approx(2 * math.pi * r, rel=1e-3)


def test_degenerate_segment_has_finite_gradient():
    sketch = Sketch.from_strokes([[[5, 5]] * 4, _line((0, 0), (10, 0))])
    points = sketch.points[None].double().requires_grad_()
    lengths = stroke_lengths(points, sketch)
    assert lengths[0, 0] < 1e-9
    lengths.sum().backward()
    assert torch.isfinite(points.grad).all()


def test_arc_length_gradcheck():
    rng = np.random.default_rng(1)
    ctrl = torch.tensor(rng.uniform(0, 100, size=(3, 4, 2)), requires_grad=True)
    assert torch.autograd.gradcheck(lambda c: cubic_arc_length(c), (ctrl,))
    sketch = _random_sketch(2, 2, seed=3)
    points = sketch.points[None].double().repeat(2, 1, 1).requires_grad_()
    assert torch.autograd.gradcheck(lambda p: stroke_lengths(p, sketch), (points,))


# ================================================================ swept area
def _segment_sketch(length: float = 100.0) -> Sketch:
    return Sketch.from_strokes([_line((50, 100), (50 + length, 100))])


def test_perpendicular_translation_sweeps_length_times_distance():
    sketch = _segment_sketch(100.0)
    rest = sketch.points.double()
    frames = torch.stack([rest, rest + torch.tensor([0.0, 3.0], dtype=F64), rest + torch.tensor([0.0, 10.0], dtype=F64)])
    area = swept_area(frames, sketch)
    assert area.shape == (2, 1)
    assert torch.allclose(area[:, 0], torch.tensor([300.0, 700.0], dtype=F64), rtol=1e-9)


def test_translation_along_itself_sweeps_nothing():
    sketch = _segment_sketch()
    rest = sketch.points.double()
    frames = torch.stack([rest, rest + torch.tensor([17.0, 0.0], dtype=F64)])
    assert swept_area(frames, sketch).abs().max() < 1e-9


@pytest.mark.parametrize("theta", [1e-3, 1e-2, 0.05])
def test_rotation_about_the_midpoint_sweeps_l2_theta_over_4(theta):
    length = 100.0
    sketch = _segment_sketch(length)
    rest = sketch.points.double()
    frames = torch.stack([rest, _rigid(rest, theta)])  # the centre of mass is the midpoint
    linear = swept_area(frames, sketch).item()
    assert linear == pytest.approx(length**2 * math.sin(theta) / 4, rel=1e-9)  # two chord triangles
    assert linear == pytest.approx(length**2 * theta / 4, rel=theta**2)
    # through the affine, points travel on arcs: two circular sectors, exactly ℓ²θ/4
    affine = torch.stack(
        [compose_affine(*(torch.tensor(v, dtype=F64) for v in ([1.0, 1.0], [0.0, 0.0], th, [0.0, 0.0]))) for th in (0.0, theta)]
    )
    arcs = swept_area(frames, sketch, affine=affine, interpolation="affine", time_order=8).item()
    assert arcs == pytest.approx(length**2 * theta / 4, rel=1e-9)


def test_rotation_about_an_off_centre_pivot_is_exact():
    # the pivot splits the segment into a and b: two triangles (a² + b²) sin θ / 2
    ctrl0 = torch.tensor(_line((0, 0), (100, 0)), dtype=F64)
    pivot = torch.tensor([27.0, 0.0], dtype=F64)
    theta = 0.02
    ctrl1 = (ctrl0 - pivot) @ rotation_matrices(torch.tensor(theta, dtype=F64)).T + pivot
    expected = (27.0**2 + 73.0**2) * math.sin(theta) / 2
    assert cubic_swept_area_linear(ctrl0, ctrl1, split_at_still_points=True).item() == pytest.approx(expected, rel=1e-9)
    assert cubic_swept_area_linear(ctrl0, ctrl1).item() == pytest.approx(expected, rel=1e-3)  # the fast default
    sketch = Sketch.from_strokes([ctrl0.numpy()])
    frames = torch.stack([ctrl0, ctrl1])
    assert swept_area(frames, sketch, split=True).item() == pytest.approx(expected, rel=1e-9)


def test_large_rotation_through_the_affine_sweeps_sectors():
    # two arms from the centre of mass, rotated by 1 rad: sectors ℓ²θ/2 each (linear gives chords)
    length, theta = 60.0, 1.0
    sketch = Sketch.from_strokes([_line((128, 128), (128 + length, 128)), _line((128, 128), (128 - length, 128))])
    rest = sketch.points.double()
    frames = torch.stack([rest, _rigid(rest, theta)])
    affine = torch.zeros(2, 2, 3, dtype=F64)
    affine[:, :, :2] = torch.stack([torch.eye(2, dtype=F64), rotation_matrices(torch.tensor(theta, dtype=F64))])
    arcs = swept_area(frames, sketch, affine=affine, interpolation="affine")
    chords = swept_area(frames, sketch)
    assert torch.allclose(arcs, torch.full((1, 2), length**2 * theta / 2, dtype=F64), rtol=1e-9)
    assert torch.allclose(chords, torch.full((1, 2), length**2 * math.sin(theta) / 2, dtype=F64), rtol=1e-9)


def test_affine_interpolation_reduces_to_linear_for_translations():
    sketch = _random_sketch(3, 2)
    rest = sketch.points.double()
    gen = torch.Generator().manual_seed(0)
    local = torch.randn(3, sketch.num_points, 2, generator=gen, dtype=F64)
    affine = torch.zeros(3, 2, 3, dtype=F64)
    affine[:, :, :2] = torch.eye(2, dtype=F64)
    affine[:, :, 2] = torch.tensor([[0.0, 0.0], [4.0, -2.0], [1.0, 3.0]], dtype=F64)
    frames = apply_affine(rest, affine, rest.mean(0)) + local
    linear = swept_area(frames, sketch)
    via_affine = swept_area(frames, sketch, affine=affine, interpolation="affine", order=16, pieces=4, time_order=12)
    assert torch.allclose(linear, via_affine, rtol=1e-3)


def test_static_animation_sweeps_zero_and_single_frame_is_empty():
    sketch = _random_sketch()
    frames = sketch.points[None].repeat(4, 1, 1)
    assert torch.equal(swept_area(frames, sketch), torch.zeros(3, sketch.num_strokes))
    assert swept_area(frames[:1], sketch).shape == (0, sketch.num_strokes)


def test_swept_area_gradcheck():
    sketch = _random_sketch(2, 2, seed=4)
    gen = torch.Generator().manual_seed(0)
    frames = (sketch.points.double()[None] + 5 * torch.randn(3, sketch.num_points, 2, generator=gen, dtype=F64)).requires_grad_()
    assert torch.autograd.gradcheck(lambda p: swept_area(p, sketch), (frames,))
    assert torch.autograd.gradcheck(lambda p: swept_area(p, sketch, split=True), (frames,))
    affine = torch.zeros(3, 2, 3, dtype=F64)
    affine[:, :, :2] = torch.eye(2, dtype=F64) + 0.05 * torch.randn(3, 2, 2, generator=gen, dtype=F64)
    affine[:, :, 2] = torch.randn(3, 2, generator=gen, dtype=F64)
    affine.requires_grad_()
    assert torch.autograd.gradcheck(
        lambda p, a: swept_area(p, sketch, affine=a, interpolation="affine", order=8, pieces=1, time_order=4), (frames, affine)
    )


# ================================================================ batching
def test_batched_equals_unbatched():
    sketch = _random_sketch(4, 2, seed=5)
    gen = torch.Generator().manual_seed(1)
    frames = sketch.points.double()[None] + 3 * torch.randn(2, 5, sketch.num_points, 2, generator=gen, dtype=F64)
    lengths = stroke_lengths(frames, sketch)
    areas = swept_area(frames, sketch)
    energies = arap_energy(frames, sketch)
    assert lengths.shape == (2, 5, 4) and areas.shape == (2, 4, 4) and energies.shape == (2, 5)
    for batch in range(2):
        assert torch.allclose(lengths[batch], stroke_lengths(frames[batch], sketch))
        assert torch.allclose(areas[batch], swept_area(frames[batch], sketch))
        assert torch.allclose(energies[batch], arap_energy(frames[batch], sketch))
        for frame in range(5):
            assert torch.allclose(lengths[batch, frame], stroke_lengths(frames[batch, frame], sketch))
            assert torch.allclose(energies[batch, frame], arap_energy(frames[batch, frame], sketch))


# ================================================================ ARAP
def test_procrustes_recovers_rotation_and_scale():
    gen = torch.Generator().manual_seed(0)
    source = torch.randn(5, 3, 2, generator=gen, dtype=F64)
    angles = torch.tensor([0.3, -2.0, 3.0, 0.0, 1.2], dtype=F64)
    target = source @ rotation_matrices(angles).transpose(-1, -2) * 1.7
    assert torch.allclose(procrustes_rotation(source, target), rotation_matrices(angles), atol=1e-12)
    rotation, scale = procrustes_similarity(source, target)
    assert torch.allclose(rotation, rotation_matrices(angles), atol=1e-12)
    assert torch.allclose(scale, torch.full((5,), 1.7, dtype=F64))
    collapsed = procrustes_rotation(source, torch.zeros_like(source))
    assert torch.equal(collapsed, torch.eye(2, dtype=F64).expand(5, 2, 2))


def test_arap_zero_for_rigid_motion():
    sketch = _random_sketch(6, 2, seed=6)
    rest = sketch.points.double()
    frames = torch.stack([rest, _rigid(rest, 0.4, (10, -3)), _rigid(rest, -2.5, (0, 40)), _rigid(rest, math.pi, (1, 1))])
    for variant in ("rigid", "similarity"):
        energy = arap_energy(frames, sketch, variant=variant)
        assert energy.shape == (4,)
        assert energy.abs().max() < 1e-8


def test_arap_similarity_ignores_uniform_scale_rigid_does_not():
    sketch = _random_sketch(6, 2, seed=7)
    rest = sketch.points.double()
    frames = torch.stack([_rigid(rest, 0.3, scale=1.5), _rigid(rest, -1.0, (5, 5), scale=0.7)])
    assert arap_energy(frames, sketch, variant="similarity").abs().max() < 1e-8
    assert (arap_energy(frames, sketch, variant="rigid") > 1.0).all()


@pytest.mark.parametrize("variant", ["rigid", "similarity"])
def test_arap_grows_with_shear_and_stretch(variant):
    sketch = _random_sketch(6, 2, seed=8)
    rest = sketch.points.double()
    centre = rest.mean(0)

    def linear_map(matrix):
        return (rest - centre) @ torch.tensor(matrix, dtype=F64).T + centre

    shear = torch.stack([linear_map([[1.0, k], [0.0, 1.0]]) for k in (0.05, 0.1, 0.2, 0.4)])
    stretch = torch.stack([linear_map([[s, 0.0], [0.0, 1.0]]) for s in (1.05, 1.1, 1.2, 1.4)])
    for frames in (shear, stretch):
        energy = arap_energy(frames, sketch, variant=variant)
        assert (energy > 1e-3).all()
        assert (energy[1:] > energy[:-1]).all()


def test_arap_uses_the_delaunay_mesh_of_the_rest_points():
    sketch = _random_sketch(5, 2, seed=9)
    gen = torch.Generator().manual_seed(2)
    frames = sketch.points.double()[None] + torch.randn(3, sketch.num_points, 2, generator=gen, dtype=F64)
    mesh = delaunay_triangles(sketch.points)
    assert torch.allclose(arap_energy(frames, sketch), arap_energy(frames, sketch, triangles=mesh))
    assert not torch.allclose(arap_energy(frames, sketch), arap_energy(frames, sketch, triangles=mesh[: len(mesh) // 2]))


def test_arap_edge_weights_follow_rest_edge_length():
    # one triangle; moving a vertex by the same amount costs more on the long edges
    sketch = Sketch.from_strokes([[[0, 0], [100, 0], [0, 10], [0, 10]]])
    rest = sketch.points.double()
    mesh = torch.tensor([[0, 1, 2]])
    a, b = rest.clone(), rest.clone()
    a[1] += torch.tensor([3.0, 0.0], dtype=F64)  # stretches the two long edges
    b[2] += torch.tensor([0.0, 3.0], dtype=F64)  # stretches one short and one long edge
    energy = arap_energy(torch.stack([a, b]), sketch, triangles=mesh)
    assert energy[0] > energy[1] > 0


def test_arap_gradcheck():
    sketch = _random_sketch(3, 1, seed=10)
    gen = torch.Generator().manual_seed(3)
    frames = (sketch.points.double()[None] + 2 * torch.randn(2, sketch.num_points, 2, generator=gen, dtype=F64)).requires_grad_()
    for variant in ("rigid", "similarity"):
        assert torch.autograd.gradcheck(lambda p: arap_energy(p, sketch, variant=variant), (frames,))


def test_arap_is_zero_without_a_mesh():
    sketch = Sketch.from_strokes([_line((0, 0), (100, 0), 2)])  # collinear: no triangles
    frames = sketch.points[None].repeat(2, 1, 1) + 1.0
    assert torch.equal(arap_energy(frames, sketch), torch.zeros(2))
    assert ARAPLoss(sketch)(frames)["arap"].item() == 0.0


# ================================================================ loss modules
def _doubling_animation():
    sketch = Sketch.from_strokes([_line((0, 0), (40, 0)), _line((0, 50), (0, 80))])
    rest = sketch.points.double()
    longer = rest.clone()
    longer[:4] = torch.tensor(_line((0, 0), (80, 0)), dtype=F64)  # stroke 0: 40 -> 80 px
    return sketch, torch.stack([rest, longer, longer])


def test_length_term_modes():
    sketch, frames = _doubling_animation()
    terms = {}
    for mode in ("consecutive", "initial", "both"):
        cfg = LossConfig(length_mode=mode, lambda_length=1.0, lambda_area=0.0)
        terms[mode] = LengthAreaLoss(sketch, cfg).double()(frames)["length"].item()
    assert terms["consecutive"] == pytest.approx(40.0, rel=1e-9)  # |80 − 40| + |80 − 80|
    assert terms["initial"] == pytest.approx(80.0, rel=1e-9)  # |40 − 40| + |80 − 40| + |80 − 40|
    assert terms["both"] == pytest.approx(120.0, rel=1e-9)


def test_length_area_loss_weights_and_keys():
    sketch, frames = _doubling_animation()
    loss = LengthAreaLoss(sketch).double()
    terms = loss(frames)
    assert set(terms) == {"length", "area"} and all(t.ndim == 0 for t in terms.values())
    assert terms["length"].item() == pytest.approx(0.1 * 40.0, rel=1e-9)
    assert terms["area"].item() == pytest.approx(1e-5 * swept_area(frames, sketch).sum().item(), rel=1e-9)


def test_losses_mean_the_same_at_any_canvas_size():
    sketch = _random_sketch(5, 2, seed=11)
    gen = torch.Generator().manual_seed(4)
    frames = sketch.points[None] + 4 * torch.randn(4, sketch.num_points, 2, generator=gen)
    big = sketch.rescaled(512)
    cfg = LossConfig(length_mode="both")
    for make in (LengthAreaLoss, ARAPLoss):
        small_terms, big_terms = make(sketch, cfg)(frames), make(big, cfg)(frames * 2)
        for name in small_terms:
            assert big_terms[name].item() == pytest.approx(small_terms[name].item(), rel=1e-4)


def test_arap_loss_reduction_and_weight():
    sketch = _random_sketch(5, 2, seed=12)
    gen = torch.Generator().manual_seed(5)
    frames = sketch.points[None] + 2 * torch.randn(3, sketch.num_points, 2, generator=gen)
    energy = arap_energy(frames, sketch)
    total = ARAPLoss(sketch, LossConfig(lambda_arap=0.1))(frames)["arap"]
    mean = ARAPLoss(sketch, LossConfig(lambda_arap=0.1, arap_reduction="mean"))(frames)["arap"]
    assert total.item() == pytest.approx(0.1 * energy.sum().item(), rel=1e-5)
    assert mean.item() == pytest.approx(0.1 * energy.mean().item(), rel=1e-5)
    dropped = ARAPLoss(sketch, LossConfig(arap_drop_long_edges=1.5))
    assert 0 < dropped.num_triangles < ARAPLoss(sketch).num_triangles


def test_loss_modules_move_with_dtype_and_backpropagate():
    sketch = _random_sketch(4, 2, seed=13)
    gen = torch.Generator().manual_seed(6)
    frames = (sketch.points.double()[None] + torch.randn(3, sketch.num_points, 2, generator=gen, dtype=F64)).requires_grad_()
    affine = torch.zeros(3, 2, 3, dtype=F64)
    affine[:, :, :2] = torch.eye(2, dtype=F64)
    cfg = LossConfig(area_interpolation="affine")
    terms = {**LengthAreaLoss(sketch, cfg).to(torch.float64)(frames, affine), **ARAPLoss(sketch, cfg).to(torch.float64)(frames)}
    assert all(t.dtype == F64 for t in terms.values())
    sum(terms.values()).backward()
    assert torch.isfinite(frames.grad).all() and frames.grad.abs().sum() > 0


def test_bad_inputs_raise():
    sketch = _random_sketch(2, 1)
    with pytest.raises(InputError):
        stroke_lengths(torch.zeros(2, sketch.num_points + 1, 2), sketch)
    with pytest.raises(InputError):
        swept_area(sketch.points, sketch)  # no frames axis
    with pytest.raises(InputError):
        swept_area(sketch.points[None], sketch, interpolation="cubic")
    with pytest.raises(InputError):
        arap_energy(sketch.points[None], sketch, variant="affine")
    with pytest.raises(ConfigError):
        LossConfig(length_mode="total")
    with pytest.raises(ConfigError):
        LossConfig(lambda_area=-1.0)
    with pytest.raises(ConfigError):
        LossConfig(area_order=0)


def test_polar_decomposition_round_trip():
    gen = torch.Generator().manual_seed(7)
    linear = torch.eye(2, dtype=F64) + 0.3 * torch.randn(6, 2, 2, generator=gen, dtype=F64)
    theta, stretch = polar_decompose(linear)
    assert torch.allclose(stretch, stretch.transpose(-1, -2), atol=1e-12)
    assert torch.allclose(rotation_matrices(theta) @ stretch, linear, atol=1e-12)
