"""The pocketsphinx en-us acoustic model read in numpy: formats, triphone lookup, scores."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from usdface.speech import acoustic_model as am

MODEL_DIR = am.default_model_dir()


class BinaryMdef:
    """The wheel's binary mdef read independently: header, context tree, phones, senone sequences."""

    def __init__(self, path: Path) -> None:
        data = path.read_bytes()
        assert data[:4] == b"BMDF"
        desc = int(np.frombuffer(data, "<i4", 1, 8)[0])
        pos = 12 + desc
        head = [int(v) for v in np.frombuffer(data, "<i4", 10, pos)]
        (self.n_ci, self.n_phone, self.n_emit, self.n_ci_sen, self.n_sen, self.n_tmat, self.n_sseq, _, n_tree, self.sil) = head
        pos += 40
        self.names = []
        for _ in range(self.n_ci):
            end = data.index(b"\0", pos)
            self.names.append(data[pos:end].decode())
            pos = end + 1
        pos = (pos + 3) & ~3
        self.tree = np.frombuffer(data, np.dtype([("ctx", "<i2"), ("n_down", "<i2"), ("down", "<i4")]), n_tree, pos)
        pos += 8 * n_tree
        self.phones = np.frombuffer(data, np.dtype([("ssid", "<i4"), ("tmat", "<i4"), ("attr", "u1", 4)]), self.n_phone, pos)
        pos += 12 * self.n_phone
        size = int(np.frombuffer(data, "<i4", 1, pos)[0])
        self.sseq = np.frombuffer(data, "<u2", size, pos + 4).reshape(-1, self.n_emit)
        self.filler = self.phones["attr"][: self.n_ci, 0].astype(bool)

    def tree_lookup(self, base: int, left: int, right: int, position: int) -> int:
        """The phone id of an exact triphone by walking the context tree (fillers read as SIL), or -1."""
        left = self.sil if self.filler[left] else left
        right = self.sil if self.filler[right] else right
        start, count = 0, 4
        for ctx in (position, base, left, right):
            level = self.tree[start : start + count]
            hits = np.nonzero(level["ctx"] == ctx)[0]
            if hits.size == 0:
                return -1
            node = level[hits[0]]
            if node["n_down"] == 0:
                return int(node["down"])
            start, count = int(node["down"]), int(node["n_down"])
        return -1

    def hmm(self, pid: int) -> tuple[int, tuple[int, int, int]]:
        phone = self.phones[pid]
        return int(phone["tmat"]), tuple(int(s) for s in self.sseq[phone["ssid"]])


@pytest.fixture(scope="module")
def model(user_cache):
    am._load.cache_clear()
    return am.load_model()


@pytest.fixture(scope="module")
def mdef():
    return BinaryMdef(MODEL_DIR / "mdef")


def write_text_mdef(mdef: BinaryMdef, path: Path) -> None:
    """The binary mdef in the text layout (as pocketsphinx's bin_mdef_write_text prints it)."""
    lines = ["0.3", f"{mdef.n_ci} n_base", f"{mdef.n_phone - mdef.n_ci} n_tri", f"{mdef.n_phone * 4} n_state_map"]
    lines += [f"{mdef.n_sen} n_tied_state", f"{mdef.n_ci_sen} n_tied_ci_state", f"{mdef.n_tmat} n_tied_tmat", "#", "# base lft rt p attrib tmat ... state id's ..."]
    for pid in range(mdef.n_phone):
        tmat, senones = mdef.hmm(pid)
        if pid < mdef.n_ci:
            context = f"{mdef.names[pid]} - - -"
            attrib = "filler" if mdef.filler[pid] else "n/a"
        else:
            position, b, lc, rc = mdef.phones[pid]["attr"]
            context = f"{mdef.names[b]} {mdef.names[lc]} {mdef.names[rc]} {am.POSITIONS[position]}"
            attrib = "filler" if mdef.filler[b] else "n/a"
        lines.append(f"{context} {attrib} {tmat} {' '.join(map(str, senones))} N")
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture(scope="module")
def text_model_dir(mdef, tmp_path_factory) -> Path:
    """The en-us model with its mdef in the text layout (the other files linked)."""
    folder = tmp_path_factory.mktemp("text-mdef-model")
    write_text_mdef(mdef, folder / "mdef")
    for name in am.MODEL_FILES[1:]:
        os.symlink(MODEL_DIR / name, folder / name)
    return folder


def test_counts_agree_with_the_file_headers(model, mdef):
    assert len(model.ci_phones) == mdef.n_ci == 42
    assert list(model.ci_phones) == mdef.names
    assert model.phone_senones.shape == (mdef.n_phone, 3)
    assert model.n_senones == mdef.n_sen
    assert model.transitions.shape == (mdef.n_tmat, 3, 4)
    assert model.means.shape == model.variances.shape == (42, 3, 128, 13)
    assert model.weights.shape == (3, 128, mdef.n_sen)
    assert [model.ci_phones[i] for i in np.nonzero(model.filler)[0]] == ["+NSN+", "+SPN+", "SIL"]
    # CI phones own the first senones, in order
    assert np.array_equal(model.phone_senones[: mdef.n_ci].reshape(-1), np.arange(mdef.n_ci_sen))
    assert np.array_equal(model.senone_codebook[: mdef.n_ci_sen], np.repeat(np.arange(mdef.n_ci), 3))
    assert model.variances.min() >= np.float32(1e-4)


def test_triphones_match_the_context_tree(model, mdef):
    rng = np.random.default_rng(1)
    speech = [i for i in range(mdef.n_ci) if not mdef.filler[i]]
    exact = 0
    for _ in range(400):
        b, lc, rc = (int(v) for v in rng.choice(speech, 3))
        position = int(rng.integers(4))
        pid = mdef.tree_lookup(b, lc, rc, position)
        if pid < 0:
            continue
        exact += 1
        names = model.ci_phones
        assert model.hmm(names[b], names[lc], names[rc], am.POSITIONS[position]) == mdef.hmm(pid)
    assert exact > 50
    # every triphone in the file is found by its own contexts
    for pid in rng.integers(mdef.n_ci, mdef.n_phone, 300):
        position, b, lc, rc = (int(v) for v in mdef.phones[pid]["attr"])
        assert mdef.tree_lookup(b, lc, rc, position) == pid
        assert model.hmm(model.ci_phones[b], model.ci_phones[lc], model.ci_phones[rc], am.POSITIONS[position]) == mdef.hmm(pid)


def test_backoff_follows_pocketsphinx(model, mdef):
    names = model.ci_phones
    index = {name: i for i, name in enumerate(names)}
    speech = [i for i in range(mdef.n_ci) if not mdef.filler[i]]
    # a word-internal triphone with no word-begin version: 'b' backs off to 'i' (tried first)
    other_position = None
    to_ci = None
    for b in speech:
        for lc in speech:
            for rc in speech:
                found = [mdef.tree_lookup(b, lc, rc, p) for p in range(4)]
                if other_position is None and found[1] < 0 and found[0] >= 0:
                    other_position = (b, lc, rc, found[0])
                if to_ci is None and max(found) < 0:
                    edge = [mdef.tree_lookup(b, mdef.sil, mdef.sil, p) for p in range(4)]
                    if max(edge) < 0:
                        to_ci = b, lc, rc
            if other_position and to_ci:
                break
        if other_position and to_ci:
            break
    b, lc, rc, pid = other_position
    assert model.hmm(names[b], names[lc], names[rc], "b") == mdef.hmm(pid)
    b, lc, rc = to_ci
    assert model.hmm(names[b], names[lc], names[rc], "s") == mdef.hmm(b)
    # filler contexts read as silence; filler bases ignore context
    assert model.hmm("AA", "+NSN+", "B", "b") == model.hmm("AA", "SIL", "B", "b")
    assert model.hmm("SIL", "AA", "B", "i") == mdef.hmm(index["SIL"])
    assert model.hmm("+SPN+", "SIL", "SIL", "s") == mdef.hmm(index["+SPN+"])
    # unknown phones and word positions are errors
    with pytest.raises(am.SpeechEngineError):
        model.hmm("AA", "XX", "B", "i")
    with pytest.raises(am.SpeechEngineError):
        model.hmm("AA", "B", "B", "x")


def test_transitions_are_normalised_left_to_right(model):
    t = model.transitions
    peak = t.max(axis=2, keepdims=True)
    total = peak[..., 0] + np.log(np.exp(t - peak).sum(axis=2))
    assert np.allclose(total, 0.0, atol=1e-9)
    for i in range(3):
        assert np.all(np.isneginf(t[:, i, :i]))  # no backward transitions
        assert np.all(np.isfinite(t[:, i, i]))  # every state can loop
    assert np.all(np.isfinite(t[:, 2, 3]))  # and the last can exit


def test_mixture_weights_sum_to_one_within_quantisation(model):
    assert np.allclose(am._weight_table(), 1.0001 ** (-1024.0 * np.arange(256)), rtol=1e-5)
    sums = model.mixture_weights(np.arange(model.n_senones)).astype(np.float64).sum(axis=1)
    # each weight is rounded down by less than one step of 1024 * ln(1.0001) nats
    assert sums.max() <= 1.0 + 1e-5
    assert sums.min() >= np.exp(-am.WEIGHT_STEP) - 1e-5
    assert abs(sums.mean() - 0.95) < 0.01


def _frames_from(model, senone, count, rng):
    """Frames drawn from a senone's own mixture, stream by stream."""
    book = model.senone_codebook[senone]
    weights = model.mixture_weights([senone])[:, :, 0].astype(np.float64)
    parts = []
    for f in range(3):
        k = rng.choice(128, count, p=weights[f] / weights[f].sum())
        parts.append(model.means[book, f, k] + rng.standard_normal((count, 13)) * np.sqrt(model.variances[book, f, k]))
    return np.concatenate(parts, axis=1).astype(np.float32)


def _reference_score(model, frame, senone):
    book = model.senone_codebook[senone]
    weights = model.mixture_weights([senone])[:, :, 0].astype(np.float64)
    total = 0.0
    for f in range(3):
        x = frame[13 * f : 13 * f + 13].astype(np.float64)
        mean = model.means[book, f].astype(np.float64)
        var = model.variances[book, f].astype(np.float64)
        log_density = -0.5 * np.sum(np.log(2 * np.pi * var) + (x - mean) ** 2 / var, axis=1)
        terms = log_density + np.log(weights[f])
        top = terms.max()
        total += top + np.log(np.exp(terms - top).sum())
    return total


def test_senone_scores_match_a_direct_computation(model, monkeypatch):
    rng = np.random.default_rng(2)
    sources = rng.integers(0, model.n_senones, 12)
    frames = np.concatenate([_frames_from(model, int(s), 100, rng) for s in sources])
    frames[::7] += rng.standard_normal((frames[::7].shape[0], 39)).astype(np.float32) * 3  # some far from every density
    senones = np.concatenate([rng.integers(0, model.n_senones, 60), sources, sources[:3]])  # repeats too
    scores = model.senone_scores(frames, senones)
    assert scores.shape == (frames.shape[0], senones.size) and scores.dtype == np.float32
    for t in rng.integers(0, frames.shape[0], 15):
        for j in rng.integers(0, senones.size, 8):
            assert scores[t, j] == pytest.approx(_reference_score(model, frames[t], senones[j]), rel=1e-3)
    assert np.array_equal(scores[:, -3:], scores[:, -15:-12])
    # scored on one thread (a batch's worker), the numbers are the same to the bit
    monkeypatch.setattr(am, "_threads", None)
    am.scoring_threads(1)
    assert np.array_equal(model.senone_scores(frames, senones), scores)
    am.scoring_threads(None)
    with pytest.raises(ValueError):
        am.scoring_threads(0)
    assert model.senone_scores(frames[:0], senones).shape == (0, senones.size)
    assert model.senone_scores(frames, senones[:0]).shape == (frames.shape[0], 0)
    with pytest.raises(am.SpeechEngineError):
        model.senone_scores(frames[:, :13], senones)
    with pytest.raises(am.SpeechEngineError):
        model.senone_scores(frames, [model.n_senones])


def test_a_senone_prefers_its_own_frames(model):
    rng = np.random.default_rng(3)
    names = model.ci_phones
    phones = [p for p in ("AA", "IY", "S", "M", "T", "UW", "SH", "R") if p in names]
    centre = np.array([3 * names.index(p) + 1 for p in phones])  # CI phones' middle states
    hits = 0
    for i, senone in enumerate(centre):
        frames = _frames_from(model, int(senone), 40, rng)
        scores = model.senone_scores(frames, centre)
        hits += np.mean(scores.argmax(axis=1) == i)
    assert hits / len(centre) > 0.9


@pytest.mark.slow
def test_text_mdef_reads_like_the_binary_one_and_is_cached(model, text_model_dir, user_cache):
    before = set(Path(user_cache).glob("sphinx-am-*.npz"))
    text_model = am.load_model(text_model_dir)
    entries = set(Path(user_cache).glob("sphinx-am-*.npz")) - before
    assert len(entries) == 1
    fresh = am.read_model_arrays(text_model_dir)
    am._load.cache_clear()
    cached = am.load_model(text_model_dir)  # from the cache entry
    assert cached is not text_model and cached is am.load_model(text_model_dir)
    assert cached.ci_phones == text_model.ci_phones == model.ci_phones
    for name in am._ARRAY_NAMES[1:]:
        assert np.array_equal(fresh[name], getattr(model, name)), name
        assert np.array_equal(getattr(cached, name), fresh[name]), name
        assert getattr(cached, name).dtype == fresh[name].dtype, name
    assert cached.hmm("K", "AE", "T", "i") == model.hmm("K", "AE", "T", "i")
    # a changed model file gives a new entry, never the stale one
    os.utime(text_model_dir / "mdef", ns=(1, 1))
    am._load.cache_clear()
    am.load_model(text_model_dir)
    assert len(set(Path(user_cache).glob("sphinx-am-*.npz")) - before) == 2


def test_the_bundled_binary_model_needs_no_cache(model, user_cache):
    am._load.cache_clear()
    before = set(Path(user_cache).glob("*"))
    again = am.load_model()
    assert set(Path(user_cache).glob("*")) == before
    assert again.hmm("K", "AE", "T", "i") == model.hmm("K", "AE", "T", "i")


def test_exp_below_peak_is_numpys_exp_of_each_row_less_its_largest_down_to_minus_87():
    from usdface.speech import _scoring

    rng = np.random.default_rng(4)
    values = (rng.standard_normal((5, 7, 128)) * 30).astype(np.float32)
    peak_expected = values.max(axis=2)
    expected = np.exp(np.maximum(values - peak_expected[:, :, None], -87.0))
    peak = np.empty((5, 7), dtype=np.float32)
    _scoring.exp_below_peak(values, peak)
    assert np.array_equal(peak, peak_expected)
    assert np.allclose(values, expected, rtol=1e-6, atol=1e-30)
    with pytest.raises(TypeError):
        _scoring.exp_below_peak(values.astype(np.float64), peak)
    with pytest.raises(ValueError):
        _scoring.exp_below_peak(values, np.empty(3, dtype=np.float32))
    with pytest.raises((BufferError, ValueError)):
        _scoring.exp_below_peak(values[:, :, ::2], np.empty((5, 7), dtype=np.float32))


def test_one_blas_thread_holds_while_any_thread_is_inside_and_restores_after():
    from threadpoolctl import threadpool_info

    def blas_threads() -> list[int]:
        return [info["num_threads"] for info in threadpool_info() if info["user_api"] == "blas"]

    before = blas_threads()
    with am.one_blas_thread() as limited:
        assert limited == bool(before)
        with am.one_blas_thread():
            assert set(blas_threads()) <= {1}
        assert set(blas_threads()) <= {1}  # the outer one still holds
    assert blas_threads() == before


def _avx2() -> bool:
    try:
        return " avx2" in Path("/proc/cpuinfo").read_text()
    except OSError:
        return False


@pytest.mark.skipif(not _avx2(), reason="the summation order pinned here is that of the AVX2 loop")
@pytest.mark.parametrize("accumulate", [False, True])
def test_mix_sums_every_dot_product_in_the_avx2_loops_order(accumulate):
    from usdface.speech import _scoring

    def dot(terms: np.ndarray, weights: np.ndarray) -> np.float32:
        """Eight lanes over the chunks in order, then the lanes: high plus low, those pairs, the last two."""
        lanes = np.zeros(8, np.float32)
        for chunk in (weights * terms).astype(np.float32).reshape(-1, 8):
            lanes = lanes + chunk
        half = lanes[4:] + lanes[:4]
        return np.float32((half[3] + half[1]) + (half[2] + half[0]))

    rng = np.random.default_rng(6)
    frames, books, width, senones = 5, 7, 128, 23  # senones four at a time, and three more
    terms = np.exp(rng.normal(size=(frames, books, width)) * 4).astype(np.float32)
    senone_books = np.sort(rng.integers(0, books, senones)).astype(np.int32)
    senone_rows = rng.integers(0, 50, senones).astype(np.int32)
    weights = rng.random((50, width)).astype(np.float32)
    out = rng.random((frames, senones)).astype(np.float32) + 0.5
    expected = np.array([[dot(terms[f, senone_books[s]], weights[senone_rows[s]]) for s in range(senones)] for f in range(frames)])
    if accumulate:
        expected = out * expected
    _scoring.mix(terms, senone_books, senone_rows, weights, out, accumulate)
    assert np.array_equal(out, expected)
