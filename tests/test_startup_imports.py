"""Starting the command line stays cheap: heavy modules load only in the commands that use them."""

from __future__ import annotations

import subprocess
import sys

import pytest

from usdface.face import builtin_variants
from usdface.pipeline import builtin_variant_count

HEAVY = ("numpy", "scipy", "trimesh", "mitsuba", "starlette", "praatio", "pydantic", "pocketsphinx", "usdface.face", "usdface.speech")


def _loaded_after(script: str) -> list[str]:
    probe = script + "\nimport sys\nprint(' '.join(sorted(m for m in sys.modules if m in HEAVY)))\n"
    result = subprocess.run([sys.executable, "-c", f"HEAVY = {HEAVY!r}\n" + probe], capture_output=True, text=True, check=True)
    return result.stdout.split()


def test_importing_the_command_line_loads_no_heavy_module():
    assert _loaded_after("import usdface.cli") == []


def test_checking_a_face_value_loads_no_heavy_module():
    script = (
        "import typer\n"
        "from usdface.cli.params import face_value\n"
        "assert face_value('builtin:2') == 'builtin:2'\n"
        "try:\n    face_value('builtin:9')\nexcept typer.BadParameter as exc:\n    assert 'must be one of 0, 1, 2' in str(exc)\n"
        "else:\n    raise AssertionError('builtin:9 was accepted')\n"
    )
    assert _loaded_after(script) == []


def test_the_variant_count_read_at_parse_time_is_the_face_packages():
    assert builtin_variant_count() == len(builtin_variants())


@pytest.mark.parametrize("value", ["builtin:3", "builtin:-1", "builtin:", "builtin:１"])
def test_out_of_range_variants_are_refused_with_the_variant_list(value):
    from usdface.errors import OptionError
    from usdface.pipeline import parse_face

    with pytest.raises(OptionError, match="the built-in variant must be one of 0, 1, 2"):
        parse_face(value)


ALIGNER = ("pocketsphinx", "usdface.speech.align", "usdface.speech.sphinx", "usdface.speech.recognize", "usdface.speech.acoustic_model")


def _imported_during(script: str) -> set[str]:
    result = subprocess.run([sys.executable, "-X", "importtime", "-c", script], capture_output=True, text=True, check=True)
    return {line.rpartition("|")[2].strip() for line in result.stderr.splitlines() if line.startswith("import time:")}


@pytest.mark.parametrize("script", ["import usdface.usd.bake, usdface.usd.edits", "import usdface.speech.audio"])
def test_baking_editing_and_reading_audio_load_no_aligner(script):
    assert _imported_during(script).isdisjoint(ALIGNER)


def test_the_speech_functions_keep_their_names_when_their_modules_load():
    script = (
        "import usdface.speech.align, usdface.speech.engines, usdface.speech.recognize\n"
        "from usdface import speech\n"
        "from usdface.speech import align, engines, recognize\n"
        "print(' '.join(f.__module__ + '.' + f.__name__ for f in (align, engines, recognize, speech.align)))\n"
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert result.stdout.split() == ["usdface.speech.align.align", "usdface.speech.engines.engines",
                                     "usdface.speech.recognize.recognize", "usdface.speech.align.align"]


# What a `usdface sync` process has no use for: the other commands' modules, the face code beyond the cached asset
# and the Python modules of the USD schemas a shot uses (usdface.usd.names spells their names).
NOT_FOR_SYNC = (
    *(f"usdface.cli.{name}" for name in ("batch", "env", "face", "interchange", "languages", "lexicon", "phonemes", "render", "studio")),
    *(f"usdface.face.{name}" for name in ("adapt", "authoring", "builtin", "evaluator", "ict", "landmarks", "model")),
    "pxr.UsdGeom", "pxr.UsdMedia", "pxr.UsdSkel",
)


def test_a_sync_process_loads_neither_the_other_commands_nor_the_face_code(user_cache, tmp_path):
    from usdface.face.builtin_asset import builtin_face_asset
    from usdface.speech import synthesize

    builtin_face_asset(0)  # the cached face, as every sync after the first finds it
    line = tmp_path / "line.wav"
    synthesize("Hello there.", out_wav=line)
    script = (
        "import sys\n"
        "from usdface.cli import run\n"
        f"status = run(['sync', {str(line)!r}, '--transcript', 'Hello there.', '--out', {str(tmp_path / 'shot')!r}])\n"
        f"print(status, *sorted(m for m in sys.modules if m in {NOT_FOR_SYNC!r}))\n"
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert result.stdout.splitlines()[-1] == "0", result.stdout + result.stderr
    assert (tmp_path / "shot" / "anim.usdc").is_file()


@pytest.mark.parametrize(("argv", "commands"), [
    ([], None), (["--help"], None), (["syn"], None), (["-v", "sync", "take.wav"], ("sync",)), (["edit", "retime", "--help"], ("edit",)),
])
def test_a_run_builds_only_the_command_its_arguments_name(argv, commands):
    from usdface.cli import COMMANDS, command_line, named_commands

    assert named_commands(argv) == (commands or tuple(COMMANDS))
    app = command_line()
    assert sorted([group.name for group in app.registered_groups] + [command.name for command in app.registered_commands]) == sorted(COMMANDS)
