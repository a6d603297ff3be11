"""The corpus and transfer pages explain the paper's terms in plain words, visibly."""

from __future__ import annotations

import pytest

from tests.ui.helpers import save_artifact

pytestmark = [pytest.mark.browser]

ZERO = {"flow": 0.0, "weight": 0.0, "time": 0.0}


def _help(page, term: str) -> str:
    """The visible help line of ``term``: one sentence, no hover needed."""
    line = page.locator(f"p.term-help[data-term='{term}']")
    assert line.count() == 1, term
    assert line.is_visible(), term
    text = line.inner_text()
    head, _, sentence = text.partition(": ")
    assert term.lower() in head.lower() and len(sentence) > 30, text
    # one sentence: it ends with a full stop and has no other one
    assert sentence.endswith(".") and ". " not in sentence, text
    return text


def test_the_corpus_page_explains_cluster_medoid_seeds_alpha_and_the_random_seed(
    open_as, trained_model
):
    page = open_as("admin1", "corpus")
    page.wait_for_selector("#clusters table")  # after matching: the table with its medoids
    texts = {t: _help(page, t) for t in ("cluster", "medoid", "seed", "α", "random seed")}
    assert "most like all the others" in texts["medoid"]
    assert "two recorded fragments" in texts["seed"]
    assert "same number" in texts["random seed"]
    assert page.inner_text("label[for='blend-seed']").strip() == "Random seed"
    # the help line sits next to the term it explains
    medoid_th = page.locator("#clusters th:text-is('medoid')").bounding_box()
    medoid_help = page.locator("p.term-help[data-term='medoid']").bounding_box()
    assert 0 < medoid_th["y"] - medoid_help["y"] < 200
    # the cluster count's placeholder "automatic" is not clipped by its box
    room, needed = page.eval_on_selector("#match-n", """el => {
        const cs = getComputedStyle(el);
        const ctx = document.createElement('canvas').getContext('2d');
        ctx.font = `${cs.fontWeight} ${cs.fontSize} ${cs.fontFamily}`;
        const pad = parseFloat(cs.paddingLeft) + parseFloat(cs.paddingRight);
        return [el.clientWidth - pad, ctx.measureText(el.placeholder).width];
    }""")
    assert needed + 16 <= room, (needed, room)  # the number spinner takes about 16 px
    page.locator("#clusters").scroll_into_view_if_needed()
    save_artifact(page, "corpus-help-1280x800")
    assert not page.console_errors, page.console_errors


def test_the_transfer_report_explains_its_columns_and_a_zero_content_ssd(
    open_as, ui_server, trained_model
):
    take_id = ui_server.take_ids[0]  # a corpus take: its own fragments are in the database
    with ui_server.api("client") as api:
        r = api.post("/transfers/preview",
                     json={"take_id": take_id, "target": ZERO, "clip_to_reach": False})
    assert r.status_code == 200, r.text
    ssd = [s["content_ssd"] for s in r.json()["report"]["snippets"]]
    zero = [n + 1 for n, v in enumerate(ssd) if abs(v) < 0.0005]
    assert zero, ssd  # the take matched its own fragments

    page = open_as("client1", "transfer")
    page.wait_for_selector(f"#transfer-take option[value='{take_id}']", state="attached")
    page.select_option("#transfer-take", str(take_id))
    page.wait_for_function(
        "() => document.querySelector('.transfer-page').dataset.previewTarget === "
        "'0.0,0.0,0.0'")
    headers = page.eval_on_selector_all("table.snippets th", "ths => ths.map(t => t.textContent)")
    assert {"matched fragment", "seeds", "α", "distance", "content SSD"} <= set(headers)
    for term in ("matched fragment", "seed", "α", "distance", "content SSD"):
        _help(page, term)
    assert "0 means the same movement" in _help(page, "content SSD")
    note = page.locator(".snippet-report .zero-ssd")
    assert note.is_visible()
    text = note.inner_text()
    assert "input take is itself in the corpus" in text
    assert all(f"#{n}" in text for n in zero), (text, zero)
    page.locator(".snippet-report").scroll_into_view_if_needed()
    save_artifact(page, "transfer-report-help-1280x800")
    assert not page.console_errors, page.console_errors
