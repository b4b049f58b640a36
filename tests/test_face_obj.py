"""The vectorised OBJ reader and the user cache folder."""

from __future__ import annotations

import os

import numpy as np
import pytest

from usdface.cache import cache_dir, files_key, load_entry, store_entry
from usdface.errors import InputFileError
from usdface.face.obj import face_section, read_obj, read_obj_points

QUAD_OBJ = """# two quads
mtllib x.mtl
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 2 0 0
v 2 1 0
vt 0 0
vt 1 0
vt 1 1
vt 0 1
usemtl Skin
f 1/1 2/2 3/3 4/4
usemtl Teeth
f 2/1 5/2 6/3 3/4
"""


def write(tmp_path, text, name="mesh.obj"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_read_polygons_uvs_and_material_groups(tmp_path):
    mesh = read_obj(write(tmp_path, QUAD_OBJ))
    assert mesh.points.shape == (6, 3)
    assert mesh.face_vertex_counts.tolist() == [4, 4]
    assert mesh.face_vertex_indices.tolist() == [0, 1, 2, 3, 1, 4, 5, 2]
    assert mesh.uv_indices.tolist() == [0, 1, 2, 3, 0, 1, 2, 3] and mesh.uvs.shape == (4, 2)
    assert mesh.material_groups == (("Skin", 0, 1), ("Teeth", 1, 2))
    assert read_obj_points(tmp_path / "mesh.obj", expected=6)[4].tolist() == [2.0, 0.0, 0.0]


@pytest.mark.parametrize(
    "faces, expected",
    [
        ("f 1 2 3\nf 1 3 4\n", [0, 1, 2, 0, 2, 3]),
        ("f 1//1 2//1 3//1\n", [0, 1, 2]),
        ("f 1/1/1 2/2/1 3/3/1 4/4/1\n", [0, 1, 2, 3]),
        ("f -4 -3 -2\n", [0, 1, 2]),
    ],
)
def test_corner_formats(tmp_path, faces, expected):
    text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\n" + faces
    assert read_obj(write(tmp_path, text)).face_vertex_indices.tolist() == expected


def test_points_interleaved_with_other_lines(tmp_path):
    text = "v 0 0 0\nvt 0 0\nv 1 2 3\n# comment\nv 4 5 6\nf 1 2 3\n"
    assert read_obj_points(write(tmp_path, text)).tolist() == [[0, 0, 0], [1, 2, 3], [4, 5, 6]]
    weighted = "v 0 0 0 1\nv 1 2 3 1\nv 4 5 6 1\nf 1 2 3\n"  # the optional w is dropped
    assert read_obj(write(tmp_path, weighted, "w.obj")).points.tolist() == [[0, 0, 0], [1, 2, 3], [4, 5, 6]]


@pytest.mark.parametrize(
    "text, message",
    [
        ("v 0 0 0\nv 1 0 0\nf 1 2 9\n", "outside"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2 3\n", "mix corner formats"),
        ("v 0 0 0\nv 1 0\nf 1 2 1\n", "numbers"),
        ("# nothing\n", "no vertices"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 x 3\n", "not an index"),
    ],
)
def test_bad_files_raise_input_errors(tmp_path, text, message):
    with pytest.raises(InputFileError, match=message):
        read_obj(write(tmp_path, text))


def test_point_count_check_and_missing_file(tmp_path):
    with pytest.raises(InputFileError, match="expected 7"):
        read_obj_points(write(tmp_path, QUAD_OBJ), expected=7)
    with pytest.raises(InputFileError, match="cannot read"):
        read_obj(tmp_path / "absent.obj")
    assert face_section(tmp_path / "mesh.obj").startswith(b"\nusemtl Skin")


def test_cache_folder_precedence(monkeypatch, tmp_path):
    monkeypatch.setenv("USDFACE_CACHE_DIR", str(tmp_path / "explicit"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "explicit"
    monkeypatch.delenv("USDFACE_CACHE_DIR")
    assert cache_dir() == tmp_path / "xdg" / "usdface"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert cache_dir() == cache_dir().home() / ".cache" / "usdface"


def test_cache_round_trip_keys_and_bad_entries(monkeypatch, tmp_path):
    monkeypatch.setenv("USDFACE_CACHE_DIR", str(tmp_path / "cache"))
    source = write(tmp_path, QUAD_OBJ)
    key = files_key("mesh", [source], "1")
    assert load_entry(key) is None
    stored = store_entry(key, {"points": np.arange(6.0)})
    assert stored.is_file() and not list(stored.parent.glob(".*tmp*"))
    assert load_entry(key)["points"].tolist() == list(range(6))
    os.utime(source, ns=(10**9, 10**9))
    assert files_key("mesh", [source], "1") != key and files_key("mesh", [source], "2") != files_key("mesh", [source], "1")
    stored.write_bytes(b"not a zip")
    assert load_entry(key) is None
    blocker = tmp_path / "blocked"
    blocker.write_text("a file where the cache folder should be")
    monkeypatch.setenv("USDFACE_CACHE_DIR", str(blocker / "cache"))
    assert store_entry(key, {"points": np.zeros(1)}) is None
