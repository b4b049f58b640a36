"""Test helpers for code that writes USD: open from disk and validate.

Used by usdface's own tests and available to pipelines that extend it::

    from usdface.testing import assert_stage_valid
    stage = assert_stage_valid("out/shot.usda")
"""

from __future__ import annotations

import os

from pxr import Usd

from .usd.layers import open_stage
from .usd.validation import errors_only, validate_stage


def assert_stage_valid(path: str | os.PathLike[str], allow_warnings: bool = True) -> Usd.Stage:
    """Open ``path`` freshly from disk and fail if it has validation errors.

    Returns the opened stage so the caller can check its content too.
    """
    stage = open_stage(path)
    issues = validate_stage(stage)
    failing = issues if not allow_warnings else errors_only(issues)
    failing = [issue for issue in failing if issue.severity != "info"]
    if failing:
        listing = "\n  ".join(str(issue) for issue in failing)
        raise AssertionError(f"{path} has {len(failing)} validation issue(s):\n  {listing}")
    return stage
