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
    assert int(viewer.get_attribute("data-view-angle")) <= 45  # from the front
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
        bow = next(f for f in frags if f["action"] == "bow" and f["take_id"] == ui_server.take_ids[0])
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
