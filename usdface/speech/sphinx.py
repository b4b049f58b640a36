"""pocketsphinx 5 decoders for forced alignment and phone recognition.

The acoustic model, dictionary and phone language model ship inside the
pocketsphinx wheel. Alignment uses ``bestpath=False`` with very wide beams
(``beam=1e-100, wbeam=1e-80, pbeam=1e-100``); the defaults fail on some
clips. Decoders are expensive to build, so each thread keeps its own pair.
Times here are in 10 ms frames of the piece of audio decoded.

A decoder's cepstral mean carries over from one utterance to the next, so a
result depends on what the decoder decoded before. Every decoding function
takes ``cmn``, a mean as :func:`cepstral_mean` returns it, to start from
instead: decoding the same audio from the same mean gives the same result in
any process (decoders are primed at build, so their first utterance is not
special), which lets pieces of long audio be decoded in parallel.
"""

from __future__ import annotations

import logging
import multiprocessing
import re
import threading
from collections.abc import Iterator, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import pocketsphinx

from .. import phonemes
from ..errors import SpeechEngineError
from ..track import SILENCE
from . import g2p

log = logging.getLogger(__name__)

FRAME_S = 0.01
ALIGNMENT_OPTIONS = {"bestpath": False, "beam": 1e-100, "wbeam": 1e-80, "pbeam": 1e-100}
ALLPHONE_OPTIONS = {"lw": 2.0, "pip": 0.3, "beam": 1e-200, "pbeam": 1e-20}
_ALTERNATE = re.compile(r"\(\d+\)$")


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


def version() -> str:
    """The installed pocketsphinx version."""
    from importlib import metadata

    try:
        return metadata.version("pocketsphinx")
    except metadata.PackageNotFoundError:
        return "?"


def _is_filler(word: str) -> bool:
    return word.startswith(("<", "[", "+", "(")) or word == ""


class _Decoders(threading.local):
    alignment: pocketsphinx.Decoder | None = None
    allphone: pocketsphinx.Decoder | None = None
    initial_mean: str = ""


_decoders = _Decoders()


# 300 ms of fixed pseudo-random noise at -20 dBFS: a first utterance with energy in every frame
_PRIMING_PCM = (np.random.default_rng(0).standard_normal(4800) * 3277.0).astype("<i2").tobytes()


def _primed(decoder: pocketsphinx.Decoder) -> pocketsphinx.Decoder:
    """``decoder`` after one throw-away utterance, its cepstral mean back at the model's initial one."""
    initial = decoder.get_cmn(False)
    _decode(decoder, _PRIMING_PCM)
    decoder.set_cmn(initial)
    return decoder


def _alignment_decoder() -> pocketsphinx.Decoder:
    if _decoders.alignment is None:
        decoder = pocketsphinx.Decoder(lm=None, loglevel="FATAL", **ALIGNMENT_OPTIONS)
        decoder.set_align_text("a")  # a search to prime it with
        _decoders.alignment = _primed(decoder)
        _decoders.initial_mean = _decoders.alignment.get_cmn(False)
    return _decoders.alignment


def _new_allphone_decoder() -> pocketsphinx.Decoder:
    return pocketsphinx.Decoder(
        allphone=pocketsphinx.get_model_path("en-us/en-us-phone.lm.bin"), lm=None, loglevel="FATAL", **ALLPHONE_OPTIONS
    )


def _allphone_decoder() -> pocketsphinx.Decoder:
    if _decoders.allphone is None:
        _decoders.allphone = _new_allphone_decoder()
    return _decoders.allphone


def initial_cepstral_mean() -> str:
    """The acoustic model's initial cepstral mean (where a fresh decoder starts)."""
    _alignment_decoder()
    return _decoders.initial_mean


def cepstral_mean() -> str:
    """The alignment decoder's cepstral mean after its last utterance (a ``cmn`` to start from)."""
    return _alignment_decoder().get_cmn(False)


def _decode(decoder: pocketsphinx.Decoder, pcm: bytes, cmn: str | None = None) -> None:
    if cmn is not None:
        decoder.set_cmn(cmn)
    decoder.start_utt()
    decoder.process_raw(pcm, full_utt=True)
    decoder.end_utt()


def recognize_phones(pcm: bytes, fresh: bool = False) -> list[Phone]:
    """Phones of 16 kHz 16-bit mono PCM by allphone recognition (no transcript).

    ``fresh`` decodes with a new decoder, so the result does not depend on
    what this process decoded before (allphone search keeps more than the
    cepstral mean from one utterance to the next).
    """
    decoder = _new_allphone_decoder() if fresh else _allphone_decoder()
    _decode(decoder, pcm)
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


def ensure_pronunciations(words: Sequence[str]) -> None:
    """Add every word the dictionary lacks, with its G2P pronunciation."""
    decoder = _alignment_decoder()
    for word in dict.fromkeys(words):
        if decoder.lookup_word(word) is None:
            phones = " ".join(p for p, _ in g2p.pronounce(word))
            log.info("adding %r to the alignment dictionary as %s", word, phones)
            decoder.add_word(word, phones, True)


def count_prefix_words(pcm: bytes, words: Sequence[str], cmn: str | None = None) -> int:
    """How many of ``words``, from the first, the audio most likely holds.

    Decodes with a grammar that accepts any prefix of ``words`` (a chain with
    an exit after every word), so a piece cut from long audio takes just the
    words it contains. Starts from cepstral mean ``cmn``.
    """
    if not words:
        return 0
    decoder = _alignment_decoder()
    grammar = pocketsphinx.FsgModel("prefix", decoder.get_logmath(), 1.0, len(words) + 2)
    final = len(words) + 1
    grammar.set_start_state(0)
    grammar.set_final_state(final)
    grammar.null_trans_add(0, final, 0)
    for index, word in enumerate(words):
        grammar.trans_add(index, index + 1, 0, grammar.word_add(word))
        grammar.null_trans_add(index + 1, final, 0)
    decoder.add_fsg("prefix", grammar)
    decoder.activate_search("prefix")
    _decode(decoder, pcm, cmn)
    hypothesis = decoder.hyp()
    if hypothesis is None:
        return 0
    return len([w for w in hypothesis.hypstr.split() if not _is_filler(w)])


def align_phones(pcm: bytes, words: Sequence[str], cmn: str | None = None) -> list[Phone]:
    """Phone-level forced alignment of ``words`` to the audio, starting from cepstral mean ``cmn``.

    Raises :class:`SpeechEngineError` when pocketsphinx finds no alignment.
    """
    decoder = _alignment_decoder()
    try:
        decoder.set_align_text(" ".join(words))
        _decode(decoder, pcm, cmn)
        if decoder.hyp() is None:
            raise SpeechEngineError("pocketsphinx found no alignment")
        decoder.set_alignment()
        _decode(decoder, pcm)
        alignment = decoder.get_alignment()
    except RuntimeError as exc:
        raise SpeechEngineError(f"pocketsphinx alignment failed: {exc}") from exc
    if alignment is None:
        raise SpeechEngineError("pocketsphinx produced no phone alignment")
    phones: list[Phone] = []
    slot = -1
    for entry in alignment:
        name = _ALTERNATE.sub("", entry.name)
        filler = _is_filler(name)
        if not filler:
            slot += 1
        for phone in entry:
            phoneme = SILENCE if filler else phonemes.from_pocketsphinx(phone.name)
            states = [state.duration for state in phone]
            phones.append(
                Phone(phoneme, phone.start, phone.start + phone.duration, float(phone.score),
                      "" if filler else name, -1 if filler else slot,
                      states[0] if states else 0, states[-1] if states else 0)
            )
    if slot + 1 != len(words):
        raise SpeechEngineError(f"pocketsphinx aligned {slot + 1} of {len(words)} words")
    return phones


class _InlineExecutor(Executor):
    """Runs each task at once in this process (the serial path)."""

    def submit(self, fn, /, *args, **kwargs):  # type: ignore[no-untyped-def, override]
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 - handed to whoever reads the future, as a pool would
            future.set_exception(exc)
        return future


def _start_worker(words: tuple[str, ...]) -> None:
    ensure_pronunciations(words)


@contextmanager
def decoder_pool(workers: int, words: Sequence[str]) -> Iterator[Executor]:
    """An executor for decoding tasks: ``workers`` processes that know ``words``, or this process when ``workers`` <= 1.

    Tasks that pass their ``cmn`` give the same results either way.
    """
    if workers <= 1:
        yield _InlineExecutor()
        return
    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    with ProcessPoolExecutor(workers, mp_context=context, initializer=_start_worker, initargs=(tuple(words),)) as pool:
        yield pool
