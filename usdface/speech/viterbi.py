"""Viterbi search over a transcript's HMM states, on acoustic scores computed once.

The transcript becomes one left-to-right graph of triphone HMMs (the
pocketsphinx en-us model's, :mod:`usdface.speech.acoustic_model`): each
word's pronunciations side by side, an optional silence before, between and
after the words. Every frame's senone scores are computed once per search,
vectorised, for the senones the graph uses; the search then keeps one score per state
and frame (arcs sorted by their target, so a frame is a gather, an add and a
segmented maximum) and walks back the best path. With ``prefix`` the path may
end after any word, so a piece cut from long audio takes just the words it
holds.

The same search over a loop of the context-independent phones is free phone
recognition (:func:`phone_loop`), the reference that tells whether a
transcript fits the audio. Times are in 10 ms frames; scores are natural-log
likelihoods.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .. import phonemes
from ..errors import SpeechEngineError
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

    def hmm(self, phone: str, left: str, right: str, position: str, word: str, slot: int) -> list[tuple[int, float]]:
        """Add one HMM; returns its exits (state, log probability of leaving)."""
        tmat, senones = self.model.hmm(phone, left, right, position)
        first = len(self.senones)
        unit = len(self.units)
        self.units.append(_Unit(phone, word, slot, first))
        self.senones.extend(senones)
        self.state_unit.extend([unit] * len(senones))
        table = self.model.transitions[tmat]
        exits = []
        for i in range(len(senones)):
            for j in range(i, len(senones)):
                if np.isfinite(table[i, j]):
                    self.arcs.append((first + i, first + j, float(table[i, j])))
            if np.isfinite(table[i, len(senones)]):
                exits.append((first + i, float(table[i, len(senones)])))
        return exits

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


def phone_loop(model: AcousticModel | None = None) -> Graph:
    """Free recognition: any sequence of the context-independent phones and silence."""
    model = model or load_model()
    builder = _Builder(model)
    phones = [p for p in model.ci_phones if not p.startswith("+")]
    exits: list[tuple[int, float]] = []
    firsts = []
    for phone in phones:
        firsts.append(len(builder.senones))
        exits.extend(builder.hmm(phone, _SILENCE_PHONE, _SILENCE_PHONE, "s", "", -1))
    for first in firsts:
        builder.enter(exits, first, PHONE_PENALTY)
    return Graph.build(builder, [(f, 0.0) for f in firsts], [(s, lp, 0) for s, lp in exits])


def search(graph: Graph, scores: np.ndarray, beam: float = BEAM) -> tuple[np.ndarray, float]:
    """The best state per frame through ``graph`` given ``scores`` (T, S) per state, and the path's total.

    On a graph whose arcs all go forward, a frame updates only the states
    from the first within ``beam`` of the best to the last such plus the
    longest arc (states behind cannot come back, none further can be
    reached). Raises :class:`SpeechEngineError` when no path fits the frames
    (fewer frames than the graph's shortest path).
    """
    frames, states = scores.shape
    if frames == 0:
        raise SpeechEngineError("no frames to align")
    sources, log_probs, starts = graph.sources, graph.log_probs, graph.segment_starts
    arc_ends = np.append(starts[1:], sources.size)
    forward = bool(np.all(graph.targets >= sources))
    reach = int(np.max(graph.targets - sources)) + 1 if forward else states
    # each frame's scores less their best (the sum of those is added back), so float32 keeps them exact enough
    table = np.full(scores.shape, -np.inf, dtype=np.float32)
    delta = graph.initial + scores[0]
    offset = float(delta.max())
    delta -= offset
    table[0] = delta
    low, high = _alive(delta, 0, beam, forward)
    for t in range(1, frames):
        first, last = low, min(high + reach, states)
        arcs = slice(starts[first], arc_ends[last - 1])
        window = np.maximum.reduceat(delta[sources[arcs]] + log_probs[arcs], starts[first:last] - starts[first])
        window += scores[t, first:last]
        best = float(window.max())
        if not np.isfinite(best):
            raise SpeechEngineError("no alignment fits the audio (too short for the words)")
        window -= best
        offset += best
        delta[:first] = -np.inf
        delta[first:last] = window
        delta[last:] = -np.inf
        table[t, first:last] = window
        low, high = _alive(window, first, beam, forward)
    ending = delta + graph.final
    state = int(np.argmax(ending))
    total = float(ending[state]) + offset
    if not np.isfinite(total):
        raise SpeechEngineError("no alignment fits the audio (too short for the words)")
    path = np.empty(frames, dtype=np.int64)
    path[-1] = state
    for t in range(frames - 1, 0, -1):
        lo, hi = starts[state], arc_ends[state]
        state = int(sources[lo + int(np.argmax(table[t - 1, sources[lo:hi]] + log_probs[lo:hi]))])
        path[t - 1] = state
    return path, total


def _alive(window: np.ndarray, first: int, beam: float, forward: bool) -> tuple[int, int]:
    """The span of states (from ``first``) within ``beam`` of the best; every state when the graph is not forward."""
    if not forward:
        return 0, first + window.size
    alive = np.flatnonzero(window > -beam)
    return first + int(alive[0]), first + int(alive[-1]) + 1


def state_scores(graph: Graph, features: np.ndarray, model: AcousticModel | None = None) -> np.ndarray:
    """(T, S) acoustic scores of the graph's states for the model features."""
    model = model or load_model()
    used, index = np.unique(graph.senones, return_inverse=True)
    return model.senone_scores(features, used)[:, index]


def phones_of_path(graph: Graph, path: np.ndarray, scores: np.ndarray) -> list[Phone]:
    """The path as phones: frames, acoustic score, word, and the frames of the first and last states."""
    units = graph.state_unit[path]
    changes = np.flatnonzero(np.diff(units)) + 1
    bounds = np.concatenate(([0], changes, [path.size]))
    frame_scores = scores[np.arange(path.size), path]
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
