"""The studio's HTTP routes (a Starlette app) over the :class:`ShotSession` of each track.

``GET /`` the page, ``/static/...`` its scripts (vendored, nothing from the
network), ``/api/state`` the composed shot, ``/api/audio`` the dialogue,
``/api/face.glb`` the face as glTF 2.0 binary with its morph targets,
``/api/export?format=NAME`` the shot in an interchange format (a download;
nothing is written); ``POST /api/edit``, ``/api/undo``, ``/api/redo`` change
``edits.usda`` (and ``track.usda`` for the options), ``/api/reload`` drops
the undo history. Several shots (one per voice) are tracks 0, 1, ...: a GET
names its track with ``?track=N``, a POST with a ``"track"`` field; both
default to 0. Every POST carries the ``version`` of edits.usda it was made
against; a stale one is answered 409. A body over ``MAX_BODY_BYTES`` is answered 413 without being
read; one that is not a JSON object (or nests too deeply to parse) 400.
:class:`~usdface.studio.guard.Guard` wraps it all.
"""

from __future__ import annotations

import json
import logging
import re
from collections.abc import Callable, Collection, Sequence
from importlib import resources
from typing import Any
from urllib.parse import quote

from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from ..errors import EditConflictError, EditError, InputLimitError, UsdFaceError
from .guard import Guard
from .session import ShotSession

log = logging.getLogger(__name__)
STATIC = resources.files("usdface.studio") / "static"
NO_STORE = {"Cache-Control": "no-store"}
# The largest request body read: an edit is a few hundred bytes.
MAX_BODY_BYTES = 1_000_000
# An interchange format's name (usdface.interchange.registry): letters, digits and dashes, never a path.
_FORMAT_NAME = re.compile(r"[a-z0-9][a-z0-9-]{0,39}")


class BodyTooLargeError(InputLimitError):
    """A request body is over MAX_BODY_BYTES (answered 413)."""


def _error(exc: Exception, session: ShotSession | None) -> JSONResponse:
    status = 413 if isinstance(exc, BodyTooLargeError) else 409 if isinstance(exc, EditConflictError) else 400
    message = session.public(str(exc)) if session is not None else str(exc)
    version = session.version() if session is not None else None
    return JSONResponse({"error": message, "conflict": status == 409, "version": version}, status_code=status, headers=NO_STORE)


def _track(value: object, count: int, query: bool = False) -> int:
    """The track a request names (a query string's digits, or a JSON integer in a body), 0 when it names none."""
    if value is None:
        return 0
    if query and isinstance(value, str) and value.isascii() and value.isdigit() and len(value) < 6:
        value = int(value)
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value < count:
        shown = repr(value)[:40]
        known = "track 0" if count == 1 else f"tracks 0 to {count - 1}"
        raise EditError(f"the studio has {known}; the request named track {shown}")
    return value


async def _read_limited(request: Request) -> bytes:
    """The request body, refused before reading when its Content-Length is over the limit, and while streaming."""
    declared = request.headers.get("content-length")
    if declared is not None:
        if not (declared.isascii() and declared.isdigit()):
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


def attachment(filename: str) -> str:
    """A Content-Disposition for a download called ``filename``: an ASCII name, and the exact one as RFC 6266 allows.

    >>> print(attachment('café "1".pgo'))
    attachment; filename="caf_1_.pgo"; filename*=UTF-8''caf%C3%A9%20%221%22.pgo
    """
    plain = re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9._-]", "_", filename))
    return f'attachment; filename="{plain}"; filename*=UTF-8\'\'{quote(filename, safe="")}'


def track_names(sessions: Sequence[ShotSession]) -> list[str]:
    """What the page calls each track: its shot folder's name, with the folder above when two share one."""
    names = [s.paths.folder.name for s in sessions]
    return [f"{s.paths.folder.parent.name}/{name}" if names.count(name) > 1 else name for s, name in zip(sessions, names)]


def create_app(sessions: Sequence[ShotSession], token: str, allowed_hosts: Callable[[], Collection[str]]) -> Guard:
    """The guarded ASGI app serving ``sessions`` (track 0, 1, ...) under ``/<token>/`` to ``allowed_hosts``."""
    names = track_names(sessions)

    def of(request: Request) -> tuple[int, ShotSession]:
        index = _track(request.query_params.get("track"), len(sessions), query=True)
        return index, sessions[index]

    def tracked(index: int, reply: dict[str, Any]) -> dict[str, Any]:
        return {**reply, "track": index, "tracks": names}

    async def index(request: Request) -> Response:
        return FileResponse(str(STATIC / "index.html"), headers=NO_STORE)

    async def state(request: Request) -> Response:
        session = None
        try:
            number, session = of(request)
            return JSONResponse(tracked(number, await run_in_threadpool(session.state)), headers=NO_STORE)
        except UsdFaceError as exc:
            return _error(exc, session)

    async def audio(request: Request) -> Response:
        try:
            _, session = of(request)
        except UsdFaceError as exc:
            return _error(exc, None)
        path = session.audio_path()
        if path is None:
            return JSONResponse({"error": "the shot's /Shot/Audio file is missing"}, status_code=404)
        return FileResponse(str(path), headers=NO_STORE)

    async def face_glb(request: Request) -> Response:
        session = None
        try:
            _, session = of(request)
            data = await run_in_threadpool(session.face_glb)
        except EditError as exc:
            return _error(exc, session)
        except (ImportError, UsdFaceError) as exc:
            shown = session.public(str(exc)) if session is not None else str(exc)
            return JSONResponse({"error": f"the face cannot be sent as glTF: {shown}"}, status_code=503)
        return Response(data, media_type="model/gltf-binary")

    async def export(request: Request) -> Response:
        session = None
        name = request.query_params.get("format", "")
        try:
            _, session = of(request)
            if not _FORMAT_NAME.fullmatch(name):
                raise EditError("export needs ?format= with the name of a format (see the export menu), not a path")
            data, filename = await run_in_threadpool(session.export, name)
        except UsdFaceError as exc:
            return _error(exc, session)
        except Exception as exc:  # a converter's own failure: said as JSON the page can show, still a 500
            log.exception("the %s export failed", name)
            shown = session.public(str(exc)) if session is not None else str(exc)
            return JSONResponse({"error": f"the {name} export failed: {shown}"}, status_code=500, headers=NO_STORE)
        headers = {**NO_STORE, "Content-Disposition": attachment(filename)}
        return Response(data, media_type="application/octet-stream", headers=headers)

    def change(call: Callable[[ShotSession, dict[str, Any]], dict[str, Any]]) -> Callable[[Request], Any]:
        async def endpoint(request: Request) -> Response:
            session = None
            try:
                body = await _body(request)
                number = _track(body.get("track"), len(sessions))
                session = sessions[number]
                return JSONResponse(tracked(number, await run_in_threadpool(call, session, body)), headers=NO_STORE)
            except UsdFaceError as exc:
                return _error(exc, session)

        return endpoint

    routes = [
        Route("/", index),
        Route("/api/state", state),
        Route("/api/audio", audio),
        Route("/api/face.glb", face_glb),
        Route("/api/export", export),
        Route("/api/edit", change(lambda s, body: s.edit(body.get("action"), body["version"])), methods=["POST"]),
        Route("/api/undo", change(lambda s, body: s.undo(body["version"])), methods=["POST"]),
        Route("/api/redo", change(lambda s, body: s.redo(body["version"])), methods=["POST"]),
        Route("/api/reload", change(lambda s, body: s.reload()), methods=["POST"]),
        Mount("/static", StaticFiles(directory=str(STATIC))),
    ]
    return Guard(Starlette(routes=routes), token, allowed_hosts)
