"""Every writer of a shot folder clears the temporaries a killed writer left there, re-baking included."""

from __future__ import annotations

from usdface.pipeline import speak
from usdface.usd.bake import bake


def test_bake_removes_the_temporaries_of_a_killed_writer(tmp_path):
    shot = speak("Hello there.", tmp_path / "shot")
    left = [shot.parent / ".anim.999999999.abc.tmp.usdc", shot.parent / ".anim.999999999.abc.tmp.XYZ123"]
    for path in left:
        path.write_bytes(b"half written")
    bake(shot)
    assert not any(path.exists() for path in left)
    assert not [p.name for p in shot.parent.iterdir() if ".tmp" in p.name]
