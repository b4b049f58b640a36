"""The studio's HTTP routes (a Starlette app) over one :class:`ShotSession`.

``GET /`` the page, ``/static/...`` its scripts (vendored, nothing from the
network), ``/api/state`` the composed shot, ``/api/audio`` the dialogue,
``/api/face.glb`` the face as glTF 2.0 binary with its morph targets;
``POST /api/edit``, ``/api/undo``, ``/api/redo`` change ``edits.usda``. Every
POST carries the ``version`` of edits.usda it was made against; a stale one
is answered 409. A body over ``MAX_BODY_BYTES`` is answered 413 without being
read; one that is not a JSON object (or nests too deeply to parse) 400.
:class:`~usdface.studio.guard.Guard` wraps it all.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Collection
from importlib import resources
from typing import Any

from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from ..errors import EditConflictError, EditError, InputLimitError, UsdFaceError
from .guard import Guard
from .session import ShotSession

STATIC = resources.files("usdface.studio") / "static"
NO_STORE = {"Cache-Control": "no-store"}
# The largest request body read: an edit is a few hundred bytes.
MAX_BODY_BYTES = 1_000_000


class BodyTooLargeError(InputLimitError):
    """A request body is over MAX_BODY_BYTES (answered 413)."""


def _error(exc: Exception, session: ShotSession) -> JSONResponse:
    status = 413 if isinstance(exc, BodyTooLargeError) else 409 if isinstance(exc, EditConflictError) else 400
    return JSONResponse({"error": str(exc), "conflict": status == 409, "version": session.version()}, status_code=status, headers=NO_STORE)


async def _read_limited(request: Request) -> bytes:
    """The request body, refused before reading when its Content-Length is over the limit, and while streaming."""
    declared = request.headers.get("content-length")
    if declared is not None:
        if not declared.isdigit():
            raise EditError(f"the Content-Length header {declared[:40]!r} is not a number of bytes")
        if int(declared) > MAX_BODY_BYTES:
            raise BodyTooLargeError(f"the request body is {int(declared):,} bytes; the studio reads at most {MAX_BODY_BYTES:,}")
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > MAX_BODY_BYTES:
            raise BodyTooLargeError(f"the request body is over {MAX_BODY_BYTES:,} bytes, the most the studio reads")
        chunks.append(chunk)
    return b"".join(chunks)


async def _body(request: Request) -> dict[str, Any]:
    data = await _read_limited(request)
    try:
        body = json.loads(data)
    except (ValueError, UnicodeDecodeError, RecursionError):
        body = None
    if not isinstance(body, dict) or not isinstance(body.get("version"), str):
        raise EditError("the request must be a JSON object with the edits.usda 'version' it was made against")
    return body


def create_app(session: ShotSession, token: str, allowed_hosts: Callable[[], Collection[str]]) -> Guard:
    """The guarded ASGI app serving ``session`` under ``/<token>/`` to ``allowed_hosts``."""
    async def index(request: Request) -> Response:
        return FileResponse(str(STATIC / "index.html"), headers=NO_STORE)

    async def state(request: Request) -> Response:
        try:
            return JSONResponse(await run_in_threadpool(session.state), headers=NO_STORE)
        except UsdFaceError as exc:
            return _error(exc, session)

    async def audio(request: Request) -> Response:
        path = session.audio_path()
        if path is None:
            return JSONResponse({"error": "the shot's /Shot/Audio file is missing"}, status_code=404)
        return FileResponse(str(path), headers=NO_STORE)

    async def face_glb(request: Request) -> Response:
        try:
            data = await run_in_threadpool(session.face_glb)
        except (ImportError, UsdFaceError) as exc:
            return JSONResponse({"error": f"the face cannot be sent as glTF: {exc}"}, status_code=503)
        return Response(data, media_type="model/gltf-binary")

    def change(method: Callable[..., dict[str, Any]], with_action: bool) -> Callable[[Request], Any]:
        async def endpoint(request: Request) -> Response:
            try:
                body = await _body(request)
                args = (body.get("action"), body["version"]) if with_action else (body["version"],)
                return JSONResponse(await run_in_threadpool(method, *args), headers=NO_STORE)
            except UsdFaceError as exc:
                return _error(exc, session)

        return endpoint

    routes = [
        Route("/", index),
        Route("/api/state", state),
        Route("/api/audio", audio),
        Route("/api/face.glb", face_glb),
        Route("/api/edit", change(session.edit, True), methods=["POST"]),
        Route("/api/undo", change(session.undo, False), methods=["POST"]),
        Route("/api/redo", change(session.redo, False), methods=["POST"]),
        Mount("/static", StaticFiles(directory=str(STATIC))),
    ]
    return Guard(Starlette(routes=routes), token, allowed_hosts)
