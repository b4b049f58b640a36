"""Connecting to a Dask cluster, for the commands that can spread their work (render, batch)."""

from __future__ import annotations

import socket
from typing import TYPE_CHECKING

from .errors import ConfigurationError, OptionError, ServiceUnavailableError

if TYPE_CHECKING:
    from distributed import Client

CONNECT_TIMEOUT_S = 30
# The schedulers a command reaches: over TCP, at a host and port a plain connection can probe.
NETWORK_SCHEMES = ("tcp", "tls", "ws", "wss")


def dask_client(scheduler: str) -> Client:
    """A client of the Dask scheduler at ``scheduler`` (``tcp://host:8786``, or tls://, ws://, wss://).

    Raises :class:`ConfigurationError` without the ``distributed`` package,
    :class:`OptionError` for an address that is not one of those, and
    :class:`ServiceUnavailableError` when the scheduler does not answer: at
    once when nothing listens there, else after ``CONNECT_TIMEOUT_S``.
    """
    try:
        from distributed import Client
    except ImportError as exc:
        raise ConfigurationError("--scheduler needs the 'distributed' package (pip install distributed)") from exc
    _probe(scheduler)
    try:
        return Client(scheduler, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ServiceUnavailableError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from exc


def _probe(scheduler: str) -> None:
    """Check the address and open (and close) a TCP connection to it: Dask itself would retry until its timeout."""
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, location = parse_address(scheduler)
        if scheme not in NETWORK_SCHEMES:
            raise ValueError(f"the scheme is not one of {', '.join(f'{s}://' for s in NETWORK_SCHEMES)}")
        host, port = parse_host_port(location)
    except ValueError as exc:
        raise OptionError(f"--scheduler takes an address such as tcp://host:8786; got {scheduler!r} ({exc})") from None
    if not 0 < port < 65536:
        raise OptionError(f"--scheduler port must be within 1..65535; got {port}")
    try:
        socket.create_connection((host, port), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise ServiceUnavailableError(f"cannot reach the Dask scheduler at {scheduler}: {exc.strerror or exc}") from None
