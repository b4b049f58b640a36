"""Finding libLLVM for Dr.Jit and choosing a Mitsuba variant."""

from __future__ import annotations

import subprocess
import sys

import pytest

from usdface import mitsuba_setup
from usdface.errors import ConfigurationError


def test_version_parsing_rejects_old_llvm(tmp_path):
    for name in ("libLLVM-14.so", "libLLVM-15.so.1", "libLLVM-19.so", "libLLVM.so.20.1"):
        (tmp_path / name).write_bytes(b"")
    found = mitsuba_setup.find_libllvm((str(tmp_path / "libLLVM*"),))
    assert found is not None and found.major == 20
    (tmp_path / "libLLVM.so.20.1").unlink()
    (tmp_path / "libLLVM-19.so").unlink()
    assert mitsuba_setup.find_libllvm((str(tmp_path / "libLLVM*"),)) is None


def _fresh_python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)


@pytest.mark.skipif(mitsuba_setup.find_libllvm() is None, reason="no libLLVM >= 16 installed (Debian: libllvm19)")
def test_llvm_variant_is_chosen_and_renders():
    code = (
        "import os\n"
        "from usdface import mitsuba_setup\n"
        "mi = mitsuba_setup.load()\n"
        "assert os.environ['DRJIT_LIBLLVM_PATH']\n"
        "scene = mi.load_dict({'type': 'scene', 'integrator': {'type': 'path'},\n"
        "  'sensor': {'type': 'perspective', 'film': {'type': 'hdrfilm', 'width': 16, 'height': 16}},\n"
        "  'emitter': {'type': 'constant'}, 'ball': {'type': 'sphere', 'center': [0, 0, 3], 'radius': 0.5}})\n"
        "import numpy as np\n"
        "image = np.array(mi.render(scene, spp=4))\n"
        "print(mi.variant(), image.shape, float(image.mean()) > 0)\n"
    )
    result = _fresh_python(code)
    assert result.returncode == 0, result.stderr
    variant, *rest = result.stdout.split()
    assert variant in ("cuda_ad_rgb", "llvm_ad_rgb")
    assert result.stdout.strip().endswith("True")


def test_forcing_an_unknown_variant_is_a_clear_error():
    with pytest.raises(ConfigurationError, match="no variant"):
        mitsuba_setup.load("not_a_variant")


def test_scalar_can_be_forced():
    result = _fresh_python("from usdface import mitsuba_setup; print(mitsuba_setup.load('scalar_rgb').variant())")
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "scalar_rgb"
