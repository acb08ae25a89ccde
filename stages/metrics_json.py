"""``metrics.json`` writing shared by the stages: JSON-safe values, one format."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any


def json_safe(x: Any) -> Any:
    """JSON-safe: numpy scalars to Python, NaN/inf to None, floats rounded to 9 digits."""
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if hasattr(x, "item") and not isinstance(x, (str, bytes)):
        x = x.item()
    if isinstance(x, float):
        return round(x, 9) if math.isfinite(x) else None
    return x


def write_metrics(path: Path, metrics: dict) -> None:
    """Write ``metrics`` JSON-safe, indented, newline-terminated."""
    Path(path).write_text(json.dumps(json_safe(metrics), indent=2) + "\n")
