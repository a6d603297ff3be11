"""``Content-Disposition`` for file downloads, built in one place (RFC 6266 / RFC 8187).

Header values travel as Latin-1, so a file name such as ``舞踏-ā.bvh`` cannot go into a
plain ``filename="..."``. Every download answers with an ASCII ``filename=`` fallback and,
when the name is not plain ASCII, ``filename*=UTF-8''<percent-encoded name>``, which
browsers prefer.
"""

from __future__ import annotations

import re
import unicodedata
from urllib.parse import quote

__all__ = ["attachment_headers", "content_disposition"]

_NOT_SAFE_ASCII = re.compile(r"[^A-Za-z0-9._-]")
_ANY_UNSAFE = re.compile(r'[\x00-\x1f\x7f"\\/]')  # controls, quote, backslash, slash


def _ascii_fallback(name: str) -> str:
    """Accents dropped (``ā`` -> ``a``), anything else outside ``[A-Za-z0-9._-]`` -> ``_``."""
    decomposed = unicodedata.normalize("NFKD", name)
    stripped = "".join(c for c in decomposed if not unicodedata.combining(c))
    out = _NOT_SAFE_ASCII.sub("_", stripped)
    stem, dot, ext = out.rpartition(".") if "." in out else (out, "", "")
    if not stem.strip("_"):  # nothing readable left of the name: "日本語.bvh" -> "download.bvh"
        return f"download{dot}{ext}"
    return out


def content_disposition(filename: str, disposition: str = "attachment") -> str:
    """The header value for ``filename``.

    >>> content_disposition("walk.bvh")
    'attachment; filename="walk.bvh"'
    >>> content_disposition("舞踏-ā.bvh")
    'attachment; filename="__-a.bvh"; filename*=UTF-8\\'\\'%E8%88%9E%E8%B8%8F-%C4%81.bvh'
    >>> content_disposition("日本語.bvh")
    'attachment; filename="download.bvh"; filename*=UTF-8\\'\\'%E6%97%A5%E6%9C%AC%E8%AA%9E.bvh'
    """
    name = _ANY_UNSAFE.sub("_", filename) or "download"
    fallback = _ascii_fallback(name)
    if fallback == name:
        return f'{disposition}; filename="{name}"'
    return f"{disposition}; filename=\"{fallback}\"; filename*=UTF-8''{quote(name, safe='')}"


def attachment_headers(filename: str) -> dict[str, str]:
    """Response headers that make the browser save the body as ``filename``."""
    return {"Content-Disposition": content_disposition(filename)}
