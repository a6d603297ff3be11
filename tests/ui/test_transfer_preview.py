"""Live style preview on the transfer page: drag a slider, the result view follows."""

from __future__ import annotations

import json

import pytest

from tests.ui.helpers import ARTIFACTS, save_artifact

pytestmark = [pytest.mark.browser, pytest.mark.slow]

# The aim is under 1 s after the last input. Wall time on a shared 2-core machine is not a
# property of the code (under load a preview took 5.1 s here), so the test asserts what makes
# the preview fast, deterministically: every slider move is answered from the take's kept
# segmentation (no re-segmenting, no job), and it records the measured times in
# tests/artifacts/transfer-preview-ms.json; bench/bench_preview.py measures the speed.
PREVIEW_SECONDS = 20.0

SLIDER_VALUES = (
    "() => ['flow', 'weight', 'time']"
    ".map(k => Number(document.querySelector('#transfer-' + k).value).toFixed(1)).join(',')"
)
SHOWS_SLIDERS = (
    "() => document.querySelector('.transfer-page').dataset.previewTarget === "
    "['flow', 'weight', 'time']"
    ".map(k => Number(document.querySelector('#transfer-' + k).value).toFixed(1)).join(',')"
)


def _failed(page) -> list[str]:
    """The page's failed requests to the take and transfer routes this page uses."""
    return [r for r in page.failed_requests if "/transfers" in r or "/takes" in r]


def _drag(page, selector: str, fraction: float) -> None:
    """Press on the slider's thumb (at its middle: the value is 0) and drag it."""
    box = page.locator(selector).bounding_box()
    y = box["y"] + box["height"] / 2
    page.mouse.move(box["x"] + box["width"] / 2, y)
    page.mouse.down()
    for k in range(1, 6):  # several input events while dragging, as a hand would
        page.mouse.move(box["x"] + box["width"] * (0.5 + (fraction - 0.5) * k / 5), y)
    page.mouse.up()


@pytest.fixture(scope="module")
def long_take(ui_server) -> int:
    """A 20 s take on the demo skeleton (demo phrases one after another), the client's."""
    from app.motion import bvh
    from bench.bench_preview import long_demo_motion

    text = bvh.dumps(long_demo_motion(PREVIEW_SECONDS))
    with ui_server.api("client") as api:
        r = api.post("/takes", files={"file": ("preview-20s.bvh", text.encode(), "text/plain")},
                     data={"name": "preview 20 s"})
    assert r.status_code == 201, r.text
    return int(r.json()["id"])


def test_dragging_a_slider_updates_the_preview_in_place_from_the_kept_segmentation(
    open_as, ui_server, trained_model, long_take
):
    page = open_as("client1", "transfer")
    page.wait_for_selector(f"#transfer-take option[value='{long_take}']", state="attached")
    page.select_option("#transfer-take", str(long_take))
    # choosing the take previews the sliders' values (and segments the take once)
    page.wait_for_function(SHOWS_SLIDERS, timeout=60_000)
    assert page.get_attribute(".transfer-page", "data-preview-target") == "0.0,0.0,0.0"
    assert "Preview (not saved)" in page.inner_text("#transfer-preview-state")
    assert page.get_attribute(".transfer-page", "data-preview-cached") == "false"  # segmented

    measured, parts = [], []
    for selector, fraction in [("#transfer-flow", 0.9), ("#transfer-weight", 0.15),
                               ("#transfer-time", 0.75)]:
        before = page.evaluate(SLIDER_VALUES)
        _drag(page, selector, fraction)
        after = page.evaluate(SLIDER_VALUES)
        assert after != before, (selector, after)
        page.wait_for_function(SHOWS_SLIDERS, timeout=30_000)
        # answered from the segmentation kept at the first preview: only blends and synthesis
        assert page.get_attribute(".transfer-page", "data-preview-cached") == "true", selector
        assert "segmented it" not in page.inner_text("#transfer-preview-state")
        ms = page.evaluate(
            "() => performance.getEntriesByName('transfer-preview', 'measure').at(-1).duration"
        )
        assert abs(float(page.get_attribute(".transfer-page", "data-preview-ms")) - ms) <= 1
        measured.append(ms)
        parts.append(page.evaluate(
            "() => { const d = document.querySelector('.transfer-page').dataset;"
            " return [Number(d.previewServerMs), Number(d.previewFetchMs)]; }"))
        page.wait_for_function(
            "() => Number(document.querySelectorAll('.transfer-page .viewer')[1].dataset.draws) > 0"
        )
    print(f"live preview of a {PREVIEW_SECONDS:g} s take, ms after the last slider input "
          f"(150 ms debounce included): {[round(m) for m in measured]}; "
          f"server ms, ms to the answer: {parts}")
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    (ARTIFACTS / "transfer-preview-ms.json").write_text(json.dumps(
        {"take_seconds": PREVIEW_SECONDS, "after_last_input_ms": [round(m) for m in measured],
         "server_ms_and_answer_ms": parts}))
    for ms, (server_ms, answer_ms) in zip(measured, parts, strict=True):
        assert 0 < server_ms <= answer_ms + 1 and answer_ms <= ms + 1, (ms, server_ms, answer_ms)
    state = page.inner_text("#transfer-preview-state")
    assert "Preview (not saved)" in state and "Queued" not in state
    assert page.get_attribute(".transfer-page", "data-transfer") is None
    assert page.locator("table.snippets tbody tr").count() >= 1
    assert page.locator(".track .segment").count() == page.locator(
        "table.snippets tbody tr").count()
    with ui_server.api("client") as api:  # nothing was stored
        assert not [t for t in api.get("/transfers").json()["items"]
                    if t["take_id"] == long_take]
    assert not page.console_errors, page.console_errors
    assert not _failed(page), page.failed_requests
    save_artifact(page, "transfer-preview-1280x800")


def test_a_burst_of_inputs_shows_only_the_last_target(open_as, ui_server, trained_model,
                                                      long_take):
    page = open_as("client1", "transfer")
    page.wait_for_selector(f"#transfer-take option[value='{long_take}']", state="attached")
    page.select_option("#transfer-take", str(long_take))
    page.wait_for_function(SHOWS_SLIDERS, timeout=60_000)
    page.focus("#transfer-flow")
    for _ in range(4):
        page.keyboard.press("ArrowRight")  # each within the debounce: one request at most
    page.wait_for_function(SHOWS_SLIDERS, timeout=30_000)
    assert page.get_attribute(".transfer-page", "data-preview-target") == "2.0,0.0,0.0"
    page.check("#mode-keys")  # keyframes: no live preview
    assert "one style for the whole take" in page.inner_text("#transfer-preview-state")
    assert not page.console_errors and not _failed(page)
