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


@pytest.fixture(scope="module")
def spoken(tmp_path_factory):
    """espeak-ng speech of a sentence long enough for several score blocks: its features, words and their pronunciations."""
    from usdface.speech import sphinx, synthesize
    from usdface.speech.acoustic_model import load_model
    from usdface.speech.audio import load_audio
    from usdface.speech.features import cepstra, model_features
    from usdface.speech.text import words

    sentence = "The birch canoe slid on the smooth planks, and the box was thrown beside the parked truck."
    path = tmp_path_factory.mktemp("viterbi") / "line.wav"
    synthesize(sentence, path, engine="espeak-ng")
    features = model_features(cepstra(np.frombuffer(load_audio(path).pcm16(), dtype=np.int16)))
    said = words(sentence)
    return features, said, [sphinx.pronunciations(w) for w in said], load_model()


def test_lazy_scores_are_the_dense_scores(spoken):
    features, said, lexicon, model = spoken
    graph = viterbi.transcript_graph(lexicon, said, model=model)
    assert features.shape[0] > 2 * viterbi.SCORE_BLOCK
    used, index = np.unique(graph.senones, return_inverse=True)
    dense = model.senone_scores(features, used)[:, index] + np.float32(0.5)
    lazy = viterbi.state_scores(graph, features, model, offset=0.5)
    rng = np.random.default_rng(0)
    states = graph.senones.size
    for frame in rng.integers(0, features.shape[0], size=40):  # asked in any order, widened either way
        first = int(rng.integers(0, states - 1))
        last = int(rng.integers(first + 1, states + 1))
        block, first_frame, low = lazy.block(int(frame), first, last)
        row = block[frame - first_frame, first - low:last - low]
        assert np.allclose(row, dense[frame, first:last], rtol=1e-6, atol=1e-4)
    frames = np.arange(features.shape[0])
    chosen = rng.integers(0, states, size=frames.size)
    assert np.allclose(lazy.at(frames, chosen), dense[frames, chosen], rtol=1e-6, atol=1e-4)
    assert np.allclose(lazy.dense(), dense, rtol=1e-6, atol=1e-4)


def test_the_banded_search_on_lazy_scores_is_the_full_search(spoken):
    """A prefix search offered the words twice over (as a piece of long audio is): only the band is scored."""
    features, said, lexicon, model = spoken
    graph = viterbi.transcript_graph(lexicon * 2, said * 2, prefix=True, model=model)
    lazy = viterbi.state_scores(graph, features, model)
    path, total = viterbi.search(graph, lazy)
    dense_path, dense_total = viterbi.search(graph, viterbi.state_scores(graph, features, model).dense(), beam=np.inf)
    assert np.array_equal(path, dense_path)
    assert total == pytest.approx(dense_total, rel=1e-5)
    assert viterbi.words_said(graph, path) == len(said)
    scored = sum(block.size for block in lazy._blocks if block is not None)
    assert scored < 0.5 * features.shape[0] * graph.senones.size  # the band, not the whole graph
