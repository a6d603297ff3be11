"""First sight for an LMA expert: what is rated, the figure, and no noise on the page."""

from __future__ import annotations

import pytest

from tests.ui.helpers import save_artifact, wait_for_new_item

pytestmark = [pytest.mark.browser, pytest.mark.slow]

# (factor, words of its definition, negative pole, its description, positive pole, its description)
FACTORS = [
    ("flow", "ongoing energy", "Bound", "controlled, contained, restrained",
     "Free", "released, outpouring, fluid"),
    ("weight", "body weight", "Light", "delicate, buoyant, fine touch",
     "Strong", "forceful, powerful, firm"),
    ("time", "attitude toward time", "Sustained", "lingering, leisurely, indulging in time",
     "Sudden", "urgent, quick, staccato"),
]


@pytest.fixture(scope="module", autouse=True)
def no_hidden_repeats(ui_server):
    with ui_server.api("admin") as api:
        r = api.put("/project", json={"repeat_share": 0.0})
        assert r.status_code == 200, r.text


def _rect(box: dict) -> tuple[float, float, float, float]:
    return box["x"], box["y"], box["x"] + box["width"], box["y"] + box["height"]


def _overlap(a: dict, b: dict) -> bool:
    ax0, ay0, ax1, ay1 = _rect(a)
    bx0, by0, bx1, by1 = _rect(b)
    return ax0 < bx1 and bx0 < ax1 and ay0 < by1 and by0 < ay1


@pytest.mark.parametrize("viewport", [(1280, 800), (1920, 1080)])
def test_the_factors_and_poles_read_without_hovering(open_as, viewport):
    page = open_as("expert1", "label", viewport=viewport)
    wait_for_new_item(page, "")
    for key, words, neg, neg_about, pos, pos_about in FACTORS:
        row = f".effort-row[data-factor='{key}']"
        assert page.is_visible(f"{row} .factor")
        definition = page.locator(f"{row} .definition")
        assert definition.is_visible() and words in definition.inner_text()
        for side, name, about in (("neg", neg, neg_about), ("pos", pos, pos_about)):
            pole = f"{row} .pole.{side}"
            assert page.is_visible(f"{pole} .pole-name")
            assert page.inner_text(f"{pole} .pole-name") == name
            assert page.is_visible(f"{pole} .pole-about")
            assert page.inner_text(f"{pole} .pole-about") == about
            sign = "−3" if side == "neg" else "+3"
            assert page.get_attribute(pole, "title") == f"{name} ({sign}): {about}"
        # -3, 0, +3 marks: a datalist for the track and visible numbers under it
        assert page.eval_on_selector(
            f"#label-{key}", "el => el.list ? [...el.list.options].map(o => o.value) : []"
        ) == ["-3", "0", "3"]
        ticks = page.locator(f"{row} .tick")
        assert [t.inner_text() for t in ticks.all()] == ["−3", "0", "+3"]
        assert all(t.is_visible() for t in ticks.all())
        assert page.is_visible(f"output[for='label-{key}']")
        # the tick labels sit under the track, left to right, within it
        track = page.locator(f"#label-{key}").bounding_box()
        xs = [t.bounding_box()["x"] + t.bounding_box()["width"] / 2 for t in ticks.all()]
        assert track["x"] <= xs[0] < xs[1] < xs[2] <= track["x"] + track["width"]
        assert abs(xs[1] - (track["x"] + track["width"] / 2)) < 3
        assert ticks.first.bounding_box()["y"] >= track["y"] + track["height"] - 2

    # nothing labelled yet: no "All labels saved." and no cluster jargon
    main = page.inner_text("main")
    assert "All labels saved" not in main
    assert "cluster" not in main.lower()

    # layout: nothing in the side panel wider than the viewport, the factor rows apart
    overflow = page.evaluate(
        """w => [...document.querySelectorAll('.label-page .panel *')]
            .filter(el => el.getBoundingClientRect().right > w + 0.5)
            .map(el => el.tagName + '.' + el.className)""",
        viewport[0],
    )
    assert not overflow, overflow
    rows = [page.locator(f".effort-row[data-factor='{k}']").bounding_box() for k, *_ in FACTORS]
    for i in range(len(rows)):
        for j in range(i + 1, len(rows)):
            assert not _overlap(rows[i], rows[j]), (i, j, rows)
    for key, *_ in FACTORS:  # within a row the parts do not overlap either
        parts = [page.locator(f".effort-row[data-factor='{key}'] {sel}").bounding_box()
                 for sel in (".definition", "input[type='range']", ".ticks", ".pole.neg")]
        for i in range(len(parts)):
            for j in range(i + 1, len(parts)):
                assert not _overlap(parts[i], parts[j]), (key, i, j, parts)
        neg = page.locator(f".effort-row[data-factor='{key}'] .pole.neg").bounding_box()
        pos = page.locator(f".effort-row[data-factor='{key}'] .pole.pos").bounding_box()
        assert not _overlap(neg, pos)
    save_artifact(page, f"expert-label-{viewport[0]}x{viewport[1]}")
    assert not page.console_errors, page.console_errors


def test_the_figure_shows_its_facing_a_torso_hands_feet_and_a_legend(open_as):
    page = open_as("expert1", "label")
    wait_for_new_item(page, "")
    viewer = page.locator(".label-page .viewer")
    assert viewer.get_attribute("data-facing") == "nose"
    assert set(viewer.get_attribute("data-body").split()) == {"torso", "ends"}
    # the camera is on the side the figure faces (the clip may turn: the home view follows
    # its mean facing), not behind it
    assert int(viewer.get_attribute("data-view-angle")) < 90
    legend = page.locator(".label-page .viewer-legend")
    assert legend.is_visible()
    text = legend.inner_text()
    for words in ("left", "right", "foot on the ground", "nose: facing"):
        assert words in text, text
    # the legend's swatches are the figure's colours
    colours = page.eval_on_selector_all(
        ".label-page .viewer-legend .swatch", "ss => ss.map(s => getComputedStyle(s).color)")
    assert colours[:2] == ["rgb(59, 125, 216)", "rgb(224, 123, 57)"]
    # the loop's restart is marked: the player counts it and the mark flashes
    page.wait_for_function(
        "() => Number(document.querySelector('.label-page .player').dataset.loops || 0) >= 1",
        timeout=20_000)
    save_artifact(page, "expert-figure-label")
    assert not page.console_errors, page.console_errors


def test_a_bow_is_seen_from_the_front(open_as, ui_server):
    with ui_server.api("admin") as api:
        frags = api.get("/fragments", params={"limit": 500}).json()["items"]
        first_take = ui_server.take_ids[0]
        bow = next(f for f in frags if f["action"] == "bow" and f["take_id"] == first_take)
        take = api.get(f"/takes/{bow['take_id']}").json()
    page = open_as("admin1", "corpus")
    page.wait_for_selector("text=Takes (")
    page.click(f"button[aria-label='Open take {take['name']}']")
    page.wait_for_function(
        "() => Number(document.querySelector('.corpus-page .viewer').dataset.frame) >= 0")
    page.click(".corpus-page .player .play")  # pause
    deepest = (bow["start"] + bow["end"]) // 2
    page.eval_on_selector(
        ".corpus-page .scrub",
        "(el, f) => { el.value = String(f); el.dispatchEvent(new Event('input')); }", deepest)
    page.wait_for_function(
        "f => document.querySelector('.corpus-page .viewer').dataset.frame === String(f)",
        arg=deepest)
    assert page.get_attribute(".corpus-page .viewer", "data-facing") == "nose"
    # seen from the front (the camera within 30 degrees of the facing), not from behind
    assert int(page.get_attribute(".corpus-page .viewer", "data-view-angle")) <= 30
    page.locator(".corpus-page .viewer").scroll_into_view_if_needed()
    save_artifact(page, "expert-figure-bow")


def _json(route, body, status=200):
    import json

    route.fulfill(status=status, content_type="application/json", body=json.dumps(body))


def _goto(page, ui_server, route: str) -> None:
    page.goto(f"{ui_server.url}/#/{route}")
    page.wait_for_selector(f"main[data-page='{route}']")


def test_blank_viewers_say_what_to_do(open_as, ui_server):
    page = open_as("admin1", "corpus")
    empty = page.locator(".corpus-page .viewer-empty")
    empty.wait_for()
    assert empty.is_visible() and "Open a take" in empty.inner_text()
    first_name = page.locator(".corpus-page tbody tr td:nth-child(2)").first.inner_text()
    page.click(f"button[aria-label='Open take {first_name}']")
    page.wait_for_function(
        "() => Number(document.querySelector('.corpus-page .viewer').dataset.frame) >= 0")
    assert not empty.is_visible()

    client = open_as("client1", "transfer")
    texts = [t.strip() for t in client.locator(".transfer-page .viewer-empty").all_inner_texts()]
    assert len(texts) == 2
    assert "Choose an input take" in texts[0] and "run a transfer" in texts[1]
    assert all(v.is_visible() for v in client.locator(".transfer-page .viewer-empty").all())


def test_models_page_empty_states_errors_and_machine_estimates(open_as, ui_server):
    import re

    page = open_as("admin1")
    page.route(re.compile(r"/api/v1/models(\?|$)"), lambda r: _json(r, {"items": [], "total": 0}))
    page.route(re.compile(r"/api/v1/evaluations(\?|$)"),
               lambda r: _json(r, {"items": [], "total": 0}))
    page.route(re.compile(r"/api/v1/clusters(\?|$)"), lambda r: _json(
        r, {"code": "unavailable", "detail": "the database is busy"}, status=503))
    _goto(page, ui_server, "models")
    page.wait_for_selector(".models-box .empty-state")
    text = page.inner_text(".models-box")
    assert "No models yet" in text and "may still be running" in text
    assert page.get_attribute(".models-box a", "href") == "#/jobs"
    evaluation = page.locator(".models-page .chart-box .empty-state").first
    evaluation.wait_for()
    assert "run one above" in evaluation.inner_text()
    assert page.is_disabled("#eval-select")
    assert page.inner_text("#eval-select") == "no evaluations yet"
    # the failed request is shown, not swallowed
    shown = page.locator(".models-page .error:not([hidden])")
    shown.wait_for()
    assert "the database is busy" in shown.inner_text()
    # plain words next to the paper's terms
    main = page.inner_text("main")
    for words in ("kernel ridge regression", "α mixes two clips", "baseline"):
        assert words in main, words
    assert "Table 1:" not in main and "Figure 1:" not in main

    model = {"id": 99, "kind": "krr", "version": 1, "hyperparameters": {}, "n_labels": 8,
             "cv_scores": {"flow": 0.5, "weight": 0.4, "time": 0.3, "mean": 0.4}, "active": True,
             "decision": {"activated": True, "reason": "no model was active",
                          "label_sources": {"expert": 3, "estimate": 5}},
             "created_at": "2024-01-01T00:00:00Z"}
    page.unroute(re.compile(r"/api/v1/models(\?|$)"))
    page.route(re.compile(r"/api/v1/models(\?|$)"),
               lambda r: _json(r, {"items": [model], "total": 1}))
    page.reload()
    page.wait_for_selector(".trained-on[data-estimates='5']")
    assert page.inner_text(".trained-on") == "3 clips rated by experts + 5 machine estimates"
    assert "cross-validated" in page.inner_text(".models-box caption")
    save_artifact(page, "expert-models-machine-estimates")
    assert not page.console_errors, page.console_errors


def test_jobs_page_shows_a_failed_workers_request(open_as, ui_server):
    import re

    page = open_as("admin1")
    page.route(re.compile(r"/api/v1/workers(\?|$)"), lambda r: _json(
        r, {"code": "unavailable", "detail": "worker table locked"}, status=503))
    _goto(page, ui_server, "jobs")
    page.wait_for_selector(".jobs-page .error:has-text('worker table locked')")
    assert "Could not load the workers" in page.inner_text(".jobs-page")
    assert not page.console_errors, page.console_errors
