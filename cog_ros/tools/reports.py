"""Writing the commands' JSON reports: whole or not at all."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any


def write_json_report(path: Path, doc: dict[str, Any], *, allow_nan: bool = False) -> Path:
    """Write ``doc`` to ``path`` (parents created) through a temporary file renamed into place,
    so an interrupted write never leaves a truncated report under the real name."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f'.{path.name}.partial')
    tmp.write_text(json.dumps(doc, indent=2, allow_nan=allow_nan) + '\n')
    os.replace(tmp, path)
    return path
