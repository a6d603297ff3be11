"""Downloads carry an RFC 6266 Content-Disposition: ASCII fallback plus ``filename*``."""

from __future__ import annotations

from urllib.parse import unquote

import pytest

from app.api.downloads import content_disposition
from tests.factories import tiny_bvh


def _upload(client, who, filename="walk.bvh", **form):
    return client.post(
        "/api/v1/takes",
        files={"file": (filename, tiny_bvh().encode(), "text/plain")},
        data=form,
        headers=who.headers,
    )


def _filename_star(header: str) -> str:
    value = header.split("filename*=", 1)[1].split(";")[0]
    assert value.startswith("UTF-8''")
    return unquote(value[len("UTF-8''"):], encoding="utf-8", errors="strict")


@pytest.mark.parametrize(
    ("form", "filename", "expected"),
    [({"name": "舞踏-ā"}, "walk.bvh", "舞踏-ā.bvh"), ({}, "日本語.bvh", "日本語.bvh"),
     ({"name": "Ünïcode take"}, "walk.bvh", "Ünïcode_take.bvh")],
)
def test_non_latin1_take_names_download(client, admin, form, filename, expected):
    take = _upload(client, admin, filename, **form).json()
    r = client.get(f"/api/v1/takes/{take['id']}/bvh", headers=admin.headers)
    assert r.status_code == 200, r.text
    header = r.headers["content-disposition"]
    header.encode("latin-1")  # the whole value is sendable as a header
    assert header.isascii()
    assert header.startswith('attachment; filename="')
    assert _filename_star(header) == expected
    assert r.content == tiny_bvh().encode()


def test_ascii_names_keep_the_plain_form(client, admin):
    take = _upload(client, admin, "walk-1.bvh").json()
    r = client.get(f"/api/v1/takes/{take['id']}/bvh", headers=admin.headers)
    assert r.headers["content-disposition"] == 'attachment; filename="walk-1.bvh"'


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("walk.bvh", 'attachment; filename="walk.bvh"'),
        ("舞踏-ā.bvh",
         "attachment; filename=\"__-a.bvh\"; filename*=UTF-8''%E8%88%9E%E8%B8%8F-%C4%81.bvh"),
        ("日本語.bvh",
         "attachment; filename=\"download.bvh\"; filename*=UTF-8''%E6%97%A5%E6%9C%AC%E8%AA%9E.bvh"),
        ('a"b\\c/d\r\n.bvh', 'attachment; filename="a_b_c_d__.bvh"'),
        ("two words.zip",
         "attachment; filename=\"two_words.zip\"; filename*=UTF-8''two%20words.zip"),
        ("", 'attachment; filename="download"'),
    ],
)
def test_content_disposition(name, expected):
    assert content_disposition(name) == expected


def test_every_download_route_uses_the_helper():
    """No route writes a Content-Disposition of its own."""
    from pathlib import Path

    routes = Path(__file__).resolve().parents[2] / "app" / "api" / "routes"
    offenders = [p.name for p in routes.glob("*.py") if "Content-Disposition" in p.read_text()]
    assert offenders == []
