"""Viseme weights onto a face's channels: direct, via fd16, via recipes."""

from __future__ import annotations

import numpy as np
import pytest

from usdface.errors import VisemeSetError
from usdface.visemes import drive_matrix, drive_weights, viseme_set

FD16_SHAPES = ["blink", "browRaise", "smileClosed"] + [v for v in viseme_set("fd16").visemes if v != "sil"]


def test_a_face_with_the_sets_own_shapes_is_driven_directly():
    madsen = viseme_set("madsen4")
    channels = ["jawOpen", "other", "closed", "FV", "oval"]
    matrix = drive_matrix("madsen4", channels)
    assert matrix.shape == (len(madsen.visemes), len(channels))
    for row, viseme in enumerate(madsen.visemes):
        expected = np.zeros(len(channels))
        if viseme != "sil":
            expected[channels.index(viseme)] = 1.0
        np.testing.assert_array_equal(matrix[row], expected)


@pytest.mark.parametrize("name", ["sapi22", "rhubarb", "fd10", "fd16"])
def test_a_face_with_fd16_shapes_gets_each_visemes_representative(name):
    chosen = viseme_set(name)
    matrix = drive_matrix(name, FD16_SHAPES)
    for row, viseme in enumerate(chosen.visemes):
        if viseme == chosen.rest:
            assert not matrix[row].any()
        else:
            assert FD16_SHAPES[int(np.argmax(matrix[row]))] == chosen.representative_fd16[viseme]
            assert matrix[row].sum() == 1.0
    assert not matrix[:, :3].any()  # expression shapes are never driven by speech


def test_recipes_drive_other_faces_and_missing_parts_are_reported():
    arkit = ["jawOpen", "mouthClose", "mouthFunnel", "mouthPucker", "mouthRollLower"]
    recipes = {v: {"jawOpen": 0.2} for v in viseme_set("fd16").visemes if v != "sil"}
    recipes["MBP"] = {"mouthClose": 1.0, "jawOpen": 0.05}
    recipes["OW"] = {"mouthFunnel": 0.6, "mouthPucker": 0.5, "noSuchShape": 1.0}
    recipes["FV"] = {"mouthRollLower": 0.8}
    matrix = drive_matrix("madsen4", arkit, recipes)
    madsen = viseme_set("madsen4").visemes
    np.testing.assert_allclose(matrix[madsen.index("closed")], [0.05, 1.0, 0, 0, 0])
    np.testing.assert_allclose(matrix[madsen.index("oval")], [0, 0, 0.6, 0.5, 0])
    np.testing.assert_allclose(matrix[madsen.index("FV")], [0, 0, 0, 0, 0.8])
    assert not matrix[madsen.index("sil")].any()
    del recipes["EH"]
    with pytest.raises(VisemeSetError, match="no entry for fd16 viseme 'EH'"):
        drive_matrix("madsen4", arkit, recipes)
    with pytest.raises(VisemeSetError, match="no recipes were given"):
        drive_matrix("madsen4", arkit)


def test_names_are_compared_after_normalising():
    channels = ["Viseme_" + v.lower() for v in viseme_set("fd16").visemes if v != "sil"]
    matrix = drive_matrix("fd16", channels, normalise=lambda n: n.lower().removeprefix("viseme_"))
    assert np.array_equal(matrix[:-1], np.eye(len(channels)))


def test_drive_weights_multiplies_and_clamps():
    sapi = viseme_set("sapi22").visemes
    matrix = drive_matrix("sapi22", FD16_SHAPES)
    weights = np.zeros((3, len(sapi)), dtype=np.float32)
    weights[0, sapi.index("sapi21")] = 0.7
    weights[1, sapi.index("sapi02")] = weights[1, sapi.index("sapi03")] = 0.9  # both drive AA
    driven = drive_weights(weights, matrix)
    assert driven.shape == (3, len(FD16_SHAPES))
    assert driven[0, FD16_SHAPES.index("MBP")] == pytest.approx(0.7)
    assert driven[1, FD16_SHAPES.index("AA")] == 1.0 and not driven[2].any()
    with pytest.raises(VisemeSetError, match="do not fit"):
        drive_weights(np.zeros((3, 4)), matrix)
