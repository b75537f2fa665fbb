"""The web outputs in a real browser: headless Chromium (the system's, through Playwright's Python package).

- The animated SVG really plays: with the document timeline paused at two times, Chromium shows
  the frames the export renderer (resvg) draws for those times, and the two differ; resampled to
  another frame rate (``--fps``), it shows the resampled poses between keyframes.
- The HTML preview: the frame slider shows the frame it is moved to, the Play button plays, and
  the page makes no request beyond its own file.

Skipped, with the reason, without the playwright package or a Chromium executable
(``apt-get install chromium``); never uses Playwright's own browser download.
"""

from __future__ import annotations

import pytest

from browser_utils import (
    SAMPLE_FPS,
    SAMPLE_FRAMES,
    chromium_context,
    file_url,
    ink_iou,
    playwright_driver,
    sample_animation,
    screenshot_rgb,
    skip_reason,
)
from sketchmotion.writers import render_frames, write_outputs

_REASON = skip_reason()
pytestmark = [pytest.mark.browser, pytest.mark.skipif(_REASON is not None, reason=_REASON or "")]

MIN_IOU = 0.9


@pytest.fixture(scope="module")
def anim():
    return sample_animation()


@pytest.fixture(scope="module")
def driver():
    with playwright_driver() as playwright:
        yield playwright


@pytest.fixture(scope="module")
def browser(driver):
    with chromium_context(driver) as context:
        yield context


@pytest.fixture
def page(browser):
    page = browser.new_page()
    requests: list[str] = []
    page.on("request", lambda request: requests.append(request.url))
    page.requests = requests  # type: ignore[attr-defined]
    yield page
    page.close()


def _pause_at(page, seconds: float) -> None:
    page.evaluate(
        "t => { const svg = document.documentElement; svg.pauseAnimations(); svg.setCurrentTime(t); }",
        seconds,
    )


def _only_local(requests: list[str]) -> bool:
    return bool(requests) and all(url.startswith(("file:", "data:", "about:")) for url in requests)


def test_smil_svg_shows_the_exported_frames_when_paused(tmp_path, anim, page):
    (path,) = write_outputs(anim, [tmp_path / "anim.svg"])
    page.goto(file_url(path))
    shots = {}
    for frame_idx in (1, 4):
        # the middle of frame f's display interval [f / fps, (f + 1) / fps)
        _pause_at(page, (frame_idx + 0.5) / SAMPLE_FPS)
        assert page.evaluate("document.documentElement.animationsPaused()")
        shots[frame_idx] = screenshot_rgb(page.locator("svg"))
    width = shots[1].shape[1]
    assert shots[1].shape[:2] == (100, 200)  # the document's own 200 x 100 size
    reference = render_frames(anim, width)
    for frame_idx, shot in shots.items():
        iou = ink_iou(shot, reference[frame_idx])
        assert iou >= MIN_IOU, f"frame {frame_idx}: IoU {iou:.3f}"
        # and it is that frame, not another one
        best = max(range(SAMPLE_FRAMES), key=lambda other: ink_iou(shot, reference[other]))
        assert best == frame_idx
    assert ink_iou(shots[1], shots[4]) < 0.8
    assert _only_local(page.requests)


def test_smil_svg_loops_with_the_cycle_duration(tmp_path, anim, page):
    (path,) = write_outputs(anim, [tmp_path / "anim.svg"])
    page.goto(file_url(path))
    reference = render_frames(anim, 200)
    cycle = SAMPLE_FRAMES / SAMPLE_FPS
    _pause_at(page, 2 * cycle + 2.5 / SAMPLE_FPS)  # third pass, frame 2
    assert ink_iou(screenshot_rgb(page.locator("svg")), reference[2]) >= MIN_IOU


def test_smil_svg_plays_the_resampled_curve(tmp_path, page):
    """``--fps 30`` on a looped 6-frame, 12-fps animation: 15 poses of the periodic cubic through
    the keyframes; paused in the middle of an output frame that is no keyframe, Chromium shows that
    resampled pose (what the GIF shows), not a keyframe."""
    looped = sample_animation(metadata={"loop": True})
    (path,) = write_outputs(looped, [tmp_path / "resampled.svg"], fps=30.0)
    resampled = looped.resampled(30.0)
    assert resampled.num_frames == 15
    page.goto(file_url(path))
    reference = render_frames(resampled, 200)
    for frame_idx in (3, 14):  # 3: between keyframes 1 and 2; 14: the closing piece, keyframe 5 -> 0
        _pause_at(page, (frame_idx + 0.5) / 30.0)
        shot = screenshot_rgb(page.locator("svg"))
        assert ink_iou(shot, reference[frame_idx]) >= MIN_IOU, frame_idx
        best = max(range(resampled.num_frames), key=lambda other: ink_iou(shot, reference[other]))
        assert best == frame_idx
    assert _only_local(page.requests)


def test_html_preview_slider_moves_the_frame(tmp_path, anim, page):
    (path,) = write_outputs(anim, [tmp_path / "preview.html"], size=300)
    page.goto(file_url(path))
    stage = page.locator("#sm-animation")
    # reduced motion (set by chromium_context) starts the player paused on frame 0
    assert page.evaluate("window.sketchmotion.frame()") == 0
    assert page.locator("#sm-play").text_content() == "Play"
    reference = render_frames(anim, 300)
    shots = {}
    for frame_idx in (3, 5):
        page.evaluate(
            "v => { const s = document.getElementById('sm-frame'); s.value = String(v);"
            " s.dispatchEvent(new Event('input', { bubbles: true })); }",
            frame_idx,
        )
        assert page.evaluate("window.sketchmotion.frame()") == frame_idx
        assert page.locator("#sm-frame-label").text_content().startswith(f"frame {frame_idx + 1} / {SAMPLE_FRAMES}")
        shots[frame_idx] = screenshot_rgb(stage)
        assert shots[frame_idx].shape[:2] == (150, 300)
        iou = ink_iou(shots[frame_idx], reference[frame_idx])
        assert iou >= MIN_IOU, f"frame {frame_idx}: IoU {iou:.3f}"
    assert ink_iou(shots[3], shots[5]) < 0.8
    # the input sketch beside it is the rest pose, static
    assert page.locator("#sm-input animate").count() == 0
    assert page.locator("#sm-animation animate").count() == 0  # the player took over from SMIL
    assert _only_local(page.requests), page.requests


def test_html_preview_plays_and_pauses(tmp_path, anim, page):
    (path,) = write_outputs(anim, [tmp_path / "preview.html"], size=200)
    page.goto(file_url(path))
    page.fill("#sm-fps", "60")
    page.click("#sm-play")
    assert page.locator("#sm-play").text_content() == "Pause"
    page.wait_for_function("() => window.sketchmotion.frame() !== 0", timeout=5000)
    assert page.evaluate("window.sketchmotion.fps()") == 60
    page.click("#sm-play")
    assert page.locator("#sm-play").text_content() == "Play"
    held = page.evaluate("window.sketchmotion.frame()")
    page.wait_for_timeout(150)  # ~9 frames at 60 fps had it kept playing
    assert page.evaluate("window.sketchmotion.frame()") == held
    assert _only_local(page.requests)


def test_html_preview_requests_nothing_even_without_its_csp(tmp_path, anim, driver):
    """The page's own policy would block any fetch; with it bypassed, still nothing is requested
    beyond the file itself, while an external reference added to the page is seen."""
    (path,) = write_outputs(anim, [tmp_path / "preview.html"], size=200, svg_interpolation="linear")
    with chromium_context(driver, bypass_csp=True) as context:
        page = context.new_page()
        requests: list[str] = []
        page.on("request", lambda request: requests.append(request.url))
        page.goto(file_url(path))
        page.evaluate("v => window.sketchmotion.show(v)", 2)
        page.wait_for_timeout(100)
        assert requests == [file_url(path)], requests
        page.evaluate("() => { const img = new Image(); img.src = 'http://127.0.0.1:9/probe.png'; document.body.append(img); }")
        page.wait_for_timeout(200)
        assert any(url.startswith("http://127.0.0.1:9/") for url in requests), requests
