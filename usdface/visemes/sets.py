"""Viseme sets as data: a registry of the TOML files in ``visemes/data``.

Each set maps every canonical phoneme (and ``SIL``) to one of its visemes and
names, for every viseme, the Flemming–Dobbs 16 viseme that stands for it on a
face that only has fd16 shapes. A phone of any other language takes the
viseme of the English phoneme its articulatory features put it nearest
(:func:`usdface.ipa.face_phoneme`): bilabials close the lips, labiodentals
are FV, rounded vowels are rounded, and so on, in every set alike, with no
table per language. Sets are loaded lazily by name, like
colour-science's method registries; :func:`register_viseme_set` adds one from
a file of the same format.

>>> fd16 = viseme_set("fd16")
>>> fd16.phoneme_to_viseme["NG"], fd16.rest, fd16.closed
('EH', 'sil', 'MBP')
>>> convert("sapi21", "sapi22", "fd16")
'MBP'
>>> [viseme_set("madsen4").viseme_of(p) for p in ("ɓ", "y", "ʋ", "ʁ", "SIL")]
['closed', 'oval', 'FV', 'other', 'sil']
"""

from __future__ import annotations

import logging
import re
import tomllib
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from types import MappingProxyType

from .. import ipa
from ..errors import VisemeSetError
from ..phonemes import inventory
from ..track import SILENCE
from .reduction import BILABIALS

log = logging.getLogger(__name__)

BUILTIN_SETS = ("fd16", "fd10", "madsen4", "sapi22", "oculus15", "polly", "preston_blair", "rhubarb")
IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")

_registry: dict[str, Traversable | Path] = {}
_loaded: dict[str, VisemeSet] = {}


@dataclass(frozen=True, eq=False)
class VisemeSet:
    """One viseme set: its visemes (rest included) and how phonemes map onto them."""

    name: str
    title: str
    visemes: tuple[str, ...]
    rest: str
    phoneme_to_viseme: Mapping[str, str]
    representative_fd16: Mapping[str, str]
    provenance: str
    native: Mapping[str, str]

    @property
    def closed(self) -> str:
        """The viseme of the bilabials M, B, P (lips closed)."""
        return self.phoneme_to_viseme["M"]

    def viseme_of(self, phone: str) -> str:
        """The viseme of a canonical phoneme, ``SIL`` or an IPA phone (by its features)."""
        known = self.phoneme_to_viseme.get(phone)
        if known is not None:
            return known
        return self.phoneme_to_viseme[ipa.face_phoneme(phone)]

    def phonemes_of(self, viseme: str) -> tuple[str, ...]:
        """The phonemes that map to ``viseme``, typical one first."""
        self.check(viseme)
        return tuple(p for p, v in self.phoneme_to_viseme.items() if v == viseme)

    def check(self, viseme: str) -> str:
        """``viseme`` if it belongs to this set, else a :class:`VisemeSetError`."""
        if viseme not in self.visemes:
            raise VisemeSetError(f"unknown viseme {viseme!r} in set {self.name!r}: expected one of {' '.join(self.visemes)}")
        return viseme

    def from_native(self, label: str) -> str:
        """The viseme a vendor label names (e.g. SAPI ``"21"``, Polly ``"@"``)."""
        for viseme, native in self.native.items():
            if native == label:
                return viseme
        return self.check(label)


def viseme_sets() -> tuple[str, ...]:
    """The names of the registered viseme sets, built-in ones first."""
    _register_builtins()
    return tuple(_registry)


def viseme_set(name: str | VisemeSet) -> VisemeSet:
    """The registered set called ``name`` (a :class:`VisemeSet` is returned as is)."""
    if isinstance(name, VisemeSet):
        return name
    _register_builtins()
    if name not in _registry:
        raise VisemeSetError(f"unknown viseme set {name!r}: expected one of {', '.join(_registry)}")
    if name not in _loaded:
        loaded = load_viseme_set(_registry[name])
        if loaded.name != name:
            raise VisemeSetError(f"{_registry[name]} defines set {loaded.name!r}, registered as {name!r}")
        _loaded[name] = loaded
    return _loaded[name]


def register_viseme_set(path: str | Path) -> str:
    """Register the set defined by a TOML file (format of ``visemes/data``); returns its name."""
    loaded = load_viseme_set(path)
    _register_builtins()
    _registry[loaded.name] = Path(path)
    _loaded[loaded.name] = loaded
    return loaded.name


def convert(viseme: str, from_set: str | VisemeSet, to_set: str | VisemeSet) -> str:
    """The viseme of ``to_set`` that best stands for ``viseme`` of ``from_set``.

    To fd16 this is the source set's ``representative_fd16``. Otherwise it is
    the ``to_set`` viseme most of ``viseme``'s phonemes map to (ties go to
    the viseme of the first-listed, typical phoneme); rest maps to rest. For
    sets that merge whole fd16 groups (fd10, madsen4) this is exact.
    """
    source, target = viseme_set(from_set), viseme_set(to_set)
    source.check(viseme)
    if source.name == target.name:
        return viseme
    if viseme == source.rest:
        return target.rest
    if target.name == "fd16":
        return source.representative_fd16[viseme]
    votes = Counter(target.phoneme_to_viseme[p] for p in source.phonemes_of(viseme))
    best = max(votes.values())
    return next(target.phoneme_to_viseme[p] for p in source.phonemes_of(viseme) if votes[target.phoneme_to_viseme[p]] == best)


def load_viseme_set(path: str | Path | Traversable) -> VisemeSet:
    """Read and check one viseme-set TOML file."""
    path = Path(path) if isinstance(path, str) else path
    try:
        document = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise VisemeSetError(f"cannot read viseme set {path}: {error}") from error
    return _build(document, str(path))


def _build(document: dict, where: str) -> VisemeSet:
    try:
        name, rest = str(document["name"]), str(document["rest"])
        groups = {str(v): [str(p) for p in phonemes] for v, phonemes in document["visemes"].items()}
        representative = {str(k): str(v) for k, v in document["representative_fd16"].items()}
    except (KeyError, AttributeError, TypeError) as error:
        raise VisemeSetError(f"{where}: needs name, rest, [visemes] and [representative_fd16] ({error})") from error
    visemes = tuple(groups)
    for viseme in visemes:
        if not IDENTIFIER.match(viseme):
            raise VisemeSetError(f"{where}: viseme name {viseme!r} is not an identifier")
    if rest not in groups or groups[rest] != [SILENCE]:
        raise VisemeSetError(f"{where}: rest viseme {rest!r} must map exactly {SILENCE}")
    mapping: dict[str, str] = {}
    for viseme, phonemes in groups.items():
        for phoneme in phonemes:
            if phoneme in mapping:
                raise VisemeSetError(f"{where}: phoneme {phoneme} maps to both {mapping[phoneme]} and {viseme}")
            if phoneme not in inventory() and phoneme != SILENCE:
                raise VisemeSetError(f"{where}: {phoneme!r} (viseme {viseme}) is not a canonical phoneme")
            mapping[phoneme] = viseme
    missing = [p for p in (*inventory(), SILENCE) if p not in mapping]
    if missing:
        raise VisemeSetError(f"{where}: phonemes without a viseme: {' '.join(missing)}")
    if len({mapping[p] for p in BILABIALS}) != 1:
        raise VisemeSetError(f"{where}: M, B and P must share one (closed) viseme")
    _check_representatives(representative, visemes, rest, name, where)
    native = {v: str(document.get("native", {}).get(v, v)) for v in visemes}
    ordered = {p: mapping[p] for viseme in visemes for p in groups[viseme]}
    log.debug("loaded viseme set %s from %s", name, where)
    return VisemeSet(
        name=name,
        title=str(document.get("title", name)),
        visemes=visemes,
        rest=rest,
        phoneme_to_viseme=MappingProxyType(ordered),
        representative_fd16=MappingProxyType({v: representative[v] for v in visemes}),
        provenance=str(document.get("provenance", "")),
        native=MappingProxyType(native),
    )


def _check_representatives(representative: dict[str, str], visemes: tuple[str, ...], rest: str, name: str, where: str) -> None:
    if set(representative) != set(visemes):
        raise VisemeSetError(f"{where}: [representative_fd16] must name exactly the set's visemes")
    if representative[rest] != "sil":
        raise VisemeSetError(f"{where}: the rest viseme must be represented by fd16 'sil'")
    fd16 = set(visemes) if name == "fd16" else set(viseme_set("fd16").visemes)
    unknown = sorted(v for v in representative.values() if v not in fd16)
    if unknown:
        raise VisemeSetError(f"{where}: representatives that are not fd16 visemes: {' '.join(unknown)}")


def _register_builtins() -> None:
    if _registry:
        return
    data = resources.files(__package__) / "data"
    for name in BUILTIN_SETS:
        _registry[name] = data / f"{name}.toml"
