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
