"""``usdface phonemes``: the timed phonemes of text (synthesised) or of a recording."""

from __future__ import annotations

import enum
from pathlib import Path

import typer

from . import params


class OutputFormat(str, enum.Enum):
    json = "json"
    tsv = "tsv"


def phonemes(
    audio: Path | None = typer.Argument(None, help="A recording to align (with --transcript) or recognise.", show_default=False),
    text: str | None = typer.Option(None, "--text", "-t", help="Text to synthesise instead of reading a recording."),
    transcript: str | None = typer.Option(None, "--transcript", help="What the recording says: a text file or the text itself."),
    engine: str = typer.Option("espeak-ng", "--engine", "-e", callback=params.engine_value, help="TTS engine for --text: espeak-ng or flite."),
    voice: str | None = typer.Option(None, "--voice", help="TTS voice (see --list-voices); default: the language's own espeak-ng voice."),
    language: str | None = typer.Option(None, "--language", help="The language: an espeak-ng language code (fr, de, ru, hi, cmn, ...; see 'usdface languages'). Default: the language of --voice, else English. Phonemes are ARPAbet in English, IPA in the others."),
    rate: float | None = typer.Option(None, "--rate", help="Speaking rate in words per minute (80-450)."),
    pitch: float | None = typer.Option(None, "--pitch", help="Pitch 0-100 (50 normal)."),
    volume: float | None = typer.Option(None, "--volume", help="Volume 0-200 (100 normal)."),
    output: Path | None = typer.Option(None, "--output", "-o", callback=params.output_file, help="Where --text writes its WAV (default: a temporary file)."),
    output_format: OutputFormat = typer.Option(OutputFormat.json, "--format", "-f", help="json or tsv."),
    lexicon: Path | None = typer.Option(None, "--lexicon", help="A pronunciation lexicon: CMU dictionary lines (WORD  PH ON EMES; IPA phones for another --language). Its entries win over the dictionary and the G2P."),
    list_voices: bool = typer.Option(False, "--list-voices", help="List the voices of --engine and exit."),
) -> None:
    """Print a PhonemeTrack (phonemes with start/end seconds, words, stress, confidence; ARPAbet in English, IPA otherwise).

    Examples: usdface phonemes --text "Hello there" -o hello.wav;
    usdface phonemes take1.flac --transcript take1.txt --format tsv;
    usdface phonemes --text "Bonjour" --language fr
    """
    from .. import speech
    from ..pipeline import speech_language, with_language
    from ..speech.lexicon import read_lexicon

    if list_voices:
        for name in speech.get_engine(engine).voices():
            typer.echo(name)
        return
    if text is not None and audio is None:
        if transcript is not None:
            raise typer.BadParameter("--transcript goes with an AUDIO file, not with --text")
        code, voice = speech_language(language, engine, voice)
        words = None if lexicon is None else read_lexicon(lexicon, language=code)
        track = speech.synthesize(text, output, engine=engine, voice=voice, rate=rate, pitch=pitch, volume=volume, lexicon=words)
    elif audio is not None and text is None:
        if output is not None:
            raise typer.BadParameter("-o/--output goes with --text; a recording is read, not written")
        code = params.language_code(language)
        words = None if lexicon is None else read_lexicon(lexicon, language=code)
        track = speech.phonemes_for_audio(audio, params.transcript_text(transcript) if transcript is not None else None, language=code,
                                          lexicon=words)
    else:
        raise typer.BadParameter("give either --text or an AUDIO file (not both)")
    track = with_language(track, code)
    for warning in track.warnings:
        typer.echo(f"usdface: warning: {warning}", err=True)
    typer.echo(track.to_json() if output_format is OutputFormat.json else track.to_tsv().rstrip("\n"))
