"""The expert's labelling page in a real browser against the real service."""

from __future__ import annotations

import pytest

from tests.ui.helpers import (
    current_item,
    expert_labels,
    item_key,
    save_artifact,
    slider_values,
    wait_for_new_item,
)

pytestmark = [pytest.mark.browser, pytest.mark.slow]

PERF_TARGET_MS = 300.0


@pytest.fixture(scope="module", autouse=True)
def no_hidden_repeats(ui_server):
    """Test setup: no hidden test-retest repeats, so every item handed out is fresh."""
    with ui_server.api("admin") as api:
        r = api.put("/project", json={"repeat_share": 0.0})
        assert r.status_code == 200, r.text


def _measures(page, name: str) -> list[float]:
    return page.evaluate(
        "n => performance.getEntriesByName(n, 'measure').map(m => m.duration)", name
    )


def _label_with_mouse(page, fractions: tuple[float, float, float]) -> tuple[float, ...]:
    for factor, fraction in zip(("flow", "weight", "time"), fractions, strict=True):
        slider = page.locator(f"#label-{factor}")
        box = slider.bounding_box()
        slider.click(position={"x": box["width"] * fraction, "y": box["height"] / 2})
    values = slider_values(page)
    shown = tuple(
        float(page.text_content(f"output[for='label-{f}']")) for f in ("flow", "weight", "time")
    )
    assert shown == values
    page.click("#label-submit")
    return values


KEY_SEQUENCES = [
    # (keys, expected values after them, starting from 0 and the factor left selected)
    (["1", "ArrowRight", "ArrowRight", "2", "ArrowLeft", "3", "Shift+ArrowRight",
      "Shift+ArrowRight", "Shift+ArrowRight"], (1.0, -0.5, 0.3)),
    (["q"] + ["ArrowLeft"] * 7 + ["w"] + ["ArrowRight"] * 7, (-3.0, 3.0, 0.0)),
    (["ArrowDown", "ArrowRight", "ArrowUp", "ArrowUp", "Shift+ArrowLeft", "Shift+ArrowLeft"],
     (-0.2, 0.0, 0.5)),
]


def test_expert_labels_with_mouse_and_keyboard_and_progress_survives_reload(
    open_as, ui_server
):
    expert = ui_server.accounts["expert1"]
    page = open_as("expert1", "label")
    item = wait_for_new_item(page, "")
    assert not page.console_errors, page.console_errors
    assert not page.failed_requests, page.failed_requests
    # blind: nothing about the clip's origin on the page
    text = page.inner_text("main")
    assert "α" not in text and "alpha" not in text.lower() and "blend" not in text.lower()
    assert page.locator("#label-estimate").count() == 0  # the project hides estimates
    # nothing the expert cannot act on: no empty reference viewer, no "none chosen" notice
    page.wait_for_function("() => !(document.querySelector('.anchors-slot')?.textContent || '')"
                           ".includes('Loading')")
    assert not page.is_visible(".stage.reference")
    assert "No reference clips" not in page.inner_text("main")
    # pole names with their LMA descriptions on hover, and in the sliders' accessible text
    assert page.get_attribute(".effort-row[data-factor='flow'] .pole.neg", "title") == (
        "Bound (−3): controlled, contained, restrained")
    assert "Sudden (+3): urgent, quick" in page.get_attribute("#label-time", "title")
    assert page.get_attribute("#label-weight", "aria-label") == "Weight: Light (−3) to Strong (+3)"
    save_artifact(page, "label-1280x800")
    start = page.eval_on_selector(".progress-box", "el => Number(el.dataset.labelled)")
    total = page.eval_on_selector(".progress-box", "el => Number(el.dataset.total)")

    expected: dict[str, tuple[float, ...]] = {}
    for fractions in [(0.1, 0.5, 0.9), (0.9, 0.2, 0.35), (0.7, 0.95, 0.05)]:
        values = _label_with_mouse(page, fractions)
        assert values != (0.0, 0.0, 0.0)
        expected[item_key(item)] = values
        item = wait_for_new_item(page, item)

    page.mouse.click(5, 5)  # focus nothing in particular: shortcuts work anywhere
    for keys, values in KEY_SEQUENCES:
        for key in keys:
            page.keyboard.press(key)
        assert slider_values(page) == values
        page.keyboard.press("Enter")
        expected[item_key(item)] = values
        item = wait_for_new_item(page, item)

    stored = expert_labels(ui_server.db_url, expert.id)
    assert stored == {k: pytest.approx(v) for k, v in expected.items()}
    labelled = page.eval_on_selector(".progress-box", "el => Number(el.dataset.labelled)")
    assert labelled == start + 6

    first = _measures(page, "label-open-to-first-frame")
    nexts = _measures(page, "label-submit-to-next-frame")
    page.reload()
    page.wait_for_selector("main[data-page='label']")
    wait_for_new_item(page, "")
    assert current_item(page) == item  # the open assignment is kept over a reload
    assert page.eval_on_selector(".progress-box", "el => Number(el.dataset.labelled)") == labelled
    assert page.inner_text(".progress-box").startswith(f"{labelled} / {total} labelled")
    reload_first = _measures(page, "label-open-to-first-frame")

    assert len(first) == 1 and len(nexts) == 6 and len(reload_first) == 1
    print(
        f"\nlabelling page: open -> first frame {first[0]:.0f} ms (after reload "
        f"{reload_first[0]:.0f} ms); submit -> next clip drawn "
        f"median {sorted(nexts)[3]:.0f} ms, max {max(nexts):.0f} ms "
        f"(target < {PERF_TARGET_MS:.0f} ms; localhost, headless SwiftShader, shared machine)"
    )


def test_undo_deletes_the_label_and_shows_the_clip_again(open_as, ui_server):
    expert = ui_server.accounts["expert2"]
    page = open_as("expert2", "label")
    item = wait_for_new_item(page, "")
    for key in ["1", "ArrowRight", "2", "ArrowRight", "ArrowRight"]:
        page.keyboard.press(key)
    page.keyboard.press("Enter")
    following = wait_for_new_item(page, item)
    assert expert_labels(ui_server.db_url, expert.id)[item_key(item)] == (0.5, 1.0, 0.0)

    page.keyboard.press("u")
    wait_for_new_item(page, following)
    assert current_item(page) == item
    assert slider_values(page) == (0.5, 1.0, 0.0)  # the undone values, ready to adjust
    assert item_key(item) not in expert_labels(ui_server.db_url, expert.id)

    page.keyboard.press("3")
    page.keyboard.press("ArrowLeft")
    page.keyboard.press("Enter")
    assert wait_for_new_item(page, item) == following  # back to the clip handed out before
    assert expert_labels(ui_server.db_url, expert.id)[item_key(item)] == (0.5, 1.0, -0.5)


def test_skip_after_undo_skips_the_clip_on_screen(open_as, ui_server):
    expert = ui_server.accounts["expert2"]
    page = open_as("expert2", "label")
    item = wait_for_new_item(page, "")
    page.keyboard.press("Enter")
    following = wait_for_new_item(page, item)
    page.keyboard.press("u")
    wait_for_new_item(page, following)
    assert current_item(page) == item
    with page.expect_response(lambda r: r.url.endswith("/api/v1/labels/skip")) as skipped:
        page.keyboard.press("s")
    assert skipped.value.status == 204, skipped.value.status
    assert wait_for_new_item(page, item) == following
    assert page.locator(".error:visible").count() == 0
    assert item_key(item) not in expert_labels(ui_server.db_url, expert.id)
    assert not page.console_errors, page.console_errors
    assert not page.failed_requests, page.failed_requests


def _wait_for_save_state(page, text: str, timeout_ms: int = 15_000) -> None:
    page.wait_for_function(
        "t => (document.querySelector('.save-state')?.innerText || '').includes(t)",
        arg=text, timeout=timeout_ms,
    )


def test_a_failed_save_is_shown_kept_and_resent_after_reload(open_as, ui_server):
    expert = ui_server.accounts["expert2"]
    page = open_as("expert2", "label")
    item = wait_for_new_item(page, "")

    def refuse(route):
        if route.request.method == "POST":
            route.fulfill(status=503, content_type="application/json",
                          body='{"code": "unavailable", "detail": "database is down"}')
        else:
            route.continue_()

    page.route("**/api/v1/labels", refuse)
    page.keyboard.press("1")
    page.keyboard.press("ArrowLeft")
    assert slider_values(page) == (-0.5, 0.0, 0.0)
    with page.expect_response(lambda r: r.request.method == "POST"
                              and r.url.endswith("/api/v1/labels")) as refused:
        page.keyboard.press("Enter")
    assert refused.value.status == 503
    # The warning appears as soon as the label is queued, before the server answers; wait
    # for the state that carries the server's answer, not for a moment.
    _wait_for_save_state(page, "database is down")
    state = page.inner_text(".save-state")
    assert "1 label not saved yet" in state and "database is down" in state
    assert current_item(page) == item  # not advanced past an unsaved label
    pending = page.evaluate(
        "k => JSON.parse(localStorage.getItem(k) || '[]')",
        f"motionstyle.{expert.id}.pendingLabels",
    )
    assert [p["body"]["item_id"] for p in pending] == [int(item.split(":")[1])]
    assert item_key(item) not in expert_labels(ui_server.db_url, expert.id)

    page.unroute("**/api/v1/labels")
    page.reload()
    page.wait_for_selector("main[data-page='label']")
    following = wait_for_new_item(page, "")
    assert following != item
    assert expert_labels(ui_server.db_url, expert.id)[item_key(item)] == (-0.5, 0.0, 0.0)
    _wait_for_save_state(page, "All labels saved")


def test_the_machine_estimate_is_offered_only_when_the_project_allows_it(open_as, ui_server):
    with ui_server.api("admin") as api:
        assert api.put("/project", json={"show_estimates": True}).status_code == 200
    try:
        page = open_as("expert2", "label")
        wait_for_new_item(page, "")
        assert not page.is_checked("#label-estimate")  # blind unless asked
        with page.expect_request(lambda r: "/labels/next?with_estimate=true" in r.url):
            page.check("#label-estimate")
    finally:
        with ui_server.api("admin") as api:
            assert api.put("/project", json={"show_estimates": False}).status_code == 200


def test_skip_moves_on_without_a_label(open_as, ui_server):
    expert = ui_server.accounts["expert2"]
    page = open_as("expert2", "label")
    item = wait_for_new_item(page, "")
    before = expert_labels(ui_server.db_url, expert.id)
    page.keyboard.press("s")
    assert wait_for_new_item(page, item, timeout_ms=5_000) != item
    assert expert_labels(ui_server.db_url, expert.id) == before
