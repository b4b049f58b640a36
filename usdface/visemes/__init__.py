"""Visemes: viseme sets as data, markers from phonemes, the reduction pass, driving a face.

>>> viseme_sets()[:3]
('fd16', 'fd10', 'madsen4')
>>> convert("MBP", "fd16", "madsen4")
'closed'
"""

from __future__ import annotations

from .drive import drive_matrix, drive_weights
from .markers import VisemeMarker, markers_from_phonemes
from .reduction import ReductionRules, resolve_reduction
from .sets import VisemeSet, convert, load_viseme_set, register_viseme_set, viseme_set, viseme_sets

__all__ = [
    "ReductionRules",
    "VisemeMarker",
    "VisemeSet",
    "convert",
    "drive_matrix",
    "drive_weights",
    "load_viseme_set",
    "markers_from_phonemes",
    "register_viseme_set",
    "resolve_reduction",
    "viseme_set",
    "viseme_sets",
]
