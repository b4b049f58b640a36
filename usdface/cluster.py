"""Connecting to a Dask cluster, for the commands that can spread their work (render, batch)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .errors import ConfigurationError, UsdFaceError

if TYPE_CHECKING:
    from distributed import Client

CONNECT_TIMEOUT_S = 30


def dask_client(scheduler: str, unreachable: type[UsdFaceError]) -> Client:
    """A client of the Dask scheduler at ``scheduler`` (``tcp://host:8786``).

    Raises :class:`ConfigurationError` without the ``distributed`` package and
    ``unreachable`` (the caller's error class) when the scheduler does not answer.
    """
    try:
        from distributed import Client
    except ImportError as exc:
        raise ConfigurationError("--scheduler needs the 'distributed' package (pip install distributed)") from exc
    try:
        return Client(scheduler, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise unreachable(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from exc
