"""The pocketsphinx en-us acoustic model, read and scored directly in numpy.

A phonetically tied mixture (PTM) model: one codebook of 128 diagonal
Gaussians per CI phone and feature stream (three streams of 13 dimensions:
cepstra, deltas, double deltas), and for each senone 128 mixture weights per
stream over the codebook of its base phone. The files are those of a
SphinxTrain model folder:

- ``mdef`` — phones and triphones with their transition matrix and senones
  (the binary ``BMDF`` layout, as shipped in the wheel, or the text one);
- ``means``, ``variances``, ``transition_matrices`` — s3 binary files (a text
  header ``s3`` ... ``endhdr``, an int32 byte-order magic, dimensions, float32
  data, a checksum);
- ``sendump`` — 8-bit mixture weights: each byte ``v`` is ``-log(w)`` in units
  of ``1024 * ln(1.0001)`` nats (pocketsphinx's log base ``1.0001`` shifted by
  ``SENSCR_SHIFT = 10``), so ``w = 1.0001 ** (-1024 v)``; laid out as
  ``[stream][density][senone]``.

Scores here are exact (every density of a codebook, not pocketsphinx's top 4)
natural-log likelihoods, in float32: the densities' products in numpy (BLAS),
their exps and the per-senone mixture sums in C (``_scoring.c``), on two
threads over blocks of frames. A binary mdef is read with numpy in about
30 ms; the arrays parsed from a text mdef (most of a second) are kept in the
user cache (:mod:`usdface.cache`), keyed by the model files' names,
sizes and modification times.
"""

from __future__ import annotations

import functools
import os
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import SpeechEngineError
from ._scoring import exp_below_peak, mix

#: Word positions of a triphone, in the mdef's order.
POSITIONS = "ibes"
#: Mixture weight units: nats per step of a sendump byte.
WEIGHT_STEP = 1024 * np.log(1.0001)
#: pocketsphinx's default variance floor (``-varfloor``) and transition floor (``-tmatfloor``).
VARIANCE_FLOOR = 1e-4
TRANSITION_FLOOR = 1e-4
MODEL_FILES = ("mdef", "means", "variances", "sendump", "transition_matrices")
CACHE_VERSION = "1"
_BLOCK_FRAMES = 512
_MIN_SPLIT_FRAMES = 32  # fewer frames than twice this are scored on one thread
_S3_MAGIC = 0x11223344
_BINARY_MDEF_MAGIC = (b"BMDF", b"FDMB")


@dataclass(frozen=True, eq=False)
class AcousticModel:
    """A PTM acoustic model: triphone lookup, transition matrices and senone scoring."""

    ci_phones: tuple[str, ...]
    transitions: np.ndarray
    filler: np.ndarray = field(repr=False)  # (n_ci,) bool: filler CI phones (SIL, +NSN+...)
    phone_keys: np.ndarray = field(repr=False)  # (n_tri,) int64 sorted triphone keys
    phone_ids: np.ndarray = field(repr=False)  # (n_tri,) int32 phone id of each key
    phone_tmat: np.ndarray = field(repr=False)  # (n_phone,) int32
    phone_senones: np.ndarray = field(repr=False)  # (n_phone, 3) int32
    senone_codebook: np.ndarray = field(repr=False)  # (n_sen,) int32: codebook (base CI phone) of each senone
    weights: np.ndarray = field(repr=False)  # (3, 128, n_sen) uint8 sendump values
    means: np.ndarray = field(repr=False)  # (n_cb, 3, 128, 13) float32
    variances: np.ndarray = field(repr=False)  # (n_cb, 3, 128, 13) float32, floored
    _gauss: tuple[np.ndarray, ...] = field(init=False, repr=False)
    _mixture: np.ndarray = field(init=False, repr=False)  # (n_streams, n_sen, n_densities) float32 linear weights
    _ci_index: dict[str, int] = field(init=False, repr=False)
    _memo: dict = field(init=False, repr=False, default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_ci_index", {name: i for i, name in enumerate(self.ci_phones)})
        object.__setattr__(self, "_gauss", tuple(_gaussian_matrix(self.means[:, f], self.variances[:, f]) for f in range(self.n_streams)))
        object.__setattr__(self, "_mixture", np.ascontiguousarray(_weight_table()[self.weights].transpose(0, 2, 1)))

    @property
    def n_senones(self) -> int:
        """Number of senones (CI senones first)."""
        return int(self.senone_codebook.shape[0])

    @property
    def n_streams(self) -> int:
        """Number of feature streams."""
        return int(self.means.shape[1])

    @property
    def n_densities(self) -> int:
        """Gaussians per codebook and stream."""
        return int(self.means.shape[2])

    @property
    def stream_sizes(self) -> tuple[int, ...]:
        """Dimensions of each feature stream."""
        return tuple(int(self.means.shape[3]) for _ in range(self.n_streams))

    def _key(self, base: int, left: int, right: int, position: int) -> int:
        n = len(self.ci_phones)
        return ((position * n + base) * n + left) * n + right

    def _phone_id(self, base: int, left: int, right: int, position: int) -> int:
        """The exact triphone's phone id (filler contexts read as SIL), or -1."""
        sil = self._ci_index.get("SIL", -1)
        if sil >= 0:
            left = sil if self.filler[left] else left
            right = sil if self.filler[right] else right
        key = self._key(base, left, right, position)
        i = int(np.searchsorted(self.phone_keys, key))
        if i < self.phone_keys.shape[0] and int(self.phone_keys[i]) == key:
            return int(self.phone_ids[i])
        return -1

    def _nearest(self, base: int, left: int, right: int, position: int) -> int:
        order = [position, *(p for p in range(len(POSITIONS)) if p != position)]
        for p in order:
            pid = self._phone_id(base, left, right, p)
            if pid >= 0:
                return pid
        sil = self._ci_index.get("SIL", -1)
        if sil >= 0:
            new_left = sil if self.filler[left] or POSITIONS[position] in "bs" else left
            new_right = sil if self.filler[right] or POSITIONS[position] in "es" else right
            if (new_left, new_right) != (left, right):
                for p in order:
                    pid = self._phone_id(base, new_left, new_right, p)
                    if pid >= 0:
                        return pid
        return base

    def phone_index(self, name: str) -> int:
        """The id of a CI phone name (``SIL``, ``AA``...)."""
        try:
            return self._ci_index[name]
        except KeyError:
            raise SpeechEngineError(f"the acoustic model has no phone {name!r}") from None

    def hmm(self, base: str, left: str, right: str, position: str) -> tuple[int, tuple[int, int, int]]:
        """(transition matrix id, senone ids of the 3 states) of a triphone.

        ``position`` is ``'b'``, ``'e'``, ``'i'`` or ``'s'`` (word begin, end,
        internal, single). An absent triphone backs off as pocketsphinx does:
        other word positions, SIL for filler or word-edge contexts, then the
        CI phone. Filler bases (SIL, +NSN+...) ignore context; contexts may be
        fillers (read as SIL).
        """
        memo_key = (base, left, right, position)
        found = self._memo.get(memo_key)
        if found is not None:
            return found
        if position not in POSITIONS or len(position) != 1:
            raise SpeechEngineError(f"word position must be one of {', '.join(POSITIONS)}, not {position!r}")
        b, lc, rc = self.phone_index(base), self.phone_index(left), self.phone_index(right)
        pid = b if self.filler[b] else self._nearest(b, lc, rc, POSITIONS.index(position))
        senones = self.phone_senones[pid]
        found = (int(self.phone_tmat[pid]), (int(senones[0]), int(senones[1]), int(senones[2])))
        self._memo[memo_key] = found
        return found

    def mixture_weights(self, senones: np.ndarray) -> np.ndarray:
        """(n_streams, n_densities, len(senones)) float32 linear mixture weights, dequantised."""
        return self._mixture[:, np.asarray(senones, dtype=np.intp), :].transpose(0, 2, 1)

    def senone_scores(self, features: np.ndarray, senones: np.ndarray) -> np.ndarray:
        """(T, len(senones)) float32 natural-log likelihoods of each frame under each senone.

        ``features``: (T, 39) float32, the model's ``1s_c_d_dd`` vectors after
        CMN (streams 0-12, 13-25, 26-38). A senone's score sums over the
        streams the log of its weighted sum of all 128 densities of its
        codebook (variances floored at 1e-4).
        """
        x = np.ascontiguousarray(features, dtype=np.float32)
        width = sum(self.stream_sizes)
        if x.ndim != 2 or x.shape[1] != width:
            raise SpeechEngineError(f"features must have shape (frames, {width}), not {x.shape}")
        wanted = np.asarray(senones, dtype=np.int64).reshape(-1)
        if wanted.size and (wanted.min() < 0 or wanted.max() >= self.n_senones):
            raise SpeechEngineError(f"senone ids must lie in 0..{self.n_senones - 1}")
        out = np.empty((x.shape[0], wanted.size), dtype=np.float32)
        if x.shape[0] == 0 or wanted.size == 0:
            return out
        unique, inverse = np.unique(wanted, return_inverse=True)
        books = self.senone_codebook[unique]
        order = np.argsort(books, kind="stable")
        sorted_senones = unique[order]
        present, counts = np.unique(books[order], return_counts=True)
        columns = (present[:, None] * self.n_densities + np.arange(self.n_densities)).reshape(-1)
        plan = _ScoringPlan(
            senone_books=np.repeat(np.arange(present.size, dtype=np.int32), counts),
            senone_rows=sorted_senones.astype(np.int32),
            n_books=present.size,
            n_densities=self.n_densities,
            streams=[],
        )
        offset = 0
        for f, size in enumerate(self.stream_sizes):
            plan.streams.append((offset, size, np.take(self._gauss[f], columns, axis=0), self._mixture[f]))
            offset += size
        scores = np.empty((x.shape[0], sorted_senones.size), dtype=np.float32)
        # The blocks are those of the machine's thread count, however many threads score them:
        # BLAS products of other sizes round differently.
        size = min(_BLOCK_FRAMES, max(_MIN_SPLIT_FRAMES, -(-x.shape[0] // _default_workers())))
        blocks = [(start, min(start + size, x.shape[0])) for start in range(0, x.shape[0], size)]
        with one_blas_thread() as limited:
            if limited and len(blocks) > 1 and _workers() > 1:  # frame blocks in threads, each with a one-thread BLAS
                list(_pool(_workers()).map(lambda span: plan.score(x[span[0] : span[1]], scores[span[0] : span[1]]), blocks))
            else:
                for a, b in blocks:
                    plan.score(x[a:b], scores[a:b])
        position = np.empty(sorted_senones.size, dtype=np.intp)
        position[order] = np.arange(sorted_senones.size)
        np.take(scores, position[inverse], axis=1, out=out)
        return out


@dataclass
class _ScoringPlan:
    """What :meth:`AcousticModel.senone_scores` needs per frame block: senones grouped by codebook."""

    senone_books: np.ndarray  # (n,) int32 index among the codebooks present of each senone column
    senone_rows: np.ndarray  # (n,) int32 senone id of each column (its row of the stream's weights)
    n_books: int
    n_densities: int
    streams: list  # (first feature, size, Gaussian rows of the codebooks present, linear weights (n_sen, 128))

    def score(self, block: np.ndarray, out: np.ndarray) -> None:
        """Write the senone scores of ``block`` (frames, features) into ``out`` (frames, senones)."""
        frames = block.shape[0]
        peak_total = np.zeros((frames, self.n_books), dtype=np.float32)
        # The product over streams of each weighted sum stays above the smallest
        # weight cubed (~1e-34 > float32's smallest normal): one log at the end.
        for index, (offset, size, params, weights) in enumerate(self.streams):
            part = block[:, offset : offset + size]
            augmented = np.concatenate([part * part, part, np.ones((frames, 1), np.float32)], axis=1)
            dens = (augmented @ params.T).reshape(frames, self.n_books, self.n_densities)
            peak = np.empty((frames, self.n_books), dtype=np.float32)
            exp_below_peak(dens, peak)  # dens -> exp(dens - peak), peak: each codebook's largest
            peak_total += peak
            mix(dens, self.senone_books, self.senone_rows, weights, out, index > 0)
        np.log(out, out=out)
        out += np.take(peak_total, self.senone_books, axis=1)


_threads: int | None = None  # set by scoring_threads


def scoring_threads(count: int | None) -> None:
    """Score on ``count`` threads from now on (None: the default, two where the process may use two CPUs).

    A process that is one of several decoding side by side (a batch's
    workers) scores on one: the CPUs are already shared out.
    """
    global _threads
    if count is not None and count < 1:
        raise ValueError(f"scoring threads must be >= 1, got {count}")
    _threads = count


def _workers() -> int:
    return _threads or _default_workers()


@functools.cache
def _default_workers() -> int:
    return max(1, min(2, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)))


_BLAS_LOCK = threading.Lock()
_blas_users = 0  # threads inside one_blas_thread
_blas_limiter = None  # what restores the BLAS's own thread count when the last of them leaves


@functools.cache
def _blas():
    """threadpoolctl's view of the BLAS libraries loaded (numpy's), or None when there is none."""
    from threadpoolctl import ThreadpoolController

    blas = ThreadpoolController().select(user_api="blas")
    return blas if blas.lib_controllers else None


@contextmanager
def one_blas_thread() -> Iterator[bool]:
    """numpy's BLAS on one thread while any thread is inside; yields whether there is a BLAS to limit.

    Decoding's products are small: the BLAS's own threads would spin on the
    cores that scoring's threads, or a batch's other workers, decode on. And
    a product's rounding depends on how many threads share it, so on one
    thread an alignment is the same on every machine.
    """
    global _blas_users, _blas_limiter
    blas = _blas()
    if blas is None:
        yield False
        return
    with _BLAS_LOCK:
        if not _blas_users:
            _blas_limiter = blas.limit(limits=1)
        _blas_users += 1
    try:
        yield True
    finally:
        with _BLAS_LOCK:
            _blas_users -= 1
            if not _blas_users and _blas_limiter is not None:
                _blas_limiter.restore_original_limits()
                _blas_limiter = None


@functools.cache
def _pool(workers: int):
    from concurrent.futures import ThreadPoolExecutor

    return ThreadPoolExecutor(max_workers=workers, thread_name_prefix="senone-scores")


# A forked process has none of its parent's threads: it makes its own pool.
os.register_at_fork(after_in_child=_pool.cache_clear)


@functools.cache
def _weight_table() -> np.ndarray:
    """Linear weight of each sendump byte value."""
    return np.exp(-WEIGHT_STEP * np.arange(256)).astype(np.float32)


def _gaussian_matrix(means: np.ndarray, variances: np.ndarray) -> np.ndarray:
    """(n_cb * n_dens, 2 d + 1) float32: log N(x) = [x², x, 1] @ this.T, for every density of one stream.

    One row per density, so the codebooks a block needs are gathered as whole rows.
    """
    mean = means.reshape(-1, means.shape[-1]).astype(np.float64)
    var = variances.reshape(-1, variances.shape[-1]).astype(np.float64)
    constant = -0.5 * (np.sum(mean * mean / var, axis=1) + np.sum(np.log(2.0 * np.pi * var), axis=1))
    return np.concatenate([-0.5 / var, mean / var, constant[:, None]], axis=1).astype(np.float32)


def default_model_dir() -> Path:
    """The en-us model folder inside the pocketsphinx wheel."""
    import pocketsphinx

    return Path(pocketsphinx.get_model_path("en-us/en-us"))


def load_model(directory: str | os.PathLike[str] | None = None) -> AcousticModel:
    """The acoustic model in ``directory`` (default: pocketsphinx's en-us), once per process."""
    folder = Path(directory) if directory is not None else default_model_dir()
    return _load(str(folder.resolve()))


@functools.cache
def _load(folder: str) -> AcousticModel:
    directory = Path(folder)
    files = [directory / name for name in MODEL_FILES]
    missing = [str(f) for f in files if not f.is_file()]
    if missing:
        raise SpeechEngineError(f"acoustic model files missing: {', '.join(missing)}")
    with open(files[0], "rb") as head:
        binary = head.read(4) in _BINARY_MDEF_MAGIC
    if binary:  # read in ~30 ms: quicker than importing the cache helpers
        return _model_from_arrays(read_model_arrays(directory))
    from ..cache import files_key, load_entry, store_entry

    key = files_key("sphinx-am", files, CACHE_VERSION)
    arrays = load_entry(key)
    if arrays is None or set(arrays) != set(_ARRAY_NAMES):
        arrays = read_model_arrays(directory)
        store_entry(key, arrays)
    return _model_from_arrays(arrays)


_ARRAY_NAMES = (
    "ci_phones",
    "transitions",
    "filler",
    "phone_keys",
    "phone_ids",
    "phone_tmat",
    "phone_senones",
    "senone_codebook",
    "weights",
    "means",
    "variances",
)


def _model_from_arrays(arrays: dict[str, np.ndarray]) -> AcousticModel:
    values = {name: arrays[name] for name in _ARRAY_NAMES if name != "ci_phones"}
    return AcousticModel(ci_phones=tuple(str(name) for name in arrays["ci_phones"]), **values)


def read_model_arrays(directory: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Parse a PTM model folder into the arrays an :class:`AcousticModel` is made of (no cache)."""
    directory = Path(directory)
    mdef = read_mdef(directory / "mdef")
    n_ci = len(mdef["ci_phones"])
    means, mean_dims = read_gaussians(directory / "means")
    variances, var_dims = read_gaussians(directory / "variances")
    if mean_dims != var_dims:
        raise SpeechEngineError("means and variances of the acoustic model differ in shape")
    if means.shape[0] != n_ci:
        raise SpeechEngineError(f"not a PTM model: {means.shape[0]} codebooks for {n_ci} CI phones")
    if len(set(mean_dims[3])) != 1 or means.shape[1] > 3:
        raise SpeechEngineError("only models of at most 3 feature streams of one size are supported")
    np.maximum(variances, np.float32(VARIANCE_FLOOR), out=variances)
    weights = read_sendump(directory / "sendump", n_streams=means.shape[1], n_densities=means.shape[2], n_senones=mdef["n_sen"])
    transitions = read_transitions(directory / "transition_matrices")
    if transitions.shape[0] != mdef["n_tmat"]:
        raise SpeechEngineError(f"{transitions.shape[0]} transition matrices for an mdef of {mdef['n_tmat']}")
    return {
        "ci_phones": np.array(mdef["ci_phones"]),
        "transitions": transitions,
        "filler": mdef["filler"],
        "phone_keys": mdef["phone_keys"],
        "phone_ids": mdef["phone_ids"],
        "phone_tmat": mdef["phone_tmat"],
        "phone_senones": mdef["phone_senones"],
        "senone_codebook": mdef["senone_codebook"],
        "weights": weights,
        "means": means,
        "variances": variances,
    }


# --- file formats -------------------------------------------------------------


def read_mdef(path: str | os.PathLike[str]) -> dict:
    """An mdef (binary ``BMDF`` or text) as arrays: phones, triphone keys, tmats, senones, fillers."""
    data = Path(path).read_bytes()
    if data[:4] in _BINARY_MDEF_MAGIC:
        parsed = _read_binary_mdef(data)
    else:
        parsed = _read_text_mdef(data.decode("ascii"))
    ci_phones, filler, ctx, tmat, senones, n_sen = parsed
    n_ci = len(ci_phones)
    # ctx: (n_phone, 4) word position, base, left, right; CI phones first (-1)
    cd = np.arange(n_ci, ctx.shape[0])
    keys = ((ctx[cd, 0].astype(np.int64) * n_ci + ctx[cd, 1]) * n_ci + ctx[cd, 2]) * n_ci + ctx[cd, 3]
    order = np.argsort(keys, kind="stable")
    codebook = np.full(n_sen, -1, dtype=np.int32)
    base = np.concatenate([np.arange(n_ci), ctx[n_ci:, 1]]).astype(np.int32)
    codebook[senones.reshape(-1)] = np.repeat(base, senones.shape[1])
    if (codebook < 0).any():
        raise SpeechEngineError("the mdef has senones no phone uses")
    return {
        "ci_phones": ci_phones,
        "filler": filler,
        "phone_keys": keys[order],
        "phone_ids": cd[order].astype(np.int32),
        "phone_tmat": tmat.astype(np.int32),
        "phone_senones": senones.astype(np.int32),
        "senone_codebook": codebook,
        "n_sen": n_sen,
        "n_tmat": int(tmat.max()) + 1,
        "n_ci_sen": int(senones[:n_ci].max()) + 1,
    }


def _read_binary_mdef(data: bytes):
    order = "<" if data[:4] == b"BMDF" else ">"
    i32 = np.dtype(order + "i4")
    _magic, _version, desc_len = np.frombuffer(data, i32, 3)
    pos = 12 + int(desc_len)
    (n_ci, n_phone, n_emit, _n_ci_sen, n_sen, _n_tmat, n_sseq, _n_ctx, n_tree, _sil) = (int(v) for v in np.frombuffer(data, i32, 10, pos))
    pos += 40
    if n_emit != 3:
        raise SpeechEngineError(f"only 3-state HMMs are supported, not {n_emit}")
    names = []
    for _ in range(n_ci):
        end = data.index(b"\0", pos)
        names.append(data[pos:end].decode("ascii"))
        pos = end + 1
    pos = (pos + 3) & ~3
    pos += n_tree * 8  # the context tree: the phones carry their contexts too
    phones = np.frombuffer(data, np.dtype([("ssid", i32), ("tmat", i32), ("attr", "u1", 4)]), n_phone, pos)
    pos += n_phone * 12
    (n_values,) = np.frombuffer(data, i32, 1, pos)
    sseq = np.frombuffer(data, np.dtype(order + "u2"), int(n_values), pos + 4).reshape(n_sseq, n_emit)
    attr = phones["attr"].astype(np.int32)
    ctx = attr.copy()
    ctx[:n_ci] = -1
    filler = attr[:n_ci, 0].astype(bool)
    return names, filler, ctx, phones["tmat"].copy(), sseq[phones["ssid"]].astype(np.int32), n_sen


def _read_text_mdef(text: str):
    lines = [line.split() for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    header = {}
    body = 1
    while body < len(lines) and len(lines[body]) == 2 and lines[body][0].isdigit():
        header[lines[body][1]] = int(lines[body][0])
        body += 1
    rows = lines[body:]
    n_ci = header["n_base"]
    if len(rows) != n_ci + header["n_tri"]:
        raise SpeechEngineError("the text mdef's phone count does not match its header")
    names = [row[0] for row in rows[:n_ci]]
    index = {name: i for i, name in enumerate(names)}
    filler = np.array([row[4] == "filler" for row in rows[:n_ci]])
    ctx = np.full((len(rows), 4), -1, dtype=np.int32)
    for i, row in enumerate(rows[n_ci:], n_ci):
        ctx[i] = (POSITIONS.index(row[3]), index[row[0]], index[row[1]], index[row[2]])
    tmat = np.array([int(row[5]) for row in rows], dtype=np.int32)
    senones = np.array([[int(v) for v in row[6:-1]] for row in rows], dtype=np.int32)
    if senones.shape[1] != 3:
        raise SpeechEngineError("only 3-state HMMs are supported")
    return names, filler, ctx, tmat, senones, header["n_tied_state"]


def _read_s3(path: Path) -> tuple[dict[str, str], np.ndarray, str]:
    """An s3 binary file: its header fields, its payload as bytes after the magic, and its byte order."""
    data = path.read_bytes()
    if not data.startswith(b"s3\n"):
        raise SpeechEngineError(f"{path.name}: not an s3 binary file")
    end = data.index(b"endhdr\n") + len(b"endhdr\n")
    fields = {}
    for line in data[3:end].decode("ascii").splitlines()[:-1]:
        words = line.split()
        if len(words) >= 2 and not words[0].startswith("#"):
            fields[words[0]] = words[1]
    if np.frombuffer(data, "<u4", 1, end)[0] == _S3_MAGIC:
        order = "<"
    elif np.frombuffer(data, ">u4", 1, end)[0] == _S3_MAGIC:
        order = ">"
    else:
        raise SpeechEngineError(f"{path.name}: bad byte-order magic")
    return fields, np.frombuffer(data, np.uint8, offset=end + 4), order


def read_gaussians(path: str | os.PathLike[str]) -> tuple[np.ndarray, tuple]:
    """Means or variances: (n_codebooks, n_streams, n_densities, stream_size) float32 and the dimensions."""
    _fields, payload, order = _read_s3(Path(path))
    i32 = np.dtype(order + "i4")
    n_cb, n_feat, n_dens = (int(v) for v in np.frombuffer(payload, i32, 3))
    sizes = tuple(int(v) for v in np.frombuffer(payload, i32, n_feat, 12))
    (count,) = np.frombuffer(payload, i32, 1, 12 + 4 * n_feat)
    if int(count) != n_cb * n_dens * sum(sizes):
        raise SpeechEngineError(f"{Path(path).name}: parameter count does not match its dimensions")
    values = np.frombuffer(payload, order + "f4", int(count), 16 + 4 * n_feat).astype(np.float32)
    if len(set(sizes)) != 1:
        raise SpeechEngineError("feature streams of different sizes are not supported")
    return values.reshape(n_cb, n_feat, n_dens, sizes[0]), (n_cb, n_feat, n_dens, sizes)


def read_transitions(path: str | os.PathLike[str]) -> np.ndarray:
    """(n_tmat, n_state, n_state + 1) float64 natural-log transition probabilities, normalised and floored as pocketsphinx does."""
    _fields, payload, order = _read_s3(Path(path))
    n_tmat, n_src, n_dst, count = (int(v) for v in np.frombuffer(payload, order + "i4", 4))
    if n_dst != n_src + 1 or count != n_tmat * n_src * n_dst:
        raise SpeechEngineError(f"{Path(path).name}: unsupported transition matrix shape")
    raw = np.frombuffer(payload, order + "f4", count, 16).astype(np.float64).reshape(n_tmat, n_src, n_dst)
    prob = raw / raw.sum(axis=2, keepdims=True)
    prob = np.where((prob != 0) & (prob < TRANSITION_FLOOR), TRANSITION_FLOOR, prob)
    prob /= prob.sum(axis=2, keepdims=True)
    with np.errstate(divide="ignore"):
        return np.log(prob)


def read_sendump(path: str | os.PathLike[str], n_streams: int, n_densities: int, n_senones: int) -> np.ndarray:
    """(n_streams, n_densities, n_senones) uint8 quantised mixture weights (``-log w`` in :data:`WEIGHT_STEP` units)."""
    data = Path(path).read_bytes()
    order = "<"
    (n,) = np.frombuffer(data, "<i4", 1)
    if not 0 < n < 1000:
        order = ">"
    i32 = np.dtype(order + "i4")
    pos = 0
    fields = {}
    while True:
        (n,) = np.frombuffer(data, i32, 1, pos)
        pos += 4
        if n == 0:
            break
        words = data[pos : pos + int(n)].rstrip(b"\0").decode("ascii", "replace").split()
        if len(words) == 2 and words[1].isdigit():
            fields[words[0]] = int(words[1])
        pos += int(n)
    if fields.get("cluster_count", 0) != 0:
        raise SpeechEngineError("clustered (4-bit) sendump files are not supported")
    if fields.get("cluster_bits", 8) != 8:
        raise SpeechEngineError("only 8-bit sendump files are supported")
    rows, cols = (int(v) for v in np.frombuffer(data, i32, 2, pos))
    pos += 8
    streams = fields.get("feature_count", n_streams)
    if (streams, rows, cols) != (n_streams, n_densities, n_senones):
        raise SpeechEngineError(f"sendump shape {(streams, rows, cols)} does not match the model {(n_streams, n_densities, n_senones)}")
    size = streams * rows * cols
    if len(data) - pos != size:
        raise SpeechEngineError(f"sendump holds {len(data) - pos} weight bytes, not {size}")
    return np.frombuffer(data, np.uint8, size, pos).reshape(streams, rows, cols).copy()
