"""Matching two long, nearly equal symbol sequences in linear time.

:class:`difflib.SequenceMatcher` is quadratic in the sequences' length; the
sequences matched here (the phonemes an engine spoke against those of the
text's words) run in the same order, so they are matched window by window,
each window of ``a`` against ``b`` from where the last match ended.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterator, Sequence


def matched_pairs(a: Sequence[str], b: Sequence[str], window: int = 1000) -> Iterator[tuple[int, int]]:
    """(index in ``a``, index in ``b``) of each matched element, both increasing.

    >>> list(matched_pairs(["HH", "AH", "L", "OW"], ["HH", "EH", "L", "OW"]))
    [(0, 0), (2, 2), (3, 3)]
    """
    a_start = b_start = 0
    while a_start < len(a):
        a_end = min(a_start + window, len(a))
        b_end = min(b_start + window + window // 2, len(b))
        matcher = difflib.SequenceMatcher(None, a[a_start:a_end], b[b_start:b_end], autojunk=False)
        matched_to = b_start
        for block in matcher.get_matching_blocks():
            for offset in range(block.size):
                yield a_start + block.a + offset, b_start + block.b + offset
            if block.size:
                matched_to = b_start + block.b + block.size
        a_start, b_start = a_end, matched_to
