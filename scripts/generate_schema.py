"""Regenerate schemas/generatedSchema.usda and schemas/plugInfo.json.

Run after editing schemas/schema.usda:

    .venv/bin/pip install jinja2
    .venv/bin/python scripts/generate_schema.py

usdGenSchema ships in usd-core as pxr/Usd/usdGenSchema.py. For a codeless
(resource-only) plugin the @PLUG_INFO_*@ placeholders it leaves in
plugInfo.json are filled with paths relative to the plugin folder.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pxr

SCHEMAS = Path(__file__).resolve().parent.parent / "schemas"
PLACEHOLDERS = {
    "@PLUG_INFO_LIBRARY_PATH@": "",
    "@PLUG_INFO_RESOURCE_PATH@": ".",
    "@PLUG_INFO_ROOT@": ".",
}


def main() -> int:
    generator = Path(pxr.__file__).parent / "Usd" / "usdGenSchema.py"
    subprocess.run([sys.executable, str(generator), "schema.usda", "."], cwd=SCHEMAS, check=True)
    plug_info = SCHEMAS / "plugInfo.json"
    text = plug_info.read_text()
    for placeholder, value in PLACEHOLDERS.items():
        text = text.replace(placeholder, value)
    plug_info.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
