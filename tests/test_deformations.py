"""The vocabulary's motions as pure deformations (sketchmotion.geometry.deformations): each clip starts
at the still drawing and has the shape issue 27 defines over the frame-0 box."""

import math

import pytest
import torch

from sketchmotion.geometry.deformations import DEFORMATIONS, bounce, deform, flap, frame_box, sway, wave

F = 9  # odd, so that s = 0.5 is a frame


def _drawing(batch: int = 2) -> torch.Tensor:
    generator = torch.Generator().manual_seed(0)
    points = 60 + 140 * torch.rand(batch, 40, 2, generator=generator)
    points[:, 0] = torch.tensor([60.0, 60.0])  # box corners: x 60-200, y 60-200
    points[:, 1] = torch.tensor([200.0, 200.0])
    return points


@pytest.mark.parametrize("kind", sorted(DEFORMATIONS))
def test_every_clip_starts_at_the_still_drawing_and_keeps_its_shape(kind):
    points = _drawing()
    amount = torch.tensor([1.2, 0.4]) if kind in ("rotate", "scale", "flap") else torch.tensor([40.0, 20.0])
    clip = deform(kind, points, amount, F)
    assert clip.shape == (2, F, 40, 2)
    assert torch.equal(clip[:, 0], points) or torch.allclose(clip[:, 0], points, atol=1e-5)
    assert (clip[:, 1:] - points[:, None]).abs().amax() > 1.0  # it moves


def test_sway_keeps_the_bottom_and_swings_the_top_right_then_left():
    points = _drawing()
    clip = sway(points, torch.tensor([50.0, 50.0]), F)
    u, v, _ = frame_box(points)
    dx = clip[..., 0] - points[:, None, :, 0]
    assert torch.allclose(dx, 50.0 * torch.sin(2 * math.pi * torch.linspace(0, 1, F))[None, :, None] * v[:, None] ** 2, atol=1e-4)
    assert (clip[..., 1] == points[:, None, :, 1]).all()
    bottom = v < 0.01
    assert dx[0][:, bottom[0]].abs().max() < 0.01 and dx[0, F // 4].max() > 45 and dx[0, 3 * F // 4].min() < -45


def test_wave_travels_right_with_one_wavelength_across_and_rests_at_both_ends():
    points = _drawing(1)
    clip = wave(points, torch.tensor([25.0]), F)
    dy = clip[0, :, :, 1] - points[0, :, 1]
    assert dy[0].abs().max() < 1e-4 and dy[-1].abs().max() < 1e-3
    u = frame_box(points)[0][0]
    # the crest (most negative dy: up on screen) moves right over the clip's middle frames
    crest = [float(u[dy[f].argmin()]) for f in (2, 3, 4)]
    assert crest[0] < crest[1] < crest[2]


def test_flap_turns_both_halves_up_then_down_mirror_symmetrically():
    points = torch.tensor([[[60.0, 100.0], [100.0, 100.0], [130.0, 100.0], [160.0, 100.0], [200.0, 100.0]]])
    clip = flap(points, torch.tensor([math.radians(30)]), F)
    up, down = clip[0, F // 4], clip[0, 3 * F // 4]
    assert up[0, 1] < 100 - 30 and up[-1, 1] < 100 - 30 and up[0, 1] == pytest.approx(float(up[-1, 1]))  # both tips up
    assert down[0, 1] > 100 + 30 and down[-1, 1] > 100 + 30
    assert up[2].tolist() == pytest.approx([130.0, 100.0])  # the mid-line stays
    # each half turned rigidly: the tip's distance to the mid-line point is kept
    assert float((up[0] - torch.tensor([130.0, 100.0])).norm()) == pytest.approx(70.0, rel=1e-5)


def test_bounce_hops_twice_lands_squashed_and_starts_still():
    points = _drawing(1)
    clip = bounce(points, torch.tensor([50.0]), F)
    bottom = clip[0, :, :, 1].max(dim=1).values  # y down: the lowest point
    lift = float(points[0, :, 1].max()) - bottom
    assert lift[0] == 0 and lift[F // 4] == pytest.approx(50.0, abs=1e-3) and lift[3 * F // 4] == pytest.approx(50.0, abs=1e-3)
    assert lift[F // 2].abs() < 1e-3  # landed in the middle
    height = clip[0, :, :, 1].max(dim=1).values - clip[0, :, :, 1].min(dim=1).values
    assert height[F // 2] < 0.95 * height[0] and height[-1] < 0.95 * height[0]  # squashed at the landings
    assert height[0] == pytest.approx(140.0)
