"""The command line on a corpus of bad inputs: a clear error or a success, never a traceback or a hang.

Every case runs ``usdface.cli.run(argv)`` in this process (the same entry
point as the console script, without a Python start per case) on inputs
generated here: text, audio files, damaged shots and edit arguments. Each
must end within its time limit with exit status 0 or one of the documented
error statuses, print no traceback, and report an error on one line. An
edit that is refused leaves ``edits.usda`` byte-identical. A sample of the
cases also runs through the installed console script.
"""

from __future__ import annotations

import shutil
import socket
import struct
import subprocess
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import soundfile
from pxr import Gf, Sdf

from usdface.cli import run
from usdface.pipeline import ShotOptions, speak

from .conftest import usdface_command

# Exit statuses a bad input may end with (see usdface.errors); 70 is a bug.
ERROR_STATUSES = {2, 64, 65, 66, 69, 73, 75}
CASE_TIME_LIMIT_S = 60
LINE = "Bob, pop up a map."
# A transcript pasted inline: 10,000 characters of ordinary words.
PARAGRAPH = ("The map was on the table by the window, and nobody had folded it. " * 200)[:10_000]


@dataclass(frozen=True)
class Case:
    """One command line; ``{shot}``, ``{work}``, ``{faces}``, ``{refused_port}`` and file names in ``argv`` are filled in per case."""

    name: str
    argv: tuple[str, ...]
    shot: str | None = None  # how the shot copy is damaged before the command runs (see _damage)
    success_allowed: bool = True


def _texts() -> dict[str, str]:
    return {
        "empty": "",
        "spaces": "   \t  ",
        "dots": "...",
        "nines_400": "9" * 400,
        "ones_400": "1" * 400,
        "nines_100k": "9" * 100_000,
        "word_5000": "b" * 5000,
        "text_100k": ("Hello there. " * 8000)[:100_000],
        "emoji": "\U0001f600\U0001f600",
        "cjk": "\u4f60\u597d\u4e16\u754c",
        "rtl": "\u05e9\u05dc\u05d5\u05dd",
        "controls": "\x07\x08\x1b[31m",
        "mark_only": '<mark name="m1"/>',
        "mark_junk": "<mark name=",
        "url": "see https://example.org/a/b?c=1",
        "email": "mail bob@example.com",
        "date": "on 2026-12-16 and 12/25/2026",
        "currency_huge": "$" + "9" * 60 + ".99",
        "ordinal_huge": "9" * 40 + "th",
        "decimal_long": "3." + "1" * 300,
        "negative": "-42 and -0.5",
        "symbols": "&%@+=#" * 5,
        "mixed_digits_word": "abc123def456" * 4,
        "apostrophes": "'''' ' ''",
        "long_sentence": "word " * 600,
    }


def _cases() -> list[Case]:
    cases: list[Case] = []
    texts = _texts()
    for label, text in texts.items():
        for engine in ("espeak-ng", "flite"):
            cases.append(Case(f"phonemes-{engine}-{label}", ("phonemes", "--text", text, "--engine", engine, "-o", "{work}/out.wav")))
    for label in ("empty", "dots", "nines_400", "nines_100k", "word_5000", "emoji", "controls", "mark_only", "symbols", "text_100k"):
        for engine in ("espeak-ng", "flite"):
            cases.append(Case(f"speak-{engine}-{label}", ("speak", texts[label], "--engine", engine, "-o", "{work}/shot")))
    bad_options = {
        "face-builtin-abc": ("--face", "builtin:abc"),
        "face-builtin-empty": ("--face", "builtin:"),
        "face-builtin-negative": ("--face", "builtin:-1"),
        "face-builtin-99": ("--face", "builtin:99"),
        "face-builtin-float": ("--face", "builtin:1.5"),
        "face-builtin-unicode-digit": ("--face", "builtin:\u0661"),
        "face-missing": ("--face", "{work}/missing.usd"),
        "face-folder": ("--face", "{work}"),
        "face-text-file": ("--face", "{work}/notes.txt"),
        "face-empty-string": ("--face", ""),
        "face-long": ("--face", "x" * 5000),
        "face-nan-points": ("--face", "{faces}/nan_points.usdc"),
        "face-short-offsets": ("--face", "{faces}/short_offsets.usdc"),
        "fps-0": ("--fps", "0"),
        "fps-negative": ("--fps", "-1"),
        "fps-fraction": ("--fps", "23.976"),
        "fps-word": ("--fps", "abc"),
        "fps-huge": ("--fps", "1000000000"),
        "seed-negative": ("--seed", "-1"),
        "seed-word": ("--seed", "abc"),
        "seed-huge": ("--seed", "1e30"),
        "reduction-0": ("--reduction", "0"),
        "reduction-5": ("--reduction", "5"),
        "reduction-word": ("--reduction", "x"),
        "visemes-unknown": ("--visemes", "xx"),
        "visemes-empty": ("--visemes", ""),
        "interp-unknown": ("--interp", "cubic"),
        "modifier-negative": ("--modifier", "-0.1"),
        "modifier-2": ("--modifier", "2"),
        "modifier-nan": ("--modifier", "nan"),
        "modifier-inf": ("--modifier", "inf"),
        "engine-unknown": ("--engine", "sapi"),
        "voice-unknown": ("--voice", "zz-nonexistent"),
        "language-unknown": ("--language", "zz-nowhere"),
        "language-empty": ("--language", ""),
        "language-long": ("--language", "x" * 5000),
        "language-control": ("--language", "fr\x1b[2J"),
        "language-flite": ("--language", "fr", "--engine", "flite"),
        "out-is-file": ("-o", "{work}/notes.txt"),
        "out-foreign-folder": ("-o", "{work}/foreign"),
        "out-long-name": ("-o", "{work}/" + "n" * 300),
        "out-empty": ("-o", ""),
    }
    for label, option in bad_options.items():
        argv = ("speak", "Hi.", "-o", "{work}/shot", *option)
        cases.append(Case(f"speak-option-{label}", argv, success_allowed=False))
    for audio in _AUDIO_FILES:
        for transcript in (None, "hello there", PARAGRAPH):
            suffix = "" if transcript is None else f"-transcript{len(transcript)}"
            extra = () if transcript is None else ("--transcript", transcript)
            cases.append(Case(f"sync-{audio}{suffix}", ("sync", f"{{work}}/{audio}", "-o", "{work}/shot", *extra)))
            cases.append(Case(f"phonemes-audio-{audio}{suffix}", ("phonemes", f"{{work}}/{audio}", *extra)))
    for transcript_file in ("utf16.txt", "latin1.txt", "empty.txt", "utf8bom.txt", "binary.txt"):
        cases.append(Case(f"sync-transcript-file-{transcript_file}", ("sync", "{work}/speech.wav", "-o", "{work}/shot", "--transcript", f"{{work}}/{transcript_file}")))
    shot_commands = {
        "track": ("track", "{shot}"),
        "track-tsv": ("track", "{shot}", "--format", "tsv"),
        "bake": ("bake", "{shot}"),
        "edit-delete": ("edit", "delete", "{shot}", "w000_p00"),
        "edit-retime": ("edit", "retime", "{shot}", "w001_p00", "--start", "0.5"),
        "render": ("render", "{shot}", "-o", "{work}/render", "--res", "8x8", "--spp", "1", "--frames", "0", "--no-denoise"),
    }
    render = shot_commands["render"]
    cases.append(Case("render-view-unknown", (*render, "--view", "nope"), shot="intact", success_allowed=False))
    cases.append(Case("render-frames-empty", (*render[:-3], "--no-denoise", "--frames", ""), shot="intact", success_allowed=False))
    schedulers = {
        "refused": "tcp://127.0.0.1:{refused_port}",
        "no-port": "tcp://localhost",
        "port-huge": "tcp://127.0.0.1:99999",
        "in-process": "inproc://nothing",
        "unknown-scheme": "foo://x:1",
    }
    for label, address in schedulers.items():
        cases.append(Case(f"render-scheduler-{label}", (*render, "--scheduler", address), shot="intact", success_allowed=False))
    for damage in _DAMAGES:
        for label, command in shot_commands.items():
            cases.append(Case(f"{label}-{damage}", command, shot=damage))
    edits = {
        "retime-start-1e6": ("retime", "{shot}", "w001_p00", "--start", "1e6"),
        "retime-start-negative": ("retime", "{shot}", "w001_p00", "--start", "-1"),
        "retime-start-nan": ("retime", "{shot}", "w001_p00", "--start", "nan"),
        "retime-start-inf": ("retime", "{shot}", "w001_p00", "--start", "inf"),
        "retime-duration-0": ("retime", "{shot}", "w001_p00", "--duration", "0"),
        "retime-duration-huge": ("retime", "{shot}", "w001_p00", "--duration", "1e308"),
        "retime-duration-negative": ("retime", "{shot}", "w001_p00", "--duration", "-0.1"),
        "retime-nothing": ("retime", "{shot}", "w001_p00"),
        "retime-overlap": ("retime", "{shot}", "w001_p00", "--duration", "0.9"),
        "retime-unknown": ("retime", "{shot}", "nope", "--start", "0.1"),
        "retime-path-name": ("retime", "{shot}", "/Shot/VisemeTrack", "--start", "0.1"),
        "retime-long-name": ("retime", "{shot}", "m" * 300, "--start", "0.1"),
        "insert-huge": ("insert", "{shot}", "MBP", "--start", "1.6", "--duration", "1e308"),
        "insert-past-end": ("insert", "{shot}", "MBP", "--start", "100", "--duration", "0.1"),
        "insert-unknown-viseme": ("insert", "{shot}", "ZZ", "--start", "0.0", "--duration", "0.01"),
        "insert-bad-name": ("insert", "{shot}", "MBP", "--start", "0.0", "--duration", "0.01", "--name", "bad name"),
        "insert-existing-name": ("insert", "{shot}", "MBP", "--start", "0.0", "--duration", "0.01", "--name", "w000_p00"),
        "insert-intensity-2": ("insert", "{shot}", "MBP", "--start", "0.0", "--duration", "0.01", "--intensity", "2"),
        "insert-overlap": ("insert", "{shot}", "MBP", "--start", "0.2", "--duration", "0.3"),
        "expression-huge": ("expression", "{shot}", "smileClosed", "--start", "0", "--duration", "1e308"),
        "expression-weight-2": ("expression", "{shot}", "smileClosed", "--start", "0", "--duration", "0.5", "--weight", "2"),
        "expression-ramp-nan": ("expression", "{shot}", "smileClosed", "--start", "0", "--duration", "0.5", "--ramp", "nan"),
        "expression-unknown": ("expression", "{shot}", "frown", "--start", "0", "--duration", "0.5"),
        "replace-unknown": ("replace", "{shot}", "w001_p00", "ZZ"),
        "intensity-2": ("intensity", "{shot}", "w001_p00", "2"),
        "intensity-nan": ("intensity", "{shot}", "w001_p00", "nan"),
        "delete-unknown": ("delete", "{shot}", "nope"),
        "restore-unknown": ("restore", "{shot}", "nope"),
        "missing-shot": ("delete", "{work}/noshot", "w000_p00"),
    }
    for label, argv in edits.items():
        cases.append(Case(f"edit-{label}", ("edit", *argv), shot="intact"))
    refused_edits = {
        "retime-duration-sliver": ("retime", "{shot}", "w001_p00", "--duration", "1e-12"),
        "insert-duration-sliver": ("insert", "{shot}", "MBP", "--start", "1.6", "--duration", "1e-12"),
        "expression-duration-sliver": ("expression", "{shot}", "smileClosed", "--start", "0", "--duration", "1e-12"),
        "expression-ramp-huge": ("expression", "{shot}", "smileClosed", "--start", "0", "--duration", "0.5", "--ramp", "1e300"),
        "expression-name-empty": ("expression", "{shot}", "smileClosed", "--start", "0", "--duration", "0.5", "--name", ""),
        "expression-name-shot": ("expression", "{shot}", "smileClosed", "--start", "0", "--duration", "0.5", "--name", "Shot"),
        "expression-name-face": ("expression", "{shot}", "smileClosed", "--start", "0", "--duration", "0.5", "--name", "Face"),
    }
    for label, argv in refused_edits.items():
        cases.append(Case(f"edit-{label}", ("edit", *argv), shot="intact", success_allowed=False))
    for state in ("dropped", "deleted"):
        argv = ("edit", "retime", "{shot}", "w001_p01", "--start", "0.62", "--trim")
        cases.append(Case(f"edit-retime-trim-{state}-marker", argv, shot=f"marker-{state}", success_allowed=False))
    face_builtin_options = {
        "out-existing-folder": ("-o", "{work}/foreign"),
        "out-text-extension": ("-o", "{work}/f.txt"),
        "out-no-extension": ("-o", "{work}/noext"),
        "modifier-negative": ("-o", "{work}/f.usdc", "--modifier", "-1"),
        "modifier-2": ("-o", "{work}/f.usdc", "--modifier", "2"),
        "modifier-nan": ("-o", "{work}/f.usdc", "--modifier", "nan"),
    }
    for label, option in face_builtin_options.items():
        cases.append(Case(f"face-builtin-{label}", ("face", "builtin", *option), success_allowed=False))
    for name in _HEAD_FILES:
        cases.append(Case(f"face-import-{name}", ("face", "import", f"{{work}}/{name}", "-o", "{work}/head.usdc"), success_allowed=False))
    face_import_options = {
        "out-text-extension": ("{work}/speech.wav", "-o", "{work}/f.txt"),
        "out-existing-folder": ("{work}/speech.wav", "-o", "{work}/foreign"),
        "names-no-equals": ("{work}/no_shapes.gltf", "-o", "{work}/f.usdc", "--names", "jawOpen"),
        "modifier-2": ("{work}/no_shapes.gltf", "-o", "{work}/f.usdc", "--modifier", "2"),
    }
    for label, option in face_import_options.items():
        cases.append(Case(f"face-import-{label}", ("face", "import", *option), success_allowed=False))
    for name in _IMPORT_FILES:
        cases.append(Case(f"import-{name}", ("import", f"{{work}}/{name}", "-o", "{work}/imported"), success_allowed=False))
    return cases


_AUDIO_FILES = ("empty.wav", "random.wav", "text.wav", "one_hz.wav", "huge_rate.wav", "long_header.wav", "truncated.wav",
                "silence_8bit.wav", "stereo_44k.wav", "tiny.wav", "missing.wav")
_DAMAGES = ("intact", "shot-empty", "shot-text", "shot-bytes", "shot-plain-usd", "edits-bytes", "edits-missing",
            "start-word", "viseme-int", "fps-zero", "duration-nan", "intensity-word", "key-weight-word", "track-missing", "anim-missing", "face-missing", "orphan")


_IMPORT_FILES = ("azure_list.TextGrid", "json_number.TextGrid", "deep_json.TextGrid", "endless.TextGrid")


def _write_import_files(work: Path) -> None:
    """Files of another shape behind an interchange format's extension."""
    (work / "azure_list.TextGrid").write_text('[{"Offset": 500000, "VisemeId": 21}, {"Offset": 1800000, "VisemeId": 0}]')
    (work / "json_number.TextGrid").write_text("5")
    (work / "deep_json.TextGrid").write_text("[" * 200_000)
    (work / "endless.TextGrid").write_text('{"start": 0, "end": 1e400, "tiers": {"phones": {"type": "IntervalTier", "entries": [[0, 1, "AA"]]}}}')


_HEAD_FILES = ("truncated.glb", "text.glb", "list.gltf", "nested.gltf", "wrong_types.gltf", "url_buffer.gltf", "version1.gltf",
               "no_shapes.gltf", "nan_points.gltf", "bad_indices.gltf", "instancing.gltf", "notes.txt")


def _triangle_gltf(points: list[float], indices: list[int], targets: dict[str, list[float]] | None = None, version: str = "2.0") -> str:
    """A one-triangle glTF document with its buffer as a data URI, morph targets named as given."""
    import base64
    import json

    arrays = [np.asarray(points, dtype=np.float32).tobytes(), np.asarray(indices, dtype=np.uint32).tobytes()]
    arrays += [np.asarray(offsets, dtype=np.float32).tobytes() for offsets in (targets or {}).values()]
    blob, views, accessors = b"", [], []
    for number, data in enumerate(arrays):
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)})
        kind, component = ("SCALAR", 5125) if number == 1 else ("VEC3", 5126)
        accessors.append({"bufferView": number, "componentType": component, "count": len(data) // (4 if number == 1 else 12), "type": kind})
        blob += data
    primitive = {"attributes": {"POSITION": 0}, "indices": 1, "targets": [{"POSITION": 2 + k} for k in range(len(targets or {}))]}
    document = {
        "asset": {"version": version}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"name": "Head", "mesh": 0}],
        "meshes": [{"primitives": [primitive], "extras": {"targetNames": list(targets or {})}}],
        "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
        "bufferViews": views, "accessors": accessors,
    }
    return json.dumps(document)


def _write_head_files(work: Path) -> None:
    """Head files that are not heads usdface can import: cut short, foreign, malformed, without shapes."""
    triangle = [0, 0, 0, 1, 0, 0, 0, 1, 0]
    jaw = {"jawOpen": [0, 0, 0, 0, -0.1, 0, 0, 0, 0]}
    (work / "truncated.glb").write_bytes(b"glTF" + (2).to_bytes(4, "little") + (10_000).to_bytes(4, "little") + b"\0" * 64)
    (work / "text.glb").write_text("a head, honestly\n")
    (work / "list.gltf").write_text("[1, 2, 3]")
    (work / "nested.gltf").write_text("[" * 200_000)
    (work / "wrong_types.gltf").write_text('{"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "nodes": 5}')
    (work / "url_buffer.gltf").write_text(_triangle_gltf(triangle, [0, 1, 2], jaw).replace("data:application/octet-stream;base64,", "https://example.invalid/"))
    (work / "version1.gltf").write_text(_triangle_gltf(triangle, [0, 1, 2], jaw, version="1.0"))
    (work / "no_shapes.gltf").write_text(_triangle_gltf(triangle, [0, 1, 2]))
    (work / "nan_points.gltf").write_text(_triangle_gltf([float("nan"), *triangle[1:]], [0, 1, 2], jaw))
    (work / "bad_indices.gltf").write_text(_triangle_gltf(triangle, [0, 1, 7], jaw))
    instanced = _triangle_gltf(triangle, [0, 1, 2], jaw).replace('"asset":', '"extensionsRequired": ["EXT_mesh_gpu_instancing"], "asset":')
    (work / "instancing.gltf").write_text(instanced)


def _write_audio(work: Path) -> None:
    rate = 16_000
    (work / "empty.wav").write_bytes(b"")
    (work / "random.wav").write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    (work / "text.wav").write_text("this is not audio\n")
    data = (np.sin(np.arange(16_000) / 5) * 8000).astype("<i2").tobytes()
    for name, header_rate in (("one_hz.wav", 1), ("huge_rate.wav", 10_000_000)):
        (work / name).write_bytes(_wav_header(header_rate, len(data)) + data)
    (work / "long_header.wav").write_bytes(_wav_header(8000, 2**31 - 64) + data)
    (work / "truncated.wav").write_bytes((_wav_header(rate, len(data)) + data)[:30])
    soundfile.write(work / "silence_8bit.wav", np.zeros(8000, dtype=np.float32), 8000, subtype="PCM_U8")
    soundfile.write(work / "stereo_44k.wav", np.zeros((44_100, 2), dtype=np.float32), 44_100)
    soundfile.write(work / "tiny.wav", np.zeros(80, dtype=np.float32), rate)


def _wav_header(rate: int, data_bytes: int) -> bytes:
    return (b"RIFF" + struct.pack("<I", 36 + data_bytes) + b"WAVEfmt " + struct.pack("<IHHIIHH", 16, 1, 1, rate, rate * 2, 2, 16)
            + b"data" + struct.pack("<I", data_bytes))


def _write_transcripts(work: Path) -> None:
    (work / "utf16.txt").write_text("hello there", encoding="utf-16")
    (work / "latin1.txt").write_bytes("caf\xe9 au lait".encode("latin-1"))
    (work / "empty.txt").write_bytes(b"")
    (work / "utf8bom.txt").write_bytes("\ufeffhello there".encode("utf-8"))
    (work / "binary.txt").write_bytes(bytes(range(256)))


def _track_override(body: str, marker: str | None = "w001_p00") -> str:
    """An ``edits.usda`` text with ``body`` under the track, or under one of its markers."""
    inner = f'over "{marker}"\n{{\n{body}\n}}' if marker else body
    return f'#usda 1.0\n\nover "Shot"\n{{\nover "VisemeTrack"\n{{\n{inner}\n}}\n}}\n'


def _damage(folder: Path, how: str) -> None:
    """Break a copy of a good shot in one way a person or a crash might."""
    shot, edits, track = folder / "shot.usda", folder / "edits.usda", folder / "track.usda"
    damages = {
        "shot-empty": lambda: shot.write_bytes(b""),
        "shot-text": lambda: shot.write_text("this is not a USD layer\n"),
        "shot-bytes": lambda: shot.write_bytes(np.random.default_rng(1).integers(0, 256, 2048, dtype=np.uint8).tobytes()),
        "shot-plain-usd": lambda: shot.write_text('#usda 1.0\ndef Xform "Shot"\n{\n}\n'),
        "edits-bytes": lambda: edits.write_bytes(b"\x00\xff#usda 1.0 garbage"),
        "edits-missing": edits.unlink,
        "start-word": lambda: edits.write_text(_track_override('string start = "soon"')),
        "viseme-int": lambda: edits.write_text(_track_override("int viseme = 3")),
        "intensity-word": lambda: edits.write_text(_track_override('string intensity = "loud"')),
        "key-weight-word": lambda: edits.write_text(_track_override(
            'def UsdFaceExpressionKey "k"\n{\ntoken expression = "smileClosed"\ndouble start = 0\n'
            'double duration = 0.5\nstring weight = "heavy"\n}', marker=None)),
        "duration-nan": lambda: edits.write_text(_track_override("uniform double duration = nan", marker=None)),
        "fps-zero": lambda: shot.write_text(shot.read_text().replace("timeCodesPerSecond = 24", "timeCodesPerSecond = 0")),
        "track-missing": track.unlink,
        "anim-missing": (folder / "anim.usdc").unlink,
        "face-missing": (folder / "face.usdc").unlink,
        "orphan": lambda: edits.write_text(_track_override("double start = 0.1", marker="w999_p09")),
        "marker-dropped": lambda: edits.write_text(_track_override('token reduction = "dropped"', marker="w001_p01")),
        "marker-deleted": lambda: edits.write_text(_track_override("", marker="w001_p01").replace('over "w001_p01"', 'over "w001_p01" (active = false)')),
    }
    if how != "intact":
        damages[how]()


@pytest.fixture(scope="module")
def template(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("template") / "shot"
    speak(LINE, folder, options=ShotOptions(seed=1))
    return folder


@pytest.fixture(scope="module")
def inputs(tmp_path_factory, template) -> Path:
    work = tmp_path_factory.mktemp("inputs")
    _write_audio(work)
    _write_transcripts(work)
    _write_import_files(work)
    _write_head_files(work)
    shutil.copy(template / "dialogue.wav", work / "speech.wav")
    (work / "notes.txt").write_text("not a face\n")
    (work / "foreign").mkdir()
    (work / "foreign" / "thesis.pdf").write_text("someone else's file")
    return work


def _write_broken_faces(template: Path, folder: Path) -> None:
    """Face assets that cannot be evaluated: a NaN rest point, a blend shape with an offset too few."""
    for name, damage in (("nan_points.usdc", "points"), ("short_offsets.usdc", "offsets")):
        shutil.copy(template / "face.usdc", folder / name)
        layer = Sdf.Layer.FindOrOpen(str(folder / name))
        mesh = next(spec for spec in layer.rootPrims[0].nameChildren if spec.typeName == "Mesh")
        if damage == "points":
            points = list(mesh.attributes["points"].default)
            points[3] = Gf.Vec3f(float("nan"), 0.0, 0.0)
            mesh.attributes["points"].default = points
        else:
            shape = next(spec for spec in mesh.nameChildren if spec.typeName == "BlendShape")
            shape.attributes["offsets"].default = list(shape.attributes["offsets"].default)[:-1]
        layer.Save()


@pytest.fixture(scope="module")
def fillers(tmp_path_factory, template) -> Iterator[dict[str, str]]:
    """What the placeholders shared by every case stand for: broken faces, and a loopback port that refuses connections."""
    faces = tmp_path_factory.mktemp("faces")
    _write_broken_faces(template, faces)
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))  # bound, never listening
        yield {"{faces}": str(faces), "{refused_port}": str(sock.getsockname()[1])}


def _prepare(case: Case, template: Path, inputs: Path, tmp_path: Path, fillers: dict[str, str]) -> tuple[list[str], Path | None]:
    work = tmp_path / "work"
    shutil.copytree(inputs, work)
    shot = None
    if case.shot is not None:
        shot = work / "case_shot"
        shutil.copytree(template, shot)
        _damage(shot, case.shot)
    values = {**fillers, "{work}": str(work), "{shot}": str(shot)}
    argv = list(case.argv)
    for placeholder, value in values.items():
        argv = [arg.replace(placeholder, value) for arg in argv]
    return argv, shot


CASES = _cases()
#: The cases that take seconds (flite speaking hundreds of words): in the full suite only (the slow marker).
SLOW_CASES = {"phonemes-flite-long_sentence", "phonemes-flite-nines_400", "phonemes-flite-ones_400", "phonemes-flite-decimal_long",
              "speak-flite-nines_400"}


def test_the_corpus_is_large_enough():
    assert len(CASES) >= 300 and len({c.name for c in CASES}) == len(CASES)


@pytest.mark.timeout(CASE_TIME_LIMIT_S)
@pytest.mark.parametrize("case", [pytest.param(c, marks=pytest.mark.slow) if c.name in SLOW_CASES else c for c in CASES],
                         ids=[c.name for c in CASES])
def test_bad_input_gives_a_clear_error_or_success(case, template, inputs, tmp_path, fillers, capsys):
    argv, shot = _prepare(case, template, inputs, tmp_path, fillers)
    edits = shot / "edits.usda" if shot is not None else None
    before = edits.read_bytes() if edits is not None and edits.is_file() else None
    status = run(argv)
    out, err = capsys.readouterr()
    assert status != 70, f"internal error:\n{err}"
    assert status == 0 or status in ERROR_STATUSES, f"unexpected status {status}:\n{err}"
    assert "Traceback" not in out + err
    if status != 0:
        assert err.strip(), "a refusal must say why"
        if err.startswith("usdface: error:"):
            assert len(err.strip().splitlines()) == 1, err
        if case.argv[0] == "edit" and before is not None:
            assert edits.read_bytes() == before, "a refused edit changed edits.usda"
    else:
        assert case.success_allowed, f"{case.name} should have been refused:\n{out}"


SUBPROCESS_SAMPLE = ("speak-option-face-builtin-abc", "phonemes-espeak-ng-nines_400", "phonemes-flite-word_5000",
                     "sync-one_hz.wav-transcript10000", "track-shot-bytes", "edit-insert-huge", "edit-retime-start-1e6",
                     "sync-transcript-file-latin1.txt")


@pytest.mark.parametrize("name", SUBPROCESS_SAMPLE)
def test_the_console_script_ends_the_same_way(name, template, inputs, tmp_path, fillers):
    case = next(c for c in CASES if c.name == name)
    argv, _ = _prepare(case, template, inputs, tmp_path, fillers)
    result = subprocess.run([*usdface_command(), *argv], capture_output=True, text=True, timeout=CASE_TIME_LIMIT_S)
    assert result.returncode in ERROR_STATUSES | {0} and "Traceback" not in result.stderr, result.stderr
