"""Checking authored stages: UsdValidation plus the checks it does not make.

UsdValidation runs every registered validator (stage metadata, UsdGeom,
UsdSkel, UsdShade, ...). It does not compare a BlendShape's ``offsets`` with
its ``pointIndices`` or with the mesh it deforms, so
:func:`blend_shape_issues` does.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pxr import Usd, UsdSkel, UsdValidation


@dataclass(frozen=True)
class ValidationIssue:
    """One problem found on a stage."""

    severity: str  # "error", "warning" or "info"
    message: str
    check: str
    sites: tuple[str, ...] = field(default=())

    def __str__(self) -> str:
        where = f" at {', '.join(self.sites)}" if self.sites else ""
        return f"[{self.severity}] {self.check}: {self.message}{where}"


_SEVERITY = {
    UsdValidation.ValidationErrorType.Error: "error",
    UsdValidation.ValidationErrorType.Warn: "warning",
    UsdValidation.ValidationErrorType.Info: "info",
}


def usd_validation_issues(stage: Usd.Stage) -> list[ValidationIssue]:
    """Everything UsdValidation's registered validators report on ``stage``."""
    registry = UsdValidation.ValidationRegistry()
    context = UsdValidation.ValidationContext(registry.GetOrLoadAllValidators())
    issues = []
    for error in context.Validate(stage):
        if error.HasNoError():
            continue
        validator = error.GetValidator()
        name = str(validator.GetMetadata().name) if validator else error.GetName()
        sites = tuple(str(site.GetPrim().GetPath()) for site in error.GetSites() if site.IsPrim())
        issues.append(ValidationIssue(_SEVERITY.get(error.GetType(), "error"), error.GetMessage(), name, sites))
    return issues


def blend_shape_issues(stage: Usd.Stage) -> list[ValidationIssue]:
    """Length and index-range problems of every BlendShape bound to a mesh."""
    issues: list[ValidationIssue] = []
    for prim in stage.Traverse():
        binding = UsdSkel.BindingAPI(prim)
        if not prim.HasAPI(UsdSkel.BindingAPI):
            continue
        names = binding.GetBlendShapesAttr().Get() or []
        targets = binding.GetBlendShapeTargetsRel().GetTargets()
        if len(names) != len(targets):
            issues.append(
                ValidationIssue(
                    "error",
                    f"{len(names)} skel:blendShapes but {len(targets)} skel:blendShapeTargets",
                    "usdface:BlendShapeBinding",
                    (str(prim.GetPath()),),
                )
            )
        points = prim.GetAttribute("points").Get()
        point_count = len(points) if points is not None else 0
        for target in targets:
            shape = UsdSkel.BlendShape(stage.GetPrimAtPath(target))
            if not shape:
                issues.append(
                    ValidationIssue("error", f"target {target} is not a BlendShape", "usdface:BlendShapeBinding", (str(prim.GetPath()),))
                )
                continue
            issues.extend(_shape_issues(shape, point_count))
    return issues


def _shape_issues(shape: UsdSkel.BlendShape, point_count: int) -> list[ValidationIssue]:
    site = (str(shape.GetPath()),)
    found = []
    indices = shape.GetPointIndicesAttr().Get()
    arrays = [("offsets", shape.GetOffsetsAttr().Get()), ("normalOffsets", shape.GetNormalOffsetsAttr().Get())]
    for inbetween in shape.GetInbetweens():
        arrays.append((f"inbetween {inbetween.GetAttr().GetName()}", inbetween.GetOffsets()))
    expected = len(indices) if indices is not None and len(indices) else point_count
    for label, values in arrays:
        if values is None or (label == "normalOffsets" and len(values) == 0):
            continue
        if len(values) != expected:
            found.append(
                ValidationIssue("error", f"{label} has {len(values)} entries, expected {expected}", "usdface:BlendShapeOffsets", site)
            )
    if indices is not None and len(indices):
        bad = [int(i) for i in indices if i < 0 or i >= point_count]
        if bad:
            found.append(
                ValidationIssue(
                    "error",
                    f"{len(bad)} pointIndices outside the mesh's {point_count} points (first: {bad[0]})",
                    "usdface:BlendShapeOffsets",
                    site,
                )
            )
    return found


def validate_stage(stage: Usd.Stage) -> list[ValidationIssue]:
    """All UsdValidation and usdface issues on ``stage``, errors and warnings."""
    return usd_validation_issues(stage) + blend_shape_issues(stage)


def errors_only(issues: list[ValidationIssue]) -> list[ValidationIssue]:
    """The issues of severity ``error``."""
    return [issue for issue in issues if issue.severity == "error"]
