"""The admin pages (corpus, compare, models, jobs) and screenshots of every page."""

from __future__ import annotations

import shutil

import pytest

from tests.conftest import REPO_ROOT
from tests.ui.helpers import save_artifact

pytestmark = [pytest.mark.browser, pytest.mark.slow]

VIEWPORTS = [(1280, 800), (1920, 1080)]
DOCS_IMG = REPO_ROOT / "docs" / "img" / "labelling.png"


def _all_drawn(page, scope: str, *, with_motion: bool = True) -> None:
    """Wait until every viewer under ``scope`` has drawn (a motion, unless told otherwise)."""
    check = "Number(v.dataset.frame) >= 0" if with_motion else "Number(v.dataset.draws) > 0"
    page.wait_for_function(
        "s => { const vs = [...document.querySelectorAll(s + ' .viewer')];"
        f" return vs.length > 0 && vs.every(v => {check}); }}",
        arg=scope,
    )


def test_corpus_upload_fragment_by_dragging_matching_and_blends(open_as, ui_server):
    from app.demo.corpus import demo_corpus

    extra = demo_corpus(n_performers=4)[3]
    page = open_as("admin1", "corpus")
    page.wait_for_selector("text=Takes (")
    n_takes = page.locator(".corpus-page table caption:has-text('Takes')").inner_text()
    page.set_input_files("#take-file", files=[{
        "name": "extra-take.bvh", "mimeType": "text/plain", "buffer": extra.bvh_text.encode(),
    }])
    page.click("form[aria-label='Upload takes'] button[type='submit']")
    page.wait_for_function(
        "old => { const c = [...document.querySelectorAll('.corpus-page caption')]"
        ".find(c => c.textContent.startsWith('Takes')); return c && c.textContent !== old; }",
        arg=n_takes,
    )
    page.click("button[aria-label='Open take extra-take']")
    page.wait_for_selector("h2:has-text('Take #')")
    _all_drawn(page, ".corpus-page")

    track = page.locator(".corpus-page .track")
    track.scroll_into_view_if_needed()
    box = track.bounding_box()
    y = box["y"] + box["height"] / 2
    page.mouse.move(box["x"] + box["width"] * 0.2, y)
    page.mouse.down()
    page.mouse.move(box["x"] + box["width"] * 0.45, y, steps=6)
    page.mouse.up()
    start, end = int(page.input_value("#frag-start")), int(page.input_value("#frag-end"))
    n_frames = extra.motion.n_frames
    assert abs(start - 0.2 * n_frames) <= 2 and abs(end - 0.45 * n_frames) <= 2
    page.fill("#frag-action", "kick")
    page.click("form[aria-label='Define a fragment'] button[type='submit']")
    page.wait_for_selector(".corpus-page td:text-is('kick')")
    with ui_server.api("admin") as api:
        take = next(t for t in api.get("/takes", params={"limit": 500}).json()["items"]
                    if t["name"] == "extra-take")
        frags = api.get("/fragments", params={"take_id": take["id"]}).json()["items"]
    assert [(f["start"], f["end"], f["action"]) for f in frags] == [(start, end, "kick")]

    page.fill("#match-n", "3")
    page.click("form[aria-label='Run matching'] button[type='submit']")
    page.wait_for_selector("form[aria-label='Run matching'] .job-progress[data-status='succeeded']",
                           timeout=120_000)
    # every fragment has an action name: one cluster per action (the demo's five, "kick",
    # and whatever other tests of this session named); the number asked for splits only
    # unnamed fragments
    with ui_server.api("admin") as api:
        listed = api.get("/fragments", params={"limit": 500}).json()
        assert listed["total"] == len(listed["items"])  # one page holds them all
        actions = {f["action"] for f in listed["items"]}
    assert "kick" in actions and len(actions) >= 6
    page.wait_for_selector(f"caption:text('Content clusters ({len(actions)})')")

    page.fill("#blend-count", "2")
    page.fill("#blend-seed", "7")
    page.click("form[aria-label='Generate blends'] button[type='submit']")
    page.wait_for_selector(
        "form[aria-label='Generate blends'] .job-progress[data-status='succeeded']",
        timeout=120_000,
    )
    assert not page.console_errors, page.console_errors
    assert not page.failed_requests, page.failed_requests


def test_compare_plays_seeds_and_blend_in_sync_and_sets_an_anchor(
    open_as, ui_server, trained_model
):
    page = open_as("admin1", "compare")
    page.wait_for_selector(".compare-page table")
    _all_drawn(page, ".compare-page")
    blend_id = int(page.get_attribute(".compare-page", "data-blend"))
    assert page.locator(".compare-page .viewer").count() == 3
    page.click(".player .play")  # pause; the three views show the same phase
    frames = page.eval_on_selector_all(".compare-page .viewer",
                                       "vs => vs.map(v => Number(v.dataset.frame))")
    with ui_server.api("admin") as api:
        blend = api.get(f"/blends/{blend_id}").json()
        lengths = [api.get(f"/fragments/{blend['fragment_i']}").json()["n_frames"],
                   blend["n_frames"],
                   api.get(f"/fragments/{blend['fragment_j']}").json()["n_frames"]]
    phases = [f / (n - 1) for f, n in zip(frames, lengths, strict=True)]
    assert max(phases) - min(phases) < 0.03, (frames, lengths)

    page.select_option("#anchor-clip", "blend")
    page.select_option("#anchor-pole", "flow:bound")
    page.click("text=Set anchor")
    page.wait_for_selector(f"text=Anchor set: flow bound → blend #{blend_id}")
    with ui_server.api("expert") as api:
        anchors = api.get("/anchors").json()["items"]
    assert any(a["factor"] == "flow" and a["pole"] == "bound" and a["item_id"] == blend_id
               and a["item_type"] == "blend" for a in anchors)

    expert = open_as("expert1", "label")
    expert.click("button[aria-label='Play the reference clip for Flow: Bound']")
    _all_drawn(expert, ".anchors-slot")
    assert expert.inner_text(".anchors-slot").count("Reference for Flow: Bound") == 1
    assert not page.console_errors and not expert.console_errors


def test_models_train_evaluate_and_figure_1_curves(open_as, ui_server, trained_model):
    page = open_as("admin1", "models")
    page.wait_for_selector(".models-page table")
    before = page.locator(".models-page table:has(caption:text('Models')) tbody tr").count()
    page.select_option("#train-kind", "krr")
    page.click("text=Train now")
    page.wait_for_selector(
        "form[aria-label='Train a model'] .job-progress[data-status='succeeded']", timeout=120_000
    )
    page.wait_for_function(
        "n => document.querySelectorAll('.models-page table:first-of-type tbody tr').length > n",
        arg=before,
    )
    inactive = page.locator("button.admin-action[aria-label^='Activate model']").first
    model_id = int(inactive.get_attribute("aria-label").rsplit(" ", 1)[1])
    inactive.click()
    page.wait_for_selector(f"button[aria-label='Activate model {model_id}']", state="detached")
    with ui_server.api("client") as api:
        active = [m["id"] for m in api.get("/models").json()["items"] if m["active"]]
    assert active == [model_id]

    page.fill("#eval-splits", "10")
    page.fill("#eval-test", "3")
    page.click("text=Run evaluation")
    page.wait_for_selector(
        "form[aria-label='Run an evaluation'] .job-progress:is([data-status='succeeded'],"
        " [data-status='failed'])", timeout=180_000)
    assert page.get_attribute("form[aria-label='Run an evaluation'] .job-progress",
                              "data-status") == "succeeded", page.inner_text(".models-page")
    page.wait_for_selector("table.table1")
    assert page.locator("table.table1 tbody tr").count() >= 2
    assert page.locator(".chart rect.bar").count() >= 6  # methods x factors

    page.click("text=Draw curves")
    page.wait_for_selector(".chart polyline.curve")
    assert sorted(page.eval_on_selector_all(
        ".chart polyline.curve", "ls => ls.map(l => l.dataset.series)")) == [
        "Flow", "Time", "Weight"]
    save_artifact(page, "models-after-evaluation")
    assert not page.console_errors, page.console_errors
    assert not page.failed_requests, page.failed_requests


def test_jobs_page_lists_jobs_and_filters(open_as, trained_model):
    page = open_as("admin1", "jobs")
    page.wait_for_selector(".jobs-page table tbody tr")
    page.select_option("#jobs-status", "succeeded")
    page.wait_for_function(
        "() => { const rs = [...document.querySelectorAll('.jobs-page tbody tr[data-status]')];"
        " return rs.length > 0 && rs.every(r => r.dataset.status === 'succeeded'); }"
    )
    assert not page.console_errors, page.console_errors


# Inputs, selects and buttons that have neither a <label>, aria-label(ledby), title nor text.
UNNAMED_CONTROLS = """() => [...document.querySelectorAll('input, select, textarea, button')]
  .filter(el => el.offsetParent !== null && el.type !== 'hidden')
  .filter(el => !((el.labels && el.labels.length) || el.getAttribute('aria-label')
    || el.getAttribute('aria-labelledby') || el.title
    || (el.tagName === 'BUTTON' && el.textContent.trim())))
  .map(el => el.outerHTML.slice(0, 80))"""

PAGES = [("login", None), ("label", "expert1"), ("transfer", "client1"), ("models", "client1"),
         ("corpus", "admin1"), ("compare", "admin1"), ("models", "admin1"), ("jobs", "admin1")]


def test_every_page_renders_without_errors_or_overflow(open_as, browser, ui_server, trained_model):
    """Each page at 1280x800 and 1920x1080: no script errors, no failed requests, no
    horizontal overflow, every control named; screenshots go to tests/artifacts/."""
    pages: dict[str | None, object] = {}
    anon = browser.new_context()
    try:
        for viewport in VIEWPORTS:
            for route, account in PAGES:
                if account not in pages:
                    if account is None:
                        page = anon.new_page()
                        page.console_errors, page.failed_requests = [], []
                        page.on("pageerror", lambda exc, p=page: p.console_errors.append(str(exc)))
                    else:
                        page = open_as(account)
                    pages[account] = page
                page = pages[account]
                page.set_viewport_size({"width": viewport[0], "height": viewport[1]})
                page.goto(f"{ui_server.url}/#/{route}")
                page.reload()  # a fresh mount at this size
                page.wait_for_selector(f"main[data-page='{route}']")
                page.wait_for_load_state("networkidle")
                if page.locator(".viewer").count():
                    _all_drawn(page, "main", with_motion=route in ("label", "compare"))
                width = page.evaluate("document.documentElement.scrollWidth")
                assert width <= viewport[0], f"{route} overflows at {viewport}: {width}px"
                if route == "label" and page.locator("details.clusters").count():
                    page.click("details.clusters summary")  # show the per-cluster progress
                unnamed = page.evaluate(UNNAMED_CONTROLS)
                assert not unnamed, f"controls without an accessible name on {route}: {unnamed}"
                name = f"page-{route}-{account or 'anon'}-{viewport[0]}x{viewport[1]}"
                path = save_artifact(page, name)
                if route == "label" and viewport == (1280, 800) and not DOCS_IMG.exists():
                    DOCS_IMG.parent.mkdir(parents=True, exist_ok=True)
                    shutil.copy(path, DOCS_IMG)  # the README's picture (delete it to renew)
                assert not page.console_errors, (route, page.console_errors)
                assert not page.failed_requests, (route, page.failed_requests)
    finally:
        anon.close()
