"""The one reader of baked weights, on a shot spoken on the built-in face and on broken bakes of it."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf

from usdface.errors import StageError
from usdface.face.evaluator import FaceEvaluator
from usdface.interchange.gltf import glb_bytes
from usdface.pipeline import ShotOptions, speak
from usdface.studio.session import ShotSession
from usdface.usd.bake import bake, face_channels, write_anim_layer
from usdface.usd.baked_weights import read_baked_weights
from usdface.usd.layers import open_stage, save_layer
from usdface.usd.shot import ANIM_PRIM, FACE_PRIM, ShotPaths, frame_count, open_shot
from usdface.usd.track_prims import read_track

LINE = "Bob moved five boxes."
FPS = 24


@pytest.fixture(scope="module")
def spoken(tmp_path_factory) -> Path:
    """The shot, spoken once per module."""
    return speak(LINE, tmp_path_factory.mktemp("spoken"), options=ShotOptions(fps=FPS, seed=3)).parent


@pytest.fixture
def shot(spoken, tmp_path) -> ShotPaths:
    """A copy of the spoken shot, for a test to break."""
    return ShotPaths(Path(shutil.copytree(spoken, tmp_path / "copy")))


def _rebake(paths: ShotPaths, channels: tuple[str, ...], weights: np.ndarray) -> None:
    write_anim_layer(paths.anim, channels, weights, FPS)


def test_a_baked_shot_reads_back_as_baked(shot):
    result = bake(shot.shot)
    stage = open_shot(shot.shot)
    baked = read_baked_weights(stage)
    frames = frame_count(read_track(stage).info.duration, FPS)
    assert baked.channels == face_channels(stage) == result.channels
    assert baked.weights.dtype == np.float32 and baked.weights.shape == (frames, len(baked.channels))
    np.testing.assert_array_equal(baked.weights, result.weights)
    np.testing.assert_array_equal(baked.time_codes, np.arange(frames))
    assert baked.time_codes_per_second == FPS
    np.testing.assert_allclose(baked.seconds, np.arange(frames) / FPS)
    from_prim = read_baked_weights(stage.GetPrimAtPath(ANIM_PRIM))
    np.testing.assert_array_equal(from_prim.weights, baked.weights)


def test_weights_at_given_times_are_interpolated_between_frames(shot):
    stage = open_shot(shot.shot)
    baked = read_baked_weights(stage)
    at = read_baked_weights(stage, [2, 2.5, 1e6])
    np.testing.assert_array_equal(at.time_codes, [2, 2.5, 1e6])
    np.testing.assert_array_equal(at.weights[0], baked.weights[2])
    np.testing.assert_allclose(at.weights[1], (baked.weights[2] + baked.weights[3]) / 2, atol=1e-7)
    np.testing.assert_array_equal(at.weights[2], baked.weights[-1])


def test_a_stage_without_animation_is_refused(shot):
    with pytest.raises(StageError, match=f"no baked weights \\(no SkelAnimation at {ANIM_PRIM}\\)") as refused:
        read_baked_weights(open_stage(shot.builtin_face))
    assert refused.value.exit_code == 65
    stage = open_shot(shot.shot)
    with pytest.raises(StageError, match=f"no SkelAnimation at {FACE_PRIM}"):
        read_baked_weights(stage.GetPrimAtPath(FACE_PRIM))


@pytest.mark.parametrize("unbaked", ["empty anim.usdc", "no frames"])
def test_an_animation_without_samples_is_refused_unless_read_at_given_times(shot, unbaked):
    channels = face_channels(open_shot(shot.shot))
    if unbaked == "empty anim.usdc":
        save_layer(Sdf.Layer.CreateAnonymous(".usdc"), shot.anim)
    else:
        _rebake(shot, channels, np.zeros((0, len(channels)), dtype=np.float32))
    stage = open_shot(shot.shot)
    with pytest.raises(StageError, match="no baked weights .*has no time samples"):
        read_baked_weights(stage)
    np.testing.assert_array_equal(read_baked_weights(stage, [0.0, 1.0]).weights, np.zeros((2, len(channels))))


def test_a_weight_count_other_than_the_blend_shapes_is_refused(shot):
    channels = face_channels(open_shot(shot.shot))
    _rebake(shot, channels[:-1], np.zeros((3, len(channels)), dtype=np.float32))
    with pytest.raises(StageError, match=f"{len(channels)} weights at time 0 but {len(channels) - 1} blendShapes"):
        read_baked_weights(open_shot(shot.shot))


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_weights_that_are_not_finite_are_refused(shot, bad):
    channels = face_channels(open_shot(shot.shot))
    weights = np.zeros((5, len(channels)), dtype=np.float32)
    weights[3, 1] = bad
    _rebake(shot, channels, weights)
    with pytest.raises(StageError, match="not finite .* at time 3"):
        read_baked_weights(open_shot(shot.shot))


def test_every_reader_of_a_shot_refuses_its_nan_weights(shot):
    channels = face_channels(open_shot(shot.shot))
    weights = np.zeros((5, len(channels)), dtype=np.float32)
    weights[2, 0] = np.nan
    _rebake(shot, channels, weights)
    with pytest.raises(StageError, match="not finite"):
        glb_bytes(shot.folder)
    with pytest.raises(StageError, match="not finite"):
        FaceEvaluator.from_stage(open_shot(shot.shot), FACE_PRIM).animation_weights([2.0])
    with pytest.raises(StageError, match="not finite"):
        ShotSession(shot.shot).state()
