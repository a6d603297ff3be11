"""The 3D viewer draws the figure and plays at the take's frame rate."""

from __future__ import annotations

import io
import re

import numpy as np
import pytest
from PIL import Image

from tests.ui.helpers import save_artifact

pytestmark = [pytest.mark.browser, pytest.mark.slow]

LEFT_BLUE = (59, 125, 216)
RIGHT_ORANGE = (224, 123, 57)


def _canvas_image(page) -> np.ndarray:
    """The first viewer's canvas as an (H, W, 3) int array."""
    png = page.locator(".viewer canvas").first.screenshot()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int32)


def _share_near(img: np.ndarray, colour: tuple[int, int, int], tol: int = 60) -> float:
    """Fraction of pixels within ``tol`` (sum of channel differences) of a lit colour."""
    return float((np.abs(img - np.array(colour)).sum(axis=-1) < tol).mean())


def _draws(page) -> int:
    return int(page.eval_on_selector(".viewer", "el => Number(el.dataset.draws)"))


def _wait_for_draw_after(page, draws: int) -> None:
    """Wait until the first viewer has drawn again since it had drawn ``draws`` times."""
    page.wait_for_function(
        "n => Number(document.querySelector('.viewer').dataset.draws) > n", arg=draws
    )


def _frame(page) -> int:
    return int(page.eval_on_selector(".player", "el => el.dataset.frame"))


def test_viewer_draws_the_figure_and_plays_at_the_take_frame_rate(open_as, ui_server):
    with ui_server.api("admin") as api:
        take = api.get(f"/takes/{ui_server.take_ids[0]}").json()
    fps = take["fps"]
    page = open_as("admin1", "corpus")
    page.wait_for_selector("text=Takes (")
    blank = _canvas_image(page)  # the viewer before any motion: background only
    page.click(f"button[aria-label='Open take {take['name']}']")
    page.wait_for_function("() => Number(document.querySelector('.viewer').dataset.draws) > 3")
    drawn = _canvas_image(page)
    changed = float((np.abs(drawn - blank).max(axis=-1) > 24).mean())
    assert changed > 0.01, f"only {changed:.2%} of the canvas changed after loading a take"
    # both sides of the body are drawn in their colours (lit, so allow a tolerance)
    assert _share_near(drawn, LEFT_BLUE) > 0.0005
    assert _share_near(drawn, RIGHT_ORANGE) > 0.0005
    page.locator(".viewer").first.scroll_into_view_if_needed()
    save_artifact(page, "viewer-corpus-take")

    # The player advances by the time between animation frames, each gap capped at 0.25 s
    # (a stalled tab does not jump ahead). Watch the same animation frames in the page, so
    # the expected advance follows the frames the browser actually ran, however loaded.
    watched = page.evaluate(
        """() => new Promise((done) => {
            const el = document.querySelector('.player');
            const stamps = [], frames = [];
            function step(t) {
                stamps.push(t);
                frames.push(Number(el.dataset.frame));
                if (t - stamps[0] < 1000) requestAnimationFrame(step);
                else done({ stamps, frames });
            }
            requestAnimationFrame(step);
        })"""
    )
    n_frames = int(page.eval_on_selector(".scrub", "el => Number(el.max) + 1"))
    gaps = np.minimum(np.diff(watched["stamps"]) / 1000, 0.25)
    advanced = (watched["frames"][-1] - watched["frames"][0]) % n_frames
    expected = fps * float(gaps.sum())
    # a reading may lag the player's own tick by one animation frame at either end
    slack = 2 * fps * float(gaps.max()) + 1
    assert abs(advanced - expected) <= slack, (advanced, expected, slack)
    assert re.fullmatch(rf"frame \d+ / {n_frames}", page.inner_text(".frame-readout"))

    # pause holds the frame; the scrub timeline seeks
    page.click(".player .play")
    assert page.eval_on_selector(".player", "el => el.dataset.playing") == "false"
    held = _frame(page)
    # ten animation frames later (a playing one would have moved on by several): the same frame
    page.evaluate("""() => new Promise(done => {
        let n = 0;
        const tick = () => (++n >= 10 ? done() : requestAnimationFrame(tick));
        requestAnimationFrame(tick);
    })""")
    assert _frame(page) == held
    page.eval_on_selector(
        ".scrub", "el => { el.value = '42'; el.dispatchEvent(new Event('input')); }"
    )
    assert _frame(page) == 42
    assert page.inner_text(".frame-readout") == f"frame 43 / {n_frames}"
    assert page.eval_on_selector(".viewer", "el => el.dataset.frame") == "42"

    # the camera orbits on drag, zooms on the wheel and double-click returns to the framing
    home = _canvas_image(page)
    canvas = page.locator(".viewer canvas").first
    box = canvas.bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(cx, cy)
    drawn_before = _draws(page)
    page.mouse.down()
    page.mouse.move(cx + 120, cy + 30, steps=5)
    page.mouse.up()
    _wait_for_draw_after(page, drawn_before)
    orbited = _canvas_image(page)
    assert float((np.abs(orbited - home).max(axis=-1) > 24).mean()) > 0.01
    drawn_before = _draws(page)
    page.mouse.wheel(0, -600)
    _wait_for_draw_after(page, drawn_before)
    zoomed = _canvas_image(page)
    assert float((np.abs(zoomed - orbited).max(axis=-1) > 24).mean()) > 0.01
    drawn_before = _draws(page)
    canvas.dblclick()
    _wait_for_draw_after(page, drawn_before)
    assert float((np.abs(_canvas_image(page) - home).max(axis=-1) > 24).mean()) < 0.002

    # without loop, playing stops on the last frame
    page.uncheck(".player input[type='checkbox']")
    page.eval_on_selector(
        ".scrub",
        "(el, n) => { el.value = String(n - 5); el.dispatchEvent(new Event('input')); }",
        n_frames,
    )
    page.select_option(".player select", "2")
    page.click(".player .play")
    page.wait_for_function(
        "() => document.querySelector('.player').dataset.playing === 'false'", timeout=5000
    )
    assert _frame(page) == n_frames - 1
    assert not page.console_errors, page.console_errors
