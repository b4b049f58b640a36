"""The UsdGeom, UsdSkel and UsdMedia names a shot reads and writes, and the few of their queries it makes.

They are spelled out here (and the schema types looked up by name) so that
writing and baking a shot imports none of those Python modules, which take
tens of milliseconds together; each query answers as the module's own does.
``tests/test_usd_names.py`` checks both against the modules.
"""

from __future__ import annotations

from pxr import Tf, Usd, Vt

# UsdGeom
UP_AXIS = "upAxis"
METERS_PER_UNIT = "metersPerUnit"
POINTS = "points"
MESH = "UsdGeomMesh"
# UsdSkel
SKEL_ROOT = "UsdSkelRoot"
SKELETON = "UsdSkelSkeleton"
BLEND_SHAPE = "UsdSkelBlendShape"
BINDING_API = "UsdSkelBindingAPI"
SKEL_ANIMATION_SOURCE = "skel:animationSource"
SKEL_BLEND_SHAPES = "skel:blendShapes"
SKEL_BLEND_SHAPE_TARGETS = "skel:blendShapeTargets"
POINT_INDICES = "pointIndices"
OFFSETS = "offsets"
INBETWEENS = "inbetweens:"
NORMAL_OFFSETS = ":normalOffsets"  # the suffix of an inbetween's normals, which is no inbetween itself
# UsdMedia
FILE_PATH = "filePath"
AURAL_MODE = "auralMode"
NON_SPATIAL = "nonSpatial"
START_TIME = "startTime"
END_TIME = "endTime"


def schema_type(name: str) -> Tf.Type:
    """The type of a schema by its C++ name (``UsdSkelRoot``), for ``Usd.Prim.IsA`` and ``HasAPI``."""
    return Tf.Type.FindByName(name)


def stage_up_axis(stage: Usd.Stage) -> str:
    """``UsdGeom.GetStageUpAxis``: the authored up axis, else UsdGeom's fallback."""
    if stage.HasAuthoredMetadata(UP_AXIS):
        return str(stage.GetMetadata(UP_AXIS))
    from pxr import UsdGeom  # only for the fallback, which plugins may configure

    return str(UsdGeom.GetFallbackUpAxis())


def stage_meters_per_unit(stage: Usd.Stage) -> float:
    """``UsdGeom.GetStageMetersPerUnit``: the stage's metersPerUnit, centimetres (0.01) when it holds no number."""
    value = stage.GetMetadata(METERS_PER_UNIT)
    return value if isinstance(value, float) else 0.01


def inbetween_offsets(shape: Usd.Prim) -> list[Vt.Vec3fArray]:
    """``[i.GetOffsets() for i in UsdSkel.BlendShape(shape).GetInbetweens()]``.

    An inbetween is an attribute in the ``inbetweens:`` namespace other than
    an inbetween's normal offsets; a value that is not a float3 array reads
    as no offsets.
    """
    offsets = []
    for prop in shape.GetPropertiesInNamespace(INBETWEENS):
        if isinstance(prop, Usd.Attribute) and not prop.GetName().endswith(NORMAL_OFFSETS):
            value = prop.Get()
            offsets.append(value if isinstance(value, Vt.Vec3fArray) else Vt.Vec3fArray())
    return offsets
