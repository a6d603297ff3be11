"""A minimal HTTP/1.1 keep-alive client over asyncio streams, for load generators.

The latency benches run their simulated clients on the same two cores as the server and
PostgreSQL. A general client (httpx) spends about 4-6 ms of CPU per request here; when a
response arrives while the client's event loop is busy with another expert, the wait is
counted as the server's latency. This client does only what the benches need: one
connection per client, requests with a fixed header block, ``Content-Length`` bodies (the
service never answers these routes chunked), JSON in and out. Anything else raises
:class:`RawHTTPError`, so a change on the server's side cannot pass unnoticed.
"""

from __future__ import annotations

import asyncio
import json
from typing import Any


class RawHTTPError(Exception):
    """The server answered something this client does not read (or closed the connection)."""


class RawConnection:
    """One keep-alive connection to ``host:port``; ``headers`` go with every request."""

    def __init__(self, host: str, port: int, headers: dict[str, str] | None = None) -> None:
        self.host, self.port = host, port
        fixed = {"Host": f"{host}:{port}", **(headers or {})}
        self._fixed = "".join(f"{k}: {v}\r\n" for k, v in fixed.items()).encode("latin-1")
        self._reader: asyncio.StreamReader | None = None
        self._writer: asyncio.StreamWriter | None = None

    async def __aenter__(self) -> RawConnection:
        self._reader, self._writer = await asyncio.open_connection(self.host, self.port)
        return self

    async def __aexit__(self, *_exc: object) -> None:
        if self._writer is not None:
            self._writer.close()
            try:
                await self._writer.wait_closed()
            except (ConnectionError, OSError):
                pass

    async def request(self, method: str, path: str, body: Any = None) -> tuple[int, Any]:
        """Send one request (``body`` as JSON when given); return the status and the parsed
        JSON body (``None`` when the body is empty)."""
        if self._reader is None or self._writer is None:
            raise RawHTTPError("not connected")
        head = f"{method} {path} HTTP/1.1\r\n".encode("latin-1") + self._fixed
        if body is None:
            self._writer.write(head + b"\r\n")
        else:
            data = json.dumps(body).encode()
            self._writer.write(
                head + b"Content-Type: application/json\r\nContent-Length: "
                + str(len(data)).encode() + b"\r\n\r\n" + data
            )
        return await self._read_response()

    async def _read_response(self) -> tuple[int, Any]:
        assert self._reader is not None
        try:
            raw = await self._reader.readuntil(b"\r\n\r\n")
        except asyncio.IncompleteReadError as exc:
            raise RawHTTPError("the server closed the connection") from exc
        lines = raw.decode("latin-1").split("\r\n")
        parts = lines[0].split(" ", 2)
        if len(parts) < 2 or not parts[0].startswith("HTTP/1."):
            raise RawHTTPError(f"not an HTTP/1.x status line: {lines[0]!r}")
        status = int(parts[1])
        length = None
        for line in lines[1:]:
            name, _, value = line.partition(":")
            name = name.strip().lower()
            if name == "content-length":
                length = int(value.strip())
            elif name == "transfer-encoding":
                raise RawHTTPError(f"transfer-encoding {value.strip()} is not read here")
        if length is None:
            raise RawHTTPError("an answer without Content-Length")
        data = await self._reader.readexactly(length) if length else b""
        return status, (json.loads(data) if data else None)
