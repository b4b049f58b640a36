"""Word timing of forced alignment on recorded human speech, against pocketsphinx's own word segmentation.

The recordings and transcripts come from the Debian package
``pocketsphinx-testdata``: ``goforward.raw`` (raw 16 kHz 16-bit mono, made
into a WAV file here), the librivox clips and the cards clips. The reference
is a ``pocketsphinx.Decoder`` with its default settings forced to the same
transcript (``set_align_text``): ``seg()`` gives each word's first and last
10 ms frame. Words are matched by their position in the transcript (fillers
and silences skipped), and each word's start and end are compared.

pocketsphinx's default search rarely segments a pause inside an utterance or
after its last word: it stretches the word before the pause over it, so that
word's end lies past ours by the pause's length. Such an end is a *swallowed
pause* when the reference puts no pause after the word, the alignment does,
ends earlier, and the audio between the two ends is quieter than the word
(median frame level at least ``PAUSE_DB`` lower). The end test counts those
as agreeing and reports the raw share too; the start test takes no such
allowance.

Print the per-word table with::

    python -c "from tests.test_speech_recorded_words import print_table; print_table()"
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import soundfile

pytestmark = pytest.mark.slow  # aligns recorded speech: seconds of setup, in the full suite only

TESTDATA = Path("/usr/share/pocketsphinx/test/data")
GOFORWARD = ("goforward.raw", "go forward ten meters")
TRANSCRIPTIONS = (("librivox", "transcription"), ("cards", "cards.transcription"))
TOLERANCE_S = 0.05
MIN_SHARE = 0.9
PAUSE_S = 0.05  # a gap this long after a word is a pause
PAUSE_DB = 5.0
_FRAME_S = 0.01


@dataclass(frozen=True)
class Word:
    word: str
    start: float
    end: float
    pause_after: bool = False  # silence of at least PAUSE_S follows (up to the next word or the end of the audio)


def recordings(folder: Path) -> list[tuple[Path, str]]:
    """(WAV path, transcript) for every transcribed recording; ``goforward.raw`` is written as a WAV into ``folder``."""
    raw = TESTDATA / GOFORWARD[0]
    if not raw.is_file() or not all((TESTDATA / d / t).is_file() for d, t in TRANSCRIPTIONS):
        pytest.skip(f"pocketsphinx-testdata is not installed ({TESTDATA} lacks its recordings); "
                    "apt-get install pocketsphinx-testdata")
    wav = folder / "goforward.wav"
    soundfile.write(wav, np.frombuffer(raw.read_bytes(), dtype="<i2"), 16000, subtype="PCM_16")
    items = [(wav, GOFORWARD[1])]
    for directory, transcription in TRANSCRIPTIONS:
        for line in (TESTDATA / directory / transcription).read_text().splitlines():
            text, _, name = line.replace("<s>", "").replace("</s>", "").rpartition("(")
            if text.strip():
                items.append((TESTDATA / directory / f"{name.strip(') ')}.wav", " ".join(text.split())))
    return items


def _with_pauses(spans: list[tuple[str, float, float]], duration: float) -> list[Word]:
    nexts = [s for _, s, _ in spans[1:]] + [duration]
    return [Word(w, s, e, following - e >= PAUSE_S - 1e-9) for (w, s, e), following in zip(spans, nexts)]


def pocketsphinx_words(path: Path, transcript: str) -> list[Word]:
    """pocketsphinx's own word segmentation: its default decoder forced to the transcript."""
    import pocketsphinx

    samples, rate = soundfile.read(path, dtype="int16")
    assert rate == 16000 and samples.ndim == 1
    decoder = pocketsphinx.Decoder(loglevel="FATAL")
    decoder.set_align_text(transcript)
    decoder.start_utt()
    decoder.process_raw(samples.tobytes(), full_utt=True)
    decoder.end_utt()
    spans = [(s.word.split("(")[0], s.start_frame * _FRAME_S, (s.end_frame + 1) * _FRAME_S)
             for s in decoder.seg() if s.word and not s.word.startswith(("<", "[", "+"))]
    return _with_pauses(spans, samples.size / rate)


def usdface_words(path: Path, transcript: str) -> tuple[list[Word], object]:
    """The words of usdface's alignment (first phone's start to last phone's end), and the track."""
    from usdface.speech import align

    track = align(path, transcript)
    spans: dict[int, tuple[str, float, float]] = {}
    for segment in track.speech():
        first = spans.get(segment.word_index)
        spans[segment.word_index] = (segment.word, first[1] if first else segment.start, segment.end)
    return _with_pauses([spans[i] for i in sorted(spans)], track.duration), track


@dataclass(frozen=True)
class Comparison:
    name: str
    transcript: str
    ours: list[Word]
    reference: list[Word]
    track: object
    levels: np.ndarray  # dBFS every 10 ms

    def deltas(self) -> list[tuple[float, float]]:
        """(start, end) of ours minus the reference, word by word in transcript order."""
        return [(o.start - r.start, o.end - r.end) for o, r in zip(self.ours, self.reference)]

    def _level(self, start: float, end: float) -> float:
        first = round(start / _FRAME_S)
        return float(np.median(self.levels[first:max(round(end / _FRAME_S), first + 1)]))

    def quieter_by(self, index: int) -> float:
        """How much quieter (dB, median frame level) the audio between our end and the reference's is than the word."""
        o, r = self.ours[index], self.reference[index]
        return self._level(o.start, o.end) - self._level(o.end, r.end)

    def swallowed_pause(self, index: int) -> bool:
        """The reference's word runs on over a pause the alignment found (see the module docstring)."""
        o, r = self.ours[index], self.reference[index]
        return (o.pause_after and not r.pause_after and r.end - o.end > TOLERANCE_S
                and self.quieter_by(index) >= PAUSE_DB)

    def within(self) -> tuple[int, int, int]:
        """Word starts within the tolerance, word ends within it, and ends off by a swallowed pause."""
        deltas = self.deltas()
        ends = [abs(e) <= TOLERANCE_S for _, e in deltas]
        return (sum(abs(s) <= TOLERANCE_S for s, _ in deltas), sum(ends),
                sum(not ok and self.swallowed_pause(i) for i, ok in enumerate(ends)))

    def outliers(self) -> list[str]:
        lines = []
        for index, ((ds, de), o, r) in enumerate(zip(self.deltas(), self.ours, self.reference)):
            if abs(ds) > TOLERANCE_S or abs(de) > TOLERANCE_S:
                why = (f"; pause swallowed by the reference, {self.quieter_by(index):.1f} dB quieter than the word"
                       if self.swallowed_pause(index) else "")
                lines.append(f"{self.name} #{index} {o.word!r}: ours {o.start:.3f}-{o.end:.3f} s, pocketsphinx "
                             f"{r.start:.3f}-{r.end:.3f} s (start {ds * 1000:+.0f} ms, end {de * 1000:+.0f} ms{why})")
        return lines


def compare_all(folder: Path) -> list[Comparison]:
    from usdface.speech.audio import frame_levels_db, load_audio

    comparisons = []
    for path, text in recordings(folder):
        ours, track = usdface_words(path, text)
        audio = load_audio(path)
        levels = frame_levels_db(audio.samples, audio.sample_rate, _FRAME_S, 0.025)
        comparisons.append(Comparison(path.name, text, ours, pocketsphinx_words(path, text), track, levels))
    return comparisons


def summary(comparisons: list[Comparison]) -> str:
    counts = np.array([c.within() for c in comparisons]).sum(axis=0)
    total = sum(len(c.reference) for c in comparisons)
    starts, ends, pauses = (int(x) for x in counts)
    per_recording = "; ".join(f"{c.name}: starts {c.within()[0]}/{len(c.reference)}, ends {c.within()[1]}/"
                              f"{len(c.reference)} (+{c.within()[2]} swallowed pauses)" for c in comparisons)
    return (f"within {TOLERANCE_S * 1000:.0f} ms of pocketsphinx's word segmentation, {total} words: starts "
            f"{starts}/{total} ({starts / total:.1%}), ends {ends}/{total} ({ends / total:.1%}), ends with swallowed "
            f"pauses counted {ends + pauses}/{total} ({(ends + pauses) / total:.1%})\n{per_recording}\noutliers:\n"
            + "\n".join(line for c in comparisons for line in c.outliers()))


def print_table(folder: str | Path | None = None) -> None:
    """Print every recording's words, ours against pocketsphinx's, and the shares within the tolerance."""
    import tempfile

    with tempfile.TemporaryDirectory() as scratch:
        comparisons = compare_all(Path(folder or scratch))
    for c in comparisons:
        print(f"\n{c.name}: {c.transcript}")
        print(f"{'#':>3} {'word':>12}  {'ours':>13}  {'pocketsphinx':>13}  {'start':>8} {'end':>8}")
        for index, ((ds, de), o, r) in enumerate(zip(c.deltas(), c.ours, c.reference)):
            flag = ""
            if abs(ds) > TOLERANCE_S or abs(de) > TOLERANCE_S:
                flag = "  << swallowed pause" if c.swallowed_pause(index) else "  <<"
            print(f"{index:3d} {o.word:>12}  {o.start:6.3f}-{o.end:6.3f}  {r.start:6.3f}-{r.end:6.3f}  "
                  f"{ds * 1000:+6.0f}ms {de * 1000:+6.0f}ms{flag}")
    print("\n" + summary(comparisons))


@pytest.fixture(scope="module")
def comparisons(tmp_path_factory) -> list[Comparison]:
    return compare_all(tmp_path_factory.mktemp("recorded_words"))


def test_recorded_words_are_aligned_in_transcript_order(comparisons):
    from usdface.speech.text import words

    for c in comparisons:
        assert c.track.source == "alignment" and not c.track.warnings, (c.name, c.track.warnings)
        assert c.track.words() == words(c.transcript), c.name
        assert [w.word for w in c.ours] == words(c.transcript), c.name
        assert [w.word for w in c.reference] == c.transcript.split(), c.name
        assert all(a.end <= b.start + 1e-9 and a.start < a.end for a, b in zip(c.ours, c.ours[1:])), c.name


def test_recorded_word_starts_agree_with_pocketsphinx(comparisons):
    total = sum(len(c.reference) for c in comparisons)
    assert sum(c.within()[0] for c in comparisons) >= MIN_SHARE * total, summary(comparisons)


def test_recorded_word_ends_agree_with_pocketsphinx_or_end_at_a_pause_it_swallowed(comparisons):
    total = sum(len(c.reference) for c in comparisons)
    assert sum(c.within()[1] + c.within()[2] for c in comparisons) >= MIN_SHARE * total, summary(comparisons)
