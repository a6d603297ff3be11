"""The labelling page's keyboard shortcuts are on screen without scrolling."""

from __future__ import annotations

import pytest

from tests.ui.helpers import save_artifact, wait_for_new_item

pytestmark = [pytest.mark.browser, pytest.mark.slow]

N_SHORTCUTS = 8  # label-keys.js SHORTCUTS

# the shortcut entries that are outside the viewport or covered by another element
HIDDEN_ENTRIES = """() => [...document.querySelectorAll('.label-page .shortcuts dl > div')]
    .filter(el => {
        const r = el.getBoundingClientRect();
        const hit = document.elementFromPoint(r.left + r.width / 2, r.top + r.height / 2);
        return !(hit && el.contains(hit));
    })
    .map(el => el.textContent)"""


@pytest.fixture(scope="module")
def keys_expert(ui_server) -> str:
    """An expert of its own: this module's label and undo leave the other experts' queues be."""
    from tests.ui.conftest import Account

    name = "keys-expert"
    if name not in ui_server.accounts:
        with ui_server.api("admin") as api:
            r = api.post("/users", json={"name": name, "role": "expert"})
        assert r.status_code == 201, r.text
        body = r.json()
        ui_server.accounts[name] = Account(body["user"]["id"], name, "expert", body["token"])
    return name


def _inside(box: dict | None, width: int, height: int) -> bool:
    return (box is not None and box["width"] > 0 and box["height"] > 0
            and box["x"] >= 0 and box["y"] >= 0
            and box["x"] + box["width"] <= width + 0.5 and box["y"] + box["height"] <= height + 0.5)


@pytest.mark.parametrize("viewport", [(1280, 800), (1920, 1080)])
def test_the_shortcut_list_is_inside_the_viewport_without_scrolling(
    open_as, keys_expert, viewport
):
    width, height = viewport
    page = open_as(keys_expert, "label", viewport=viewport)
    wait_for_new_item(page, "")
    page.wait_for_selector(".label-page .progress-box[data-total]")  # the panel is complete
    assert page.evaluate("() => [window.scrollX, window.scrollY]") == [0, 0]
    shortcuts = page.locator(".label-page .shortcuts")
    assert _inside(shortcuts.bounding_box(), width, height), (shortcuts.bounding_box(), viewport)
    entries = page.locator(".label-page .shortcuts dl > div")
    assert entries.count() == N_SHORTCUTS
    for k in range(N_SHORTCUTS):
        box = entries.nth(k).bounding_box()
        assert _inside(box, width, height), (k, box, viewport)
    assert not page.evaluate(HIDDEN_ENTRIES)
    # still on screen once the panel grows (a notice after undo)
    first = page.eval_on_selector(".label-page", "el => el.dataset.item")
    page.keyboard.press("Enter")
    wait_for_new_item(page, first)
    page.keyboard.press("u")
    page.wait_for_function(
        "() => document.querySelector('.label-page .notice').textContent.includes('undone')")
    assert _inside(shortcuts.bounding_box(), width, height), (shortcuts.bounding_box(), viewport)
    assert not page.evaluate(HIDDEN_ENTRIES)
    # the clip keeps most of the height: nothing was squeezed out of the figure to make room
    stage = page.locator(".label-page .stage.single").bounding_box()
    assert stage["height"] >= 0.7 * height, (stage, viewport)
    save_artifact(page, f"label-shortcuts-{width}x{height}")
    assert not page.console_errors, page.console_errors
