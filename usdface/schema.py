"""Registration of the usdface schema plugin and the names it defines.

``import usdface`` calls :func:`register` before anything else touches USD,
because the schema registry is built once, on first use, from the plugins
known at that moment. Tools that never import usdface (usdview) find the
plugin through ``PXR_PLUGINPATH_NAME``; :func:`plugin_path_line` prints it.
"""

from __future__ import annotations

import logging
import os
from importlib import resources
from pathlib import Path

from .errors import SchemaError

log = logging.getLogger(__name__)

VISEME_TRACK = "UsdFaceVisemeTrack"
VISEME_MARKER = "UsdFaceVisemeMarker"
EXPRESSION_KEY = "UsdFaceExpressionKey"
WORD_EDIT = "UsdFaceWordEdit"
PRIM_TYPES = (VISEME_TRACK, VISEME_MARKER, EXPRESSION_KEY, WORD_EDIT)

PLUGIN_PATH_VARIABLE = "PXR_PLUGINPATH_NAME"


def plugin_dir() -> Path:
    """The folder holding ``plugInfo.json`` of the usdface schema."""
    folder = Path(str(resources.files("usdface.schemas")))
    if not (folder / "plugInfo.json").is_file():
        raise SchemaError(f"usdface schema plugin is incomplete: no plugInfo.json in {folder}")
    return folder


def register() -> None:
    """Register the schema plugin with USD (idempotent).

    Raises :class:`SchemaError` when USD's schema registry was already built
    without the usdface types (``pxr.Usd`` used before ``import usdface``
    in a process that does not set ``PXR_PLUGINPATH_NAME``).
    """
    from pxr import Plug, Usd

    Plug.Registry().RegisterPlugins(str(plugin_dir()))
    if Usd.SchemaRegistry().FindConcretePrimDefinition(VISEME_TRACK) is None:
        raise SchemaError(
            "USD's schema registry was built before the usdface schema was registered; "
            "import usdface before using pxr.Usd, or set "
            f"{plugin_path_line()}"
        )
    log.debug("registered usdface schema from %s", plugin_dir())


def plugin_path_line() -> str:
    """The shell line that lets usdview and other USD tools see the schema."""
    return f'export {PLUGIN_PATH_VARIABLE}="{plugin_dir()}${{{PLUGIN_PATH_VARIABLE}:+:${PLUGIN_PATH_VARIABLE}}}"'


def plugin_path_environment() -> dict[str, str]:
    """A copy of ``os.environ`` with the schema folder prepended to the plugin path."""
    env = dict(os.environ)
    existing = env.get(PLUGIN_PATH_VARIABLE)
    env[PLUGIN_PATH_VARIABLE] = str(plugin_dir()) + (os.pathsep + existing if existing else "")
    return env
