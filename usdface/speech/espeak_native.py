"""ctypes binding of libespeak-ng (standard library only), and its synthesis worker.

This module loads ``libespeak-ng.so.1``, initialises it in synchronous mode
with phoneme events, and collects PCM plus PHONEME / WORD / SENTENCE / MARK
events through the synth callback (layouts as in espeak-ng's ``speak_lib.h``).

The library keeps state in function statics (pitch flutter, wave phase) that
carry from one synthesis to the next, so the same text comes out slightly
differently on every call in one process. Run as a script, this module is a
one-shot worker: it reads a JSON request on stdin, synthesises it in a fresh
process and writes a JSON header line plus the raw PCM to stdout, so every
synthesis starts from the same state and is reproducible. With ``--serve`` it
is a fork server instead (:func:`fork_server`): one request per line, each
synthesised in a child forked from the initialised, never-used library, so
the result is the same and a process that synthesises many lines starts
Python and the library once. ``--serve --ipa`` serves phoneme events that
name IPA phones rather than espeak-ng mnemonics (the library fixes this when
it is initialised), for languages other than English. It imports nothing outside the standard
library, so it starts quickly.
"""

from __future__ import annotations

import ctypes
import json
import os
import sys

LIBRARY = "libespeak-ng.so.1"

# speak_lib.h
AUDIO_OUTPUT_SYNCHRONOUS = 2
INITIALIZE_PHONEME_EVENTS = 0x0001
INITIALIZE_PHONEME_IPA = 0x0002
PHONEMES_IPA = 0x0002
INITIALIZE_DONT_EXIT = 0x8000
CHARS_UTF8 = 1
SSML = 0x10
# espeakPHONEMES: text inside [[ ]] is read as espeak-ng phoneme mnemonics. Always on: text
# normalisation strips brackets, so the only [[ ]] espeak-ng sees are a lexicon word's phonemes.
PHONEME_INPUT = 0x100
POS_CHARACTER = 1
EVENT_LIST_TERMINATED = 0
EVENT_WORD = 1
EVENT_SENTENCE = 2
EVENT_MARK = 3
EVENT_MSG_TERMINATED = 6
EVENT_PHONEME = 7
PARAMETERS = {"rate": 1, "volume": 2, "pitch": 3}
RANGES = {"rate": (80, 450), "volume": (0, 200), "pitch": (0, 100)}
SEPARATOR = "|"


class NativeError(Exception):
    """Something went wrong inside libespeak-ng; ``kind`` is "configuration", "option" or "engine"."""

    def __init__(self, message: str, kind: str = "engine") -> None:
        super().__init__(message)
        self.kind = kind


class _EventId(ctypes.Union):
    _fields_ = [("number", ctypes.c_int), ("name", ctypes.c_char_p), ("string", ctypes.c_char * 8)]


class _Event(ctypes.Structure):
    _fields_ = [
        ("type", ctypes.c_int),
        ("unique_identifier", ctypes.c_uint),
        ("text_position", ctypes.c_int),
        ("length", ctypes.c_int),
        ("audio_position", ctypes.c_int),
        ("sample", ctypes.c_int),
        ("user_data", ctypes.c_void_p),
        ("id", _EventId),
    ]


class _Voice(ctypes.Structure):
    _fields_ = [
        ("name", ctypes.c_char_p),
        ("languages", ctypes.c_void_p),
        ("identifier", ctypes.c_char_p),
        ("gender", ctypes.c_ubyte),
        ("age", ctypes.c_ubyte),
        ("variant", ctypes.c_ubyte),
        ("xx1", ctypes.c_ubyte),
        ("score", ctypes.c_int),
        ("spare", ctypes.c_void_p),
    ]


_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_short), ctypes.c_int, ctypes.POINTER(_Event))


class _Collector:
    """Receives the synth callback's PCM blocks and events (as plain lists)."""

    def __init__(self) -> None:
        self.blocks: list[bytes] = []
        self.events: list[list] = []

    def __call__(self, wav: ctypes._Pointer[ctypes.c_short], count: int, events: ctypes._Pointer[_Event]) -> int:
        if wav and count > 0:
            self.blocks.append(ctypes.string_at(wav, count * 2))
        index = 0
        while events and events[index].type != EVENT_LIST_TERMINATED:
            event = events[index]
            if event.type == EVENT_PHONEME:
                value = event.id.string.decode("utf-8", "replace")
                self.events.append(["phoneme", event.sample, event.text_position, 0, value])
            elif event.type == EVENT_WORD:
                self.events.append(["word", event.sample, event.text_position, event.length, str(event.id.number)])
            elif event.type == EVENT_SENTENCE:
                self.events.append(["sentence", event.sample, event.text_position, 0, ""])
            elif event.type == EVENT_MARK:
                name = event.id.name.decode("utf-8", "replace") if event.id.name else ""
                self.events.append(["mark", event.sample, event.text_position, 0, name])
            elif event.type == EVENT_MSG_TERMINATED:
                break
            index += 1
        return 0


class Library:
    """The loaded, initialised libespeak-ng of this process (``ipa``: phoneme events name IPA phones)."""

    def __init__(self, ipa: bool = False) -> None:
        try:
            lib = ctypes.CDLL(LIBRARY)
        except OSError as exc:
            raise NativeError(f"cannot load {LIBRARY} ({exc}); install espeak-ng (Debian: libespeak-ng1)", "configuration") from exc
        lib.espeak_Initialize.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_char_p, ctypes.c_int]
        lib.espeak_SetSynthCallback.argtypes = [_CALLBACK]
        lib.espeak_Synth.argtypes = [
            ctypes.c_void_p, ctypes.c_size_t, ctypes.c_uint, ctypes.c_int, ctypes.c_uint, ctypes.c_uint,
            ctypes.POINTER(ctypes.c_uint), ctypes.c_void_p,
        ]
        lib.espeak_SetVoiceByName.argtypes = [ctypes.c_char_p]
        lib.espeak_SetParameter.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int]
        lib.espeak_GetParameter.argtypes = [ctypes.c_int, ctypes.c_int]
        lib.espeak_TextToPhonemes.argtypes = [ctypes.POINTER(ctypes.c_void_p), ctypes.c_int, ctypes.c_int]
        lib.espeak_TextToPhonemes.restype = ctypes.c_char_p
        lib.espeak_ListVoices.argtypes = [ctypes.c_void_p]
        lib.espeak_ListVoices.restype = ctypes.POINTER(ctypes.POINTER(_Voice))
        lib.espeak_Info.argtypes = [ctypes.c_void_p]
        lib.espeak_Info.restype = ctypes.c_char_p
        options = INITIALIZE_PHONEME_EVENTS | INITIALIZE_DONT_EXIT | (INITIALIZE_PHONEME_IPA if ipa else 0)
        rate = lib.espeak_Initialize(AUDIO_OUTPUT_SYNCHRONOUS, 0, None, options)
        if rate <= 0:
            raise NativeError(f"{LIBRARY} failed to initialise (is espeak-ng-data installed?)", "configuration")
        self.lib = lib
        self.sample_rate = rate
        self.version = (lib.espeak_Info(None) or b"?").decode()
        self.collector = _Collector()
        self._callback = _CALLBACK(self._dispatch)  # must live as long as the library
        lib.espeak_SetSynthCallback(self._callback)
        self.defaults = {name: lib.espeak_GetParameter(code, 0) for name, code in PARAMETERS.items()}

    def _dispatch(self, wav: ctypes._Pointer[ctypes.c_short], count: int, events: ctypes._Pointer[_Event]) -> int:
        return self.collector(wav, count, events)

    def languages(self) -> dict[str, str]:
        """Language code -> voice identifier, for every installed voice (first listed wins)."""
        listing = self.lib.espeak_ListVoices(None)
        found: dict[str, str] = {}
        index = 0
        while listing[index]:
            voice = listing[index].contents
            if voice.languages and voice.identifier:
                language = ctypes.string_at(voice.languages + 1).decode()
                found.setdefault(language, voice.identifier.decode())
            index += 1
        return found

    def set_voice(self, voice: str) -> None:
        """Select a voice by name, identifier or language code, with an optional ``+variant``."""
        if self.lib.espeak_SetVoiceByName(voice.encode()) == 0:
            return
        base, plus, variant = voice.partition("+")
        identifier = {code.lower(): name for code, name in self.languages().items()}.get(base.lower())
        if identifier and self.lib.espeak_SetVoiceByName(f"{identifier}{plus}{variant}".encode()) == 0:
            return
        raise NativeError(f"espeak-ng has no voice {voice!r} (usdface phonemes --list-voices lists them)", "option")

    def set_parameters(self, values: dict[str, float | None]) -> None:
        for name, code in PARAMETERS.items():
            value = values.get(name)
            if value is None:
                value = self.defaults[name]
            low, high = RANGES[name]
            if not low <= value <= high:
                raise NativeError(f"espeak-ng {name} must be between {low} and {high}, got {value}", "option")
            self.lib.espeak_SetParameter(code, int(round(value)), 0)

    def synthesize(self, text: str, ssml: bool) -> tuple[bytes, list[list]]:
        """(16-bit PCM bytes, events) of ``text`` with the current voice and parameters."""
        data = text.encode("utf-8")
        self.collector = _Collector()
        flags = CHARS_UTF8 | PHONEME_INPUT | (SSML if ssml else 0)
        status = self.lib.espeak_Synth(data, len(data) + 1, 0, POS_CHARACTER, 0, flags, None, None)
        if status != 0:
            raise NativeError(f"espeak_Synth failed with status {status}")
        return b"".join(self.collector.blocks), self.collector.events

    def text_to_phonemes(self, text: str, ipa: bool = False) -> list[list[str]]:
        """Mnemonics (or IPA phones) per word, stress marks kept as prefixes, clause after clause."""
        buffer = ctypes.create_string_buffer(text.encode("utf-8"))
        pointer = ctypes.c_void_p(ctypes.addressof(buffer))
        mode = (ord(SEPARATOR) << 8) | (PHONEMES_IPA if ipa else 0)
        words: list[list[str]] = []
        while pointer.value:
            clause = self.lib.espeak_TextToPhonemes(ctypes.byref(pointer), CHARS_UTF8, mode)
            for word in (clause or b"").decode("utf-8", "replace").split():
                words.append([token for token in word.split(SEPARATOR) if token])
        return words


def serve(request: dict, library: Library | None = None) -> tuple[dict, bytes]:
    """Carry out one request with ``library`` (a new one when None): (header, PCM bytes).

    A request with ``phonemes`` asks for that text's IPA phones per word
    (``words`` in the header) instead of a synthesis.
    """
    try:
        library = library or Library(bool(request.get("ipa")))
        library.set_voice(request["voice"])
        if "phonemes" in request:
            return {"words": library.text_to_phonemes(request["phonemes"], ipa=True), "bytes": 0}, b""
        library.set_parameters(request.get("parameters", {}))
        pcm, events = library.synthesize(request["text"], bool(request.get("ssml")))
    except NativeError as exc:
        return {"error": str(exc), "kind": exc.kind}, b""
    header = {"sample_rate": library.sample_rate, "version": library.version, "bytes": len(pcm), "events": events}
    return header, pcm


def _reply(header: dict, pcm: bytes) -> None:
    sys.stdout.buffer.write(json.dumps(header).encode("utf-8") + b"\n")
    sys.stdout.buffer.write(pcm)
    sys.stdout.buffer.flush()


def main() -> int:
    """One request on stdin, its reply on stdout."""
    _reply(*serve(json.loads(sys.stdin.buffer.read().decode("utf-8"))))
    return 0


def fork_server(ipa: bool = False) -> int:
    """Requests as JSON lines on stdin, replies on stdout, until stdin closes.

    The library is loaded and initialised once; each request is synthesised
    in a child forked from this process, which has never synthesised, so
    every child starts from the same library state, as a fresh worker would.
    """
    try:
        library: Library | None = Library(ipa)
    except NativeError:
        library = None  # every request then reports the error itself
    for line in sys.stdin.buffer:
        sys.stdout.buffer.flush()
        child = os.fork()
        if child == 0:
            status = 1
            try:
                _reply(*serve(json.loads(line.decode("utf-8")), library))
                status = 0
            finally:
                os._exit(status)
        _, status = os.waitpid(child, 0)
        if status != 0:
            _reply({"error": f"the espeak-ng synthesis process ended with status {status}", "kind": "engine"}, b"")
    return 0


if __name__ == "__main__":
    if sys.argv[1:2] == ["--serve"]:
        sys.exit(fork_server(ipa=sys.argv[2:] == ["--ipa"]))
    sys.exit(main())
