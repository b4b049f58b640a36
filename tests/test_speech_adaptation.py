"""Feature-space MLLR between the alignment passes, on real speech."""

from __future__ import annotations

import numpy as np
import pytest

from usdface.speech import adaptation, sphinx, synthesize, viterbi
from usdface.speech.acoustic_model import load_model
from usdface.speech.audio import load_audio
from usdface.speech.features import cepstra, model_features
from usdface.speech.text import words

SENTENCE = "Bob made me a pie with plums and apples."


@pytest.fixture(scope="module")
def aligned(tmp_path_factory):
    """espeak-ng speech (a voice the model fits badly): its features and the senone of each frame by a first pass."""
    path = tmp_path_factory.mktemp("adapt") / "line.wav"
    synthesize(SENTENCE, path, engine="espeak-ng")
    features = model_features(cepstra(np.frombuffer(load_audio(path).pcm16(), dtype=np.int16)))
    said = words(SENTENCE)
    model = load_model()
    graph = viterbi.transcript_graph([sphinx.pronunciations(w) for w in said], said, model=model)
    path_states, _ = viterbi.search(graph, viterbi.state_scores(graph, features, model))
    return features, graph.senones[path_states], model


def _path_likelihood(features: np.ndarray, senones: np.ndarray, model) -> float:
    used, index = np.unique(senones, return_inverse=True)
    scores = model.senone_scores(features, used)
    return float(scores[np.arange(len(senones)), index].sum())


def test_adaptation_makes_the_first_pass_more_likely(aligned):
    features, senones, model = aligned
    mapped, log_jacobian = adaptation.adapt(features, senones, model)
    before = _path_likelihood(features, senones, model)
    after = _path_likelihood(mapped, senones, model) + log_jacobian * len(senones)
    assert after > before + 1.0 * len(senones)  # at least a nat per frame on a voice the model fits badly
    assert mapped.shape == features.shape and mapped.dtype == np.float32


def test_the_transform_is_block_diagonal_per_stream(aligned):
    features, senones, model = aligned
    matrix, offset = adaptation.fmllr(features, senones, model)
    bounds = np.cumsum((0, *model.stream_sizes))
    for first, last in zip(bounds[:-1], bounds[1:]):
        block = matrix[first:last, first:last]
        assert np.linalg.det(block) > 0
        outside = np.delete(matrix[first:last], np.s_[first:last], axis=1)
        assert not outside.any()
    assert np.all(np.isfinite(offset))


def test_constant_features_do_not_break_it(aligned):
    _, senones, model = aligned
    flat = np.zeros((len(senones), 39), dtype=np.float32)
    mapped, log_jacobian = adaptation.adapt(flat, senones, model)
    assert np.all(np.isfinite(mapped)) and np.isfinite(log_jacobian)
    with pytest.raises(ValueError):
        adaptation.adapt(flat, senones[:-1], model)
