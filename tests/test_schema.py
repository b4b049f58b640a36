"""The usdface schema plugin: registration, fallbacks, validation, plugin path."""

from __future__ import annotations

import subprocess
import sys

import pytest
from pxr import Sdf, Usd, UsdGeom

from usdface import schema
from usdface.testing import assert_stage_valid


def test_registry_knows_the_prim_types():
    registry = Usd.SchemaRegistry()
    for type_name in schema.PRIM_TYPES:
        definition = registry.FindConcretePrimDefinition(type_name)
        assert definition is not None, type_name
        assert Usd.SchemaRegistry.IsConcrete(Usd.SchemaRegistry.GetTypeFromName(type_name))


def test_fallbacks_resolve_on_a_stage_opened_from_disk(tmp_path):
    path = tmp_path / "track.usda"
    layer = Sdf.Layer.CreateNew(str(path))
    layer.ImportFromString(
        """#usda 1.0
        def UsdFaceVisemeTrack "Track" {
            def UsdFaceVisemeMarker "m0" {
                token viseme = "AA"
            }
        }
        """
    )
    layer.Save()
    stage = Usd.Stage.Open(str(path))
    track = stage.GetPrimAtPath("/Track")
    marker = stage.GetPrimAtPath("/Track/m0")
    assert track.GetTypeName() == schema.VISEME_TRACK
    assert track.GetAttribute("visemeSet").Get() == "fd16"
    assert track.GetAttribute("reductionLevel").Get() == "first"
    assert marker.GetAttribute("viseme").Get() == "AA"
    assert marker.GetAttribute("intensity").Get() == pytest.approx(1.0)
    assert marker.GetAttribute("reduction").Get() == "kept"
    assert marker.GetAttribute("wordIndex").Get() == -1
    allowed = track.GetAttribute("reductionLevel").GetMetadata("allowedTokens")
    assert list(allowed) == ["first", "second", "third", "fourth"]
    assert marker.GetAttribute("confidence").Get() == pytest.approx(1.0)  # a shot made before markers had one
    assert track.GetAttribute("lexicon").Get() == ""
    assert list(track.GetAttribute("phones").Get()) == [] and list(track.GetAttribute("phoneStarts").Get()) == []


def test_a_word_edit_has_its_record_and_the_track_s_phone_arrays():
    definition = Usd.SchemaRegistry().FindConcretePrimDefinition(schema.WORD_EDIT)
    track = Usd.SchemaRegistry().FindConcretePrimDefinition(schema.VISEME_TRACK)
    phones = {name for name in track.GetPropertyNames() if name.startswith("phone")}
    assert phones == {"phones", "phoneStarts", "phoneEnds", "phoneWords", "phoneWordIndices", "phoneStresses", "phoneConfidences"}
    assert set(definition.GetPropertyNames()) == phones | {"wordIndex", "oldText", "newText", "pronunciation", "start", "end"}
    for name in phones:
        assert definition.GetSchemaAttributeSpec(name).typeName == track.GetSchemaAttributeSpec(name).typeName
    assert definition.GetAttributeFallbackValue("wordIndex") == -1


def test_stage_using_the_types_validates_with_zero_errors(tmp_path):
    path = tmp_path / "valid.usda"
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    root = stage.DefinePrim("/Shot", "Xform")
    stage.SetDefaultPrim(root)
    track = stage.DefinePrim("/Shot/VisemeTrack", schema.VISEME_TRACK)
    track.GetAttribute("visemeSet").Set("madsen4")
    marker = stage.DefinePrim("/Shot/VisemeTrack/w0_p0", schema.VISEME_MARKER)
    marker.GetAttribute("viseme").Set("closed")
    marker.GetAttribute("start").Set(0.25)
    stage.DefinePrim("/Shot/VisemeTrack/blink0", schema.EXPRESSION_KEY)
    stage.GetRootLayer().Save()
    reopened = assert_stage_valid(path)
    assert reopened.GetPrimAtPath("/Shot/VisemeTrack/w0_p0").GetAttribute("start").Get() == 0.25


def test_plugin_path_alone_makes_a_fresh_python_see_the_types():
    code = (
        "import sys\n"
        "from pxr import Usd\n"
        "assert 'usdface' not in sys.modules\n"
        "d = Usd.SchemaRegistry().FindConcretePrimDefinition('UsdFaceVisemeMarker')\n"
        "print(d.GetAttributeFallbackValue('intensity'))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=schema.plugin_path_environment(), timeout=120
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "1.0"


def test_without_plugin_path_a_fresh_python_does_not_see_them():
    env = schema.plugin_path_environment()
    env.pop(schema.PLUGIN_PATH_VARIABLE)
    code = "from pxr import Usd; print(Usd.SchemaRegistry().FindConcretePrimDefinition('UsdFaceVisemeMarker'))"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert result.stdout.strip() == "None"


def test_importing_usdface_after_the_registry_was_built_is_a_clear_error():
    env = schema.plugin_path_environment()
    env.pop(schema.PLUGIN_PATH_VARIABLE)
    code = "from pxr import Usd; Usd.SchemaRegistry().FindConcretePrimDefinition('Mesh'); import usdface"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert result.returncode != 0
    assert "SchemaError" in result.stderr and "import usdface before" in result.stderr


def test_env_command_prints_the_plugin_path_line(run_cli):
    out = run_cli("env").stdout
    assert out.startswith(f"export {schema.PLUGIN_PATH_VARIABLE}=")
    assert str(schema.plugin_dir()) in out
