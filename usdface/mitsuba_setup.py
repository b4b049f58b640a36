"""Choosing and loading a Mitsuba 3 variant that works on this machine.

Dr.Jit's LLVM backend needs libLLVM 16 or newer (older system copies abort
with "Cannot select fminimum"); :func:`configure_llvm` finds one and sets
``DRJIT_LIBLLVM_PATH`` before drjit or mitsuba is imported. :func:`load`
then picks the best variant - ``cuda_ad_rgb`` with a GPU, ``llvm_ad_rgb``
with a usable libLLVM, else ``scalar_rgb`` with a warning - and returns the
``mitsuba`` module set to it.
"""

from __future__ import annotations

import glob
import logging
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

from .errors import ConfigurationError

log = logging.getLogger(__name__)

MIN_LLVM_MAJOR = 16
LLVM_PATH_VARIABLE = "DRJIT_LIBLLVM_PATH"
VARIANT_PREFERENCE = ("cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb")

_LLVM_GLOBS = (
    "/usr/lib/*-linux-gnu/libLLVM*.so*",
    "/usr/lib/llvm-*/lib/libLLVM*.so*",
    "/usr/lib64/libLLVM*.so*",
    "/usr/local/lib/libLLVM*.so*",
    "/opt/homebrew/opt/llvm/lib/libLLVM*.dylib",
    "/usr/local/opt/llvm/lib/libLLVM*.dylib",
)
_LLVM_VERSION = re.compile(r"libLLVM(?:-|\.so\.|\.)?(\d+)")


@dataclass(frozen=True)
class LibLLVM:
    """A libLLVM shared library found on disk."""

    path: Path
    major: int


def llvm_major_version(path: str | os.PathLike[str]) -> int | None:
    """The LLVM major version encoded in a library file name, if any.

    >>> llvm_major_version("/usr/lib/x86_64-linux-gnu/libLLVM-19.so")
    19
    >>> llvm_major_version("libLLVM.so.19.1")
    19
    >>> llvm_major_version("libLLVM-14.0.6.so.1")
    14
    >>> llvm_major_version("libfoo.so") is None
    True
    """
    match = _LLVM_VERSION.search(Path(path).name)
    return int(match.group(1)) if match else None


def find_libllvm(patterns: tuple[str, ...] = _LLVM_GLOBS) -> LibLLVM | None:
    """The newest libLLVM with major version >= 16 on this machine, or None."""
    found: list[LibLLVM] = []
    for pattern in patterns:
        for name in glob.glob(pattern):
            major = llvm_major_version(name)
            if major is not None and major >= MIN_LLVM_MAJOR and os.path.isfile(name):
                found.append(LibLLVM(Path(name), major))
    if not found:
        return None
    # Newest major first; among equals prefer the shortest (unversioned) name.
    found.sort(key=lambda lib: (-lib.major, len(lib.path.name)))
    return found[0]


def configure_llvm() -> LibLLVM | None:
    """Point Dr.Jit at a usable libLLVM unless the user already chose one.

    Must run before ``drjit`` is imported; after that the setting is ignored
    and a warning says so.
    """
    chosen = os.environ.get(LLVM_PATH_VARIABLE)
    if chosen:
        major = llvm_major_version(chosen)
        return LibLLVM(Path(chosen), major or 0)
    library = find_libllvm()
    if library is None:
        log.warning(
            "no libLLVM >= %d found; Mitsuba's llvm variants are unavailable "
            "(on Debian: apt-get install libllvm19)",
            MIN_LLVM_MAJOR,
        )
        return None
    if "drjit" in sys.modules:
        log.warning("drjit was imported before %s could be set; LLVM may not load", LLVM_PATH_VARIABLE)
    os.environ[LLVM_PATH_VARIABLE] = str(library.path)
    return library


def available_variants() -> list[str]:
    """Variants of the installed Mitsuba that can run here, best first."""
    configure_llvm()
    import drjit as dr
    import mitsuba as mi

    compiled = set(mi.variants())
    usable = []
    for variant in VARIANT_PREFERENCE:
        if variant not in compiled:
            continue
        if variant.startswith("cuda") and not dr.has_backend(dr.JitBackend.CUDA):
            continue
        if variant.startswith("llvm") and not dr.has_backend(dr.JitBackend.LLVM):
            continue
        usable.append(variant)
    return usable


def load(variant: str | None = None) -> ModuleType:
    """Import mitsuba set to ``variant``, or to the best usable one.

    A forced ``variant`` that cannot run raises :class:`ConfigurationError`;
    falling back to ``scalar_rgb`` logs a warning, since it is about ten
    times slower than ``llvm_ad_rgb``.
    """
    usable = available_variants()
    import mitsuba as mi

    if variant is not None:
        if variant not in mi.variants():
            raise ConfigurationError(f"Mitsuba has no variant {variant!r}; compiled: {', '.join(mi.variants())}")
        if variant not in usable:
            raise ConfigurationError(
                f"Mitsuba variant {variant!r} cannot run here (usable: {', '.join(usable) or 'none'})"
            )
        chosen = variant
    elif usable:
        chosen = usable[0]
    else:
        raise ConfigurationError("no usable Mitsuba variant (need scalar_rgb at least)")
    if chosen == "scalar_rgb" and variant is None:
        log.warning(
            "Mitsuba falls back to scalar_rgb (no GPU, no libLLVM >= %d): renders are much slower",
            MIN_LLVM_MAJOR,
        )
    mi.set_variant(chosen)
    log.info("mitsuba variant %s", chosen)
    return mi
