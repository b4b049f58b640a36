"""The names face assets share with the rest of usdface.

Viseme targets follow the Flemming–Dobbs 16-viseme set ("fd16") of the
thesis's Fig. 2.2; silence/rest (``sil``) has no shape (all weights 0).
The expression shapes are the thesis's non-viseme targets. Landmark and
region names label vertices that tests and tools query (lip gap, teeth).

The thesis: Tunde Adegbola, *Facial Animation and Speech Synthesis*, MS thesis, DigiPen Institute of Technology, 2008.
"""

from __future__ import annotations

#: fd16 viseme names in the thesis's order (1: IY ... 16: J).
FD16_VISEMES: tuple[str, ...] = (
    "IY", "EH", "AA", "OW", "ER", "Y", "LTD", "R", "MBP", "N", "FV", "TH", "SZ", "SH", "KG", "J",
)

#: The rest viseme: no shape of its own.
REST_VISEME = "sil"

#: Non-viseme shapes of the built-in face (thesis ch. 9: blink, brow raise, closed-mouth smile).
EXPRESSION_SHAPES: tuple[str, ...] = ("blink", "browRaise", "smileClosed")

#: What a part of a face is; every mesh of a face asset carries one as ``usdface:part``.
PART_KINDS: tuple[str, ...] = ("skin", "mouth", "teeth", "tongue", "eyes", "lashes", "other")

#: Named vertices every face model provides (inner lip midpoints and mouth corners).
LANDMARKS: tuple[str, ...] = ("upperLipCentre", "lowerLipCentre", "mouthCornerLeft", "mouthCornerRight")

#: Named vertex sets every face model provides.
REGIONS: tuple[str, ...] = ("upperTeeth", "lowerTeeth")

#: USD attribute naming a mesh's part kind.
PART_ATTRIBUTE = "usdface:part"
#: Prefix of the per-mesh landmark attributes (``int``, a local point index).
LANDMARK_PREFIX = "usdface:landmark:"
#: Prefix of the per-mesh region attributes (``int[]``, local point indices).
REGION_PREFIX = "usdface:region:"
#: The key of a glTF node's ``extras`` where usdface keeps a part's kind: ``{"usdface": {"part": "teeth"}}``.
GLTF_EXTRAS = "usdface"
