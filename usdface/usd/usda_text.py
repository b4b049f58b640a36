"""Prims formatted as USDA text directly, for layers of thousands of small prims.

Authoring through Sdf costs some 15–20 µs per attribute (a C++ spec for each,
then Sdf's text writer); the generated track of a 10-minute line has tens of
thousands of them. :func:`prim_text` formats a ``def`` prim whose attributes
have the simple value types of :data:`SIMPLE_TYPES` as Sdf's writer lays it
out (four-space indents, values written to round-trip exactly), and
:func:`with_children` puts such prims under the last prim of a layer that Sdf
exported, so the layer's own metadata and prims are still written by Sdf.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence

SIMPLE_TYPES = frozenset({"double", "float", "int", "string", "token", "token[]"})
INDENT = "    "

_SPECIAL = re.compile(r'[\\"\x00-\x1f\x7f]')
_ESCAPES = {"\\": "\\\\", '"': '\\"', "\n": "\\n", "\r": "\\r", "\t": "\\t"}
# How Sdf ends a layer whose last prim is a child of its last root prim.
_NESTED_END = f"{INDENT}}}\n}}\n\n"


def quoted(text: str) -> str:
    r"""``text`` as a USDA string literal (C escapes for quotes, backslashes and control characters).

    >>> print(quoted('say "hi"\n'))
    "say \"hi\"\n"
    """
    if not _SPECIAL.search(text):
        return f'"{text}"'
    return '"' + _SPECIAL.sub(lambda m: _ESCAPES.get(m.group(), f"\\x{ord(m.group()):02x}"), text) + '"'


def number(value: float) -> str:
    """A float as USDA text that reads back to the same value; whole numbers without ``.0``, as Sdf writes them.

    >>> number(0.1), number(2.0), number(1e-7)
    ('0.1', '2', '1e-07')
    """
    text = repr(float(value))
    return text[:-2] if text.endswith(".0") else text


def value_text(type_name: str, value: object) -> str:
    """``value`` of USDA type ``type_name`` (one of :data:`SIMPLE_TYPES`) as USDA text."""
    if type_name in ("string", "token"):
        return quoted(str(value))
    if type_name == "token[]":
        return "[" + ", ".join(quoted(str(item)) for item in value) + "]"  # type: ignore[attr-defined]
    if type_name == "int":
        return str(int(value))  # type: ignore[call-overload]
    if type_name in ("double", "float"):
        return number(value)  # type: ignore[arg-type]
    raise ValueError(f"{type_name!r} is not one of the simple USDA types {sorted(SIMPLE_TYPES)}")


def prim_text(type_name: str, name: str, attributes: Iterable[tuple[str, str, object]], depth: int) -> str:
    """A ``def`` prim at nesting ``depth`` with (attribute, USDA type, value) in the order given, no trailing newline.

    >>> print(prim_text("Marker", "m0", [("start", "double", 1.0), ("viseme", "token", "AA")], 0))
    def Marker "m0"
    {
        double start = 1
        token viseme = "AA"
    }
    """
    outer = INDENT * depth
    inner = outer + INDENT
    lines = [f'{outer}def {type_name} "{name}"', f"{outer}{{"]
    lines += [f"{inner}{value_type} {attribute} = {value_text(value_type, value)}" for attribute, value_type, value in attributes]
    lines.append(f"{outer}}}")
    return "\n".join(lines)


def with_children(layer_text: str, children: Sequence[str]) -> str | None:
    """Sdf's text of a layer whose last prim is a child of its last root prim, with ``children`` (prims at depth 2) under it.

    None when the text does not end the way Sdf lays such a layer out.
    """
    if not layer_text.endswith(_NESTED_END):
        return None
    if not children:
        return layer_text
    body = "\n\n".join(children)
    return f"{layer_text[: -len(_NESTED_END)]}\n{body}\n{_NESTED_END}"
