"""``usdface lexicon``: the project's pronunciation lexicon, how invented and proper names are said.

Errors exit as :mod:`usdface.errors` says: an unknown phone or a bad word 65
(:class:`~usdface.errors.PhonemeError`), a lexicon file that is missing or
has a bad line 66 (:class:`~usdface.errors.InputFileError`), an unknown
``--language`` 64.
"""

from __future__ import annotations

from pathlib import Path

import typer

from . import params

#: The project lexicon: this file in the current folder unless ``--lexicon`` names another.
DEFAULT_LEXICON = Path("lexicon.dict")

lexicon_app = typer.Typer(
    help="The pronunciation lexicon (CMU dictionary lines) that speak, sync and batch take with --lexicon.",
    no_args_is_help=True,
)

_LANGUAGE_HELP = ("The lexicon's language: an espeak-ng code (fr, de, ...; see 'usdface languages'). English (the default) "
                  "takes ARPAbet phonemes, stress digits allowed (IH1); every other language IPA phones.")


@lexicon_app.command("add")
def add(
    word: str = typer.Argument(..., help="The word, as the transcript writes it (Zyxthor)."),
    phones: list[str] = typer.Argument(..., metavar="PHONEMES", help="Its pronunciation: ARPAbet (Z IH1 K S TH AO0 R) or, with --language, IPA (ʒ e ʁ a ʁ)."),
    lexicon: Path = typer.Option(DEFAULT_LEXICON, "--lexicon", callback=params.output_file, help="The lexicon file (created when absent)."),
    language: str | None = typer.Option(None, "--language", help=_LANGUAGE_HELP),
) -> None:
    """Say WORD as PHONEMES in the lexicon file, replacing its earlier pronunciations there."""
    from ..speech.lexicon import add_entry

    written = add_entry(lexicon, word, " ".join(phones), language=params.language_code(language))
    typer.echo(written.text([word]), nl=False)
    typer.echo(f"{lexicon}: {len(written)} word{'' if len(written) == 1 else 's'}", err=True)


@lexicon_app.command("show")
def show(
    lexicon: Path = typer.Option(DEFAULT_LEXICON, "--lexicon", help="The lexicon file."),
    language: str | None = typer.Option(None, "--language", help=_LANGUAGE_HELP),
) -> None:
    """Print every entry of the lexicon file as CMU dictionary lines."""
    from ..speech.lexicon import read_lexicon

    read = read_lexicon(lexicon, language=params.language_code(language))
    typer.echo(read.text(), nl=False)
    if not len(read):
        typer.echo(f"{lexicon} has no entries; add one with 'usdface lexicon add WORD PHONEMES'", err=True)
