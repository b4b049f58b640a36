"""The Viterbi search: small graphs whose best path is known, and the transcript graph on the real model."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from usdface.errors import SpeechEngineError
from usdface.speech import viterbi


def _chain_graph(states: int, stay: float = np.log(0.5), move: float = np.log(0.5)) -> viterbi.Graph:
    """A left-to-right chain: each state loops or moves on; starts in state 0, ends in the last."""
    arcs = [(s, s, stay) for s in range(states)] + [(s, s + 1, move) for s in range(states - 1)]
    sources, targets, lps = map(np.array, zip(*sorted(arcs, key=lambda a: (a[1], a[0]))))
    initial = np.full(states, -np.inf)
    initial[0] = 0.0
    final = np.full(states, -np.inf)
    final[-1] = 0.0
    return viterbi.Graph(np.arange(states), np.arange(states), tuple(viterbi._Unit("AA", "", 0, s) for s in range(states)),
                         sources.astype(np.int64), targets.astype(np.int64), lps.astype(np.float64),
                         np.searchsorted(targets, np.arange(states)), initial, final, np.zeros(states, dtype=np.int64))


def _brute_force(graph: viterbi.Graph, scores: np.ndarray) -> tuple[tuple[int, ...], float]:
    """The best path by trying every state sequence."""
    lp = {(s, t): p for s, t, p in zip(graph.sources, graph.targets, graph.log_probs)}
    best, best_path = -np.inf, ()
    for path in itertools.product(range(scores.shape[1]), repeat=scores.shape[0]):
        total = graph.initial[path[0]] + graph.final[path[-1]] + sum(scores[t, s] for t, s in enumerate(path))
        total += sum(lp.get((a, b), -np.inf) for a, b in zip(path, path[1:]))
        if total > best:
            best, best_path = total, path
    return best_path, best


@pytest.mark.parametrize("seed", range(5))
def test_search_finds_the_best_path(seed):
    rng = np.random.default_rng(seed)
    graph = _chain_graph(3)
    scores = rng.normal(size=(6, 3)).astype(np.float32) * 3
    path, total = viterbi.search(graph, scores)
    expected_path, expected_total = _brute_force(graph, scores)
    assert tuple(path) == expected_path
    assert total == pytest.approx(expected_total, abs=1e-4)


def test_search_follows_the_scores_over_long_audio():
    graph = _chain_graph(4)
    truth = np.repeat(np.arange(4), [300, 5, 700, 2])
    scores = np.where(np.arange(4)[None, :] == truth[:, None], 0.0, -5.0).astype(np.float32) - 1000.0
    path, _ = viterbi.search(graph, scores)
    assert np.array_equal(path, truth)


def test_search_refuses_too_few_frames():
    with pytest.raises(SpeechEngineError):
        viterbi.search(_chain_graph(4), np.zeros((3, 4), dtype=np.float32))
    with pytest.raises(SpeechEngineError):
        viterbi.search(_chain_graph(4), np.zeros((0, 4), dtype=np.float32))
