"""``usdface phonemes`` as a user runs it."""

from __future__ import annotations

import json

import pytest
import soundfile

from usdface.track import PhonemeTrack


def test_text_to_json_with_a_wav(run_cli, tmp_path):
    wav = tmp_path / "hi.wav"
    result = run_cli("phonemes", "--text", "Hello there, 2 friends.", "-o", str(wav))
    document = json.loads(result.stdout)
    assert document["source"] == "tts" and document["audio"] == str(wav)
    record = document["phonemes"][1]
    assert {"phoneme", "start", "end", "word", "stress", "confidence"} <= set(record)
    track = PhonemeTrack.from_json(result.stdout)
    assert track.words() == ["hello", "there", "two", "friends"]
    info = soundfile.info(wav)
    assert track.segments[-1].end == track.duration == info.frames / info.samplerate


def test_text_without_output_still_times_real_audio(run_cli):
    result = run_cli("phonemes", "--text", "Good night", "--engine", "flite", "--voice", "awb", "--format", "tsv")
    lines = result.stdout.splitlines()
    assert lines[0].split("\t") == ["phoneme", "start", "end", "word", "word_index", "stress", "confidence"]
    rows = [line.split("\t") for line in lines[1:]]
    assert [r[3] for r in rows if r[3]] [:1] == ["good"]
    assert float(rows[-1][2]) > 0.3


@pytest.mark.slow
def test_audio_with_transcript_file_and_without(run_cli, tmp_path):
    wav = tmp_path / "take.wav"
    run_cli("phonemes", "--text", "Rice is often served in round bowls.", "--engine", "flite", "-o", str(wav))
    transcript = tmp_path / "take.txt"
    transcript.write_text("Rice is often served in round bowls.\n")
    aligned = PhonemeTrack.from_json(run_cli("phonemes", str(wav), "--transcript", str(transcript)).stdout)
    assert aligned.source == "alignment" and aligned.words() == ["rice", "is", "often", "served", "in", "round", "bowls"]
    literal = PhonemeTrack.from_json(run_cli("phonemes", str(wav), "--transcript", "rice is often served in round bowls").stdout)
    assert literal.words() == aligned.words()
    recognised = PhonemeTrack.from_json(run_cli("phonemes", str(wav)).stdout)
    assert recognised.source == "recognition" and recognised.speech()
    wrong = run_cli("phonemes", str(wav), "--transcript", "completely different words here")
    assert "usdface: warning:" in wrong.stderr and json.loads(wrong.stdout)["source"] == "recognition"


def test_errors_are_one_line_messages(run_cli, tmp_path):
    missing = run_cli("phonemes", str(tmp_path / "none.wav"), check=False)
    assert missing.returncode == 66 and missing.stderr.strip().startswith("usdface: error: audio file not found")
    empty = run_cli("phonemes", "--text", "...", check=False)
    assert empty.returncode == 65 and "nothing to pronounce" in empty.stderr and len(empty.stderr.strip().splitlines()) == 1
    voice = run_cli("phonemes", "--text", "hi", "--engine", "flite", "--voice", "zz", check=False)
    assert voice.returncode == 64 and "no voice" in voice.stderr
    both = run_cli("phonemes", "x.wav", "--text", "hi", check=False)
    assert both.returncode != 0


def test_list_voices(run_cli):
    assert "en-us" in run_cli("phonemes", "--list-voices").stdout.split()
    assert "slt" in run_cli("phonemes", "--list-voices", "--engine", "flite").stdout.split()


def test_a_project_lexicon_is_added_to_and_taken_by_sync(run_cli, tmp_path):
    run_cli("lexicon", "add", "Zyxthor", "Z", "IH1", "K", "S", "TH", "AO0", "R", cwd=tmp_path)
    assert (tmp_path / "lexicon.dict").read_text(encoding="utf-8").splitlines()[-1] == "ZYXTHOR  Z IH1 K S TH AO0 R"
    wav = tmp_path / "take.wav"
    run_cli("phonemes", "--text", "Zicks thor moved.", "-o", str(wav))
    run_cli("sync", str(wav), "--transcript", "Zyxthor moved.", "--lexicon", "lexicon.dict", "-o", "shot", "--reduction", "1",
            cwd=tmp_path)
    records = json.loads(run_cli("track", str(tmp_path / "shot")).stdout)
    assert [r["phoneme"] for r in records if r["word_index"] == 0] == ["Z", "IH", "K", "S", "TH", "AO", "R"]
    bad = tmp_path / "bad.dict"
    bad.write_text("ZYXTHOR  Z IH1 QQ\n", encoding="utf-8")
    refused = run_cli("speak", "Zyxthor.", "--lexicon", str(bad), "-o", str(tmp_path / "none"), check=False)
    assert refused.returncode == 65 and "QQ" in refused.stderr and not (tmp_path / "none").exists()
