"""EXR frames: per-channel formats, header attributes, atomic and background writes, the resume check."""

from __future__ import annotations

import os

import numpy as np
import pytest

from usdface.errors import OutputError
from usdface.render.exr import (
    Channel,
    ExrWriter,
    is_complete_exr,
    read_exr,
    read_exr_attributes,
    smpte_timecode,
    timecode_text,
    write_exr,
)

H, W = 12, 20


def _channels(seed: int = 0) -> list[Channel]:
    rng = np.random.default_rng(seed)
    return [
        *(Channel(name, "half", rng.random((H, W), dtype=np.float32)) for name in "RGBA"),
        Channel("Z", "float", (1000.0 + rng.random((H, W))).astype(np.float32)),
        Channel("ID", "float", rng.integers(0, 8, (H, W)).astype(np.float32)),
    ]


def test_channels_formats_and_attributes_read_back(tmp_path):
    channels = _channels()
    path = write_exr(
        tmp_path / "a.0001.exr",
        channels,
        {"frame": 1, "FramesPerSecond": (24000, 1001), "smpte:TimeCode": smpte_timecode(25, 24), "usdface:visemes": "AA,MBP", "usdface:timeCode": 1.0},
    )
    image = read_exr(path)
    assert image.formats == {"R": "half", "G": "half", "B": "half", "A": "half", "Z": "float", "ID": "float"}
    for channel in channels:
        tolerance = 1e-3 if channel.format == "half" else 0.0
        assert np.allclose(image.channels[channel.name], channel.pixels, atol=tolerance), channel.name
    # Float channels keep precision that half would lose.
    assert np.array_equal(image.channels["Z"], channels[4].pixels)
    attributes = image.attributes
    assert attributes["frame"] == 1 and attributes["usdface:visemes"] == "AA,MBP"
    assert tuple(attributes["FramesPerSecond"]) == (24000, 1001)
    assert timecode_text(attributes["smpte:TimeCode"]) == "00:00:01:01"
    assert attributes["oiio:ColorSpace"] == "lin_rec709_scene"
    assert attributes["compression"] == "zip"
    assert read_exr_attributes(path)["frame"] == 1


def test_bad_channels_write_nothing(tmp_path):
    target = tmp_path / "b.exr"
    with pytest.raises(OutputError):
        write_exr(target, [Channel("R", "half", np.zeros((4, 4))), Channel("G", "half", np.zeros((4, 5)))], {})
    with pytest.raises(OutputError):
        write_exr(target, [Channel("R", "int8", np.zeros((4, 4)))], {})
    with pytest.raises(OutputError):
        write_exr(target, [Channel("R", "half", np.zeros((4, 4)))], {"bad": [1, 2]})
    assert os.listdir(tmp_path) == []


def test_a_failed_write_keeps_the_previous_file(tmp_path):
    target = write_exr(tmp_path / "c.exr", _channels(1), {"frame": 3})
    before = target.read_bytes()
    with pytest.raises(OutputError):
        write_exr(target, [Channel("R", "half", np.zeros((2, 2))), Channel("G", "half", np.zeros((3, 3)))], {})
    assert target.read_bytes() == before
    assert os.listdir(tmp_path) == ["c.exr"]


def test_background_writer_writes_every_frame(tmp_path):
    with ExrWriter(max_pending=2) as writer:
        futures = [writer.submit(tmp_path / f"f.{i:04d}.exr", _channels(i), {"frame": i}) for i in range(5)]
    assert [read_exr(f.result()).attributes["frame"] for f in futures] == list(range(5))
    # A failing write surfaces through its future and does not stop the others.
    with ExrWriter() as writer:
        bad = writer.submit(tmp_path / "g.exr", [Channel("R", "half", np.zeros((2, 2))), Channel("G", "half", np.zeros((1, 1)))], {})
        good = writer.submit(tmp_path / "h.exr", _channels(), {})
    with pytest.raises(OutputError):
        bad.result()
    assert good.result().is_file()


def test_resume_check_needs_a_whole_file_with_every_channel(tmp_path):
    path = write_exr(tmp_path / "d.exr", _channels(), {})
    assert is_complete_exr(path, ["R", "G", "B", "A", "Z"])
    assert not is_complete_exr(path, ["R", "albedo.R"])
    assert not is_complete_exr(tmp_path / "missing.exr", ["R"])
    truncated = tmp_path / "e.exr"
    truncated.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    assert not is_complete_exr(truncated, ["R"])
    (tmp_path / "f.exr").write_bytes(b"not an exr")
    assert not is_complete_exr(tmp_path / "f.exr", ["R"])
