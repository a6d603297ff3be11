"""The corpus page's library import in a real browser: the form, the job's progress, the
result table; a bad regex shows the server's reason; a second import skips what is stored."""

from __future__ import annotations

import pytest

from tests.factories import tiny_bvh

pytestmark = [pytest.mark.browser]

FORM = "form[aria-label='Import a library']"
# the caption "Takes (N)" of the corpus page's takes table ('' before it is drawn)
TAKES_CAPTION = ("([...document.querySelectorAll('.corpus-page caption')]"
                 ".map(c => c.textContent).find(t => t.startsWith('Takes (')) || '')")


def _submit_and_wait(page, directory: str, regex: str = "") -> None:
    page.fill("#library-dir", directory)
    page.fill("#library-regex", regex)
    page.click(f"{FORM} button[type='submit']")
    page.wait_for_selector(f"{FORM} .job-progress[data-status='succeeded']")
    page.wait_for_selector(".library-result table.library-counts")


def _counts(page) -> list[str]:
    return page.locator(".library-counts tbody td").all_inner_texts()


def test_an_admin_imports_a_directory_from_the_corpus_page(open_as, ui_server):
    lab = ui_server.library_root / "ui-lab"
    (lab / "day1").mkdir(parents=True)
    # takes only (the regex names no action in these paths): the shared server's fragments,
    # which other browser tests match and blend, stay as they are
    (lab / "day1" / "first.bvh").write_text(tiny_bvh(12, seed=11), encoding="utf-8")
    (lab / "second.bvh").write_text(tiny_bvh(14, seed=12), encoding="utf-8")
    (lab / "day1" / "broken.bvh").write_text("HIERARCHY\nROOT Hips\n{\n", encoding="utf-8")
    page = open_as("admin1", "corpus")
    page.wait_for_function(f"() => {TAKES_CAPTION} !== ''")
    takes_before = page.evaluate(f"() => {TAKES_CAPTION}")

    page.fill("#library-dir", "ui-lab")
    page.fill("#library-regex", "([a-z]+)")
    page.click(f"{FORM} button[type='submit']")
    page.wait_for_selector(".corpus-page .error:not([hidden])")
    assert "no named group 'action'" in page.inner_text(".corpus-page .error")

    _submit_and_wait(page, "ui-lab", r"^nothing/(?P<action>[a-z]+)")
    assert _counts(page) == ["3", "2", "0", "0", "1"]
    failures = page.locator(".library-failures tbody tr").all_inner_texts()
    assert len(failures) == 1 and failures[0].startswith("day1/broken.bvh")
    assert "line" in failures[0]
    assert "No action for 2 file(s): day1/first.bvh, second.bvh" in page.inner_text(
        ".library-result")
    groups = page.locator(".library-result table:has(caption:has-text('Skeleton groups')) "
                          "tbody td").all_inner_texts()
    assert groups[1:] == ["2", "4"]  # two takes on the four-joint chain
    page.wait_for_function(  # the takes list reloaded with the imported takes
        f"before => {TAKES_CAPTION} !== before", arg=takes_before)
    with ui_server.api("admin") as api:
        r = api.get("/takes", params={"q": "imported from the library file", "limit": 500})
        names = {t["name"] for t in r.json()["items"]}
    assert {"first", "second"} <= names

    _submit_and_wait(page, "ui-lab", r"^nothing/(?P<action>[a-z]+)")
    assert _counts(page) == ["3", "0", "0", "2", "1"]
    assert page.console_errors == []
