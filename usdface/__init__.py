"""usdface: speech to facial animation authored as Pixar USD.

It follows Tunde Adegbola, *Facial Animation and Speech Synthesis*, MS thesis,
DigiPen Institute of Technology, 2008 (cited as "the thesis" throughout).

Importing the package registers the usdface USD schema plugin first, before
anything can build USD's schema registry without it.
"""

from __future__ import annotations

import logging

from . import schema as _schema
from ._version import __version__

_schema.register()

logging.getLogger(__name__).addHandler(logging.NullHandler())

__all__ = ["__version__", "render", "speak", "sync"]

_LAZY = {"speak": "pipeline", "sync": "pipeline", "ShotOptions": "pipeline"}


def __getattr__(name: str) -> object:
    """Import the heavy end-to-end API (speech engines, faces) on first use."""
    from importlib import import_module

    if name == "render":  # the review stage; the module itself is callable
        return import_module(".render", __name__)
    if name in _LAZY:
        return getattr(import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
