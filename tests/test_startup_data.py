"""What a process reads for an English line stays small: the IPA table loads only for IPA phones."""

from __future__ import annotations

import subprocess
import sys

from usdface import ipa, phonemes
from usdface.track import SILENCE


def test_no_canonical_phoneme_is_an_ipa_phone():
    # so the reduction pass may answer for ARPAbet names without the IPA table
    for name in (*phonemes.inventory(), SILENCE):
        assert phonemes.is_canonical(name)
        assert not ipa.is_ipa_phone(name)
    assert not phonemes.is_canonical("m") and ipa.is_ipa_phone("m")


def test_markers_of_an_english_track_read_no_ipa_table():
    script = (
        "from usdface import ipa\n"
        "from usdface.track import PhonemeSegment, PhonemeTrack\n"
        "from usdface.visemes import markers_from_phonemes\n"
        "names = ['SIL', 'HH', 'AH', 'L', 'OW', 'M', 'AY', 'B', 'P', 'F', 'T', 'S', 'N', 'SIL']\n"
        "segments = tuple(PhonemeSegment(name, 0.05 * k, 0.05 * (k + 1)) for k, name in enumerate(names))\n"
        "track = PhonemeTrack(segments, duration=0.05 * len(names), source='tts')\n"
        "for level in (1, 2, 3, 4):\n"
        "    markers_from_phonemes(track, viseme_set='fd10', reduction=level)\n"
        "print(ipa._table.cache_info().currsize)\n"
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert result.stdout.split() == ["0"]
