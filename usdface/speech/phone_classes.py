"""Phone classes without a transcript, in any language: free recognition over the English model's phones.

A loop of the English acoustic model's context-independent phones gives the
phones, written as the IPA phones of the English phonemes recognised: enough
for the Madsen-4 classes (closed, oval, FV, other), not for the language's
own phones. The loop carries no English phone language model (it would
favour English sequences); each phone entered costs the loop's insertion
penalty plus a bias for its Madsen-4 class (:data:`RECOGNITION_BIAS`), so
the rarer classes, the lip closures first, are not swallowed by the many
phones of ``other``; phones start :data:`RECOGNITION_DELAY_S` after the
frame that enters them. The biases and the delay are fitted
(``data/phone_classes.toml`` says how, and how they are held out).
"""

from __future__ import annotations

import functools
import tomllib
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path

import numpy as np

from .. import ipa, phonemes
from ..track import SILENCE, PhonemeSegment
from . import viterbi as viterbi_module
from .audio import SAMPLE_RATE, Audio
from .chunking import speech_chunks
from .features import cepstra, model_features

DATA_FILE = Path(__file__).resolve().parent / "data" / "phone_classes.toml"
_FITTED = tomllib.loads(DATA_FILE.read_text(encoding="utf-8"))
FPS = 100  # the acoustic model's frames a second
# The log penalty of each phone the loop enters (that of usdface.speech.viterbi's
# phone loop), raised by the bias of the phone's Madsen-4 class and, for M, by
# its own on top (:func:`class_loop`), and how much later than its frames a phone starts.
RECOGNITION_PENALTY = float(_FITTED["recognition"]["penalty"])
RECOGNITION_BIAS: dict[str, float] = {name: float(value) for name, value in _FITTED["recognition"]["bias"].items()}
RECOGNITION_DELAY_S = float(_FITTED["recognition"]["delay_s"])


def phone_loop_pieces(audio: Audio, silent: np.ndarray | None = None) -> Iterator[tuple[int, np.ndarray]]:
    """Each piece of ``audio`` (:func:`usdface.speech.chunking.speech_chunks`): its first frame and its scores under :func:`class_loop`.

    The scores are the (frames, states) log likelihoods of the loop's states,
    in the same order whatever its biases. The features are the model's of
    the whole audio (its cepstral mean removed), as the aligner computes them.
    """
    from .acoustic_model import load_model

    model = load_model()
    senones = class_loop().senones
    features = model_features(cepstra(np.frombuffer(audio.pcm16(), dtype=np.int16)))
    per_frame = SAMPLE_RATE // FPS
    for chunk in speech_chunks(audio, silent=silent):
        frames = features[chunk.start // per_frame: chunk.end // per_frame]
        if len(frames):
            yield chunk.start // per_frame, model.senone_scores(frames, senones)


def phone_loop_segments(pieces: Iterable[tuple[int, np.ndarray]], bias: Mapping[str, float] = RECOGNITION_BIAS,
                        delay_s: float = RECOGNITION_DELAY_S) -> list[PhonemeSegment]:
    """The phones of :func:`phone_loop_pieces` by the search over :func:`class_loop` with ``bias``, as IPA (silence as ``SIL``).

    Each phone starts and ends ``delay_s`` later than its frames.
    """
    from .calibration import calibration

    graph = class_loop(tuple(sorted(bias.items())))
    confidence = calibration().recognition_confidence
    segments: list[PhonemeSegment] = []
    for first, scores in pieces:
        path, _ = viterbi_module.search(graph, scores)
        offset = first / FPS + delay_s
        for phone in viterbi_module.phones_of_path(graph, path, scores):
            start, end = max(offset + phone.start / FPS, 0.0), max(offset + phone.end / FPS, 0.0)
            if phone.phoneme == SILENCE:
                segments.append(PhonemeSegment(SILENCE, start, end))
            else:
                segments.append(PhonemeSegment(ipa.from_arpabet(phone.phoneme), start, end,
                                               stress=phonemes.default_stress(phone.phoneme), confidence=confidence))
    return segments


def english_class(phone: str) -> str:
    """The Madsen-4 class of a pocketsphinx phone (``sil`` for silence and fillers), for :data:`RECOGNITION_BIAS`.

    >>> [english_class(p) for p in ("M", "UW", "F", "T", "SIL", "+NSN+")]
    ['closed', 'oval', 'FV', 'other', 'sil', 'sil']
    """
    from ..visemes import viseme_set

    name = phonemes.from_pocketsphinx(phone)
    return "sil" if name == SILENCE else str(viseme_set("madsen4").viseme_of(ipa.from_arpabet(name)))


@functools.lru_cache(maxsize=16)
def class_loop(bias: tuple[tuple[str, float], ...] = tuple(sorted(RECOGNITION_BIAS.items())),
               penalty: float = RECOGNITION_PENALTY) -> viterbi_module.Graph:
    """Free recognition: any sequence of the model's context-independent phones (SIL included, no other filler).

    Each phone's own three-state HMM (not a triphone's); entering a phone
    costs ``penalty`` plus the ``bias`` (name, value pairs) of its
    :func:`english_class` and of the phone itself (``M``: a pocketsphinx
    phone's name).
    """
    from .acoustic_model import load_model

    model = load_model()
    biases = dict(bias)
    costs = {phone: penalty + biases.get(english_class(phone), 0.0) + biases.get(phone, 0.0) for phone in model.ci_phones}
    return viterbi_module.phone_loop(model, costs, own_hmms=True)
