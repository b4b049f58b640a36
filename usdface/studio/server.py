"""Running the studio: a uvicorn server on a local port, in a thread or in the foreground.

One studio serves one shot, or several (one per voice of a scene) as tracks
0, 1, ... on one timeline; each keeps its own edits.usda, version and undo.
"""

from __future__ import annotations

import ipaddress
import logging
import os
import secrets
import socket
import threading
import time
from collections.abc import Callable, Sequence

import uvicorn

from ..errors import OptionError, OutputError
from .app import create_app
from .guard import Guard
from .session import ShotSession

log = logging.getLogger(__name__)
LOOPBACK = "127.0.0.1"
WILDCARDS = ("0.0.0.0", "::", "")


def is_loopback(host: str) -> bool:
    """Whether ``host`` only accepts connections from this machine.

    >>> is_loopback("127.0.0.1"), is_loopback("localhost"), is_loopback("0.0.0.0")
    (True, True, False)
    """
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


Shots = str | os.PathLike[str] | Sequence[str | os.PathLike[str]]


def _sessions(shots: Shots) -> list[ShotSession]:
    listed = [shots] if isinstance(shots, (str, os.PathLike)) else list(shots)
    if not listed:
        raise OptionError("the studio needs at least one shot")
    sessions = [ShotSession(shot) for shot in listed]
    folders = [s.paths.folder for s in sessions]
    twice = sorted({f.name for f in folders if folders.count(f) > 1})
    if twice:
        raise OptionError(f"the shot {', '.join(twice)} is given twice; give each voice's shot once")
    return sessions


class Studio:
    """Shots served to the browser: ``Studio(shot).start()`` (or ``Studio([shot_a, shot_b])``) returns the URL (token included)."""

    def __init__(self, shots: Shots, host: str = LOOPBACK, port: int = 0) -> None:
        self.sessions = _sessions(shots)
        self.host = host
        self.port = port
        if not is_loopback(host):
            log.warning("the studio will listen on %s: anyone who can reach this machine and has the URL can edit the shot", host)
        self.token = secrets.token_urlsafe(18)
        self._hosts: frozenset[str] = frozenset()
        self.app: Guard = create_app(self.sessions, self.token, lambda: self._hosts)
        self._server: uvicorn.Server | None = None
        self._thread: threading.Thread | None = None
        self._socket: socket.socket | None = None

    @property
    def session(self) -> ShotSession:
        """The first track's session (the only one for a single shot)."""
        return self.sessions[0]

    @property
    def url(self) -> str:
        """The page's address, token included; for a wildcard bind (0.0.0.0, ::) this machine's loopback one."""
        if self.host in (LOOPBACK, "localhost"):
            shown = "localhost"
        elif self.host in WILDCARDS:
            shown = "::1" if ":" in self.host else LOOPBACK
        else:
            shown = self.host
        return self._url(shown)

    def _url(self, name: str) -> str:
        return f"http://{f'[{name}]' if ':' in name else name}:{self.port}/{self.token}/"

    def ready_lines(self) -> list[str]:
        """What ``usdface studio`` prints once it listens: the URL, then where else it answers."""
        lines = [f"usdface studio: {self.url}"]
        if self.host in WILDCARDS:
            lines.append(f"listening on {self.host or '0.0.0.0'} port {self.port} (every address of this machine); "
                         f"from another machine: {self._url(socket.gethostname().lower())}")
        elif not is_loopback(self.host):
            lines.append(f"listening on {self.host} port {self.port}")
        return lines

    def bind(self) -> str:
        """Open the listening socket (a free port when ``port`` is 0); returns the URL."""
        self._bind()
        return self.url

    def _bind(self) -> tuple[uvicorn.Server, socket.socket]:
        """Open the listening socket and make the server that will serve it; returns both."""
        family = socket.AF_INET6 if ":" in self.host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((self.host, self.port))
        except OSError as exc:
            sock.close()
            raise OutputError(f"the studio cannot listen on {self.host}:{self.port}: {exc.strerror}") from exc
        sock.listen(128)
        self._socket = sock
        self.port = sock.getsockname()[1]
        self._hosts = frozenset(self._host_names())
        config = uvicorn.Config(self.app, log_level="warning", access_log=False, lifespan="off")
        server = uvicorn.Server(config)
        self._server = server
        return server, sock

    def _host_names(self) -> set[str]:
        names = {"localhost", LOOPBACK, "[::1]"} if is_loopback(self.host) else {self.host.lower(), f"[{self.host}]", "localhost", LOOPBACK}
        if self.host in WILDCARDS:
            names |= {"[::1]", socket.gethostname().lower(), socket.getfqdn().lower()}
            try:
                names |= {str(info[4][0]) for info in socket.getaddrinfo(socket.gethostname(), None)}  # str: the stubs allow an int
            except OSError:
                pass
        return {f"{name}:{self.port}" for name in names}

    def start(self, timeout: float = 10.0) -> str:
        """Serve in a background thread; returns the URL once the server answers."""
        if self._server is None or self._socket is None:
            server, sock = self._bind()
        else:
            server, sock = self._server, self._socket
        url = self.url
        self._thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, name="usdface-studio", daemon=True)
        self._thread.start()
        deadline = time.monotonic() + timeout
        while not server.started:
            if not self._thread.is_alive() or time.monotonic() > deadline:
                raise OutputError(f"the studio did not start on {self.host}:{self.port}")
            time.sleep(0.02)
        return url

    def run(self, on_ready: Callable[[Studio], None] | None = None) -> None:
        """Serve in this thread until interrupted (Ctrl+C); ``on_ready`` is called once the socket listens."""
        server, sock = self._bind()
        if on_ready is not None:
            on_ready(self)
        server.run(sockets=[sock])

    def stop(self) -> None:
        """Stop a server started with :meth:`start` and close its socket."""
        if self._server is not None:
            self._server.should_exit = True
        if self._thread is not None:
            self._thread.join(timeout=10)
        if self._socket is not None:
            self._socket.close()

    def __enter__(self) -> Studio:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def serve(shots: Shots, host: str = LOOPBACK, port: int = 0, open_browser: bool = True,
          on_ready: Callable[[Studio], None] | None = None) -> None:
    """Open ``shots`` (one shot, or one per voice) in the studio and serve them until interrupted."""
    import webbrowser

    def ready(studio: Studio) -> None:
        if on_ready is not None:
            on_ready(studio)
        if open_browser:
            threading.Timer(0.3, webbrowser.open, args=(studio.url,)).start()

    Studio(shots, host=host, port=port).run(ready)
