"""The PhotoFit landmarks: names, descriptions and Multi-PIE numbers (``data/photofit_landmarks.toml``).

>>> MULTI_PIE["chin"], LANDMARK_NAMES["noseTip"]
(8, 'tip of the nose')
>>> list(MULTI_PIE) == list(LANDMARK_NAMES)
True

The thesis: Tunde Adegbola, *Facial Animation and Speech Synthesis*, MS thesis, DigiPen Institute of Technology, 2008.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from importlib import resources
from types import MappingProxyType

_TABLE = tomllib.loads((resources.files("usdface.face") / "data" / "photofit_landmarks.toml").read_text(encoding="utf-8"))

#: The landmark names a landmarks file may use (the thesis's 11 PhotoFit points; left = the subject's left).
LANDMARK_NAMES: Mapping[str, str] = MappingProxyType({name: entry["description"] for name, entry in _TABLE["landmarks"].items()})

#: The Multi-PIE 68 number of each landmark (ICT-FaceKit's ``idx_to_landmark_verts`` and dlib's order).
MULTI_PIE: Mapping[str, int] = MappingProxyType({name: int(entry["multi_pie"]) for name, entry in _TABLE["landmarks"].items()})

#: Eyelid landmarks the adapted model carries (Multi-PIE numbers), for measuring a blink.
EYELIDS: Mapping[str, int] = MappingProxyType({name: int(number) for name, number in _TABLE["eyelids"].items()})
