"""Viterbi search over a transcript's HMM states, on acoustic scores computed once.

The transcript becomes one left-to-right graph of triphone HMMs (the
pocketsphinx en-us model's, :mod:`usdface.speech.acoustic_model`): each
word's pronunciations side by side, an optional silence before, between and
after the words. Senone scores are computed once per search, vectorised,
for the states the search reaches (:class:`StateScores`: a block of frames at
a time, the band of states within the beam). The frame loop is compiled
(``_viterbi.c``, arcs sorted by their target): each frame updates that band
and keeps it, and the best path is walked back from the end. With ``prefix``
the path may end after any word, so a piece cut from long audio takes just
the words it holds.

The same search over a loop of the context-independent phones is free phone
recognition (:func:`phone_loop`), the reference that tells whether a
transcript fits the audio. Times are in 10 ms frames; scores are natural-log
likelihoods.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .. import phonemes
from ..errors import SpeechEngineError
from ._viterbi import viterbi as _compiled_viterbi
from .acoustic_model import AcousticModel, load_model
from .sphinx import Phone

_SILENCE_PHONE = "SIL"
_LAST_STATE = 2  # the model's HMMs have three emitting states
# Log penalty of an optional silence between words, and of each phone in the
# free phone loop (the phone insertion penalty).
SILENCE_PENALTY = -20.0
PHONE_PENALTY = -8.0
# States further than this below the best (natural log) drop out of the search.
BEAM = 500.0
# State scores are computed per block of this many frames, for the states
# the block's first frame asks for and this many beyond.
SCORE_BLOCK = 128
SCORE_MARGIN = 96


@dataclass(frozen=True)
class _Unit:
    """One HMM in the graph: a phone of a word (``slot`` >= 0) or a silence (-1)."""

    phone: str
    word: str
    slot: int
    first_state: int


class _Builder:
    """Accumulates states and arcs; an arc from state -1 is a start of the path."""

    def __init__(self, model: AcousticModel) -> None:
        self.model = model
        self.senones: list[int] = []
        self.state_unit: list[int] = []
        self.units: list[_Unit] = []
        self.arcs: list[tuple[int, int, float]] = []
        self._topologies: dict[int, tuple[list[tuple[int, int, float]], list[tuple[int, float]]]] = {}

    def hmm(self, phone: str, left: str, right: str, position: str, word: str, slot: int) -> list[tuple[int, float]]:
        """Add one HMM (the triphone's in this context); returns its exits (state, log probability of leaving)."""
        tmat, senones = self.model.hmm(phone, left, right, position)
        return self._add(phone, tmat, senones, word, slot)

    def own_hmm(self, phone: str) -> list[tuple[int, float]]:
        """Add the context-independent phone's own HMM (no word); returns its exits."""
        index = self.model.phone_index(phone)
        senones = [int(v) for v in self.model.phone_senones[index]]
        return self._add(phone, int(self.model.phone_tmat[index]), senones, "", -1)

    def _add(self, phone: str, tmat: int, senones: Sequence[int], word: str, slot: int) -> list[tuple[int, float]]:
        first = len(self.senones)
        unit = len(self.units)
        self.units.append(_Unit(phone, word, slot, first))
        self.senones.extend(senones)
        self.state_unit.extend([unit] * len(senones))
        arcs, exits = self._topology(tmat, len(senones))
        self.arcs.extend((first + i, first + j, lp) for i, j, lp in arcs)
        return [(first + i, lp) for i, lp in exits]

    def _topology(self, tmat: int, states: int) -> tuple[list[tuple[int, int, float]], list[tuple[int, float]]]:
        """A transition matrix's arcs (from, to, log probability) and exits (from, log probability), once per matrix."""
        found = self._topologies.get(tmat)
        if found is None:
            table = self.model.transitions[tmat]
            arcs = [(i, j, float(table[i, j])) for i in range(states) for j in range(i, states) if np.isfinite(table[i, j])]
            exits = [(i, float(table[i, states])) for i in range(states) if np.isfinite(table[i, states])]
            found = self._topologies[tmat] = (arcs, exits)
        return found

    def enter(self, frontier: Sequence[tuple[int, float]], state: int, penalty: float = 0.0) -> None:
        self.arcs.extend((source, state, lp + penalty) for source, lp in frontier)

    def chain(self, phones: Sequence[str], left: str, right: str, word: str, slot: int,
              frontier: Sequence[tuple[int, float]]) -> list[tuple[int, float]]:
        """A word's HMMs one after another, entered from ``frontier``; returns the last one's exits."""
        exits = list(frontier)
        for index, phone in enumerate(phones):
            position = "s" if len(phones) == 1 else "b" if index == 0 else "e" if index == len(phones) - 1 else "i"
            before = phones[index - 1] if index else left
            after = phones[index + 1] if index + 1 < len(phones) else right
            first = len(self.senones)
            new_exits = self.hmm(phone, before, after, position, word, slot)
            self.enter(exits, first)
            exits = new_exits
        return exits


@dataclass(frozen=True)
class Graph:
    """A search graph: each state's senone, arcs sorted by target, where paths start and may end."""

    senones: np.ndarray  # (S,) senone id of each state
    state_unit: np.ndarray  # (S,) the HMM each state belongs to
    units: tuple[_Unit, ...]
    sources: np.ndarray  # (E,) arcs' source states, sorted by target
    targets: np.ndarray
    log_probs: np.ndarray
    segment_starts: np.ndarray  # (S,) first arc into each state
    initial: np.ndarray  # (S,) log probability of starting in each state (-inf: cannot)
    final: np.ndarray  # (S,) log probability of ending in each state (-inf: cannot)
    final_words: np.ndarray  # (S,) words said when the path ends in each state

    @classmethod
    def build(cls, builder: _Builder, starts: Sequence[tuple[int, float]],
              ends: Sequence[tuple[int, float, int]]) -> Graph:
        states = len(builder.senones)
        arcs = np.array([a for a in builder.arcs if a[0] >= 0], dtype=np.float64).reshape(-1, 3)
        order = np.lexsort((arcs[:, 0], arcs[:, 1]))
        arcs = arcs[order]
        targets = arcs[:, 1].astype(np.int64)
        starts_at = np.searchsorted(targets, np.arange(states))
        if np.any(np.bincount(targets, minlength=states) == 0):
            raise SpeechEngineError("search graph has a state with no way in")
        initial = np.full(states, -np.inf)
        for state, lp in starts:
            initial[state] = max(initial[state], lp)
        final = np.full(states, -np.inf)
        final_words = np.zeros(states, dtype=np.int64)
        for state, lp, words in ends:
            if lp > final[state]:
                final[state], final_words[state] = lp, words
        return cls(np.asarray(builder.senones, dtype=np.int64), np.asarray(builder.state_unit, dtype=np.int64),
                   tuple(builder.units), arcs[:, 0].astype(np.int64), targets, arcs[:, 2].copy(), starts_at,
                   initial, final, final_words)


def transcript_graph(pronunciations: Sequence[Sequence[Sequence[str]]], words: Sequence[str], prefix: bool = False,
                     model: AcousticModel | None = None) -> Graph:
    """The graph of ``words`` (each with its pronunciations, lists of pocketsphinx phones).

    An optional silence may come before the first word, between any two and
    after the last. Cross-word triphone contexts assume the words run on
    (the neighbour's phone), as in connected speech. With ``prefix`` the
    path may end after any word (or none).
    """
    model = model or load_model()
    builder = _Builder(model)
    frontier: list[tuple[int, float]] = [(-1, 0.0)]
    ends: list[tuple[int, float, int]] = []

    def silence(frontier: list[tuple[int, float]], penalty: float) -> list[tuple[int, float]]:
        first = len(builder.senones)
        exits = builder.hmm(_SILENCE_PHONE, _SILENCE_PHONE, _SILENCE_PHONE, "s", "", -1)
        builder.enter(frontier, first, penalty)
        return frontier + exits

    frontier = silence(frontier, 0.0)
    if prefix:
        ends.extend((s, lp, 0) for s, lp in frontier if s >= 0)
    for slot, (word, variants) in enumerate(zip(words, pronunciations)):
        left = pronunciations[slot - 1][0][-1] if slot else _SILENCE_PHONE
        right = pronunciations[slot + 1][0][0] if slot + 1 < len(words) else _SILENCE_PHONE
        exits: list[tuple[int, float]] = []
        for phones in variants:
            exits.extend(builder.chain(phones, left, right, word, slot, frontier))
        last = slot == len(words) - 1
        frontier = silence(exits, 0.0 if last else SILENCE_PENALTY)
        if prefix or last:
            ends.extend((s, lp, slot + 1) for s, lp in frontier)
    starts = [(target, lp) for source, target, lp in builder.arcs if source < 0]
    return Graph.build(builder, starts, ends)


def phone_loop(model: AcousticModel | None = None, entry_costs: Mapping[str, float] | None = None,
               own_hmms: bool = False) -> Graph:
    """Free recognition: any sequence of the context-independent phones and silence.

    Entering a phone costs its ``entry_costs`` (log; :data:`PHONE_PENALTY`
    for a phone not there). Each phone is its triphone between silences, or
    with ``own_hmms`` its own context-independent HMM.
    """
    model = model or load_model()
    builder = _Builder(model)
    costs = entry_costs or {}
    phones = [p for p in model.ci_phones if not p.startswith("+")]
    exits: list[tuple[int, float]] = []
    firsts = []
    for phone in phones:
        firsts.append(len(builder.senones))
        exits.extend(builder.own_hmm(phone) if own_hmms else builder.hmm(phone, _SILENCE_PHONE, _SILENCE_PHONE, "s", "", -1))
    for phone, first in zip(phones, firsts, strict=True):
        builder.enter(exits, first, costs.get(phone, PHONE_PENALTY))
    return Graph.build(builder, [(f, 0.0) for f in firsts], [(s, lp, 0) for s, lp in exits])


def search(graph: Graph, scores: StateScores | np.ndarray, beam: float = BEAM) -> tuple[np.ndarray, float]:
    """The best state per frame through ``graph`` given ``scores`` (T, S) per state, and the path's total.

    On a graph whose arcs all go forward, a frame updates only the states
    from the first within ``beam`` of the best to the last such plus the
    longest arc (states behind cannot come back, none further can be
    reached). The frame loop is compiled (``_viterbi.c``); it asks ``scores``
    for the states it reaches a block at a time. Raises
    :class:`SpeechEngineError` when no path fits the frames (fewer frames
    than the graph's shortest path).
    """
    readable = as_state_scores(scores)
    frames, states = readable.shape
    if frames == 0:
        raise SpeechEngineError("no frames to align")
    if not np.isfinite(graph.initial).any():
        raise SpeechEngineError("search graph has no start")
    forward = bool(np.all(graph.targets >= graph.sources))
    reach = int(np.max(graph.targets - graph.sources)) + 1 if forward else states
    bounds = np.append(graph.segment_starts, graph.sources.size).astype(np.int64)
    path = np.empty(frames, dtype=np.int64)
    total = _compiled_viterbi(np.ascontiguousarray(graph.sources, dtype=np.int64),
                              np.ascontiguousarray(graph.log_probs, dtype=np.float64), bounds,
                              np.ascontiguousarray(graph.initial, dtype=np.float64),
                              np.ascontiguousarray(graph.final, dtype=np.float64),
                              frames, float(beam), forward, reach, readable.block, path)
    if not np.isfinite(total):
        raise SpeechEngineError("no alignment fits the audio (too short for the words)")
    return path, float(total)


class StateScores:
    """(T, S) acoustic scores of a graph's states, computed when a search first asks for them.

    Each block of :data:`SCORE_BLOCK` frames is scored for the states its
    first frame asks for and :data:`SCORE_MARGIN` beyond, widened when a
    later frame asks for more; a search banded by its beam so costs what the
    band holds rather than the whole graph (a piece's words, or the words a
    prefix search is offered). ``offset`` is added to every score (an adapted
    feature transform's log Jacobian).
    """

    def __init__(self, graph: Graph, features: np.ndarray, model: AcousticModel | None = None, offset: float = 0.0) -> None:
        self._senones = graph.senones
        self._features = features
        self._model = model or load_model()
        self._offset = np.float32(offset)
        self.shape = (int(features.shape[0]), int(graph.senones.size))
        blocks = -(-self.shape[0] // SCORE_BLOCK)
        self._blocks: list[np.ndarray | None] = [None] * blocks
        self._spans = np.zeros((blocks, 2), dtype=np.int64)  # states scored in each block: [first, last)

    def block(self, frame: int, first: int, last: int) -> tuple[np.ndarray, int, int]:
        """The scored block holding states ``first`` to ``last`` at ``frame``: (scores, its first frame, its first state)."""
        index = frame // SCORE_BLOCK
        block, low = self._widen(index, first, last)
        return block, index * SCORE_BLOCK, low

    def at(self, frames: np.ndarray, states: np.ndarray) -> np.ndarray:
        """Scores of each (frame, state) pair."""
        out = np.empty(frames.size, dtype=np.float32)
        index = frames // SCORE_BLOCK
        for b in np.unique(index):
            chosen = np.flatnonzero(index == b)
            block, low = self._widen(int(b), int(states[chosen].min()), int(states[chosen].max()) + 1)
            out[chosen] = block[frames[chosen] - b * SCORE_BLOCK, states[chosen] - low]
        return out

    def dense(self) -> np.ndarray:
        """Every score, as a (T, S) array."""
        if not self.shape[0]:
            return np.empty(self.shape, dtype=np.float32)
        return np.concatenate([self._widen(b, 0, self.shape[1])[0] for b in range(len(self._blocks))])

    def _widen(self, index: int, first: int, last: int) -> tuple[np.ndarray, int]:
        """Block ``index`` scored for at least states ``first`` to ``last``: (its scores, its first state)."""
        block = self._blocks[index]
        low, high = (int(v) for v in self._spans[index])
        if block is not None and low <= first and last <= high:
            return block, low
        if block is None:
            low, high = first, first
            block = np.empty((min(SCORE_BLOCK, self.shape[0] - index * SCORE_BLOCK), 0), dtype=np.float32)
        new_low, new_high = min(low, first), max(high, min(last + SCORE_MARGIN, self.shape[1]))
        block = np.concatenate([self._score(index, new_low, low), block, self._score(index, high, new_high)], axis=1)
        self._blocks[index] = block
        self._spans[index] = new_low, new_high
        return block, new_low

    def _score(self, index: int, first: int, last: int) -> np.ndarray:
        frames = self._features[index * SCORE_BLOCK:(index + 1) * SCORE_BLOCK]
        used, inverse = np.unique(self._senones[first:last], return_inverse=True)
        scores = self._model.senone_scores(frames, used)[:, inverse]
        scores += self._offset
        return scores


class _DenseScores:
    """Scores given as a (T, S) array, read through :class:`StateScores`'s interface."""

    def __init__(self, scores: np.ndarray) -> None:
        self._scores = np.ascontiguousarray(scores, dtype=np.float32)
        self.shape = self._scores.shape

    def block(self, frame: int, first: int, last: int) -> tuple[np.ndarray, int, int]:
        return self._scores, 0, 0

    def at(self, frames: np.ndarray, states: np.ndarray) -> np.ndarray:
        return self._scores[frames, states]


def as_state_scores(scores: StateScores | np.ndarray) -> StateScores | _DenseScores:
    """``scores`` as something a search reads rows of: a (T, S) array is wrapped."""
    return scores if isinstance(scores, (StateScores, _DenseScores)) else _DenseScores(scores)


def state_scores(graph: Graph, features: np.ndarray, model: AcousticModel | None = None, offset: float = 0.0) -> StateScores:
    """The graph's state scores for the model features, computed as a search asks (:class:`StateScores`)."""
    return StateScores(graph, features, model, offset)


def phones_of_path(graph: Graph, path: np.ndarray, scores: StateScores | np.ndarray) -> list[Phone]:
    """The path as phones: frames, acoustic score, word, and the frames of the first and last states."""
    units = graph.state_unit[path]
    changes = np.flatnonzero(np.diff(units)) + 1
    bounds = np.concatenate(([0], changes, [path.size]))
    frame_scores = as_state_scores(scores).at(np.arange(path.size), path)
    phones = []
    for start, end in zip(bounds[:-1], bounds[1:]):
        unit = graph.units[units[start]]
        offsets = path[start:end] - unit.first_state
        phoneme = phonemes.from_pocketsphinx(unit.phone)
        phones.append(Phone(phoneme, int(start), int(end), float(frame_scores[start:end].sum()), unit.word, unit.slot,
                            int(np.count_nonzero(offsets == 0)), int(np.count_nonzero(offsets == _LAST_STATE))))
    return phones


def words_said(graph: Graph, path: np.ndarray) -> int:
    """How many words the path says (the words before its final state)."""
    return int(graph.final_words[path[-1]])
