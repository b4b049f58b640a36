"""usdface: speech to facial animation authored as Pixar USD.

Importing the package registers the usdface USD schema plugin first, before
anything can build USD's schema registry without it.
"""

from __future__ import annotations

import logging
from importlib import metadata

from . import schema as _schema

_schema.register()

logging.getLogger(__name__).addHandler(logging.NullHandler())

try:
    __version__ = metadata.version("usdface")
except metadata.PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0"

__all__ = ["__version__"]
