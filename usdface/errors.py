"""The exceptions usdface raises.

Every error the library raises on purpose derives from :class:`UsdFaceError`,
so callers (and the CLI) can catch one type and show its message. Each
subclass names the kind of input that was wrong and carries the exit status
the command line ends with (``exit_code``, after BSD's ``sysexits.h``):

====  ===========================================================
code  meaning
====  ===========================================================
2     bad command-line usage (an option value out of range, ...)
64    an option value is invalid (found past parsing: render settings, ...)
65    bad input data: text, USD, an edit, a viseme, a face, over a limit
66    an input file (audio, transcript, asset) is missing, unreadable or corrupt
69    a library, engine, schema or service (a Dask scheduler) usdface needs is unavailable
70    an internal error (a bug: the message names a log file)
73    an output cannot be written
75    a temporary conflict: another edit got there first; try again
130   interrupted (Ctrl-C); no partial files are left
====  ===========================================================
"""

from __future__ import annotations


class UsdFaceError(Exception):
    """Base class of every error usdface raises on purpose."""

    exit_code: int = 65


class ConfigurationError(UsdFaceError):
    """The environment is missing something usdface needs (a library, a package)."""

    exit_code = 69


class ServiceUnavailableError(UsdFaceError):
    """A service usdface was pointed at (a Dask scheduler) does not answer."""

    exit_code = 69


class SchemaError(UsdFaceError):
    """The usdface USD schema plugin could not be registered or found."""

    exit_code = 69


class InputFileError(UsdFaceError):
    """An input file is missing, unreadable or corrupt."""

    exit_code = 66


class AudioError(InputFileError):
    """An audio file cannot be read or holds no usable sound."""


class TextError(UsdFaceError):
    """Text given for synthesis is empty or cannot be pronounced."""


class SpeechEngineError(UsdFaceError):
    """A speech engine (synthesiser, aligner, recogniser) failed."""

    exit_code = 69


class FaceModelError(UsdFaceError):
    """Face model data is invalid (shapes, indices, NaN, degenerate topology)."""


class TopologyMismatchError(FaceModelError):
    """Two face models that must share topology do not."""


class StageError(UsdFaceError):
    """A USD stage or layer is malformed or lacks what usdface expects."""


class EditError(UsdFaceError):
    """An edit to a viseme track is invalid (unknown marker, overlap, bad time)."""


class OverlapError(EditError):
    """Two shown markers of an edited track overlap: an edit that trims the neighbours would make room."""


class EditConflictError(EditError):
    """``edits.usda`` changed since it was read, or another edit is being saved: nothing was written."""

    exit_code = 75


class InputLimitError(UsdFaceError):
    """An input is larger than usdface's documented limit for it (text, word, audio, markers)."""


class VisemeSetError(UsdFaceError):
    """A viseme set or viseme name is unknown, or a mapping is incomplete."""


class OutputError(UsdFaceError):
    """An output location cannot be written (read-only, foreign files, no space)."""

    exit_code = 73


class RenderError(UsdFaceError):
    """Rendering a frame failed."""

    exit_code = 70


class OptionError(UsdFaceError):
    """An option value is invalid (fps, reduction level, modifier, seed, face, ...)."""

    exit_code = 64


class RenderSettingsError(OptionError):
    """Render options are invalid (frame range, resolution, camera, look, light rig)."""

    exit_code = 64


class PhonemeError(UsdFaceError):
    """A phoneme name or an engine's phone symbol is unknown."""
