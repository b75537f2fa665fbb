"""Motion networks: interface, units, determinism, parameter groups and LiveSketch's two defects."""

from __future__ import annotations

import copy

import pytest
import torch

from sketchmotion.errors import ConfigError
from sketchmotion.geometry.affine import apply_affine
from sketchmotion.motion import (
    LiveSketchMotion,
    MotionConfig,
    MotionField,
    MotionOutput,
    PathOptimizers,
    TensorwiseAdam,
    build_motion_model,
)
from sketchmotion.svg.sketch import Sketch

KINDS = ("livesketch", "field")
FRAMES = 4


def _sketch(num_strokes: int = 3, seed: int = 0, canvas_size: int = 256) -> Sketch:
    gen = torch.Generator().manual_seed(seed)
    strokes = [(torch.rand(4, 2, generator=gen) * 0.8 + 0.1) * canvas_size for _ in range(num_strokes)]
    return Sketch.from_strokes([s.tolist() for s in strokes], canvas_size=canvas_size)


def _random_loss(out: MotionOutput, seed: int = 1) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    return (out.points * torch.randn(out.points.shape, generator=gen)).sum()


@pytest.mark.parametrize("kind", KINDS)
def test_output_shapes_and_consistency(kind, two_stroke_sketch):
    model = build_motion_model(kind, two_stroke_sketch, FRAMES)
    out = model()
    P = two_stroke_sketch.num_points
    for name in ("points", "local_offsets", "global_points"):
        assert getattr(out, name).shape == (FRAMES, P, 2)
    assert out.affine.shape == (FRAMES, 2, 3)
    assert torch.allclose(out.points, out.global_points + out.local_offsets)
    centre = two_stroke_sketch.points.mean(0)
    assert torch.allclose(out.global_points, apply_affine(two_stroke_sketch.points, out.affine, centre), atol=1e-4)
    assert out.points.dtype == torch.float32


@pytest.mark.parametrize("kind", KINDS)
def test_first_output_is_near_the_rest_pose(kind, two_stroke_sketch):
    out = build_motion_model(kind, two_stroke_sketch, FRAMES)()
    displacement = (out.points - two_stroke_sketch.points).norm(dim=-1)
    assert displacement.max() < 0.5
    assert displacement.max() > 0  # but not frozen: the last layers are small, not zero


def test_livesketch_reference_initialisation_is_far_from_rest(two_stroke_sketch):
    # gain 1 = PyTorch defaults as in LiveSketch: visibly off the rest pose, which is why we scale it
    out = build_motion_model("livesketch", two_stroke_sketch, FRAMES, MotionConfig(output_init_gain=1.0))()
    assert (out.points - two_stroke_sketch.points).norm(dim=-1).max() > 1.0


def test_zero_gain_starts_exactly_at_rest(two_stroke_sketch):
    for kind in KINDS:
        out = build_motion_model(kind, two_stroke_sketch, FRAMES, MotionConfig(output_init_gain=0.0))()
        assert torch.allclose(out.points, two_stroke_sketch.points.expand(FRAMES, -1, -1), atol=1e-5)


@pytest.mark.parametrize("kind", KINDS)
def test_deterministic_given_seed_and_leaves_global_rng_alone(kind, two_stroke_sketch):
    torch.manual_seed(123)
    expected_draw = torch.rand(3)
    torch.manual_seed(123)
    a = build_motion_model(kind, two_stroke_sketch, FRAMES, MotionConfig(seed=7))
    assert torch.equal(torch.rand(3), expected_draw)  # construction did not consume the caller's RNG
    b = build_motion_model(kind, two_stroke_sketch, FRAMES, MotionConfig(seed=7))
    c = build_motion_model(kind, two_stroke_sketch, FRAMES, MotionConfig(seed=8))
    assert all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values()))
    assert torch.equal(a().points, b().points)
    assert not torch.equal(a().points, c().points)


@pytest.mark.parametrize("kind", KINDS)
def test_parameter_groups_are_disjoint_and_complete(kind, two_stroke_sketch):
    model = build_motion_model(kind, two_stroke_sketch, FRAMES)
    local = {id(p) for p in model.local_parameters()}
    global_ = {id(p) for p in model.global_parameters()}
    assert local and global_ and not (local & global_)
    assert local | global_ == {id(p) for p in model.parameters()}
    assert model.num_parameters == sum(p.numel() for p in model.parameters())
    groups = model.parameter_groups(0.005, 1e-4)
    assert [g["name"] for g in groups] == ["local", "global"] and [g["lr"] for g in groups] == [0.005, 1e-4]
    # the shared backbone belongs to the local group
    backbone = model.project_points if kind == "livesketch" else model.point_encoder
    assert {id(p) for p in backbone.parameters()} <= local


@pytest.mark.parametrize("kind", KINDS)
def test_every_parameter_receives_gradient(kind, two_stroke_sketch):
    model = build_motion_model(kind, two_stroke_sketch, FRAMES)
    _random_loss(model()).backward()
    for name, param in model.named_parameters():
        assert param.grad is not None and param.grad.abs().sum() > 0, name


def test_livesketch_parameter_count_grows_with_frames_times_points():
    sketch = _sketch(2)  # P = 8
    model = LiveSketchMotion(sketch, 3)
    assert model.num_parameters == LiveSketchMotion.count_parameters(8, 3)
    # the flat layers dominate: 2 N H² with N = F P
    big = LiveSketchMotion.count_parameters(64, 24)
    assert 50e6 < big < 52e6  # "51 M parameters for a 16-stroke sketch" (64 points, 24 frames)
    assert LiveSketchMotion.count_parameters(500, 24) > 7 * big
    ratio = (LiveSketchMotion.count_parameters(128, 24) - big) / (big - LiveSketchMotion.count_parameters(0, 24))
    assert ratio == pytest.approx(1.0, rel=0.02)


def test_field_parameter_count_does_not_depend_on_points_or_frames():
    counts = {build_motion_model("field", _sketch(k), frames).num_parameters for k in (1, 5) for frames in (2, 24)}
    assert counts == {MotionField.count_parameters()}
    assert MotionField.count_parameters() < 300_000


def test_max_parameters_guard(two_stroke_sketch):
    with pytest.raises(ConfigError, match="field"):
        build_motion_model("livesketch", two_stroke_sketch, 24, MotionConfig(max_parameters=1_000_000))
    assert build_motion_model("field", two_stroke_sketch, 24, MotionConfig(max_parameters=1_000_000))


def test_bad_arguments_raise(two_stroke_sketch):
    with pytest.raises(ConfigError):
        build_motion_model("mlp", two_stroke_sketch, FRAMES)
    with pytest.raises(ConfigError):
        build_motion_model("field", two_stroke_sketch, 0)
    with pytest.raises(ConfigError):
        MotionConfig(hidden=7)
    with pytest.raises(ConfigError):
        MotionConfig(input_normalisation="unit")


# ---------------------------------------------------------------- the scale head is alive
def _set_global(model, scale_raw: float | None, shear_raw: float | None):
    """Make the global heads output constants: rotation 0, and the given raw scale / shear values."""
    with torch.no_grad():
        if isinstance(model, LiveSketchMotion):
            for head, value in ((model.scale_head[-1], scale_raw), (model.shear_head[-1], shear_raw), (model.rotation_head[-1], 0.0)):
                head.weight.zero_()
                head.bias.fill_(0.0 if value is None else value)
        else:
            last = model.global_tail[-1]
            last.weight.zero_()
            last.bias.zero_()
            last.bias[3:5] = 0.0 if shear_raw is None else shear_raw
            last.bias[5:7] = 0.0 if scale_raw is None else scale_raw


@pytest.mark.parametrize("kind", KINDS)
def test_scale_comes_from_the_scale_head(kind, two_stroke_sketch):
    cfg = MotionConfig()
    model = build_motion_model(kind, two_stroke_sketch, FRAMES, cfg)
    # scale head silent, shear head active: the diagonal stays exactly 1 (the reference would give 1 + 0.05·shear)
    _set_global(model, scale_raw=None, shear_raw=1.0)
    linear = model().affine[..., :2]
    assert torch.allclose(torch.diagonal(linear, dim1=-2, dim2=-1), torch.ones(FRAMES, 2), atol=1e-6)
    assert torch.allclose(linear[:, 0, 1], torch.full((FRAMES,), cfg.shear_weight), atol=1e-6)
    # scale head active, shear head silent: the diagonal is 1 + scale_weight·raw, no off-diagonal terms
    _set_global(model, scale_raw=2.0, shear_raw=None)
    linear = model().affine[..., :2]
    assert torch.allclose(torch.diagonal(linear, dim1=-2, dim2=-1), torch.full((FRAMES, 2), 1 + 2.0 * cfg.scale_weight), atol=1e-6)
    assert torch.allclose(linear[:, 0, 1], torch.zeros(FRAMES), atol=1e-6)


def test_livesketch_scale_head_receives_gradient(two_stroke_sketch):
    model = build_motion_model("livesketch", two_stroke_sketch, FRAMES)
    out = model()
    # a loss that only cares about the size of the drawing: pure scale signal
    spread = (out.global_points - two_stroke_sketch.points.mean(0)).pow(2).sum()
    spread.backward()
    for param in model.scale_head.parameters():
        assert param.grad is not None and param.grad.abs().sum() > 0


# ---------------------------------------------------------------- both paths are zeroed every pass
def test_path_optimizers_zero_both_paths_every_pass(two_stroke_sketch):
    """LiveSketch's loop: per step a local pass (steps local) then a global pass (steps global).

    Its global gradients are never zeroed, so each global step uses the sum of both passes'
    gradients and of all previous steps. With PathOptimizers the global step sees exactly the
    global pass's gradient.
    """
    model = build_motion_model("livesketch", two_stroke_sketch, FRAMES, MotionConfig(output_init_gain=1.0))
    opt = PathOptimizers(model, lr_local=1e-3, lr_global=1e-3)
    global_params = model.global_parameters()
    for _step in range(3):
        opt.zero_grad()
        _random_loss(model(), seed=1).backward()  # local pass
        opt.step(global_=False)

        expected = torch.autograd.grad(_random_loss(model(), seed=2), global_params)  # leaves .grad alone
        stale = [p.grad.clone() for p in global_params]  # what LiveSketch would add on top
        opt.zero_grad()
        assert all(p.grad is None for p in model.parameters())
        _random_loss(model(), seed=2).backward()  # global pass
        for param, want, extra in zip(global_params, expected, stale):
            assert torch.allclose(param.grad, want, rtol=1e-5, atol=1e-7)
            # the check has teeth: accumulating (the reference's behaviour) would differ
            if extra.abs().sum() > 1e-6 * want.abs().sum():
                assert not torch.allclose(param.grad + extra, want, rtol=1e-5, atol=1e-7)
        opt.step(local=False)
    state = opt.state_dict()
    assert set(state) == {"local", "global"} and state["global"]["state"]


def test_one_optimizer_over_parameter_groups_zeroes_everything(two_stroke_sketch):
    model = build_motion_model("field", two_stroke_sketch, FRAMES)
    opt = torch.optim.Adam(model.parameter_groups(1e-3, 1e-4))
    _random_loss(model()).backward()
    opt.step()
    opt.zero_grad()
    assert all(p.grad is None for p in model.parameters())
    assert {g["name"]: len(g["params"]) for g in opt.param_groups} == {
        "local": len(model.local_parameters()),
        "global": len(model.global_parameters()),
    }



def test_tensorwise_adam_equals_adam_when_gradients_are_of_one_size():
    torch.manual_seed(0)
    signs = torch.randint(0, 2, (3, 5)).float() * 2 - 1
    a, b = torch.zeros(3, 5, requires_grad=True), torch.zeros(3, 5, requires_grad=True)
    adam = torch.optim.Adam([a], lr=0.1, betas=(0.9, 0.9), eps=1e-6)
    mine = TensorwiseAdam([b], lr=0.1, betas=(0.9, 0.9), eps=1e-6)
    for step in range(4):
        scale = 1.0 + step  # the size changes over steps, but is equal across elements
        for param, opt in ((a, adam), (b, mine)):
            opt.zero_grad()
            param.grad = signs * scale
            opt.step()
    assert torch.allclose(a, b, atol=1e-6)


def test_tensorwise_adam_keeps_relative_gradient_sizes():
    """Adam moves a weak and a strong coordinate equally; the tensor-wise one moves them 1 : 100."""
    for kind, ratio in ((torch.optim.Adam, 1.0), (TensorwiseAdam, 0.01)):
        x = torch.zeros(2, requires_grad=True)
        opt = kind([x], lr=0.1)
        for _ in range(3):
            opt.zero_grad()
            (x * torch.tensor([1.0, 0.01])).sum().backward()
            opt.step()
        assert float(x[1].detach() / x[0].detach()) == pytest.approx(ratio, rel=1e-3)


def test_tensorwise_adam_follows_its_formula_per_tensor():
    """The vectorised step is the docstring's rule, tensor by tensor: tensors of several sizes and a
    0-d one, a tensor without a gradient at one step (its step count falls behind), two groups."""
    torch.manual_seed(1)
    shapes = [(4, 3), (7,), (), (2, 2, 5)]
    params = [torch.randn(shape, requires_grad=True) for shape in shapes]
    opt = TensorwiseAdam([{"params": params[:3]}, {"params": params[3:], "lr": 0.3}], lr=0.05, betas=(0.8, 0.95), eps=1e-4)
    reference = [p.detach().clone() for p in params]
    moments = [(torch.zeros_like(p), 0.0, 0) for p in reference]
    for step in range(5):
        grads = [torch.randn(shape) * (1 + index) for index, shape in enumerate(shapes)]
        if step == 2:
            grads[1] = None
        for param, grad in zip(params, grads):
            param.grad = grad
        opt.step()
        for index, grad in enumerate(grads):
            if grad is None:
                continue
            m, v, t = moments[index]
            lr = 0.3 if index == 3 else 0.05
            t += 1
            m = 0.8 * m + 0.2 * grad
            v = 0.95 * v + 0.05 * float(grad.pow(2).mean())
            reference[index] = reference[index] - lr / (1 - 0.8**t) * m / ((v / (1 - 0.95**t)) ** 0.5 + 1e-4)
            moments[index] = (m, v, t)
    for param, expected in zip(params, reference):
        assert torch.allclose(param.detach(), expected, rtol=1e-5, atol=1e-6)
    assert [opt.state[p]["step"] for p in params] == [5, 4, 5, 5]


def test_path_optimizers_tensorwise_resume_is_exact(two_stroke_sketch):
    model = build_motion_model("livesketch", two_stroke_sketch, FRAMES)
    opt = PathOptimizers(model, lr_local=1e-2, lr_global=1e-2, tensorwise=True)
    assert all(isinstance(o, TensorwiseAdam) for o in opt.optimizers)
    assert isinstance(PathOptimizers(model).local, torch.optim.Adam)

    def train(model, opt, steps):
        for step in range(steps):
            opt.zero_grad()
            _random_loss(model(), seed=step).backward()
            opt.step()

    train(model, opt, 2)
    saved_model = {k: v.clone() for k, v in model.state_dict().items()}
    saved_opt = copy.deepcopy(opt.state_dict())
    train(model, opt, 1)
    straight = model().points.detach()
    model.load_state_dict(saved_model)
    resumed = PathOptimizers(model, lr_local=1e-2, lr_global=1e-2, tensorwise=True)
    resumed.load_state_dict(saved_opt)
    train(model, resumed, 1)
    assert torch.equal(model().points.detach(), straight)
    with pytest.raises(ValueError):
        TensorwiseAdam([torch.zeros(1, requires_grad=True)], betas=(0.9, 1.0))


# ---------------------------------------------------------------- units, dtype, state
@pytest.mark.parametrize("kind", KINDS)
def test_canvas_size_does_not_change_the_motion(kind):
    small = _sketch(3, canvas_size=256)
    large = small.rescaled(512)
    a = build_motion_model(kind, small, FRAMES, MotionConfig(output_init_gain=1.0))()
    b = build_motion_model(kind, large, FRAMES, MotionConfig(output_init_gain=1.0))()
    assert torch.allclose(b.points, 2 * a.points, rtol=1e-4, atol=1e-3)
    assert torch.allclose(b.affine[..., 2], 2 * a.affine[..., 2], rtol=1e-4, atol=1e-4)
    assert torch.allclose(b.affine[..., :2], a.affine[..., :2], atol=1e-5)


@pytest.mark.parametrize("kind", KINDS)
def test_to_float64(kind, two_stroke_sketch):
    model = build_motion_model(kind, two_stroke_sketch, FRAMES)
    reference = model().points.detach()
    model = model.to(torch.device("cpu"), torch.float64)
    out = model()
    assert out.points.dtype == torch.float64 and out.affine.dtype == torch.float64
    assert torch.allclose(out.points.float(), reference, atol=1e-4)


@pytest.mark.parametrize("kind", KINDS)
def test_state_dict_round_trip(kind, two_stroke_sketch):
    a = build_motion_model(kind, two_stroke_sketch, FRAMES, MotionConfig(seed=1))
    b = build_motion_model(kind, two_stroke_sketch, FRAMES, MotionConfig(seed=2))
    b.load_state_dict(a.state_dict())
    assert torch.equal(a().points, b().points)


def test_livesketch_positional_dropout_only_in_training(two_stroke_sketch):
    model = build_motion_model("livesketch", two_stroke_sketch, FRAMES, MotionConfig(positional_dropout=0.1, output_init_gain=1.0))
    assert not torch.equal(model().points, model().points)
    model.eval()
    assert torch.equal(model().points, model().points)


def test_livesketch_canvas_input_normalisation_changes_only_inputs(two_stroke_sketch):
    a = build_motion_model("livesketch", two_stroke_sketch, FRAMES)
    b = build_motion_model("livesketch", two_stroke_sketch, FRAMES, MotionConfig(input_normalisation="canvas"))
    assert torch.allclose(b.centred_input() * 256, a.centred_input())
    assert not torch.allclose(a().points, b().points)


@pytest.mark.slow
def test_livesketch_at_realistic_size():
    """16 one-segment strokes (64 points) at 24 frames: ~51 M parameters, as the issue states."""
    sketch = _sketch(16)
    model = build_motion_model("livesketch", sketch, 24)
    assert model.num_parameters == LiveSketchMotion.count_parameters(64, 24)
    assert 50e6 < model.num_parameters < 52e6
    out = model()
    assert out.points.shape == (24, 64, 2)
    assert (out.points - sketch.points).norm(dim=-1).max() < 0.5
    out.points.sum().backward()
    assert all(p.grad is not None for p in model.parameters())


@pytest.mark.parametrize("kind", ["livesketch", "field"])
def test_a_nonaffine_local_path_adds_no_affine_motion(kind):
    """--local-space nonaffine: every frame's local offsets have no least-squares affine part over
    the rest points (the global path makes all of that); free (LiveSketch) offsets do have one."""
    sketch = _sketch(num_strokes=4)
    for space, affine_free in (("free", False), ("nonaffine", True)):
        model = build_motion_model(kind, sketch, 4, MotionConfig(local_space=space, output_init_gain=1.0))
        loss = _random_loss(model())
        loss.backward()  # every parameter still receives gradient
        assert all(p.grad is not None for p in model.parameters())
        local = model().local_offsets.detach().double()  # (F, P, 2)
        design = torch.cat([torch.ones(sketch.num_points, 1, dtype=torch.float64), sketch.points.double()], dim=1)
        coefficients = torch.linalg.lstsq(design.expand(4, -1, -1), local).solution  # (F, 3, 2)
        size = local.abs().max()
        assert bool(coefficients.abs().max() < 1e-6 * size) == affine_free, (space, coefficients.abs().max(), size)
    with pytest.raises(ConfigError, match="local_space"):
        MotionConfig(local_space="rigid")


def test_a_nonaffine_local_path_removes_each_objects_affine_part():
    from pathlib import Path

    from sketchmotion.svg.objects import assign_objects
    from sketchmotion.svg.reader import load_sketch

    scene = assign_objects(load_sketch(Path(__file__).resolve().parents[1] / "examples" / "kite_and_ball.svg"), "auto")
    assert scene.num_objects >= 2
    model = build_motion_model("field", scene, 4, MotionConfig(local_space="nonaffine", output_init_gain=1.0))
    local = model().local_offsets.detach().double()
    for obj in range(scene.num_objects):
        index = torch.nonzero(scene.point_object == obj).flatten()
        design = torch.cat([torch.ones(len(index), 1, dtype=torch.float64), scene.points[index].double()], dim=1)
        part = local[:, index]
        coefficients = torch.linalg.lstsq(design.expand(4, -1, -1), part).solution
        assert coefficients.abs().max() < 1e-6 * part.abs().max() and part.abs().max() > 0
