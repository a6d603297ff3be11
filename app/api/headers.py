"""Security headers on every response, set in one middleware.

The page's Content-Security-Policy allows only this origin: the UI's modules, the vendored
three.js under ``/vendor/three``, ``/style.css`` (scripts set element styles through the
CSSOM, which ``style-src 'self'`` allows) and ``fetch`` to ``/api/v1``. The one inline
script of ``index.html`` is allowed by its SHA-256 hash, computed from the file when the
app is built, so editing it cannot silently break the page. The Swagger UI at ``/docs``
loads its bundle from jsDelivr and starts it with an inline script; it gets a policy of its
own that allows exactly that. Framing is refused (``frame-ancestors 'none'`` and
``X-Frame-Options: DENY``), MIME sniffing is off and no Referer leaves the site.
"""

from __future__ import annotations

import base64
import hashlib
import re
from pathlib import Path
from typing import Any

__all__ = ["SecurityHeadersMiddleware", "content_security_policy", "inline_script_hashes"]

_INLINE_SCRIPT = re.compile(r"<script(?![^>]*\bsrc=)[^>]*>(.*?)</script>", re.S | re.I)
DOCS_PATHS = ("/docs",)
DOCS_CDN = "https://cdn.jsdelivr.net"


def inline_script_hashes(index_html: Path) -> list[str]:
    """``'sha256-…'`` sources for each inline ``<script>`` of the page (none if absent)."""
    if not index_html.is_file():
        return []
    text = index_html.read_text(encoding="utf-8")
    return [
        "'sha256-" + base64.b64encode(hashlib.sha256(body.encode()).digest()).decode() + "'"
        for body in _INLINE_SCRIPT.findall(text)
    ]


def content_security_policy(script_hashes: list[str]) -> str:
    script_src = " ".join(["'self'", *script_hashes])
    return "; ".join([
        "default-src 'self'",
        f"script-src {script_src}",
        "style-src 'self'",
        "img-src 'self' data:",
        "connect-src 'self'",
        "object-src 'none'",
        "base-uri 'none'",
        "form-action 'self'",
        "frame-ancestors 'none'",
    ])


DOCS_POLICY = "; ".join([
    "default-src 'self'",
    f"script-src 'self' {DOCS_CDN} 'unsafe-inline'",
    f"style-src 'self' {DOCS_CDN}",
    "img-src 'self' data: https://fastapi.tiangolo.com",
    "connect-src 'self'",
    "object-src 'none'",
    "base-uri 'none'",
    "frame-ancestors 'none'",
])


class SecurityHeadersMiddleware:
    """Pure ASGI middleware adding the headers to every HTTP response (a header the
    endpoint set itself is kept)."""

    def __init__(self, app: Any, frontend_dir: Path) -> None:
        self.app = app
        policy = content_security_policy(inline_script_hashes(Path(frontend_dir) / "index.html"))
        self._headers = self._encode(policy)
        self._docs_headers = self._encode(DOCS_POLICY)

    @staticmethod
    def _encode(policy: str) -> list[tuple[bytes, bytes]]:
        return [
            (b"content-security-policy", policy.encode()),
            (b"x-frame-options", b"DENY"),
            (b"x-content-type-options", b"nosniff"),
            (b"referrer-policy", b"no-referrer"),
            (b"cross-origin-opener-policy", b"same-origin"),
        ]

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path = scope.get("path", "")
        extra = self._docs_headers if path.startswith(DOCS_PATHS) else self._headers

        async def send_with_headers(message: dict) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                present = {k.lower() for k, _ in headers}
                headers += [(k, v) for k, v in extra if k not in present]
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, send_with_headers)
