"""The corpus and transfer pages page through more than 500 takes."""

from __future__ import annotations

import re

import pytest
import sqlalchemy as sa

pytestmark = [pytest.mark.browser]

N_EXTRA = 520  # with the session's own takes: a second page of 500


@pytest.fixture
def many_takes(ui_server):
    """N_EXTRA copies of the first take's row, inserted in one statement; removed after."""
    from app.db import build_engine
    from app.models import Take

    engine = build_engine(ui_server.db_url)
    cols = [c for c in Take.__table__.columns if c.name != "id"]
    with engine.begin() as conn:
        row = conn.execute(
            sa.select(*cols).where(Take.id == ui_server.take_ids[0])
        ).mappings().one()
        values = [{**row, "name": f"paging copy {n:04d}", "created_by_id": None}
                  for n in range(N_EXTRA)]
        conn.execute(sa.insert(Take.__table__), values)
        ids = [i for (i,) in conn.execute(
            sa.select(Take.id).where(Take.name.like("paging copy %")))]
        total = conn.scalar(sa.select(sa.func.count()).select_from(Take))
    yield {"ids": ids, "total": int(total)}
    with engine.begin() as conn:
        conn.execute(sa.delete(Take.__table__).where(Take.id.in_(ids)))
    engine.dispose()


def _fmt(n: int) -> str:
    return f"{n:,}"


def test_the_corpus_page_shows_the_second_page(open_as, many_takes):
    total = many_takes["total"]
    page = open_as("admin1", "corpus")
    page.wait_for_selector("#takes-pager-range")
    assert page.inner_text("#takes-pager-range") == f"takes 1–500 of {_fmt(total)}"
    assert page.locator(".corpus-page table tbody tr").first.is_visible()
    assert page.is_disabled("#takes-pager-prev")
    first_ids = page.eval_on_selector_all(
        ".corpus-page section:nth-of-type(2) tbody tr td:first-child",
        "tds => tds.map(td => Number(td.textContent))")
    assert len(first_ids) == 500
    page.click("#takes-pager-next")
    page.wait_for_function(
        "() => document.querySelector('#takes-pager').dataset.offset === '500'")
    assert page.inner_text("#takes-pager-range") == f"takes 501–{_fmt(total)} of {_fmt(total)}"
    second_ids = page.eval_on_selector_all(
        ".corpus-page section:nth-of-type(2) tbody tr td:first-child",
        "tds => tds.map(td => Number(td.textContent))")
    assert len(second_ids) == total - 500
    assert not set(first_ids) & set(second_ids)
    assert page.is_disabled("#takes-pager-next") and not page.is_disabled("#takes-pager-prev")
    page.click("#takes-pager-prev")
    page.wait_for_function(
        "() => document.querySelector('#takes-pager').dataset.offset === '0'")
    assert not page.console_errors, page.console_errors


def test_the_transfer_page_pages_its_take_list(open_as, many_takes):
    total = many_takes["total"]
    page = open_as("client1", "transfer")
    page.wait_for_selector("#transfer-takes-pager-range")
    assert page.inner_text("#transfer-takes-pager-range").startswith("takes 1–500 of ")
    n_first = page.locator("#transfer-take option").count()
    page.click("#transfer-takes-pager-next")
    page.wait_for_function(
        "() => document.querySelector('#transfer-takes-pager').dataset.offset === '500'")
    text = page.inner_text("#transfer-takes-pager-range")
    # a client sees the shared corpus and its own takes, not the admin's whole total
    assert re.fullmatch(r"takes 501–[\d,]+ of [\d,]+", text), text
    assert int(text.rsplit(" of ", 1)[1].replace(",", "")) <= total
    options = page.eval_on_selector_all(
        "#transfer-take option", "os => os.map(o => o.textContent)")
    assert any("paging copy" in o for o in options)
    assert len(options) - 1 <= 500 and n_first >= 2
    assert not page.console_errors, page.console_errors
