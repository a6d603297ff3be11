"""Downloads in a real browser: a take named in any script saves under its own name."""

from __future__ import annotations

import pytest

pytestmark = [pytest.mark.browser]


def test_a_take_with_a_non_latin_name_downloads_under_that_name(open_as, ui_server):
    from app.demo.corpus import demo_corpus

    take = demo_corpus(n_performers=1)[0]
    with ui_server.api("admin") as api:
        r = api.post("/takes", files={"file": ("日本語.bvh", take.bvh_text.encode(), "text/plain")},
                     data={"name": "舞踏-ā", "performer": "ā"})
        assert r.status_code == 201, r.text
        take_id = r.json()["id"]
    page = open_as("admin1", "corpus")
    with page.expect_download() as download:
        page.evaluate(
            """url => { const a = document.createElement('a');
                        a.href = url; document.body.append(a); a.click(); a.remove(); }""",
            f"/api/v1/takes/{take_id}/bvh",
        )
    assert download.value.suggested_filename == "舞踏-ā.bvh"
    path = download.value.path()
    assert path is not None and open(path, encoding="utf-8").read() == take.bvh_text
