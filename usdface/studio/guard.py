"""Request checks in front of the studio: the URL token, the Host and the Origin.

The studio listens on the loopback address and answers only requests whose
path starts with ``/<token>/``, whose ``Host`` header names the server itself
(a page on another site cannot reach it by rebinding a DNS name; the IP
address a connection came in on is the server's own too, so ``--host
0.0.0.0`` answers other machines that use this one's IP), and which
come from no other origin (no cross-site requests, so no CSRF). POST bodies
must be JSON (a ``Content-Type`` of ``application/json``, read as RFC 9110
says: case-insensitive, parameters allowed), which a plain HTML form cannot
send. Everything else gets 403.
"""

from __future__ import annotations

import secrets
from collections.abc import Callable, Collection

from starlette.responses import PlainTextResponse, RedirectResponse
from starlette.types import ASGIApp, Receive, Scope, Send


def media_type(content_type: str) -> str:
    """The type/subtype of a Content-Type header, lowercased, without its parameters (RFC 9110, section 8.3.1).

    >>> media_type("Application/JSON; charset=utf-8"), media_type("application/jsonp"), media_type("text/plain;x=1")
    ('application/json', 'application/jsonp', 'text/plain')
    """
    return content_type.split(";", 1)[0].strip().lower()


class Guard:
    """ASGI middleware: refuse with 403 unless token, Host and Origin are the server's own."""

    def __init__(self, app: ASGIApp, token: str, allowed_hosts: Callable[[], Collection[str]]) -> None:
        self.app = app
        self.prefix = f"/{token}"
        self.allowed_hosts = allowed_hosts

    def refusal(self, scope: Scope) -> str | None:
        """Why the request is refused, or None when it may pass."""
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])}
        hosts = set(self.allowed_hosts())
        server = scope.get("server")
        if server and server[1] is not None:  # the address this connection came in on, as an IP literal
            address = f"[{server[0]}]" if ":" in str(server[0]) else str(server[0])
            hosts.add(f"{address}:{server[1]}".lower())
        if headers.get("host", "").lower() not in hosts:
            return "unknown Host header"
        origin = headers.get("origin")
        if origin is not None and origin.lower() not in {f"http://{h}" for h in hosts}:
            return "cross-origin request"
        if headers.get("sec-fetch-site", "same-origin") not in ("same-origin", "none"):
            return "cross-site request"
        path: str = scope.get("path", "")
        head = path[: len(self.prefix)]
        if not secrets.compare_digest(head.encode(), self.prefix.encode()) or path[len(self.prefix):len(self.prefix) + 1] not in ("", "/"):
            return "missing or wrong token"
        if scope.get("method") == "POST" and media_type(headers.get("content-type", "")) != "application/json":
            return "POST bodies must be JSON (Content-Type: application/json)"
        return None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        reason = self.refusal(scope)
        if reason is not None:
            await PlainTextResponse(f"403 forbidden: {reason}", status_code=403)(scope, receive, send)
            return
        if scope["path"] == self.prefix:  # the page's relative URLs need the trailing slash
            await RedirectResponse(f"{self.prefix}/")(scope, receive, send)
            return
        # ASGI: "path" keeps the full path, "root_path" names the mount point.
        await self.app({**scope, "root_path": scope.get("root_path", "") + self.prefix}, receive, send)
