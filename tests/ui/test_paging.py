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
    from app.tables import Take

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
        "#takes-section tbody tr td:first-child",
        "tds => tds.map(td => Number(td.textContent))")
    assert len(first_ids) == 500
    page.click("#takes-pager-next")
    page.wait_for_function(
        "() => document.querySelector('#takes-pager').dataset.offset === '500'")
    assert page.inner_text("#takes-pager-range") == f"takes 501–{_fmt(total)} of {_fmt(total)}"
    second_ids = page.eval_on_selector_all(
        "#takes-section tbody tr td:first-child",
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


N_FRAGMENTS = 201  # pages of 100: 1–100, 101–200 and one more
FRAGMENT_TAKE = "fragment paging take"


@pytest.fixture
def take_with_many_fragments(ui_server):
    """A copy of the first take's row with N_FRAGMENTS fragments, inserted directly; removed
    after (with whatever fragments the test added)."""
    from app.db import build_engine
    from app.tables import Fragment, Take

    engine = build_engine(ui_server.db_url)
    cols = [c for c in Take.__table__.columns if c.name != "id"]
    with engine.begin() as conn:
        row = conn.execute(
            sa.select(*cols).where(Take.id == ui_server.take_ids[0])
        ).mappings().one()
        conn.execute(sa.insert(Take.__table__),
                     [{**row, "name": FRAGMENT_TAKE, "created_by_id": None}])
        take_id = conn.scalar(sa.select(Take.id).where(Take.name == FRAGMENT_TAKE))
        n = row["n_frames"]
        conn.execute(sa.insert(Fragment.__table__), [
            {"take_id": take_id, "start": k % (n - 5), "end": k % (n - 5) + 5,
             "action": f"piece {k:03d}", "is_medoid": False}
            for k in range(N_FRAGMENTS)])
        ids = [i for (i,) in conn.execute(
            sa.select(Fragment.id).where(Fragment.take_id == take_id).order_by(Fragment.id))]
    yield {"take_id": take_id, "ids": ids}
    with engine.begin() as conn:
        conn.execute(sa.delete(Fragment.__table__).where(Fragment.take_id == take_id))
        conn.execute(sa.delete(Take.__table__).where(Take.id == take_id))
    engine.dispose()


def _fragment_ids(page) -> list[int]:
    return page.eval_on_selector_all(
        "#fragments-pager + .table-box tbody tr td:first-child",
        "tds => tds.map(td => Number(td.textContent))")


def _wait_fragments_offset(page, offset: int) -> None:
    page.wait_for_function(
        "o => { const p = document.querySelector('#fragments-pager');"
        " return p && p.dataset.offset === String(o); }", arg=offset)


def test_the_corpus_page_pages_a_takes_fragments(open_as, take_with_many_fragments):
    ids = take_with_many_fragments["ids"]
    page = open_as("admin1", "corpus")
    page.wait_for_selector(f"button[aria-label='Open take {FRAGMENT_TAKE}']")
    assert page.locator("#fragments-pager").is_hidden()  # no take open: nothing to page
    page.click(f"button[aria-label='Open take {FRAGMENT_TAKE}']")
    page.wait_for_selector("#fragments-pager-range:text-is('fragments 1–100 of 201')")
    assert page.is_visible("#fragments-pager") and page.is_disabled("#fragments-pager-prev")
    assert _fragment_ids(page) == ids[:100]
    page.click("#fragments-pager-next")
    _wait_fragments_offset(page, 100)
    assert page.inner_text("#fragments-pager-range") == "fragments 101–200 of 201"
    assert _fragment_ids(page) == ids[100:200]
    page.click("#fragments-pager-next")
    _wait_fragments_offset(page, 200)
    assert page.inner_text("#fragments-pager-range") == "fragments 201–201 of 201"
    assert _fragment_ids(page) == ids[200:]
    assert page.is_disabled("#fragments-pager-next")

    # deleting the only fragment of the last page goes back to the page before
    page.click(f"button[aria-label='Delete fragment {ids[200]}']")
    page.wait_for_selector("#fragments-pager-range:text-is('fragments 101–200 of 200')")
    assert page.get_attribute("#fragments-pager", "data-offset") == "100"
    assert _fragment_ids(page) == ids[100:200] and page.is_disabled("#fragments-pager-next")
    page.click("#fragments-pager-prev")
    _wait_fragments_offset(page, 0)
    assert _fragment_ids(page) == ids[:100]

    # a fragment added from the first page is shown: the list goes to the page that holds it
    page.fill("#frag-action", "added last")
    page.click("#frag-whole")
    page.wait_for_selector("#fragments-pager-range:text-is('fragments 201–201 of 201')")
    assert page.locator("#fragments-pager + .table-box td:text-is('added last')").count() == 1
    assert not page.console_errors, page.console_errors
    assert not page.failed_requests, page.failed_requests
