"""Speaker adaptation between two alignment passes: feature-space MLLR per feature stream.

The features of each stream (cepstra, their first and their second
differences) are mapped ``x' = A x + b`` so that the frames, assigned to the
senones a first alignment pass chose, are as likely as they can be under the
acoustic model, the Jacobian ``log |det A|`` included (so the transform
cannot shrink the features onto the means). This is constrained MLLR in the
feature space (Gales, "Maximum likelihood linear transformations for
HMM-based speech recognition", Computer Speech and Language 12, 1998,
section 4), with a block-diagonal transform, one block per stream, estimated
row by row: with ``xi = [1, x]``, Gaussian posteriors ``g`` within each
frame's senone and precisions ``w = 1/var``, row ``i`` of ``[b, A]`` is
``(alpha p_i + k_i) G_i^-1``, where ``G_i`` and ``k_i`` are the ``g w``
weighted sums of ``xi xi^T`` and of the mean times ``xi``, ``p_i`` the
cofactor row of ``A`` and ``alpha`` the root of a quadratic that makes the
likelihood largest. The posteriors are those of the features as they came.

A second pass on the mapped features fits a voice the model never heard (a
synthesizer's) more closely: on the held-out voices of
``benchmarks/bench_speech_accuracy.py`` it moves more phone starts within
20 and 50 ms of the truth.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .acoustic_model import WEIGHT_STEP, AcousticModel

ROW_PASSES = 10
# Added to each G_i's diagonal, so a stream that never varies (digital
# silence) still has an invertible matrix.
_RIDGE = 1e-6


def fmllr(features: np.ndarray, senones: np.ndarray, model: AcousticModel) -> tuple[np.ndarray, np.ndarray]:
    """The block-diagonal transform for ``features`` aligned to ``senones`` (one per frame): ``(A, b)``.

    >>> from usdface.speech.acoustic_model import load_model
    >>> model = load_model()
    >>> x = np.random.default_rng(0).normal(size=(200, 39)).astype(np.float32)
    >>> matrix, offset = fmllr(x, np.full(200, 7), model)
    >>> matrix.shape, offset.shape, bool(np.isfinite(matrix).all() and abs(np.linalg.det(matrix)) > 0)
    ((39, 39), (39,), True)
    """
    frames, width = features.shape
    if frames == 0 or len(senones) != frames:
        raise ValueError("one senone per frame is needed")
    x = features.astype(np.float64)
    precision, precision_mean = _weighted_sums(x, np.asarray(senones), model)
    matrix, offset = np.zeros((width, width)), np.zeros(width)
    start = 0
    for size in model.stream_sizes:
        columns = slice(start, start + size)
        extended = np.hstack([np.ones((frames, 1)), x[:, columns]])
        rows = _stream_transform(extended, precision[:, columns], precision_mean[:, columns])
        offset[columns], matrix[columns, columns] = rows[:, 0], rows[:, 1:]
        start += size
    return matrix, offset


def adapt(features: np.ndarray, senones: np.ndarray, model: AcousticModel) -> tuple[np.ndarray, float]:
    """``features`` mapped by the fMLLR transform estimated on them for the frames' ``senones``, and its log Jacobian.

    Adding the log Jacobian (``log |det A|``) to every frame's score under
    the mapped features gives the likelihood of the original ones.
    """
    matrix, offset = fmllr(features, senones, model)
    mapped = features.astype(np.float64) @ matrix.T + offset
    return mapped.astype(np.float32), float(np.linalg.slogdet(matrix)[1])


def _stream_transform(extended: np.ndarray, precision: np.ndarray, precision_mean: np.ndarray) -> np.ndarray:
    """Rows ``[b_i, a_i]`` of one stream's transform from its statistics (starting from the identity)."""
    frames, size = precision.shape
    ridge = _RIDGE * np.eye(size + 1)
    inverses = np.linalg.inv(np.stack([(extended * precision[:, i:i + 1]).T @ extended + ridge for i in range(size)]))
    targets = [precision_mean[:, i] @ extended for i in range(size)]
    rows = np.hstack([np.zeros((size, 1)), np.eye(size)])
    square = rows[:, 1:]
    cofactor = np.zeros(size + 1)
    for _ in range(ROW_PASSES):
        for i in range(size):
            cofactor[1:] = np.linalg.inv(square)[:, i]
            cofactor[1:] *= np.linalg.det(square)
            weighted = cofactor @ inverses[i]
            quadratic, linear = float(weighted @ cofactor), float(weighted @ targets[i])
            root = math.sqrt(linear * linear + 4.0 * quadratic * frames)
            candidates = ((-linear + root) / (2 * quadratic), (-linear - root) / (2 * quadratic))
            alpha = max(candidates, key=lambda a: frames * np.log(abs(a * quadratic + linear)) - 0.5 * a * a * quadratic)
            rows[i] = (alpha * cofactor + targets[i]) @ inverses[i]
    return rows


def _weighted_sums(x: np.ndarray, senones: np.ndarray, model: AcousticModel) -> tuple[np.ndarray, np.ndarray]:
    """Per frame and dimension: the posterior-weighted sum over the senone's densities of the precision, and of precision times mean."""
    precision, precision_mean = np.zeros_like(x), np.zeros_like(x)
    all_precisions, all_precision_means, all_constants = _gaussian_terms(model)
    books = model.senone_codebook[senones]
    for book in np.unique(books):
        rows = np.flatnonzero(books == book)
        start = 0
        for stream, size in enumerate(model.stream_sizes):
            part = x[rows, start:start + size]
            precisions, precision_means = all_precisions[book, stream], all_precision_means[book, stream]  # (densities, size)
            log_likelihood = (part @ precision_means.T - 0.5 * (part**2) @ precisions.T + all_constants[book, stream]
                              - model.weights[stream][:, senones[rows]].T * WEIGHT_STEP)
            log_likelihood -= log_likelihood.max(axis=1, keepdims=True)
            posterior = np.exp(log_likelihood)
            posterior /= posterior.sum(axis=1, keepdims=True)
            precision[rows, start:start + size] = posterior @ precisions
            precision_mean[rows, start:start + size] = posterior @ precision_means
            start += size
    return precision, precision_mean


@functools.cache
def _gaussian_terms(model: AcousticModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per codebook, stream and density, in float64: the precisions, precision times mean, and the log density's constant."""
    means = model.means.astype(np.float64)
    precisions = 1.0 / model.variances.astype(np.float64)
    constants = 0.5 * np.sum(np.log(precisions) - means**2 * precisions, axis=-1)
    return precisions, precisions * means, constants
