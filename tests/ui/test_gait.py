"""Corpus page: suggest a walk's gait cycles on its timeline and add them as fragments."""

from __future__ import annotations

import pytest

from app.motion import bvh
from tests.ui.helpers import save_artifact
from tests.walker import walker

pytestmark = [pytest.mark.browser, pytest.mark.slow]

TAKE_NAME = "gait-walker"


def _caption(page, prefix: str) -> str:
    return page.eval_on_selector_all(
        ".corpus-page caption",
        "(cs, p) => (cs.find(c => c.textContent.startsWith(p)) || {}).textContent || ''",
        prefix,
    )


def test_suggest_gait_cycles_and_add_the_selected_ones(open_as, ui_server):
    with ui_server.api("admin") as api:
        r = api.post(
            "/takes",
            files={"file": ("walker.bvh", bvh.dumps(walker(n_strides=6)).encode(), "text/plain")},
            data={"name": TAKE_NAME},
        )
        assert r.status_code == 201, r.text
        take_id = r.json()["id"]
        demo = api.get(f"/takes/{ui_server.take_ids[0]}").json()

    page = open_as("admin1", "corpus")
    page.wait_for_selector("text=Takes (")

    # a demo phrase (wave, bow, ...) has no stride
    page.click(f"button[aria-label='Open take {demo['name']}']")
    page.wait_for_selector(f"h2:has-text('Take #{demo['id']}')")
    page.click("#gait-suggest")
    page.wait_for_selector("#gait-status:has-text('No strides found')")
    assert page.locator(".track .gait-suggestion").count() == 0

    page.click(f"button[aria-label='Open take {TAKE_NAME}']")
    page.wait_for_selector(f"h2:has-text('Take #{take_id}')")
    assert page.inner_text("#gait-status") == ""  # opening a take clears the suggestions
    page.wait_for_selector(".corpus-page p:has-text('No fragments in this take yet')")
    page.click("#gait-suggest")
    page.wait_for_selector("#gait-status:has-text('5 stride(s) found')")
    assert page.locator(".track .gait-suggestion").count() == 5
    save_artifact(page, "corpus-gait-suggestions")
    assert page.locator(".track .gait-suggestion.unpicked").count() == 0
    assert page.input_value("#gait-action") == "walk-stride"
    assert _caption(page, "Suggested") == "Suggested strides (5)"

    page.uncheck("input[aria-label='Select stride 2']")
    assert page.locator(".track .gait-suggestion.unpicked").count() == 1
    page.fill("#gait-action", "stride")
    page.click("#gait-add-selected")
    page.wait_for_selector("#gait-status:has-text('Added 4 fragment(s) named stride')")
    page.wait_for_function(
        "() => [...document.querySelectorAll('.corpus-page caption')]"
        ".some(c => c.textContent === 'Fragments of this take (4)')"
    )
    assert page.locator(".track .gait-suggestion").count() == 0
    with ui_server.api("admin") as api:
        suggested = api.get(f"/takes/{take_id}/suggested-fragments").json()["items"]
        frags = api.get("/fragments", params={"take_id": take_id}).json()["items"]
    expected = [(s["start"], s["end"]) for i, s in enumerate(suggested) if i != 1]
    assert [(f["start"], f["end"]) for f in frags] == expected
    assert {f["action"] for f in frags} == {"stride"}
    assert all(f["estimate"] is not None for f in frags)

    # adding all under the same name again is refused, and says so; nothing changes
    page.click("#gait-suggest")
    page.wait_for_selector("#gait-status:has-text('5 stride(s) found')")
    page.fill("#gait-action", "stride")
    page.click("#gait-add-all")
    page.wait_for_selector(".corpus-page [role=alert]:has-text('already has fragment')")
    assert _caption(page, "Fragments") == "Fragments of this take (4)"

    # steps, under another name, are welcome next to the strides
    page.select_option("#gait-unit", "step")
    page.click("#gait-suggest")
    page.wait_for_selector("#gait-status:has-text('11 step(s) found')")
    page.fill("#gait-action", "step")
    page.click("#gait-add-all")
    page.wait_for_function(
        "() => [...document.querySelectorAll('.corpus-page caption')]"
        ".some(c => c.textContent === 'Fragments of this take (15)')"
    )
    assert page.console_errors == []
    assert [r.split()[0] for r in page.failed_requests] == ["409"]
