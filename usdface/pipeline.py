"""The end-to-end jobs: ``speak`` (text) and ``sync`` (recorded dialogue) to a USD shot.

Both produce a shot folder (see :mod:`usdface.usd.shot`): they write the
generated layers (``track.usda``, ``anim.usdc``, ``shot.usda`` when it
changes, the built-in ``face.usdc``, copied from the user cache where it is
authored once) and never the person's ``edits.usda``,
so running them again on the same folder keeps every edit whose marker
still exists (and reports the others as orphans).

Every line has a language (:attr:`ShotOptions.language`, an espeak-ng
language code resolved by :func:`usdface.languages.language`): ``speak``
speaks in that language's espeak-ng voice unless a voice is given,
``sync`` phonemises the transcript (or recognises phone classes) in it, and
the shot records it on its track prim. English is the default.
"""

from __future__ import annotations

import functools
import logging
import os
import tomllib
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import AudioError, InputFileError, OptionError
from .progress import stage
from .textfile import existing_file

if TYPE_CHECKING:
    from .speech.audio import Audio
    from .speech.lexicon import Lexicon
    from .track import PhonemeTrack
    from .usd.shot import ShotPaths

log = logging.getLogger(__name__)

BUILTIN = "builtin"
#: The engine that speaks every espeak-ng language; the others speak English only.
ESPEAK = "espeak-ng"


@dataclass(frozen=True)
class ShotOptions:
    """How a line becomes a shot (the options shared by ``speak``, ``sync`` and ``import``).

    ``language`` is an espeak-ng language code or voice identifier (``fr``,
    ``pt-br``, ``roa/it``; any case), kept as the language's own code. None
    is English, except for ``speak`` with a voice, which speaks the voice's
    language (``--voice fr`` alone speaks French). ``lexicon`` is a
    pronunciation lexicon file (:mod:`usdface.speech.lexicon`) read in the
    line's language; its entries win over the dictionary and the G2P, and
    the shot records those the line used.
    """

    face: str | os.PathLike[str] = BUILTIN
    fps: int = 24
    visemes: str | None = None
    reduction: int = 3
    interpolation: str = "linear"
    modifier: float = 1.0
    seed: int = 0
    expressions: bool = True
    level_articulation: bool = True
    language: str | None = None
    lexicon: str | os.PathLike[str] | None = None

    def __post_init__(self) -> None:
        from .interpolation import interpolators
        from .usd.shot import SUPPORTED_FPS
        from .visemes import viseme_sets

        if self.fps not in SUPPORTED_FPS:
            raise OptionError(f"fps must be one of {', '.join(map(str, SUPPORTED_FPS))}; got {self.fps}")
        if self.reduction not in (1, 2, 3, 4):
            raise OptionError(f"reduction level must be 1-4; got {self.reduction}")
        if not (isinstance(self.modifier, (int, float)) and 0.0 <= self.modifier <= 1.0):
            raise OptionError(f"the modifier M must be within 0..1; got {self.modifier}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise OptionError(f"the seed must be an integer >= 0; got {self.seed}")
        if self.interpolation not in interpolators():
            raise OptionError(f"interpolator must be one of {', '.join(interpolators())}; got {self.interpolation!r}")
        if self.visemes is not None and self.visemes not in viseme_sets():
            raise OptionError(f"viseme set must be one of {', '.join(viseme_sets())}; got {self.visemes!r}")
        parse_face(self.face)
        if self.language is not None:
            from .languages import language

            object.__setattr__(self, "language", language(self.language).code)


def speech_language(language: str | None, engine: str = ESPEAK, voice: str | None = None) -> tuple[str, str | None]:
    """The language a line is spoken in and the voice ``engine`` speaks it with: ``(code, voice)``.

    ``language`` None is the language of an espeak-ng ``voice`` that names
    one (``fr``, ``de+f3``), else English. Without a voice, espeak-ng speaks
    with the language's own voice; a voice given speaks as given (the voice
    says who speaks, the language what is said), and a bare ``+variant``
    (``+f3``) is that variant of the language's voice. Engines other than
    espeak-ng speak English only: another language with them is an
    :class:`~usdface.errors.OptionError`.
    """
    from .track import DEFAULT_LANGUAGE

    named = engine == ESPEAK and voice and not voice.startswith("+")
    if language is None and not named:
        return DEFAULT_LANGUAGE, voice  # English as it always was (the language table is not even read)
    from .languages import language as resolve

    if language is None:
        try:
            chosen = resolve(str(voice).partition("+")[0])
        except OptionError:
            log.debug("voice %r names no language; the line is taken as %s", voice, DEFAULT_LANGUAGE)
            return DEFAULT_LANGUAGE, voice
    else:
        chosen = resolve(language)
    if engine != ESPEAK:
        if not chosen.english:
            raise OptionError(f"{engine} speaks English only; {chosen.name} ({chosen.code}) is spoken with --engine {ESPEAK}")
        return chosen.code, voice
    if voice is None:
        return chosen.code, None if chosen.code == DEFAULT_LANGUAGE else chosen.voice
    if voice.startswith("+"):
        return chosen.code, chosen.voice + voice
    return chosen.code, voice


def with_language(track: PhonemeTrack, code: str) -> PhonemeTrack:
    """``track`` labelled as spoken in ``code``, unless the speech front end already gave it a language of its own."""
    from .track import DEFAULT_LANGUAGE

    if track.language == code or track.language != DEFAULT_LANGUAGE:
        return track
    return replace(track, language=code)


def parse_face(face: str | os.PathLike[str]) -> int | Path:
    """The built-in variant (``builtin``, ``builtin:N``) or the asset path a ``--face`` value names.

    >>> parse_face("builtin:2")
    2
    >>> parse_face("builtin:abc")
    Traceback (most recent call last):
    ...
    usdface.errors.OptionError: face 'builtin:abc': the built-in variant must be one of 0, 1, 2
    """
    name = str(face)
    if name == BUILTIN or name.startswith(f"{BUILTIN}:"):
        count = builtin_variant_count()
        variant = name.partition(":")[2] if ":" in name else "0"
        if not (variant.isascii() and variant.isdigit()) or int(variant) >= count:
            raise OptionError(f"face {name!r}: the built-in variant must be one of {', '.join(map(str, range(count)))}")
        return int(variant)
    path = Path(face)
    if existing_file(name) is None:
        raise InputFileError(f"face asset {name[:200]} does not exist (use 'builtin', 'builtin:N' or a .usd/.usda/.usdc file)")
    return path


@functools.cache
def builtin_variant_count() -> int:
    """How many built-in face variants there are (:func:`usdface.face.builtin_variants`).

    Read from the variant table itself, so checking a ``--face`` value while
    the command line is parsed does not import the face package.
    """
    table = resources.files("usdface") / "face" / "data" / "builtin_variants.toml"
    return len(tomllib.loads(table.read_text(encoding="utf-8"))["variants"])


def face_asset(paths: ShotPaths, face: str | os.PathLike[str]) -> Path:
    """The face asset the shot references: the built-in one is put into the shot (copied from the cache)."""
    parsed = parse_face(face)
    if isinstance(parsed, int):
        from .face.builtin_asset import place_builtin_face

        return place_builtin_face(parsed, paths.builtin_face)
    return parsed


def build_shot(track: PhonemeTrack, paths: ShotPaths, options: ShotOptions, audio: Path, loaded: Audio | None = None,
               lexicon: Lexicon | None = None) -> Path:
    """Author the shot in ``paths`` (see :func:`~usdface.usd.shot.prepare_folder`) from a phoneme track and its audio.

    ``loaded``: ``audio`` as already read, so the bake does not decode it
    again. The track prim stores the line's phones and the entries of
    ``lexicon`` its words used.
    """
    from .expressions import generate_blinks, generate_brow_raises
    from .usd.bake import bake
    from .usd.shot import inspect_face_asset, write_shot_layers
    from .usd.track_prims import TrackInfo, write_track_layer
    from .visemes import markers_from_phonemes, resolve_reduction

    face = inspect_face_asset(face_asset(paths, options.face))
    viseme_set = resolve_reduction(options.visemes or "fd16", options.reduction).viseme_set
    markers = markers_from_phonemes(track, viseme_set=viseme_set, reduction=options.reduction)
    expressions = []
    if options.expressions:
        expressions = [*generate_blinks(track.duration, options.seed), *generate_brow_raises(track.duration, options.seed)]
    audio_relative = os.path.relpath(audio.resolve(), paths.folder.resolve())
    info = TrackInfo(
        viseme_set=viseme_set,
        reduction=options.reduction,
        source=track.source,
        engine=track.engine,
        transcript=track.transcript,
        language=track.language,
        audio=audio_relative,
        duration=track.duration,
        interpolation=options.interpolation,
        modifier=options.modifier,
        level_articulation=options.level_articulation,
        lexicon=used_entries(lexicon, track),
    )
    with stage(f"writing {len(markers):,} markers and baking {track.duration:,.1f} s of weights"):
        write_track_layer(paths.track, info, markers, expressions, phones=track.segments)
        write_shot_layers(paths, face, edited_audio(paths, track.duration, spoken=track.source == "tts") or audio, track.duration, options.fps)
        for warning in track.warnings:
            log.warning("%s", warning)
        bake(paths.shot, written=markers, audio=loaded)
    return paths.shot


def edited_audio(paths: ShotPaths, duration: float, spoken: bool = True) -> Path | None:
    """The audio a person's word edits play in place of the generated audio (the track audio ``edits.usda`` names), if any.

    A line spoken again keeps playing it, as it keeps every other edit; one
    of another length, or a recording synced into the folder (``spoken``
    False) that it now hides, is warned about.
    """
    if not paths.edits.is_file():
        return None
    from pxr import Sdf, Tf

    from .usd.shot import TRACK_PRIM

    try:
        layer = Sdf.Layer.OpenAsAnonymous(str(paths.edits))
    except Tf.ErrorException:
        return None  # opening the shot reports it
    spec = layer.GetAttributeAtPath(TRACK_PRIM.AppendProperty("audio")) if layer else None
    value = spec.default if spec is not None else None
    if not isinstance(value, Sdf.AssetPath) or not value.path or not (paths.folder / value.path).is_file():
        return None
    path = paths.folder / value.path
    import soundfile

    try:
        length = soundfile.info(str(path)).duration
    except (soundfile.LibsndfileError, RuntimeError) as exc:
        raise AudioError(f"edits.usda plays {path.name}, which cannot be read ({exc}); remove the word edits that made it "
                         "or put the file back") from exc
    if abs(length - duration) > 1e-3:
        log.warning("edits.usda plays %s (%.3f s), made by word edits of an earlier take of this line (%.3f s); "
                    "retype the words again or remove the edits to hear the new take", path.name, length, duration)
    elif not spoken:
        log.warning("edits.usda plays %s, made by word edits of a spoken take of this line, instead of the recording; "
                    "remove those word edits to hear the recording", path.name)
    return path


def read_options_lexicon(options: ShotOptions, language: str) -> Lexicon | None:
    """The lexicon ``options`` name, read in ``language`` (None when they name none)."""
    if options.lexicon is None:
        return None
    from .speech.lexicon import read_lexicon

    return read_lexicon(options.lexicon, language=language)


def used_entries(lexicon: Lexicon | None, track: PhonemeTrack) -> str:
    """The CMU-dictionary text of the entries of ``lexicon`` that the words of ``track`` used ("" when none)."""
    if lexicon is None:
        return ""
    return lexicon.text(words=track.words())


def speak(
    text: str,
    out_dir: str | os.PathLike[str],
    engine: str = ESPEAK,
    voice: str | None = None,
    options: ShotOptions | None = None,
) -> Path:
    """Synthesise ``text`` and author its shot in ``out_dir``; returns ``shot.usda``.

    The line is in ``options.language`` (see :func:`speech_language` for the voice that speaks it).
    """
    from .speech import synthesize
    from .usd.shot import prepare_folder

    options = options or ShotOptions()
    code, voice = speech_language(options.language, engine, voice)
    lexicon = read_options_lexicon(options, code)
    paths = prepare_folder(out_dir)
    with stage(f"speaking {len(text):,} characters with {engine}"):
        track = synthesize(text, out_wav=paths.dialogue, engine=engine, voice=voice, lexicon=lexicon)
    return build_shot(with_language(track, code), paths, options, paths.dialogue, lexicon=lexicon)


def sync(
    audio: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    transcript: str | None = None,
    options: ShotOptions | None = None,
) -> Path:
    """Time recorded dialogue (aligned to ``transcript`` if given) in ``options.language`` and author its shot."""
    from .speech import phonemes_for_audio
    from .speech.audio import load_audio
    from .track import DEFAULT_LANGUAGE
    from .usd.shot import prepare_folder

    options = options or ShotOptions()
    code = options.language or DEFAULT_LANGUAGE
    audio = Path(audio)
    lexicon = read_options_lexicon(options, code)
    paths = prepare_folder(out_dir)
    with stage(f"timing {audio.name}" + (" against its transcript" if transcript else " by phone recognition")):
        loaded = load_audio(audio)
        track = phonemes_for_audio(loaded, transcript=transcript, language=code, lexicon=lexicon)
    return build_shot(with_language(track, code), paths, options, audio, loaded, lexicon=lexicon)
