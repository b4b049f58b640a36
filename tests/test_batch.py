"""Batches: manifest checks, failing rows reported while the rest go on, resume after a kill, a Dask cluster."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
from pathlib import Path

import pytest

from usdface.batch import BatchError, _shot_options, read_manifest, run_batch
from usdface.errors import InputFileError
from usdface.speech import synthesize
from usdface.testing import assert_stage_valid
from usdface.usd.shot import ShotPaths, open_shot
from usdface.usd.track_prims import read_phones, read_track

from .conftest import usdface_command

WORDS = ["yes", "no", "go home", "blue map", "hello there", "move it", "okay", "thanks Mike", "right now", "fine"]


def _manifest(path: Path, rows: list[dict[str, str]]) -> Path:
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=["name", "text", "audio", "transcript", "fps"])
        writer.writeheader()
        writer.writerows(rows)
    return path


@pytest.fixture(scope="module")
def recordings(tmp_path_factory) -> list[tuple[Path, str]]:
    folder = tmp_path_factory.mktemp("takes")
    takes = []
    for number, line in enumerate(WORDS[:5]):
        wav = folder / f"take{number}.wav"
        synthesize(line, wav)
        takes.append((wav, line))
    return takes


def test_manifest_errors_name_the_row(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("name,text,colour\na,hi,red\n")
    with pytest.raises(BatchError, match="unknown column.*colour"):
        read_manifest(bad, tmp_path / "out")
    bad.write_text("name,text,audio\na,hi,take.wav\n")
    with pytest.raises(BatchError, match="row 1: give either text"):
        read_manifest(bad, tmp_path / "out")
    bad.write_text("name,text\na,hi\na,ho\n")
    with pytest.raises(BatchError, match="row 2: the name 'a' is used twice"):
        read_manifest(bad, tmp_path / "out")
    bad.write_text("name,text\n../up,hi\n")
    with pytest.raises(BatchError, match="folder name"):
        read_manifest(bad, tmp_path / "out")


@pytest.mark.slow
def test_failing_rows_are_reported_and_the_rest_go_on(tmp_path, recordings):
    wav, line = recordings[0]
    manifest = _manifest(tmp_path / "lines.csv", [
        {"name": "said", "text": "Go home.", "fps": "30"},
        {"name": "broken", "audio": "missing.wav", "transcript": "nope"},
        {"name": "synced", "audio": str(wav), "transcript": line},
        {"name": "badfps", "text": "Hi.", "fps": "99"},
    ])
    seen = []
    result = run_batch(manifest, tmp_path / "out", workers=1, on_result=seen.append)
    assert [r.status for r in result.rows] == ["done", "failed", "done", "failed"]
    assert "missing.wav" in result.rows[1].error and "fps must be one of" in result.rows[3].error
    assert len(seen) == 4
    stage = assert_stage_valid(tmp_path / "out" / "said" / "shot.usda")
    assert stage.GetTimeCodesPerSecond() == 30
    assert_stage_valid(tmp_path / "out" / "synced" / "shot.usda")
    with (tmp_path / "out" / "batch_summary.csv").open() as handle:
        summary = list(csv.DictReader(handle))
    assert [(s["name"], s["status"]) for s in summary] == [("said", "done"), ("broken", "failed"), ("synced", "done"), ("badfps", "failed")]
    assert float(summary[0]["audio_seconds"]) > 0.3
    # an unchanged row is skipped; a changed one is redone
    with manifest.open() as handle:
        rows = list(csv.DictReader(handle))
    rows[0]["text"] = "Go away."
    _manifest(manifest, rows)
    again = run_batch(manifest, tmp_path / "out", workers=1)
    assert [r.status for r in again.rows] == ["done", "failed", "skipped", "failed"]


@pytest.mark.slow
def test_two_workers_make_the_tracks_one_makes(tmp_path, recordings):
    rows = [{"name": f"take{n}", "audio": str(wav), "transcript": line} for n, (wav, line) in enumerate(recordings)]
    manifest = _manifest(tmp_path / "lines.csv", rows)
    one = run_batch(manifest, tmp_path / "one", workers=1)
    two = run_batch(manifest, tmp_path / "two", workers=2)  # each worker scores on one thread
    assert {r.status for r in (*one.rows, *two.rows)} == {"done"}
    for row in rows:
        for layer in ("track.usda", "anim.usdc"):
            assert (tmp_path / "two" / row["name"] / layer).read_bytes() == (tmp_path / "one" / row["name"] / layer).read_bytes()


@pytest.mark.slow
def test_rows_run_on_a_dask_cluster(tmp_path, recordings):
    distributed = pytest.importorskip("distributed")
    wav, line = recordings[1]
    manifest = _manifest(tmp_path / "lines.csv", [{"name": "a", "text": "Yes."}, {"name": "b", "audio": str(wav), "transcript": line}])
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        result = run_batch(manifest, tmp_path / "out", scheduler=cluster.scheduler_address)
    assert [r.status for r in result.rows] == ["done", "done"]
    assert_stage_valid(tmp_path / "out" / "b" / "shot.usda")


@pytest.mark.slow
def test_two_hundred_lines_killed_halfway_redo_only_unfinished_rows(tmp_path, recordings):
    rows = []
    for number in range(200):
        if number % 2:
            wav, line = recordings[number % len(recordings)]
            rows.append({"name": f"line{number:03d}", "audio": str(wav), "transcript": line})
        else:
            rows.append({"name": f"line{number:03d}", "text": WORDS[number % len(WORDS)].capitalize() + "."})
    manifest = _manifest(tmp_path / "lines.csv", rows)
    out = tmp_path / "out"
    command = [*usdface_command(), "batch", str(manifest), "-o", str(out), "--workers", "2", "--jsonl"]

    first = subprocess.Popen(command, stdout=subprocess.PIPE, text=True, start_new_session=True)
    finished = set()
    for text in first.stdout:
        event = json.loads(text)
        if event["event"] == "row":
            assert event["status"] == "done", event
            finished.add(event["name"])
            if len(finished) == 100:
                os.killpg(first.pid, signal.SIGKILL)
                break
    first.wait(timeout=60)
    first.stdout.close()
    assert len(finished) == 100

    second = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert second.returncode == 0, second.stderr
    events = [json.loads(line) for line in second.stdout.splitlines()]
    statuses = {e["name"]: e["status"] for e in events if e["event"] == "row"}
    assert len(statuses) == 200 and set(statuses.values()) <= {"done", "skipped"}
    skipped = {name for name, status in statuses.items() if status == "skipped"}
    assert finished <= skipped  # nothing that finished is redone
    assert len(skipped) - len(finished) <= 2  # at most the rows in flight at the kill finished unreported
    assert events[-1]["event"] == "summary" and events[-1]["done"] == 200 - len(skipped)
    for name in ("line000", "line001", "line199"):
        assert_stage_valid(out / name / "shot.usda")


def test_a_rows_lexicon_is_resolved_and_part_of_its_key(tmp_path):
    names = tmp_path / "names.dict"
    names.write_text("ZYXTHOR  Z IH1 K S TH AO0 R\n", encoding="utf-8")
    (tmp_path / "fr").mkdir()
    (tmp_path / "fr" / "names.dict").write_text("zyxthor  z i k s t ɔ ʁ\n", encoding="utf-8")
    manifest = tmp_path / "lines.csv"
    manifest.write_text("name,text,language,lexicon\nen,Hello Zyxthor.,,\nfr,Bonjour Zyxthor.,fr,fr/names.dict\n", encoding="utf-8")
    plain, french = read_manifest(manifest, tmp_path / "out", lexicon=names)
    assert dict(plain.options)["lexicon"] == str(names.resolve())  # the batch's lexicon where the cell is empty
    assert dict(french.options)["lexicon"] == str((tmp_path / "fr" / "names.dict").resolve())  # relative to the manifest
    assert _shot_options(french, None).lexicon == dict(french.options)["lexicon"]
    key = plain.key()
    assert read_manifest(manifest, tmp_path / "out", lexicon=names)[0].key() == key
    names.write_text("ZYXTHOR  Z AY1 K S TH AO0 R\n", encoding="utf-8")
    assert plain.key() != key  # a changed lexicon runs the row again
    assert "lexicon" not in dict(read_manifest(manifest, tmp_path / "out")[0].options)
    with pytest.raises(InputFileError, match="no lexicon file"):
        read_manifest(manifest, tmp_path / "out", lexicon=tmp_path / "absent.dict")
    manifest.write_text("name,text,lexicon\nen,Hello Zyxthor.,absent.dict\n", encoding="utf-8")
    with pytest.raises(InputFileError, match="row 1: no lexicon file"):
        read_manifest(manifest, tmp_path / "out")


@pytest.mark.slow
def test_batch_lexicon_says_the_rows_names_and_the_shots_record_it(tmp_path):
    names = tmp_path / "names.dict"
    names.write_text("ZYXTHOR  Z IH1 K S TH AO0 R\nKLAATU  K L AA1 T UW0\n", encoding="utf-8")
    manifest = _manifest(tmp_path / "lines.csv", [{"name": "said", "text": "Hello Zyxthor."}])
    out = tmp_path / "out"
    command = [*usdface_command(), "batch", str(manifest), "-o", str(out), "--workers", "1", "--lexicon", str(names)]
    first = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    paths = ShotPaths(out / "said")
    stage = open_shot(paths.shot)
    assert read_track(stage, generated_layer=str(paths.track.resolve())).info.lexicon == "ZYXTHOR  Z IH1 K S TH AO0 R\n"
    assert [s.phoneme for s in read_phones(stage) if s.word == "zyxthor"] == ["Z", "IH", "K", "S", "TH", "AO", "R"]
    assert "1 up to date" in subprocess.run(command, capture_output=True, text=True, timeout=300).stdout
    names.write_text("ZYXTHOR  Z AY1 K S TH ER0\n", encoding="utf-8")
    assert "1 done" in subprocess.run(command, capture_output=True, text=True, timeout=300).stdout
