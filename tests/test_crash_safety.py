"""Crash and concurrency safety of the writers: kill -9, Ctrl-C, and two edits at once.

Each writer of a shot (``speak``, ``sync``, ``bake``, ``edit``, ``render``,
``studio``) is killed with SIGKILL at random moments of a real run. Afterwards every
layer of the shot must open, every edit saved before the kill must still be
in ``edits.usda``, and the next run must leave no temporary files behind.
Two command-line edits of one shot started at the same moment must both
land (the second is redone on top of the first), and an editor working
from a stale version must be refused rather than overwrite.
"""

from __future__ import annotations

import os
import random
import select
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import OpenImageIO as oiio
import pytest
from pxr import Sdf

from usdface.errors import EditConflictError
from usdface.pipeline import ShotOptions, speak
from usdface.usd.edits import ShotEditor, edits_version
from usdface.usd.shot import ShotPaths, open_shot
from usdface.usd.track_prims import read_track

from .conftest import studio_url, usdface_command

LINE = "Bob, pop up a map."
KILLS_PER_WRITER = 20
SEED = 20261216


@pytest.fixture(scope="module")
def edited(tmp_path_factory) -> Path:
    """A shot with two saved edits, made once; tests work on copies."""
    folder = tmp_path_factory.mktemp("edited") / "shot"
    speak(LINE, folder, options=ShotOptions(seed=2))
    editor = ShotEditor(folder)
    markers = _speech_markers(folder)
    editor.replace_viseme(markers[0], "MBP")
    editor.set_intensity(markers[1], 0.5)
    editor.save()
    return folder


def _speech_markers(folder: Path) -> list[str]:
    composed = read_track(open_shot(folder / "shot.usda"))
    return [c.marker.name for c in composed.markers if c.marker.viseme != "sil" and c.marker.reduction != "dropped"]


def _composed(folder: Path) -> dict[str, tuple[str, float]]:
    composed = read_track(open_shot(folder / "shot.usda"))
    return {c.marker.name: (c.marker.viseme, c.marker.intensity) for c in composed.markers}


def _temporaries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if ".tmp" in p.name)


def _assert_intact(folder: Path, expected: dict[str, tuple[str, float]]) -> None:
    """Every layer opens, and the edits saved before the kill are all there."""
    for name in ("shot.usda", "edits.usda", "anim.usdc", "track.usda", "face.usdc"):
        path = folder / name
        assert path.is_file(), f"{name} is missing"
        assert Sdf.Layer.OpenAsAnonymous(str(path)) is not None, f"{name} does not open"
    composed = _composed(folder)
    for name, value in expected.items():
        assert composed[name] == value, f"the edit of {name} was lost"


def _kill_at_random(argv: list[str], rng: random.Random, longest: float) -> int:
    with subprocess.Popen([*usdface_command(), *argv], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) as process:
        time.sleep(rng.uniform(0.05, longest))
        process.send_signal(signal.SIGKILL)
        return process.wait(timeout=30)


def _writer_commands(folder: Path, extra: Path) -> dict[str, tuple[list[str], float]]:
    markers = _speech_markers(folder)
    return {
        "speak": (["speak", LINE, "-o", str(folder), "--seed", "2"], 1.8),
        "sync": (["sync", str(extra / "take.wav"), "-o", str(folder), "--transcript", LINE, "--seed", "2"], 2.2),
        "bake": (["bake", str(folder)], 1.2),
        "edit": (["edit", "replace", str(folder), markers[2], "AA"], 1.3),
    }


@pytest.mark.slow
@pytest.mark.parametrize("writer", ["speak", "sync", "bake", "edit"])
def test_kill_minus_nine_leaves_every_layer_and_every_saved_edit(writer, edited, tmp_path):
    folder = tmp_path / "shot"
    shutil.copytree(edited, folder)
    extra = tmp_path / "takes"
    extra.mkdir()
    shutil.copy(edited / "dialogue.wav", extra / "take.wav")
    expected = {name: value for name, value in _composed(edited).items() if name in _speech_markers(edited)[:2]}
    argv, longest = _writer_commands(folder, extra)[writer]
    rng = random.Random(f"{SEED}-{writer}")
    finished = 0
    for _ in range(KILLS_PER_WRITER):
        finished += _kill_at_random(argv, rng, longest) == 0
        _assert_intact(folder, expected)
    assert finished < KILLS_PER_WRITER, "no run was killed before it finished: the moments are too late"
    subprocess.run([*usdface_command(), "bake", str(folder)], check=True, capture_output=True, timeout=120)
    assert _temporaries(folder) == [], "the next run must remove what killed writers left"
    _assert_intact(folder, expected)


@pytest.mark.slow
def test_kill_minus_nine_during_render_leaves_only_whole_frames(edited, tmp_path):
    out = tmp_path / "render"
    argv = ["render", str(edited / "shot.usda"), "-o", str(out), "--frames", "0-7", "--res", "16x16", "--spp", "1", "--no-denoise"]
    rng = random.Random(f"{SEED}-render")
    for _ in range(KILLS_PER_WRITER):
        _kill_at_random(argv, rng, 3.5)
        for frame in (p for p in out.glob("*.exr") if not p.name.startswith(".")) if out.is_dir() else ():
            image = oiio.ImageInput.open(str(frame))
            assert image is not None, f"{frame.name} is a partial frame: {oiio.geterror()}"
            image.close()
    subprocess.run([*usdface_command(), *argv], check=True, capture_output=True, timeout=300)
    assert _temporaries(out) == []


class _StudioEditor(threading.Thread):
    """Sends replace edits to a running studio, one after another, until the server dies."""

    def __init__(self, url: str, marker: str) -> None:
        super().__init__(daemon=True)
        self.url, self.marker = url, marker
        self.acknowledged: list[str] = []  # visemes whose edit got a 200
        self.in_flight: str | None = None

    def run(self) -> None:
        with httpx.Client(timeout=30) as client:
            try:
                version = client.get(f"{self.url}api/state").json()["version"]
                while True:
                    self.in_flight = "O" if len(self.acknowledged) % 2 else "AA"
                    reply = client.post(f"{self.url}api/edit", json={"version": version, "action": {"type": "replace", "marker": self.marker, "viseme": self.in_flight}})
                    assert reply.status_code == 200, reply.text
                    version = reply.json()["version"]
                    self.acknowledged.append(self.in_flight)
                    self.in_flight = None
            except httpx.TransportError:
                return  # the server was killed


@pytest.mark.slow
def test_kill_minus_nine_during_studio_edits_keeps_every_acknowledged_edit(edited, tmp_path):
    folder = tmp_path / "shot"
    shutil.copytree(edited, folder)
    expected = {name: value for name, value in _composed(edited).items() if name in _speech_markers(edited)[:2]}
    target = _speech_markers(edited)[2]
    rng = random.Random(f"{SEED}-studio")
    for _ in range(KILLS_PER_WRITER):
        with subprocess.Popen([*usdface_command(), "studio", str(folder), "--no-browser"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True) as process:
            try:
                editor = _StudioEditor(studio_url(process), target)
                editor.start()
                time.sleep(rng.uniform(0.05, 0.8))
            finally:
                process.send_signal(signal.SIGKILL)
                process.wait(timeout=30)
        editor.join(timeout=30)
        _assert_intact(folder, expected)
        landed = _composed(folder)[target][0]
        if editor.acknowledged:
            assert landed in {editor.acknowledged[-1], editor.in_flight}, "an acknowledged studio edit was lost"
    subprocess.run([*usdface_command(), "bake", str(folder)], check=True, capture_output=True, timeout=120)
    assert _temporaries(folder) == []


@pytest.mark.slow
def test_ctrl_c_leaves_no_partial_or_temporary_files(tmp_path):
    folder = tmp_path / "shot"
    text = "The map was on the table by the window, and nobody had folded it. " * 900  # ~60,000 characters
    with subprocess.Popen([*usdface_command(), "speak", text, "-o", str(folder)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) as process:
        # The shot folder appears once speak has started its work, before the
        # synthesis of the whole text, the face, the layers and the bake.
        assert _wait_for(folder.is_dir, process, 120), "speak never started its work"
        assert process.poll() is None, "speak ended before it could be interrupted"
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=60)
    assert process.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert _temporaries(folder) == [] if folder.is_dir() else True
    assert not (folder / "shot.usda").exists() or Sdf.Layer.OpenAsAnonymous(str(folder / "shot.usda")) is not None


def _children(pid: int) -> set[int]:
    """The processes whose parent is ``pid`` (Linux /proc)."""
    found = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue  # it ended while the folder was read
        if int(fields[1]) == pid:
            found.add(int(stat.parent.name))
    return found


def _wait_for(condition, process: subprocess.Popen, timeout: float) -> bool:
    """Whether ``condition()`` holds within ``timeout`` seconds while ``process`` runs.

    Between checks (every 10 ms) it waits on the process itself, so it stops
    as soon as the process ends, and then checks once more.
    """
    deadline = time.monotonic() + timeout
    while not condition():
        left = deadline - time.monotonic()
        if left <= 0:
            return False
        try:
            process.wait(timeout=min(0.01, left))
        except subprocess.TimeoutExpired:
            continue
        return bool(condition())  # it ended: what it left is all there will be
    return True


def _pidfds(pids) -> list[int]:
    """A pidfd of each of ``pids`` still there (one already gone has ended), to wait on its end."""
    fds = []
    for pid in pids:
        try:
            fds.append(os.pidfd_open(pid))
        except ProcessLookupError:
            continue
    return fds


def _all_end(fds: list[int], timeout: float) -> bool:
    """Whether every process behind ``fds`` ends within ``timeout`` seconds; closes the pidfds.

    A pidfd turns readable when its process ends, reaped or still a zombie
    (which only waits for its parent), so this blocks on the ends themselves.
    """
    poller = select.poll()
    for fd in fds:
        poller.register(fd, select.POLLIN)
    pending = set(fds)
    deadline = time.monotonic() + timeout
    try:
        while pending and (left := deadline - time.monotonic()) > 0:
            for fd, _ in poller.poll(left * 1000):
                pending.discard(fd)
                poller.unregister(fd)
        return not pending
    finally:
        for fd in fds:
            os.close(fd)


def _pidfd_works() -> bool:
    try:
        os.close(os.pidfd_open(os.getpid()))
    except (AttributeError, OSError):
        return False
    return True


PIDFD = pytest.mark.skipif(not Path("/proc/self/stat").is_file() or not _pidfd_works(), reason="reads processes from /proc and waits on pidfds (Linux)")


@pytest.mark.slow
@PIDFD
def test_decoder_workers_exit_when_sync_is_killed(tmp_path):
    """kill -9 of a sync whose transcript does not match: the phone-recognition pool's workers go too."""
    recording = speak("The map was on the table by the window, and nobody had folded it. " * 50, tmp_path / "spoken").parent / "dialogue.wav"
    transcript = "Seven green frogs jumped over the quiet river every morning. " * 50
    argv = [*usdface_command(), "sync", str(recording), "--transcript", transcript, "-o", str(tmp_path / "shot")]
    with subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) as process:
        # Recognition starts the pool once alignment has failed to match.
        _wait_for(lambda: _children(process.pid), process, 300)
        workers = _children(process.pid)
        assert workers and process.poll() is None, "sync ended before its decoder pool started"
        watched = _pidfds(workers)  # opened before the kill, so a reused pid is never mistaken for a worker
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=30)
    assert _all_end(watched, 30), f"decoder workers {sorted(workers)} outlived sync"


@PIDFD
def test_a_worker_without_prctl_notices_its_parent_is_gone():
    """The portable watch: a forked child running it exits once its parent has."""
    script = (
        "import os\n"
        "from usdface.speech.sphinx import _exit_when_orphaned\n"
        "child = os.fork()\n"
        "if child == 0:\n    _exit_when_orphaned(os.getppid())\n"
        "print(child, flush=True)\n"
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60, check=True)
    child = int(result.stdout)
    assert _all_end(_pidfds([child]), 30), "the orphaned worker kept running"


@pytest.mark.slow
def test_two_command_line_edits_at_once_both_land(edited, tmp_path):
    folder = tmp_path / "shot"
    shutil.copytree(edited, folder)
    markers = _speech_markers(folder)
    first, second = markers[2], markers[3]
    for trial in range(20):
        visemes = ("AA", "O") if trial % 2 else ("O", "AA")
        processes = [
            subprocess.Popen([*usdface_command(), "edit", "replace", str(folder), marker, viseme], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            for marker, viseme in zip((first, second), visemes)
        ]
        results = []
        for process in processes:
            with process:
                _, err = process.communicate(timeout=120)
            results.append((process.returncode, err))
        composed = _composed(folder)
        for (status, err), marker, viseme in zip(results, (first, second), visemes):
            if status == 0:
                assert composed[marker][0] == viseme, f"trial {trial}: an edit reported success but is not in edits.usda"
            else:
                assert status == 75 and ("try again" in err or "changed since" in err), err
        assert all(status == 0 for status, _ in results), f"trial {trial}: {results}"


def test_a_stale_editor_is_refused_and_overwrites_nothing(edited, tmp_path):
    folder = tmp_path / "shot"
    shutil.copytree(edited, folder)
    markers = _speech_markers(folder)
    version = edits_version(folder)
    studio_tab, other_tool = ShotEditor(folder, expected_version=version), ShotEditor(folder)
    other_tool.delete(markers[3])
    other_tool.save()
    studio_tab.replace_viseme(markers[2], "AA")
    landed = (folder / "edits.usda").read_bytes()
    with pytest.raises(EditConflictError, match="changed since it was read"):
        studio_tab.save()
    assert (folder / "edits.usda").read_bytes() == landed
    with pytest.raises(EditConflictError):
        ShotEditor(folder, expected_version=version)
    assert f'over "{markers[3]}"' in landed.decode()


def test_stale_temporaries_of_dead_writers_are_removed_and_live_ones_kept(edited, tmp_path):
    folder = tmp_path / "shot"
    shutil.copytree(edited, folder)
    dead = folder / ".edits.4194399.x1.tmp.usda"
    live = folder / f".edits.{os.getpid()}.x2.tmp.usda"
    dead.write_text("left by a killed writer")
    live.write_text("being written")
    ShotEditor(folder).save()
    assert not dead.exists() and live.exists()
    assert ShotPaths(folder).edits.is_file()
