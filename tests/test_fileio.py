"""Atomic writes: the target appears whole or not at all."""

from __future__ import annotations

import os
import stat

import pytest

from usdface.errors import OutputError
from usdface.fileio import atomic_open, atomic_path, atomic_write_text


def test_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "edits.usda"
    target.write_text("a person's edits")
    with pytest.raises(RuntimeError):
        with atomic_open(target) as handle:
            handle.write("half a new fi")
            raise RuntimeError("disk full")
    assert target.read_text() == "a person's edits"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["edits.usda"]


def test_replacing_keeps_the_permissions_of_the_old_file(tmp_path):
    target = tmp_path / "notes.txt"
    target.write_text("old")
    os.chmod(target, 0o640)
    atomic_write_text(target, "new")
    assert target.read_text() == "new"
    assert stat.S_IMODE(target.stat().st_mode) == 0o640


def test_temporary_keeps_the_suffix_for_format_sniffing_writers(tmp_path):
    with atomic_path(tmp_path / "anim.usdc") as tmp:
        assert tmp.suffix == ".usdc" and tmp.parent == tmp_path
        tmp.write_bytes(b"x")
    assert (tmp_path / "anim.usdc").read_bytes() == b"x"


def test_unwritable_location_is_a_clear_error(tmp_path):
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("a file where a folder should be")
    with pytest.raises(OutputError, match="cannot write"):
        atomic_write_text(blocker / "x.txt", "x")
    assert blocker.read_text() == "a file where a folder should be"


def test_creates_missing_parent_folders(tmp_path):
    target = tmp_path / "a" / "b" / "c.txt"
    atomic_write_text(target, "deep")
    assert target.read_text() == "deep"


def test_a_folder_where_the_file_goes_is_a_clear_error_and_left_alone(tmp_path):
    folder = tmp_path / "face.usdc"
    folder.mkdir()
    (folder / "keep.txt").write_text("a person's file")
    with pytest.raises(OutputError, match="is a folder"):
        atomic_write_text(folder, "x")
    assert [p.name for p in folder.iterdir()] == ["keep.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["face.usdc"]


def test_a_folder_made_while_the_file_is_written_is_a_clear_error(tmp_path):
    target = tmp_path / "frame.exr"
    with pytest.raises(OutputError, match="is a folder"):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"x")
            target.mkdir()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frame.exr"] and target.is_dir()
