"""Property-based tests of the pure stages, over inputs hypothesis generates.

- text normalisation: any text becomes plain, pronounceable words or a clear error;
- the reduction pass: markers cover the line in order, name uniquely, use the set's visemes;
- interpolation: weights stay in [0, 1] and every bilabial closes fully;
- the edit checks: a valid track passes, and what passes never overlaps or leaves the line;
- the interchange readers: any bytes are read or refused with a usdface error.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from usdface.errors import EditError, InputLimitError, TextError, UsdFaceError
from usdface.interchange.registry import ADAPTERS
from usdface.interpolation import viseme_weights
from usdface.phonemes import inventory
from usdface.speech import g2p
from usdface.speech.text import normalise, words
from usdface.track import SILENCE, PhonemeSegment, PhonemeTrack
from usdface.usd.bake import check_markers
from usdface.usd.track_prims import ComposedMarker, ComposedTrack, TrackInfo
from usdface.visemes import markers_from_phonemes, viseme_set
from usdface.visemes.markers import VisemeMarker

PLAIN = re.compile(r"[A-Za-z' .,;:?!]+")
PHONEMES = sorted(p for p in inventory() if p != SILENCE)
FPS = 24


# -- text normalisation --------------------------------------------------------
TEXT = st.one_of(
    st.text(max_size=200),
    st.text(alphabet=st.sampled_from("0123456789.,$-:/ %#@abc"), max_size=80),
    st.from_regex(r"\$?[0-9]{1,40}(\.[0-9]{1,6})?(st|nd|rd|th|s)?", fullmatch=True),
)


@settings(max_examples=400, deadline=None)
@given(TEXT)
def test_normalised_text_is_plain_words_or_a_clear_error(text):
    try:
        result = normalise(text)
    except (TextError, InputLimitError):
        return
    assert PLAIN.fullmatch(result), result
    assert re.search(r"[A-Za-z]", result)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.from_regex(r"[0-9]{1,30}|\$[0-9,]{1,12}\.[0-9]{2}|[0-9]{4}-(0[1-9]|1[0-2])-(0[1-9]|1[0-9])|[a-z]{1,8}@[a-z]{1,8}\.(com|org)", fullmatch=True))
def test_numbers_dates_and_addresses_are_pronounceable(text):
    for word in words(text):
        assert g2p.pronounce(word), word


# -- the reduction pass --------------------------------------------------------
@st.composite
def phoneme_tracks(draw) -> PhonemeTrack:
    count = draw(st.integers(1, 40))
    segments, time, word_index = [], 0.0, -1
    for _ in range(count):
        if draw(st.booleans()):
            time += draw(st.floats(0.0, 0.2))
        phoneme = draw(st.sampled_from(PHONEMES))
        if draw(st.integers(0, 3)) == 0 or word_index < 0:
            word_index += 1
        duration = draw(st.floats(0.005, 0.3))
        segments.append(PhonemeSegment(phoneme, time, time + duration, f"w{word_index}", word_index, 0 if phoneme[0] in "AEIOU" else -1))
        time += duration
    tail = draw(st.floats(0.0, 0.3))
    return PhonemeTrack(tuple(segments), time + tail, "manual")


def _baked(markers):
    return [m for m in markers if m.reduction != "dropped" and m.duration > 0]


@settings(max_examples=150, deadline=None)
@given(phoneme_tracks(), st.sampled_from([1, 2, 3, 4]))
def test_the_reduction_pass_covers_the_line_in_order(track, level):
    markers = markers_from_phonemes(track, viseme_set="fd16", reduction=level)
    chosen = viseme_set({1: "fd16", 2: "fd10", 3: "fd10", 4: "madsen4"}[level])
    assert len({m.name for m in markers}) == len(markers)
    assert all(m.viseme in chosen.visemes for m in markers)
    # Markers (dropped ones included: they keep their time on the track) tile the line.
    timed = sorted((m for m in markers if m.duration > 0), key=lambda m: m.start)
    gap = 1.01e-4  # silences shorter than fill_silence's min_gap are not markers
    assert timed[0].start == pytest.approx(0.0, abs=gap)
    assert timed[-1].start + timed[-1].duration == pytest.approx(track.duration, abs=gap)
    for earlier, later in zip(timed, timed[1:]):
        assert later.start == pytest.approx(earlier.start + earlier.duration, abs=gap)
    bilabials = {"M", "B", "P"}
    for marker in markers:
        if set(marker.phonemes) & bilabials:
            assert marker.reduction != "dropped", "a bilabial was dropped"


# -- interpolation -------------------------------------------------------------
@settings(max_examples=120, deadline=None)
@given(phoneme_tracks(), st.sampled_from([2, 4]), st.sampled_from(["linear", "cohen_massaro"]), st.floats(0.0, 1.0))
def test_weights_stay_in_range_and_every_bilabial_closes(track, level, method, loudness):
    markers = markers_from_phonemes(track, viseme_set="fd16", reduction=level)
    chosen = viseme_set("fd10" if level == 2 else "madsen4")
    frames = int(np.ceil(track.duration * FPS)) + 1
    articulation = np.full(frames, loudness, dtype=np.float32)
    weights = viseme_weights(markers, chosen.visemes, FPS, frames, method=method, articulation=articulation, viseme_set=chosen.name)
    assert weights.shape == (frames, len(chosen.visemes))
    assert np.isfinite(weights).all() and weights.min() >= 0.0 and weights.max() <= 1.0
    closed = chosen.visemes.index(chosen.closed)
    for marker in _baked(markers):
        if marker.viseme == chosen.closed:
            assert weights[:, closed].max() == pytest.approx(1.0), "a bilabial never closes fully"


# -- the edit checks -----------------------------------------------------------
@st.composite
def composed_tracks(draw) -> ComposedTrack:
    length = draw(st.floats(0.5, 10.0))
    visemes = viseme_set("fd10").visemes
    markers, time = [], 0.0
    for index in range(draw(st.integers(1, 20))):
        # Markers themselves refuse times that are not finite and negative durations.
        start = draw(st.floats(-0.5, length + 0.5)) if draw(st.integers(0, 5)) == 0 else time
        duration = draw(st.floats(0.0, length)) if draw(st.integers(0, 5)) == 0 else draw(st.floats(0.01, 0.5))
        viseme = draw(st.sampled_from([*visemes, "ZZ"])) if draw(st.integers(0, 9)) == 0 else draw(st.sampled_from(visemes))
        marker = VisemeMarker(f"m{index:03d}", viseme, start, duration, (), "", -1, 1.0, "kept", "")
        markers.append(ComposedMarker(marker, True))
        time = max(time, start + duration)
    info = TrackInfo(viseme_set="fd10", reduction=2, source="manual", duration=length)
    return ComposedTrack(info, tuple(markers), (), ())


def _valid(track: ComposedTrack) -> bool:
    spans = sorted((c.marker.start, c.marker.duration) for c in track.markers)
    known = set(viseme_set("fd10").visemes)
    if not all(c.marker.viseme in known for c in track.markers):
        return False
    if not all(np.isfinite(s) and np.isfinite(d) and s >= 0 and d >= 0 and s + d <= track.info.duration + 1e-3 for s, d in spans):
        return False
    spans = [(s, d) for s, d in spans if d > 0]
    return all(b[0] >= a[0] + a[1] - 1e-6 for a, b in zip(spans, spans[1:]))


@settings(max_examples=300, deadline=None)
@given(composed_tracks())
def test_the_edit_checks_pass_exactly_the_valid_tracks(track):
    try:
        baked = check_markers(track)
    except (EditError, UsdFaceError):
        assert not _valid(track)
        return
    assert _valid(track)
    assert all(0 <= m.start and m.start + m.duration <= track.info.duration + 1e-3 for m in baked)
    for earlier, later in zip(baked, baked[1:]):
        assert later.start >= earlier.start + earlier.duration - 1e-6


# -- interchange readers --------------------------------------------------------
READERS = [adapter for adapter in ADAPTERS if adapter.can_import]
FIXTURES = Path(__file__).parent / "fixtures" / "interchange"


def _mutations():
    """Bytes, text and fixture-like content with parts cut, swapped or garbled."""
    seeds = [p.read_bytes() for p in sorted(FIXTURES.iterdir()) if p.is_file()] or [b""]
    return st.one_of(
        st.binary(max_size=400),
        st.text(max_size=200).map(lambda s: s.encode("utf-8", "surrogatepass") if s.isascii() else s.encode("utf-8", "replace")),
        st.tuples(st.sampled_from(seeds), st.integers(0, 4000), st.integers(0, 4000), st.binary(max_size=20)).map(
            lambda t: t[0][: min(t[1], t[2])] + t[3] + t[0][max(t[1], t[2]):]
        ),
    )


READER = {adapter.name: adapter for adapter in READERS}
HUGE_INTEGER = b"9" * 5000  # past Python's 4,300 digits: json raises a plain ValueError


@settings(max_examples=250, deadline=None)
@given(st.sampled_from(READERS), _mutations())
@example(READER["textgrid"], (FIXTURES / "azure.json").read_bytes())  # praatio raised AttributeError on a JSON list
@example(READER["textgrid"], b'{"xmin": 0, "xmax": 1, "tiers": [{"class": "IntervalTier", "name": 5, "xmin": 0, "xmax": 1, "entries": []}]}')
@example(READER["textgrid"], b"[" * 100_000)  # too deep for json's recursion
@example(READER["azure"], b"[" * 100_000)
@example(READER["polly"], b'{"a":' * 100_000)
@example(READER["rhubarb-json"], b"[" * 100_000)
@example(READER["azure"], b'[{"Offset": ' + HUGE_INTEGER + b', "VisemeId": 0}]')
@example(READER["polly"], b'{"time": ' + HUGE_INTEGER + b', "type": "viseme", "value": "p"}')
@example(READER["rhubarb-json"], b'{"mouthCues": [{"start": ' + HUGE_INTEGER + b"}]}")
@example(READER["rhubarb-json"], b'{"mouthCues": null}')  # TypeError: not iterable
@example(READER["rhubarb-json"], b'{"mouthCues": [], "metadata": "a duration"}')
def test_interchange_readers_read_or_refuse_any_bytes(adapter, data):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / f"input{adapter.suffixes[0]}"
        path.write_bytes(data)
        try:
            adapter.read(path)
        except UsdFaceError as exc:
            assert str(exc)


@pytest.mark.parametrize(("ci", "derandomized"), [("true", True), ("", False)])
def test_hypothesis_draws_the_same_examples_on_every_ci_run(ci, derandomized):
    code = "import tests.conftest; from hypothesis import settings; print(settings.default.derandomize, settings.default.database)"
    result = subprocess.run(
        [sys.executable, "-c", code], env={**os.environ, "CI": ci}, cwd=Path(__file__).parent.parent,
        capture_output=True, text=True, check=True, timeout=120,
    )
    drawn_the_same, database = result.stdout.split(maxsplit=1)
    assert drawn_the_same == str(derandomized)
    assert (database.strip() == "None") == derandomized
