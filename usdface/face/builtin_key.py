"""The cache key of the generic built-in head: it changes whenever the code or data the head is generated from changes.

Apart from :mod:`usdface.face.builtin`, so that checking whether the cached
built-in face asset is current (:mod:`usdface.face.builtin_asset`) reads
these files without importing the face model.
"""

from __future__ import annotations

import hashlib
from importlib import resources
from pathlib import Path

#: The modules (in this package) the generic head is generated from; builtin.py is the one that generates it.
_SOURCES = ("builtin_geometry.py", "builtin_targets.py", "model.py", "topology.py", "transfer.py", "../visemes/names.py", "builtin.py")
_DATA_FILES = ("builtin_head.toml", "builtin_sculpt.toml", "builtin_targets.toml")


def model_cache_key() -> str:
    """Changes whenever the code or data the head is generated from changes."""
    digest = hashlib.sha1()
    here = Path(__file__).parent
    for name in _SOURCES:
        digest.update((here / name).read_bytes())
    for name in _DATA_FILES:
        digest.update((resources.files("usdface.face") / "data" / name).read_bytes())
    return f"builtin-{digest.hexdigest()[:20]}"
