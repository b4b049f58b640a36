"""The ICT-FaceKit identity model PhotoFit fits, and the landmarks on it as linear functions of its coefficients.

ICT-FaceKit's ten identity heads are its first ten PCA modes about the
generic neutral (the differences identity_k − neutral are orthogonal):
head(c) = neutral + Σ c_k (identity_k − neutral), the neutral being the
model's mean head. A :class:`LandmarkModel` gives the 68 landmarks' 3D
positions the same way, L(c) = L_0 + Σ c_k J_k; it is measured on renders
of the model (:func:`usdface.render.photofit_embedding.landmark_model`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ConfigurationError, InputFileError
from .topology import faces_triangles

#: ICT-FaceKit vertex ranges: the full face area and the skin (face, head and neck) of the neutral OBJ.
FACE_VERTICES = 9409
SKIN_VERTICES = 11248


@dataclass(frozen=True)
class IdentityModel:
    """The ICT-FaceKit identity space: neutral (n, 3) + Σ c_k modes[k] (K, n, 3), in OBJ vertex order (cm)."""

    directory: Path
    neutral: np.ndarray
    modes: np.ndarray
    triangles: np.ndarray  # skin triangles (OBJ vertex indices)

    def head(self, coefficients: np.ndarray) -> np.ndarray:
        """The head's (n, 3) points at identity coefficients (as many as given, the rest 0)."""
        coefficients = np.asarray(coefficients, dtype=np.float64)
        return self.neutral + np.tensordot(coefficients, self.modes[: coefficients.size], axes=1)

    @property
    def size(self) -> int:
        """The number of identity modes."""
        return int(self.modes.shape[0])


@dataclass(frozen=True)
class LandmarkModel:
    """The 68 landmarks' 3D positions as the detector sees them: base (68, 3) + Σ c_k jacobian[k]; ``valid`` (68,)."""

    base: np.ndarray
    jacobian: np.ndarray
    valid: np.ndarray

    def points(self, coefficients: np.ndarray) -> np.ndarray:
        """The (68, 3) landmark positions at identity coefficients (as many as given, the rest 0)."""
        coefficients = np.asarray(coefficients, dtype=np.float64)
        return self.base + np.tensordot(coefficients, self.jacobian[: coefficients.size], axes=1)


def identity_model(ict_dir: str | os.PathLike[str]) -> IdentityModel:
    """The identity model of an ICT-FaceKit FaceXModel folder."""
    from .ict import load_ict_arrays

    arrays = load_ict_arrays(ict_dir)
    if arrays["identities"].shape[0] == 0:
        raise InputFileError(f"{ict_dir} has no identityKKK.obj heads: the identity model needs them")
    counts, indices = arrays["counts"], arrays["indices"]
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    skin_faces = np.flatnonzero(np.array([indices[s : s + c].max() < SKIN_VERTICES for s, c in zip(starts, counts)]))
    neutral = arrays["points"].astype(np.float64)
    return IdentityModel(Path(ict_dir), neutral, arrays["identities"] - neutral, faces_triangles(counts, indices, skin_faces))


def find_ict_dir(ict_dir: str | os.PathLike[str] | None) -> Path:
    """The FaceXModel folder: given, or ``$USDFACE_ICT_DIR``; a clear error when neither is there."""
    chosen = ict_dir if ict_dir is not None else os.environ.get("USDFACE_ICT_DIR")
    if not chosen:
        raise ConfigurationError("fitting the ICT-FaceKit model needs its FaceXModel folder: give --ict-dir (or set USDFACE_ICT_DIR)")
    path = Path(chosen)
    if not (path / "generic_neutral_mesh.obj").is_file():
        raise InputFileError(f"no ICT-FaceKit FaceXModel folder at {path} (generic_neutral_mesh.obj is missing)")
    return path
