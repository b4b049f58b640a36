"""PhonemeTrack: the canonical timed phonemes every speech front end produces.

Text-to-speech, forced alignment and phone recognition all end in a
:class:`PhonemeTrack`, so everything downstream (viseme mapping, reduction,
baking) is independent of where the timing came from. English phonemes are
ARPAbet names without stress digits (stress is its own field); every other
language's are IPA phones as espeak-ng writes them (NFC-normalised, for
example ``ʁ`` or ``ɔ̃``); silence is ``SIL`` in every language. The track's
``language`` is the espeak-ng code of the language spoken (``en-us`` unless
said otherwise). Times are seconds from the start of the audio.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Literal

from .languages import DEFAULT_LANGUAGE  # a track that does not say is English, as every track was before tracks had one

SILENCE = "SIL"
NO_STRESS = -1

Source = Literal["tts", "alignment", "recognition", "manual"]


@dataclass(frozen=True)
class PhonemeSegment:
    """One phoneme from ``start`` to ``end`` seconds."""

    phoneme: str
    start: float
    end: float
    word: str = ""
    word_index: int = -1
    stress: int = NO_STRESS
    confidence: float = 1.0

    @property
    def duration(self) -> float:
        """Length in seconds."""
        return self.end - self.start

    @property
    def is_silence(self) -> bool:
        return self.phoneme == SILENCE


RECORD_FIELDS = ("phoneme", "start", "end", "word", "word_index", "stress", "confidence")


@dataclass(frozen=True)
class PhonemeTrack:
    """The timed phonemes of one line of speech, with where they came from.

    ``warnings`` carries what a person should know about the result (for
    example that alignment failed and phone recognition was used instead).
    ``language`` is the espeak-ng code of the language spoken: English
    tracks (``en``, ``en-us``, ``en-gb`` ...) hold ARPAbet phonemes, the
    others IPA phones.
    """

    segments: tuple[PhonemeSegment, ...]
    duration: float
    source: Source
    engine: str = ""
    transcript: str = ""
    audio: Path | None = None
    warnings: tuple[str, ...] = field(default=())
    language: str = DEFAULT_LANGUAGE

    def __post_init__(self) -> None:
        previous_end = 0.0
        for index, segment in enumerate(self.segments):
            if segment.end < segment.start:
                raise ValueError(f"segment {index} ({segment.phoneme}) ends before it starts")
            if segment.start < previous_end - 1e-9:
                raise ValueError(f"segment {index} ({segment.phoneme}) starts before the previous one ends")
            previous_end = segment.end
        if self.segments and self.segments[-1].end > self.duration + 1e-6:
            raise ValueError(f"segments run to {self.segments[-1].end:.3f} s, past the audio's {self.duration:.3f} s")

    def __iter__(self) -> Iterator[PhonemeSegment]:
        return iter(self.segments)

    def __len__(self) -> int:
        return len(self.segments)

    def speech(self) -> list[PhonemeSegment]:
        """The segments that are not silence."""
        return [s for s in self.segments if not s.is_silence]

    def words(self) -> list[str]:
        """The words in order, one entry per word index."""
        seen: dict[int, str] = {}
        for segment in self.segments:
            if segment.word_index >= 0:
                seen.setdefault(segment.word_index, segment.word)
        return [seen[i] for i in sorted(seen)]

    def with_warning(self, message: str) -> PhonemeTrack:
        """A copy with ``message`` added to the warnings."""
        return replace(self, warnings=(*self.warnings, message))

    def to_records(self) -> list[dict[str, object]]:
        """One plain dict per segment (the JSON/TSV form)."""
        return [asdict(s) for s in self.segments]

    def to_json(self, indent: int | None = 2) -> str:
        """The track as a JSON object: metadata plus ``phonemes`` records (words and IPA phones as written, not escaped)."""
        document = {
            "source": self.source,
            "engine": self.engine,
            "transcript": self.transcript,
            "language": self.language,
            "audio": str(self.audio) if self.audio else None,
            "duration": self.duration,
            "warnings": list(self.warnings),
            "phonemes": self.to_records(),
        }
        return json.dumps(document, indent=indent, ensure_ascii=False)

    def to_tsv(self) -> str:
        """The segments as tab-separated values with a header row."""
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=RECORD_FIELDS, delimiter="\t", lineterminator="\n")
        writer.writeheader()
        for record in self.to_records():
            writer.writerow(record)
        return buffer.getvalue()

    @classmethod
    def from_json(cls, text: str) -> PhonemeTrack:
        """Read back what :meth:`to_json` wrote (a document without a language is English)."""
        document = json.loads(text)
        segments = tuple(PhonemeSegment(**record) for record in document["phonemes"])
        audio = Path(document["audio"]) if document.get("audio") else None
        return cls(
            segments,
            float(document["duration"]),
            document["source"],
            document.get("engine", ""),
            document.get("transcript", ""),
            audio,
            tuple(document.get("warnings", ())),
            str(document.get("language") or DEFAULT_LANGUAGE),
        )


def fill_silence(segments: Sequence[PhonemeSegment], duration: float, min_gap: float = 1e-4) -> tuple[PhonemeSegment, ...]:
    """``segments`` with ``SIL`` segments inserted in every gap (and at both ends)."""
    filled: list[PhonemeSegment] = []
    cursor = 0.0
    for segment in segments:
        if segment.start - cursor > min_gap:
            filled.append(PhonemeSegment(SILENCE, cursor, segment.start))
        filled.append(segment)
        cursor = segment.end
    if duration - cursor > min_gap:
        filled.append(PhonemeSegment(SILENCE, cursor, duration))
    return tuple(filled)
