"""espeak-ng through its C library: audio with sample-exact phoneme events.

:mod:`usdface.speech.espeak_native` binds ``libespeak-ng.so.1`` with ctypes
(synchronous mode, phoneme events). One synthesis collects the 22,050 Hz
16-bit PCM and the PHONEME / WORD / SENTENCE / MARK events; a phoneme starts
at its event's ``sample`` and ends where the next one starts, so the
durations sum exactly to the audio. Stress is not in the events: it comes
from ``espeak_TextToPhonemes`` for the same text, matched phoneme by phoneme.

English voices give the canonical ARPAbet phonemes (from espeak-ng's
mnemonics, :func:`usdface.phonemes.from_espeak`). Every other language gives
IPA phones (:mod:`usdface.ipa`): its synthesis runs in a fork server whose
library names phoneme events in IPA; a pause event is silence, a language
switch (``(en)``) gives its time to the phone before it, and a lone modifier
letter (``ʲ``) joins the phone before it.

The library is process-global state. Synthesis runs in a process forked for
each call from a fork server this process starts once (the library's
internal state would otherwise carry from one call to the next and change
the result); text-to-phonemes and the voice list use the library in this
process, serialised by :data:`_LOCK`.
"""

from __future__ import annotations

import atexit
import json
import logging
import math
import os
import selectors
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from functools import cached_property, lru_cache

import numpy as np

from .. import ipa, phonemes
from ..errors import ConfigurationError, OptionError, PhonemeError, SpeechEngineError, TextError
from ..track import NO_STRESS, SILENCE, PhonemeSegment
from . import espeak_native
from . import text as text_module
from .lexicon import Lexicon, Pronunciation
from .lexicon import data as lexicon_data
from .lexicon import stresses as lexicon_stresses
from .matching import matched_pairs
from .synthesis import Mark, Speech, SpeechEngine, register

log = logging.getLogger(__name__)

DEFAULT_VOICE = "en-us"
_STRESS_MARKS = {"'": 1, ",": 2, "ˈ": 1, "ˌ": 2}
_WORKER_TIMEOUT_S = 3600

_LOCK = threading.RLock()
_library: espeak_native.Library | None = None


@dataclass(frozen=True)
class Event:
    """One espeak-ng event: ``kind`` is phoneme, word, sentence or mark."""

    kind: str
    sample: int
    text_position: int = 0
    length: int = 0
    value: str = ""


@dataclass(frozen=True)
class RawSynthesis:
    """The PCM samples and events of one espeak-ng synthesis."""

    pcm: np.ndarray
    sample_rate: int
    version: str
    events: tuple[Event, ...]


def _typed(error: espeak_native.NativeError) -> Exception:
    if error.kind == "configuration":
        return ConfigurationError(str(error))
    if error.kind == "option":
        return OptionError(str(error))
    return SpeechEngineError(str(error))


def library() -> espeak_native.Library:
    """This process's libespeak-ng, loaded on first use (call with :data:`_LOCK` held)."""
    global _library
    if _library is None:
        try:
            _library = espeak_native.Library()
        except espeak_native.NativeError as exc:
            raise _typed(exc) from exc
    return _library


class _SynthesisServer:
    """This process's espeak-ng fork server (``espeak_native.py --serve``), started on first use.

    A process forked from one that had a server starts its own: the
    inherited pipes belong to the parent. ``ipa``: its phoneme events name
    IPA phones.
    """

    def __init__(self, ipa: bool = False) -> None:
        self.ipa = ipa
        self.process: subprocess.Popen | None = None
        self.owner = 0
        self.lock = threading.Lock()

    def request(self, request: dict, timeout: float) -> tuple[dict, bytes]:
        """Send one request; its reply header and PCM (SpeechEngineError when the server fails)."""
        with self.lock:
            if self.process is None or self.owner != os.getpid() or self.process.poll() is not None:
                self._start()
            assert self.process is not None and self.process.stdin is not None and self.process.stdout is not None
            try:
                self.process.stdin.write(json.dumps(request).encode("utf-8") + b"\n")
                self.process.stdin.flush()
                return _read_reply(self.process.stdout.fileno(), time.monotonic() + timeout)
            except (OSError, ValueError, TimeoutError) as exc:
                self.process.kill()
                self.process.wait()
                self.process = None
                raise SpeechEngineError(f"the espeak-ng worker failed: {exc}") from exc

    def close(self) -> None:
        """Let this process's server finish (it exits when its input closes)."""
        with self.lock:
            if self.process is not None and self.owner == os.getpid():
                assert self.process.stdin is not None
                self.process.stdin.close()
                try:
                    self.process.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    self.process.kill()
                    self.process.wait()
            self.process = None

    def _start(self) -> None:
        try:
            command = [sys.executable, "-I", espeak_native.__file__, "--serve", *(["--ipa"] if self.ipa else [])]
            self.process = subprocess.Popen(command, bufsize=0,
                                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
        except OSError as exc:
            raise SpeechEngineError(f"the espeak-ng worker did not run: {exc}") from exc
        self.owner = os.getpid()


def _read_reply(fd: int, deadline: float) -> tuple[dict, bytes]:
    """A JSON header line and the ``bytes`` of PCM it announces, read from ``fd`` before ``deadline``."""
    data = bytearray()
    header: dict | None = None
    with selectors.DefaultSelector() as selector:
        selector.register(fd, selectors.EVENT_READ)
        while header is None or len(data) < header.get("bytes", 0):
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not selector.select(remaining):
                raise TimeoutError("no reply in time")
            chunk = os.read(fd, 1 << 20)
            if not chunk:
                raise OSError("the worker closed its output")
            data += chunk
            if header is None and b"\n" in data:
                head, _, rest = bytes(data).partition(b"\n")
                header, data = json.loads(head), bytearray(rest)
    return header, bytes(data)


_servers = {False: _SynthesisServer(), True: _SynthesisServer(ipa=True)}
for _each in _servers.values():
    atexit.register(_each.close)


def speaks_english(voice: str) -> bool:
    """Whether an espeak-ng voice (``en-us``, ``en-gb-x-rp+m3``, ``gmw/en``) speaks English.

    >>> speaks_english("en-gb+f2"), speaks_english("fr"), speaks_english("gmw/en-US")
    (True, False, True)
    """
    base = voice.split("+")[0].split("/")[-1].lower()
    return base == "en" or base.startswith("en-")


def raw_synthesis(text: str, voice: str, ssml: bool = False, ipa: bool = False, **parameters: float | None) -> RawSynthesis:
    """Synthesise ``text`` in a child of this process's fork server: PCM and events, reproducibly.

    With ``ipa`` the phoneme events name IPA phones (``""`` for a pause).
    """
    request = {"text": text, "voice": voice, "ssml": ssml, "parameters": parameters}
    header, pcm = _servers[ipa].request(request, _WORKER_TIMEOUT_S)
    if "error" in header:
        raise _typed(espeak_native.NativeError(header["error"], header["kind"]))
    if len(pcm) != header["bytes"]:
        raise SpeechEngineError(f"the espeak-ng worker sent {len(pcm)} of {header['bytes']} bytes of audio")
    events = tuple(Event(*event) for event in header["events"])
    return RawSynthesis(np.frombuffer(pcm, dtype="<i2").astype(np.int16), header["sample_rate"], header["version"], events)


def text_to_phonemes(text: str, voice: str = DEFAULT_VOICE) -> list[list[tuple[str, int | None]]]:
    """espeak-ng's pronunciation of ``text``: per word, (mnemonic, stress or None).

    >>> text_to_phonemes("hello")
    [[('h', None), ('@', None), ('l', None), ('oU', 1)]]
    """
    with _LOCK:
        lib = library()
        try:
            lib.set_voice(voice)
        except espeak_native.NativeError as exc:
            raise _typed(exc) from exc
        raw = lib.text_to_phonemes(text)
    return [[_split_stress(token) for token in word] for word in raw]


def ipa_words(text: str, voice: str) -> list[list[tuple[str, int | None]]]:
    """espeak-ng's pronunciation of ``text`` in IPA: per word, (normalised phone, stress or None).

    It runs in a child of the fork server, as synthesis does: switching a
    library between many languages in one process is not safe. A phone the
    inventory lacks is a :class:`~usdface.errors.PhonemeError` that names it.

    >>> ipa_words("bonjour", "fr")
    [[('b', None), ('ɔ̃', None), ('ʒ', None), ('u', 1), ('ʁ', None)]]
    """
    return [list(word) for word in _ipa_words(text, voice)]


@lru_cache(maxsize=4096)
def _ipa_words(text: str, voice: str) -> tuple[tuple[tuple[str, int | None], ...], ...]:
    header, _ = _servers[True].request({"phonemes": text, "voice": voice}, _WORKER_TIMEOUT_S)
    if "error" in header:
        raise _typed(espeak_native.NativeError(header["error"], header["kind"]))
    words = []
    for word in header["words"]:
        phones: list[tuple[str, int | None]] = []
        for token, stress in map(_split_stress, word):
            phone = ipa.normalise(token)
            if not _ipa_parts(phone) or phone == SILENCE:
                if phones and _modifier_only(phone):
                    phones[-1] = (_joined(phones[-1][0], phone), phones[-1][1])
                continue
            phones.append((phone, stress))
        words.append(tuple(phones))
    return tuple(words)


def _split_stress(token: str) -> tuple[str, int | None]:
    stress = None
    while token and token[0] in "',%=ˈˌ":
        stress = _STRESS_MARKS.get(token[0], stress)
        token = token[1:]
    return token, stress


class EspeakEngine(SpeechEngine):
    """The espeak-ng text-to-speech engine (voices: every espeak-ng language, ``+variant`` allowed).

    ``rate`` is in words per minute (80–450), ``pitch`` 0–100, ``volume`` 0–200.
    """

    name = "espeak-ng"
    default_voice = DEFAULT_VOICE

    @cached_property
    def version(self) -> str:
        with _LOCK:
            return library().version

    def voices(self) -> tuple[str, ...]:
        with _LOCK:
            languages = library().languages()
        return tuple(sorted(languages))

    def speak(self, text: str, voice: str, *, rate: float | None, pitch: float | None, volume: float | None,
              lexicon: Lexicon | None = None) -> Speech:
        english = speaks_english(voice)
        language = voice_language(voice)
        plain = text_module.normalise(text, language=language)
        spoken = text_module.normalise_keeping_marks(text, language=language)
        has_marks = bool(text_module.MARK_PATTERN.search(spoken))
        said = spoken if has_marks else plain
        spans = text_module.word_spans(said, language=language)
        given = lexicon_pronunciations(spans, lexicon, voice)
        phoneme_text, spans = phoneme_input(said, spans, {index: mnemonics(p, voice) for index, p in given.items()})
        raw = raw_synthesis(phoneme_text, voice, has_marks, ipa=not english, rate=rate, pitch=pitch, volume=volume)
        if raw.pcm.size == 0:
            raise TextError(f"espeak-ng produced no audio for {text!r}")
        if english:
            segments = track_segments(raw, said, text_to_phonemes(plain, voice), voice, spans)
        else:
            segments = ipa_track_segments(raw, said, ipa_words(plain, voice), voice, spans)
        segments, relabel_warnings = lexicon_labels(segments, given, voice)
        marks = tuple(Mark(e.value, e.sample / raw.sample_rate) for e in raw.events if e.kind == "mark")
        warnings = relabel_warnings + (() if english else reading_warnings(raw, said, voice, spans))
        return Speech(raw.pcm, raw.sample_rate, segments, f"espeak-ng {raw.version} voice {voice}", plain, marks, warnings)


def lexicon_pronunciations(spans: Sequence[tuple[int, int, str]], lexicon: Lexicon | None, voice: str) -> dict[int, Pronunciation]:
    """The lexicon's first pronunciation of each word of ``spans`` it has, by word index.

    The lexicon is in the voice's language: ARPAbet for an English voice,
    IPA of the same language otherwise (an :class:`OptionError` when not).
    """
    if lexicon is None or not len(lexicon):
        return {}
    language = voice_language(voice)
    if lexicon.english != speaks_english(voice) or (
            not lexicon.english and lexicon.language.lower().partition("-")[0] != language.partition("-")[0]):
        raise OptionError(f"the lexicon is in {lexicon.language} but espeak-ng's voice {voice!r} speaks {language}; "
                          "give a lexicon read in the voice's language")
    found = {index: lexicon.lookup(word) for index, (_, _, word) in enumerate(spans)}
    return {index: pronunciations[0] for index, pronunciations in found.items() if pronunciations}


def mnemonics(pronunciation: Pronunciation, voice: str) -> tuple[str, ...]:
    """espeak-ng's mnemonics for each phone of a lexicon pronunciation (``data/lexicon.toml``), stress marks included.

    An English phone's stress digit becomes espeak-ng's stress mark. A phone
    the language's table lacks cannot be given to espeak-ng: a
    :class:`PhonemeError` names every such phone.

    >>> mnemonics(("Z", "IH1", "K", "S", "TH", "AO0", "R"), "en-us")
    ('z', "'I", 'k', 's', 'T', 'O:', 'r')
    >>> mnemonics(("ʒ", "e", "ʁ", "a", "ʁ"), "fr")
    ('Z', 'e', 'r', 'a', 'r')
    """
    tables = lexicon_data()
    if speaks_english(voice):
        spoken, unstressed = tables["english"]["espeak"], tables["english"]["unstressed"]
        result = []
        for phone in pronunciation:
            base, digit = phone.rstrip("012"), phone[len(phone.rstrip("012")):]
            if base not in spoken:
                raise PhonemeError(f"{phone!r} is not an ARPAbet phoneme espeak-ng can be given; it takes {' '.join(spoken)}")
            *onset, nucleus = (unstressed[base] if digit == "0" and base in unstressed else spoken[base]).split("|")
            result.append("|".join([*onset, {"1": "'", "2": ","}.get(digit, "") + nucleus]))
        return tuple(result)
    language = voice_language(voice)
    table = tables["espeak"].get(language) or tables["espeak"].get(language.partition("-")[0])
    if table is None:
        raise PhonemeError(f"usdface cannot give espeak-ng's {language} voice phones from a lexicon (no verified table for "
                           f"{language}; it has one for {', '.join(sorted(tables['espeak']))})")
    missing = [phone for phone in pronunciation if phone not in table]
    if missing:
        raise PhonemeError(f"espeak-ng's {language} voice cannot be given the phone{'s' if len(missing) > 1 else ''} "
                           f"{', '.join(dict.fromkeys(missing))} from a lexicon; it takes {' '.join(sorted(table))}")
    return tuple(table[phone] for phone in pronunciation)


def phoneme_input(said: str, spans: Sequence[tuple[int, int, str]],
                  replaced: Mapping[int, tuple[str, ...]]) -> tuple[str, list[tuple[int, int, str]]]:
    """``said`` with each word of ``replaced`` (by index) as espeak-ng phoneme input, ``[[m|n]]``, and the words' spans in it.

    A replaced word's span covers its mnemonics from the first phoneme (a
    stress mark before it is not in it, as espeak-ng's word event is not);
    its word stays the text's.

    >>> phoneme_input("hello zyxthor there", [(0, 5, "hello"), (6, 13, "zyxthor"), (14, 19, "there")], {1: ("'z", "I")})
    ("hello [['z|I]] there", [(0, 5, 'hello'), (9, 12, 'zyxthor'), (15, 20, 'there')])
    """
    if not replaced:
        return said, list(spans)
    out: list[str] = []
    length = cursor = 0
    result = []
    for index, (start, end, word) in enumerate(spans):
        out.append(said[cursor:start])
        length += start - cursor
        if index in replaced:
            piece = "|".join(replaced[index])
            out.append(f"[[{piece}]]")
            marks = len(piece) - len(piece.lstrip("',"))  # espeak-ng's word starts at its first phoneme
            result.append((length + 2 + marks, length + 2 + len(piece), word))
            length += len(piece) + 4
        else:
            out.append(said[start:end])
            result.append((length, length + end - start, word))
            length += end - start
        cursor = end
    out.append(said[cursor:])
    return "".join(out), result


def lexicon_labels(segments: list[PhonemeSegment], given: Mapping[int, Pronunciation],
                   voice: str) -> tuple[list[PhonemeSegment], tuple[str, ...]]:
    """``segments`` with each lexicon word's phonemes named and stressed as its pronunciation (``given`` by word index).

    espeak-ng names the phonemes it was given (a YU as its Y and UW, which
    join again); where it said a word with another number of phonemes, its
    own names stay and a warning says so.
    """
    if not given:
        return segments, ()
    english = speaks_english(voice)
    result = list(segments)
    warnings = []
    for index, pronunciation in sorted(given.items(), reverse=True):
        places = [k for k, s in enumerate(result) if s.word_index == index and not s.is_silence]
        if english:
            parts = [(phone, stress, len(lexicon_data()["english"]["espeak"][phone].split("|")))
                     for phone, stress in lexicon_stresses(pronunciation)]
        else:
            parts = [(phone, phonemes.default_stress(phone), 1) for phone in pronunciation]
        if not places or len(places) != sum(count for _, _, count in parts) or places != list(range(places[0], places[-1] + 1)):
            word = result[places[0]].word if places else str(index)
            warnings.append(f"espeak-ng said {word!r} with {len(places)} phonemes where the lexicon gives "
                            f"{' '.join(pronunciation)}; its phonemes are espeak-ng's")
            continue
        named = []
        cursor = places[0]
        for phone, stress, count in parts:
            first, last = result[cursor], result[cursor + count - 1]
            if not phonemes.is_vowel(phone):
                stress = NO_STRESS
            named.append(PhonemeSegment(phone, first.start, last.end, first.word, first.word_index, stress))
            cursor += count
        result[places[0]: places[-1] + 1] = _with_time(named)
    return result, tuple(reversed(warnings))


def _with_time(named: list[PhonemeSegment]) -> list[PhonemeSegment]:
    """A word's phonemes, each one espeak-ng gave no time (a final r before a pause) taking half of its neighbour's."""
    result = list(named)
    for k, segment in enumerate(result):
        if segment.end > segment.start or len(result) < 2:
            continue
        if k > 0:
            before = result[k - 1]
            middle = (before.start + before.end) / 2
            result[k - 1], result[k] = replace(before, end=middle), replace(segment, start=middle, end=before.end)
        else:
            after = result[1]
            middle = (after.start + after.end) / 2
            result[0], result[1] = replace(segment, start=after.start, end=middle), replace(after, start=middle)
    return result


def reading_warnings(raw: RawSynthesis, spoken: str, voice: str,
                     spans: Sequence[tuple[int, int, str]] | None = None) -> tuple[str, ...]:
    """A warning per language espeak-ng switched to from ``voice``'s own, naming the words of ``spoken`` it said so.

    ``spans`` are the words' places in the text espeak-ng was given (by default, ``spoken``'s).

    espeak-ng speaks a word it takes as foreign, or cannot read (kanji, to its
    Japanese voice), in another language, usually English: the visemes
    follow what it said, not what the language would say.
    """
    language = voice_language(voice)
    spans = list(spans) if spans is not None else text_module.word_spans(spoken, language=language)
    own = language.partition("-")[0]
    current = own
    foreign: dict[str, dict[str, None]] = {}  # language -> the words said in it, in order
    for group, words_spoken in _word_groups(raw.events, spans):
        for event in group:
            if event.value.startswith("("):
                current = event.value.strip("()").lower().partition("-")[0]
            if current != own:
                foreign.setdefault(current, {}).update(dict.fromkeys(w for _, w in words_spoken if w))
    how = "in kana" if own == "ja" else f"as {language} is written"
    return tuple(
        f"espeak-ng's {language} voice spoke {', '.join(map(repr, words))} as {code}, not {language}; respell "
        f"{'it' if len(words) == 1 else 'them'} {how} to have {language} said"
        for code, words in foreign.items()
    )


def track_segments(raw: RawSynthesis, spoken: str, stress_words: list[list[tuple[str, int | None]]],
                   voice: str = DEFAULT_VOICE, spans: Sequence[tuple[int, int, str]] | None = None) -> list[PhonemeSegment]:
    """The timed phonemes of an English synthesis (before silence filling).

    Each phoneme event runs to the next phoneme event (the last to the end of
    the audio); two-phone mnemonics split by their time shares; dropped
    mnemonics extend the phoneme before them. Phonemes belong to the words
    of ``spoken``, each word its own: where espeak-ng speaks several words as
    one ("of the"), their phonemes are shared out by each word's own
    pronunciation.
    """
    def pronounce(word: str) -> list[str]:
        return [m for spoken_word in text_to_phonemes(word, voice) for m, _ in spoken_word]

    spans = list(spans) if spans is not None else text_module.word_spans(spoken)
    return _timed_segments(raw, spans, stress_words, lambda value: value, phonemes.from_espeak, pronounce)


def ipa_track_segments(raw: RawSynthesis, spoken: str, stress_words: list[list[tuple[str, int | None]]],
                       voice: str, spans: Sequence[tuple[int, int, str]] | None = None) -> list[PhonemeSegment]:
    """The timed IPA phones of a synthesis in another language (events named in IPA), as :func:`track_segments`."""
    def pronounce(word: str) -> list[str]:
        return [phone for spoken_word in ipa_words(word, voice) for phone, _ in spoken_word]

    spans = list(spans) if spans is not None else text_module.word_spans(spoken, language=voice_language(voice))
    return _timed_segments(raw, spans, stress_words, ipa.normalise, _ipa_parts, pronounce)


def voice_language(voice: str) -> str:
    """The language code of an espeak-ng voice: ``fr+m3`` -> ``fr``, ``roa/pt-BR`` -> ``pt-br``."""
    return voice.split("+")[0].split("/")[-1].lower()


def _ipa_parts(phone: str) -> tuple[tuple[str, float], ...]:
    """One IPA phone event as (phone, share) parts: a pause is silence; a language switch or lone modifier is nothing."""
    if not phone:
        return ((SILENCE, 1.0),)
    if phone.startswith("(") or _modifier_only(phone):
        return ()
    ipa.features(phone)  # a PhonemeError names an unknown phone
    return ((phone, 1.0),)


def _modifier_only(phone: str) -> bool:
    try:
        ipa.features(phone)
    except PhonemeError as error:
        return "has no IPA letter" in str(error)
    return False


def _timed_segments(raw: RawSynthesis, spans: list[tuple[int, int, str]], stress_words: list[list[tuple[str, int | None]]],
                    name: Callable[[str], str], parts_of: Callable[[str], tuple[tuple[str, float], ...]],
                    pronounce: Callable[[str], list[str]]) -> list[PhonemeSegment]:
    phoneme_events = [
        (event, index, word)
        for group, words_spoken in _word_groups(raw.events, spans)
        for event, (index, word) in zip(group, _owners([name(e.value) for e in group], words_spoken, pronounce))
    ]
    names = [name(e.value) for e, _, _ in phoneme_events]
    stresses = _stresses(names, stress_words)
    total = raw.pcm.size
    segments: list[PhonemeSegment] = []
    for index, (event, w_index, w_text) in enumerate(phoneme_events):
        start = min(event.sample, total)
        end = min(phoneme_events[index + 1][0].sample, total) if index + 1 < len(phoneme_events) else total
        parts = parts_of(names[index])
        if not parts:
            if segments and end > start:
                last = segments[-1]
                segments[-1] = PhonemeSegment(_joined(last.phoneme, names[index]), last.start, end / raw.sample_rate,
                                              last.word, last.word_index, last.stress)
            continue
        cursor = start
        for part_index, (phoneme, share) in enumerate(parts):
            part_end = end if part_index == len(parts) - 1 else cursor + int(round(share * (end - start)))
            if phoneme == SILENCE:
                segments.append(PhonemeSegment(SILENCE, cursor / raw.sample_rate, part_end / raw.sample_rate))
            else:
                stress = stresses[index] if part_index == 0 else phonemes.default_stress(phoneme)
                if not phonemes.is_vowel(phoneme):
                    stress = NO_STRESS
                elif stress == NO_STRESS:
                    stress = 0
                segments.append(PhonemeSegment(phoneme, cursor / raw.sample_rate, part_end / raw.sample_rate, w_text, w_index, stress))
            cursor = part_end
    return segments


def _joined(phone: str, modifier: str) -> str:
    """``phone`` with a lone IPA modifier letter that followed it (``p`` + ``ʲ``), when that is a phone."""
    if phone == SILENCE or not modifier or modifier.startswith("(") or not ipa.is_ipa_phone(phone):
        return phone
    joined = ipa.normalise(phone + modifier)
    return joined if ipa.is_ipa_phone(joined) else phone


def _word_groups(events: Sequence[Event], spans: list[tuple[int, int, str]]) -> list[tuple[list[Event], list[tuple[int, str]]]]:
    """The phoneme events of each espeak-ng word, with the (index, word) of ``spans`` it spoke.

    An espeak-ng word speaks the words of the text that start between its own
    position and the next espeak-ng word's; one that starts inside a word
    (a word espeak-ng splits) speaks that word.
    """
    positions = [event.text_position - 1 for event in events if event.kind == "word"]
    groups: list[tuple[list[Event], list[tuple[int, str]]]] = [([], [])]
    number = -1
    for event in events:
        if event.kind == "word":
            number += 1
            start, following = positions[number], positions[number + 1] if number + 1 < len(positions) else math.inf
            spoken = [(i, w) for i, (s, _, w) in enumerate(spans) if start <= s < following]
            spoken = spoken or [(i, w) for i, (s, e, w) in enumerate(spans) if s <= start < e]
            groups.append(([], spoken or [(-1, "")]))
        elif event.kind == "phoneme":
            groups[-1][0].append(event)
    if not groups[0][0]:
        groups.pop(0)
    else:  # phonemes before the first word (a leading pause) belong to no word
        groups[0] = (groups[0][0], [(-1, "")])
    return groups


def _owners(mnemonics: list[str], words: list[tuple[int, str]], pronounce: Callable[[str], list[str]]) -> list[tuple[int, str]]:
    """Which of ``words`` (spoken as one espeak-ng word) each of its phoneme ``mnemonics`` belongs to (``pronounce``: a word's phones).

    Each word starts at the first phoneme matched to its own pronunciation
    (or where its share of the pronunciations puts it) and keeps at least one
    phoneme when there are enough.
    """
    if len(words) == 1:
        return words * len(mnemonics)
    pronunciations = [pronounce(word) for _, word in words]
    reference = [m for p in pronunciations for m in p]
    owner = [k for k, p in enumerate(pronunciations) for _ in p]
    first: list[int | None] = [None] * len(words)
    for event, position in matched_pairs(mnemonics, reference):
        if first[owner[position]] is None:
            first[owner[position]] = event
    count, total, offset = len(mnemonics), max(len(reference), 1), 0
    starts: list[int] = []
    for found, pronunciation in zip(first, pronunciations):
        starts.append(round(offset / total * count) if found is None else found)
        offset += len(pronunciation)
    starts[0] = 0
    for k in range(1, len(starts)):
        starts[k] = max(starts[k], starts[k - 1] + (1 if count >= len(words) else 0))
    if count >= len(words):
        starts[-1] = min(starts[-1], count - 1)
        for k in range(len(starts) - 2, 0, -1):
            starts[k] = min(starts[k], starts[k + 1] - 1)
    return [words[max(k for k, start in enumerate(starts) if start <= event)] for event in range(count)]


def _stresses(event_mnemonics: list[str], stress_words: list[list[tuple[str, int | None]]]) -> list[int]:
    """Stress per phoneme event, matched from the text-to-phonemes output."""
    reference = [(m, s) for word in stress_words for m, s in word]
    stresses = [NO_STRESS] * len(event_mnemonics)
    for event_index, reference_index in matched_pairs(event_mnemonics, [m for m, _ in reference]):
        stress = reference[reference_index][1]
        stresses[event_index] = 0 if stress is None else stress
    return stresses


register(EspeakEngine())
