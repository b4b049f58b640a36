"""The generated track layer: its marker and key prims, formatted as USDA text, read back as Sdf would have written them."""

from __future__ import annotations

from dataclasses import replace

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pxr import Sdf, Usd

from usdface.errors import StageError
from usdface.expressions import ExpressionKey
from usdface.track import PhonemeSegment
from usdface.usd import track_prims, usda_text
from usdface.usd.shot import TRACK_PRIM
from usdface.usd.track_prims import (
    TrackInfo,
    read_marker,
    read_phones,
    read_track,
    write_expression_key,
    write_marker,
    write_track_layer,
)
from usdface.visemes.markers import REDUCTION_STATES, VisemeMarker

INFO = TrackInfo(viseme_set="fd16", reduction=1, source="tts", engine="espeak-ng", transcript='He said "no".', audio="dialogue.wav", duration=3.0)
PLAIN_MARKERS = [
    VisemeMarker("sil_start", "sil", 0.0, 0.011972789115646, ("SIL",), reason=""),
    VisemeMarker("w000_p00", "MBP", 0.011972789115646, 0.1, ("B",), "Bob's", 0, 0.7, "kept", "bilabial"),
    VisemeMarker("w000_p01", "AA", 0.111972789115646, 0.25, ("AA", "B"), "Bob's", 0, 1.0, "merged", "merged with B"),
    VisemeMarker("w001_p00", "FV", 2.0, 1.0, (), "five", 1, 0.0, "dropped", "shorter than a frame", confidence=0.25),
]
PHONES = [
    PhonemeSegment("SIL", 0.0, 0.011972789115646),
    PhonemeSegment("B", 0.011972789115646, 0.111972789115646, "Bob's", 0, -1, 0.75),
    PhonemeSegment("AA", 0.111972789115646, 0.3, "Bob's", 0, 1, 0.1),  # read back as float32
    PhonemeSegment("F", 2.0, 2.5, 'say "five"', 1, -1, 1.0),
]
PLAIN_KEYS = [ExpressionKey("blink_000", "blink", 0.5, 0.15, 1.0, 0.08), ExpressionKey("brow_000", "browInnerUp", 1.0, 1.5, 0.35, 0.3, "manual")]


def _sdf_layer(markers, keys) -> Sdf.Layer:
    """The marker and key prims authored one attribute at a time with Sdf, as the edit layer is."""
    layer = Sdf.Layer.CreateAnonymous(".usda")
    for marker in markers:
        write_marker(layer, marker)
    for key in keys:
        write_expression_key(layer, key)
    return layer


def test_a_plain_track_is_written_byte_for_byte_as_sdf_writes_it(tmp_path, monkeypatch):
    text_written = write_track_layer(tmp_path / "text.usda", INFO, PLAIN_MARKERS, PLAIN_KEYS, PHONES).read_text()
    monkeypatch.setattr(usda_text, "with_children", lambda layer_text, children: None)  # as if Sdf laid text out otherwise
    sdf_written = write_track_layer(tmp_path / "sdf.usda", INFO, PLAIN_MARKERS, PLAIN_KEYS, PHONES).read_text()
    assert text_written == sdf_written
    assert text_written.count("def UsdFaceVisemeMarker") == len(PLAIN_MARKERS)


def test_phones_lexicon_and_confidence_read_back(tmp_path):
    info = TrackInfo("fd16", 1, "alignment", duration=3.0, lexicon="TSAAK  T S AA1 K\n")
    stage = Usd.Stage.Open(str(write_track_layer(tmp_path / "track.usda", info, PLAIN_MARKERS, (), PHONES)))
    assert read_phones(stage) == (*PHONES[:2], replace(PHONES[2], confidence=0.10000000149011612), PHONES[3])
    assert read_track(stage).info.lexicon == info.lexicon
    markers = stage.GetPrimAtPath(TRACK_PRIM).GetAllChildren()  # the layer alone: /Shot is an over, so no marker is defined
    assert [read_marker(prim).confidence for prim in markers] == [1.0, 1.0, 1.0, 0.25]


def test_a_track_written_without_phones_has_none(tmp_path):
    stage = Usd.Stage.Open(str(write_track_layer(tmp_path / "track.usda", INFO, PLAIN_MARKERS)))
    assert read_phones(stage) == ()
    assert "phones" not in (tmp_path / "track.usda").read_text()


def test_phone_arrays_of_different_lengths_are_refused(tmp_path):
    stage = Usd.Stage.Open(str(write_track_layer(tmp_path / "track.usda", INFO, [], (), PHONES)))
    stage.GetPrimAtPath(TRACK_PRIM).GetAttribute("phoneEnds").Set([1.0])
    with pytest.raises(StageError, match="phone arrays must be as long as each other"):
        read_phones(stage)


def test_a_track_with_no_markers_is_the_track_prim_alone(tmp_path):
    layer = Sdf.Layer.FindOrOpen(str(write_track_layer(tmp_path / "track.usda", INFO, [])))
    assert [child.name for child in layer.GetPrimAtPath(TRACK_PRIM).nameChildren] == []
    assert layer.GetAttributeAtPath(TRACK_PRIM.AppendProperty("transcript")).default == INFO.transcript


def test_names_used_twice_are_refused_before_anything_is_written(tmp_path):
    with pytest.raises(StageError, match="two markers are named w000_p00"):
        write_track_layer(tmp_path / "track.usda", INFO, [PLAIN_MARKERS[1], PLAIN_MARKERS[1]])
    with pytest.raises(StageError, match="both named blink_000"):
        write_track_layer(tmp_path / "track.usda", INFO, [VisemeMarker("blink_000", "AA", 0.0, 0.1)], PLAIN_KEYS)
    assert not (tmp_path / "track.usda").exists()


NAMES = st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,12}", fullmatch=True)
TEXT = st.text(max_size=30)
TIMES = st.floats(min_value=0.0, max_value=1e7, allow_nan=False, allow_infinity=False)
MARKERS = st.lists(
    st.builds(VisemeMarker, NAMES, TEXT, st.floats(allow_nan=False, allow_infinity=False), TIMES,
              st.lists(TEXT, max_size=3).map(tuple), TEXT, st.integers(-2**31, 2**31 - 1), TIMES,
              st.sampled_from(REDUCTION_STATES), TEXT, st.floats(min_value=0.0, max_value=1.0)),
    max_size=6, unique_by=lambda marker: marker.name,
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(markers=MARKERS)
def test_every_value_reads_back_as_the_sdf_authored_one(tmp_path, markers):
    written = Sdf.Layer.OpenAsAnonymous(str(write_track_layer(tmp_path / "track.usda", INFO, markers)))
    authored = _sdf_layer(markers, [])
    for marker in markers:
        for name, _, _ in track_prims._MARKER_ATTRIBUTES:
            path = TRACK_PRIM.AppendChild(marker.name).AppendProperty(name)
            assert written.GetAttributeAtPath(path).default == authored.GetAttributeAtPath(path).default, (marker, name)
