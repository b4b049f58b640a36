"""Running the studio: a uvicorn server on a local port, in a thread or in the foreground."""

from __future__ import annotations

import ipaddress
import logging
import os
import secrets
import socket
import threading
import time
from collections.abc import Callable

import uvicorn

from ..errors import OutputError
from .app import create_app
from .guard import Guard
from .session import ShotSession

log = logging.getLogger(__name__)
LOOPBACK = "127.0.0.1"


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


class Studio:
    """One shot served to the browser: ``Studio(shot).start()`` returns its URL (token included)."""

    def __init__(self, shot: str | os.PathLike[str], host: str = LOOPBACK, port: int = 0) -> None:
        self.session = ShotSession(shot)
        self.host = host
        self.port = port
        if not is_loopback(host):
            log.warning("the studio will listen on %s: anyone who can reach this machine and has the URL can edit the shot", host)
        self.token = secrets.token_urlsafe(18)
        self._hosts: frozenset[str] = frozenset()
        self.app: Guard = create_app(self.session, self.token, lambda: self._hosts)
        self._server: uvicorn.Server | None = None
        self._thread: threading.Thread | None = None
        self._socket: socket.socket | None = None

    @property
    def url(self) -> str:
        """The page's address, token included."""
        shown = "localhost" if self.host in (LOOPBACK, "localhost") else self.host
        name = f"[{shown}]" if ":" in shown else shown
        return f"http://{name}:{self.port}/{self.token}/"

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
        if self.host in ("0.0.0.0", "::"):
            names |= {socket.gethostname().lower(), socket.getfqdn().lower()}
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

    def run(self, on_ready: Callable[[str], None] | None = None) -> None:
        """Serve in this thread until interrupted (Ctrl+C)."""
        server, sock = self._bind()
        if on_ready is not None:
            on_ready(self.url)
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


def serve(shot: str | os.PathLike[str], host: str = LOOPBACK, port: int = 0, open_browser: bool = True,
          on_ready: Callable[[str], None] | None = None) -> None:
    """Open ``shot`` in the studio and serve it until interrupted."""
    import webbrowser

    def ready(url: str) -> None:
        if on_ready is not None:
            on_ready(url)
        if open_browser:
            threading.Timer(0.3, webbrowser.open, args=(url,)).start()

    Studio(shot, host=host, port=port).run(ready)
