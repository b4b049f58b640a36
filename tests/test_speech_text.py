"""Text normalisation for the speech engines and the aligner."""

from __future__ import annotations

import pytest

from usdface.errors import TextError
from usdface.speech import text


@pytest.mark.parametrize(
    ("written", "spoken"),
    [
        ("I have 42 apples.", "I have forty two apples."),
        ("It cost $3.50, not $1.", "It cost three dollars fifty cents, not one dollar."),
        ("Pay €12 or £0.01", "Pay twelve euros or one penny"),
        ("In 1999 and 2024", "In nineteen ninety nine and twenty twenty four"),
        ("the 1990s and the 80s", "the nineteen nineties and the eighties"),
        ("She came 1st, he came 22nd.", "She came first, he came twenty second."),
        ("Meet at 10:30 or 9:05 or 12:00.", "Meet at ten thirty or nine oh five or twelve o'clock."),
        ("1,234 is not 3.14", "one thousand two hundred and thirty four is not three point one four"),
        ("It's -5 outside", "It's minus five outside"),
        ("Mr. Smith & Dr. Jones, etc.", "mister Smith and doctor Jones, et cetera."),
        ("50% of the well-known café's crème brûlée", "fifty percent of the well known cafe's creme brulee"),
        ("“Quoted” — and… done", "Quoted, and... done"),
        ("version 2.0.1", "version two point zero point one"),
        ("Hello   (world)  [again] *now*", "Hello world again now"),
    ],
)
def test_normalise(written, spoken):
    assert text.normalise(written) == spoken


def test_words_are_lower_case_dictionary_tokens():
    assert text.words("Don't stop, 2 the END!") == ["don't", "stop", "two", "the", "end"]


def test_non_ascii_without_a_latin_reading_is_dropped():
    assert text.normalise("hello 日本 world") == "hello world"


@pytest.mark.parametrize("bad", ["", "   ", "!!! ...", "日本語", "<mark name=\"x\"/>", "--"])
def test_nothing_pronounceable_raises_text_error(bad):
    with pytest.raises(TextError):
        text.normalise(bad)
    with pytest.raises(TextError):
        text.words(bad)


def test_marks_are_kept_or_removed():
    written = 'Say <mark name="one"/> 1 then <mark name="two"/> 2.'
    assert text.normalise(written) == "Say one then two."
    assert text.normalise_keeping_marks(written) == 'Say <mark name="one"/> one then <mark name="two"/> two.'
