"""The exceptions usdface raises.

Every error the library raises on purpose derives from :class:`UsdFaceError`,
so callers (and the CLI) can catch one type and show its message. Each
subclass names the kind of input that was wrong.
"""

from __future__ import annotations


class UsdFaceError(Exception):
    """Base class of every error usdface raises on purpose."""


class ConfigurationError(UsdFaceError):
    """The environment is missing something usdface needs (a library, a package)."""


class SchemaError(UsdFaceError):
    """The usdface USD schema plugin could not be registered or found."""


class InputFileError(UsdFaceError):
    """An input file is missing, unreadable or corrupt."""


class AudioError(InputFileError):
    """An audio file cannot be read or holds no usable sound."""


class TextError(UsdFaceError):
    """Text given for synthesis is empty or cannot be pronounced."""


class SpeechEngineError(UsdFaceError):
    """A speech engine (synthesiser, aligner, recogniser) failed."""


class FaceModelError(UsdFaceError):
    """Face model data is invalid (shapes, indices, NaN, degenerate topology)."""


class TopologyMismatchError(FaceModelError):
    """Two face models that must share topology do not."""


class StageError(UsdFaceError):
    """A USD stage or layer is malformed or lacks what usdface expects."""


class EditError(UsdFaceError):
    """An edit to a viseme track is invalid (unknown marker, overlap, bad time)."""


class VisemeSetError(UsdFaceError):
    """A viseme set or viseme name is unknown, or a mapping is incomplete."""


class OutputError(UsdFaceError):
    """An output location cannot be written (read-only, foreign files, no space)."""


class RenderError(UsdFaceError):
    """Rendering a frame failed."""


class RenderSettingsError(UsdFaceError):
    """Render options are invalid (frame range, resolution, camera, look, light rig)."""


class PhonemeError(UsdFaceError):
    """A phoneme name or an engine's phone symbol is unknown."""
