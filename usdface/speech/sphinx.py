"""pocketsphinx 5: phone recognition, the pronouncing dictionary, and the phones both aligners report.

The acoustic model, dictionary and phone language model ship inside the
pocketsphinx wheel. Recognition without a transcript is pocketsphinx's
allphone search over triphones with its phone language model; forced
alignment is :mod:`usdface.speech.align`'s own search on the same acoustic
model. Each thread keeps one decoder (the acoustic model loads once). Times
here are in 10 ms frames of the piece of audio decoded.

A decoder's cepstral mean and its front end's noise estimate carry over from
one utterance to the next, so a result would depend on what the decoder
decoded before. Every decode therefore starts from ``cmn``, a mean as
:func:`cepstral_mean` returns it (default: the model's initial one), with a
fresh noise estimate. Decoding the same audio from the same mean so gives the
same result in any process and in any order.
"""

from __future__ import annotations

import ctypes
import functools
import logging
import os
import signal
import sys
import tempfile
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor, Future
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import ParamSpec, TypeVar

import numpy as np
import pocketsphinx

from .. import phonemes
from . import g2p

log = logging.getLogger(__name__)

_P = ParamSpec("_P")
_T = TypeVar("_T")

FRAME_S = 0.01
# The decoder's options; the allphone search is made with ALLPHONE_OPTIONS.
DECODER_OPTIONS = {"bestpath": False, "beam": 1e-100, "wbeam": 1e-80, "pbeam": 1e-100}
ALLPHONE_OPTIONS = {"lw": 2.0, "pip": 0.3, "beam": 1e-200, "pbeam": 1e-20}
# prctl's option asking the kernel to signal this process when its parent dies (Linux).
PR_SET_PDEATHSIG = 1
# How often a pool worker without prctl looks whether its parent is still there, in seconds.
PARENT_CHECK_S = 0.5


@dataclass(frozen=True)
class Phone:
    """One decoded phone: frames ``start`` to ``end`` (exclusive) and its acoustic score.

    Aligned phones also carry the frames of their first and last HMM state
    (0 when unknown, as for recognised phones).
    """

    phoneme: str
    start: int
    end: int
    score: float
    word: str = ""
    word_slot: int = -1  # position in the aligned word list; -1 for silence and fillers
    first_state: int = 0
    last_state: int = 0

    @property
    def frames(self) -> int:
        return self.end - self.start


@functools.cache
def version() -> str:
    """The installed pocketsphinx version: its wheel's dist-info folder says it (reading the package metadata takes 30 ms)."""
    found = list(Path(pocketsphinx.__file__).resolve().parent.parent.glob("pocketsphinx-*.dist-info"))
    if len(found) == 1:
        return found[0].name.removeprefix("pocketsphinx-").removesuffix(".dist-info")
    from importlib import metadata

    try:
        return metadata.version("pocketsphinx")
    except metadata.PackageNotFoundError:
        return "?"


def _is_filler(word: str) -> bool:
    return word.startswith(("<", "[", "+", "(")) or word == ""


class _Decoders(threading.local):
    decoder: pocketsphinx.Decoder | None = None
    initial_mean: str = ""
    allphone_ready: bool = False


_decoders = _Decoders()

_ALLPHONE_SEARCH = "allphone"


def _decoder() -> pocketsphinx.Decoder:
    """This thread's decoder, with an empty word dictionary (phone recognition needs none; the whole one would cost most of its start)."""
    if _decoders.decoder is None:
        with tempfile.TemporaryDirectory(prefix="usdface-dict-") as folder:
            path = os.path.join(folder, "words.dict")
            open(path, "w", encoding="utf-8").close()
            decoder = pocketsphinx.Decoder(lm=None, dict=path, loglevel="FATAL", **DECODER_OPTIONS)
        _decoders.initial_mean = decoder.get_cmn(False)
        _decoders.decoder = decoder
        _decoders.allphone_ready = False
    return _decoders.decoder


@functools.lru_cache(maxsize=65536)
def pronunciations(word: str) -> tuple[tuple[str, ...], ...]:
    """Each pronunciation of a dictionary word as pocketsphinx phones: the pronouncing dictionary's, else G2P's.

    >>> pronunciations("the")
    (('DH', 'AH'), ('DH', 'IY'))
    """
    lines = _dictionary_lines(word)
    if lines:
        return tuple(tuple(line.decode("utf-8").split()[1:]) for line in lines)
    phones = tuple(p for p, _ in g2p.pronounce(word))
    log.info("pronouncing %r by G2P as %s", word, " ".join(phones))
    return (phones,)


@functools.cache
def _dictionary() -> bytes:
    with open(pocketsphinx.get_model_path("en-us/cmudict-en-us.dict"), "rb") as handle:
        return handle.read()


def _head(text: bytes, start: int) -> tuple[bytes, int]:
    """The word (without its ``(n)`` alternate mark) of the dictionary line at ``start``, and where the line ends."""
    end = text.find(b"\n", start)
    end = len(text) if end < 0 else end
    space = text.find(b" ", start, end)
    head = text[start: end if space < 0 else space]
    if head.endswith(b")") and b"(" in head:
        head = head[: head.rindex(b"(")]
    return head, end


def _dictionary_lines(word: str) -> list[bytes]:
    """The pronouncing dictionary's lines for ``word`` (its alternates too), by binary search.

    The dictionary lists words in sorted order, each word's alternates after it.
    """
    text, key = _dictionary(), word.encode("utf-8")
    lo, hi = 0, len(text)  # lines starting before lo sort before key; lines from hi on do not
    while lo < hi:
        middle = text.rfind(b"\n", 0, (lo + hi) // 2) + 1
        middle = max(middle, lo)
        head, end = _head(text, middle)
        if head < key:
            lo = end + 1
        else:
            hi = middle
    lines = []
    while lo < len(text):
        head, end = _head(text, lo)
        if head != key:
            break
        lines.append(text[lo:end].rstrip(b"\r"))
        lo = end + 1
    return lines


def _allphone(decoder: pocketsphinx.Decoder) -> None:
    """Activate the decoder's phone-loop search (added on first use with :data:`ALLPHONE_OPTIONS`).

    A search reads its beams and weights from the configuration when it is
    made, so the recognition options are set only while it is made.
    """
    if not _decoders.allphone_ready:
        config = decoder.config
        kept = {name: config[name] for name in ALLPHONE_OPTIONS}
        for name, value in ALLPHONE_OPTIONS.items():
            config[name] = value
        try:
            decoder.add_allphone_file(_ALLPHONE_SEARCH, pocketsphinx.get_model_path("en-us/en-us-phone.lm.bin"))
        finally:
            for name, value in kept.items():
                config[name] = value
        _decoders.allphone_ready = True
    decoder.activate_search(_ALLPHONE_SEARCH)


def initial_cepstral_mean() -> str:
    """The acoustic model's initial cepstral mean (where a fresh decoder starts)."""
    _decoder()
    return _decoders.initial_mean


def cepstral_mean() -> str:
    """The cepstral mean after the last utterance this thread decoded (a ``cmn`` to start from)."""
    return _decoder().get_cmn(False)


def _reset_noise(decoder: pocketsphinx.Decoder) -> None:
    # The front end's noise estimate otherwise carries over from the last
    # utterance; start_stream() resets it (deprecated for streaming use only).
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        decoder.start_stream()


def _decode(decoder: pocketsphinx.Decoder, pcm: bytes, cmn: str | None = None) -> None:
    """One utterance; with ``cmn``, from that cepstral mean and a fresh noise estimate (a first pass)."""
    if cmn is not None:
        decoder.set_cmn(cmn)
        _reset_noise(decoder)
    decoder.start_utt()
    decoder.process_raw(pcm, full_utt=True)
    decoder.end_utt()


def recognize_phones(pcm: bytes, cmn: str | None = None) -> list[Phone]:
    """Phones of 16 kHz 16-bit mono PCM by allphone recognition (no transcript).

    Starts from cepstral mean ``cmn`` (default: the model's initial one) and
    a fresh noise estimate, so the result depends on nothing decoded before
    (it is what a new decoder gives).
    """
    decoder = _decoder()
    _allphone(decoder)
    _decode(decoder, pcm, initial_cepstral_mean() if cmn is None else cmn)
    logmath = decoder.get_logmath()
    phones = []
    for segment in decoder.seg():
        score = logmath.log(segment.ascore) if segment.ascore > 0 else -1e9
        phones.append(Phone(phonemes.from_pocketsphinx(segment.word), segment.start_frame, segment.end_frame + 1, score))
    return phones


def frame_scores(phones: Sequence[Phone], frames: int) -> np.ndarray:
    """Each phone's score spread evenly over its frames: a per-frame score curve."""
    curve = np.zeros(frames, dtype=np.float64)
    for phone in phones:
        lo, hi = max(phone.start, 0), min(phone.end, frames)
        if hi > lo:
            curve[lo:hi] = phone.score / (phone.end - phone.start)
    return curve


class InlineExecutor(Executor):
    """Runs each task at once in this process (the serial path)."""

    def submit(self, fn: Callable[_P, _T], /, *args: _P.args, **kwargs: _P.kwargs) -> Future[_T]:
        future: Future[_T] = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 - handed to whoever reads the future, as a pool would
            future.set_exception(exc)
        return future


@contextmanager
def decoder_pool(workers: int) -> Iterator[Executor]:
    """An executor for decoding tasks: ``workers`` processes, or this process when ``workers`` is 0 (or this process is a daemon).

    Tasks that pass their ``cmn`` give the same results either way.
    """
    import multiprocessing  # only a pool needs it: most runs never start one
    from concurrent.futures import ProcessPoolExecutor

    if workers <= 0 or multiprocessing.current_process().daemon:
        yield InlineExecutor()  # a daemonic process (a pool's or a cluster's worker) may not start processes
        return
    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    with ProcessPoolExecutor(workers, mp_context=context, initializer=exit_with_parent, initargs=(os.getpid(),)) as pool:
        yield pool


def exit_with_parent(parent: int) -> None:
    """Pool worker initializer: end this process when ``parent`` dies, even by kill -9.

    A worker waiting for its next task would otherwise wait forever. On Linux
    the kernel sends SIGKILL (prctl's PR_SET_PDEATHSIG; the pool's processes
    are started by the thread that holds the pool, which outlives them);
    elsewhere a thread checks every ``PARENT_CHECK_S`` whether the parent is
    gone.
    """
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0:
            if os.getppid() != parent:  # it died before the request was made
                os._exit(1)
            return
    threading.Thread(target=_exit_when_orphaned, args=(parent,), name="usdface-parent-watch", daemon=True).start()


def _exit_when_orphaned(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(PARENT_CHECK_S)
    os._exit(1)
