"""Face assets: face models, generic → specific offsets, USD authoring, evaluation.

- :func:`builtin_face` — the procedural built-in head (variant 0 generic, 1.. specific heads)
- :func:`import_ict` — an ICT-FaceKit ``FaceXModel`` folder as a face model
- :func:`specialise` — the thesis's eq. 7.3: generic targets on a specific neutral
- :func:`adapt` — a face's targets on a head of any topology (landmarks, NICP, local frames)
- :func:`write_face_asset` — a face model as a UsdSkel asset (BlendShapes per part)
- :class:`FaceEvaluator` — deformed points for many frames from a face stage
- :mod:`usdface.visemes.recipes` — fd16 visemes and expressions as ARKit weights

The names load on first use, so importing one module of the package (such
as :mod:`usdface.face.builtin_asset`, which puts the cached built-in face
into a shot) loads neither the adaptation nor the authoring code.

The thesis: Tunde Adegbola, *Facial Animation and Speech Synthesis*, MS thesis, DigiPen Institute of Technology, 2008.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import load_on_first_use

if TYPE_CHECKING:
    from ..visemes.names import EXPRESSION_SHAPES, FD16_VISEMES, PART_KINDS, REST_VISEME
    from ..visemes.recipes import arkit_name, expression_recipes, recipes_for_channels, viseme_recipes
    from .adapt import adapt
    from .authoring import write_face_asset
    from .builtin import builtin_face, builtin_variants
    from .evaluator import FaceEvaluator, MeshData
    from .ict import import_ict
    from .landmarks import FaceProbe
    from .model import FaceModel, FacePart, FaceTarget, Inbetween, PartLook
    from .transfer import check_same_topology, sparse_offsets, specialise

__all__ = [
    "EXPRESSION_SHAPES",
    "FD16_VISEMES",
    "PART_KINDS",
    "REST_VISEME",
    "FaceEvaluator",
    "FaceModel",
    "FacePart",
    "FaceProbe",
    "FaceTarget",
    "Inbetween",
    "MeshData",
    "PartLook",
    "adapt",
    "arkit_name",
    "builtin_face",
    "builtin_variants",
    "check_same_topology",
    "expression_recipes",
    "import_ict",
    "recipes_for_channels",
    "sparse_offsets",
    "specialise",
    "viseme_recipes",
    "write_face_asset",
]

# public name -> the module that defines it (relative to this package)
_LAZY = {
    **dict.fromkeys(("EXPRESSION_SHAPES", "FD16_VISEMES", "PART_KINDS", "REST_VISEME"), "..visemes.names"),
    **dict.fromkeys(("arkit_name", "expression_recipes", "recipes_for_channels", "viseme_recipes"), "..visemes.recipes"),
    "adapt": ".adapt",
    "write_face_asset": ".authoring",
    "builtin_face": ".builtin",
    "builtin_variants": ".builtin",
    "FaceEvaluator": ".evaluator",
    "MeshData": ".evaluator",
    "import_ict": ".ict",
    "FaceProbe": ".landmarks",
    **dict.fromkeys(("FaceModel", "FacePart", "FaceTarget", "Inbetween", "PartLook"), ".model"),
    **dict.fromkeys(("check_same_topology", "sparse_offsets", "specialise"), ".transfer"),
}


load_on_first_use(__name__)
