"""JSON documents of the nodes: non-finite numbers as null, result files written atomically."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import tempfile
from typing import Any


def finite(obj: Any) -> Any:
    """Return ``obj`` with NaN and inf as None and numpy scalars as Python numbers (JSON)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite(v) for v in obj]
    if hasattr(obj, 'item'):
        return finite(obj.item())
    return obj


def write_json(path: str, obj: Any) -> None:
    """Write ``obj`` as JSON (NaN/inf as null) atomically: temporary file, then rename."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=target.name, dir=str(target.parent))
    with os.fdopen(fd, 'w') as fh:
        json.dump(finite(obj), fh, indent=2)
    os.replace(tmp, target)
