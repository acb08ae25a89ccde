"""The ``features.npz`` artifact of the features stage, read back by segmentation and scoring.

Keys: ``vector`` (T, 69) + ``columns`` (the seed's frame vector), ``quaternions`` (T, 4 J') +
``quaternion_columns`` (raw local joint quaternions, the Barbic baseline), ``com_m``,
``support``, ``contact_l``, ``contact_r``, ``fps`` and ``info`` (JSON).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import NamedTuple

import numpy as np

FEATURES_FILE = "features.npz"


class FeatureMatrix(NamedTuple):
    """One feature set of one clip, as read back from ``features.npz``."""

    fps: float
    data: np.ndarray  # (T, D)
    columns: list[str]
    info: dict


def load_feature_matrix(path: Path | str, kind: str = "spatiotemporal") -> FeatureMatrix:
    """Read ``features.npz`` (or its folder): ``kind`` "spatiotemporal" (the 69-dim
    vector) or "quaternion" (raw local joint quaternions, the Barbic baseline)."""
    path = Path(path)
    if path.is_dir():
        path = path / FEATURES_FILE
    key = {"spatiotemporal": "vector", "quaternion": "quaternions"}.get(kind)
    if key is None:
        raise ValueError(f"unknown feature kind {kind!r}; use 'spatiotemporal' or 'quaternion'")
    with np.load(path, allow_pickle=False) as z:
        cols = "columns" if key == "vector" else "quaternion_columns"
        return FeatureMatrix(
            float(z["fps"]),
            np.asarray(z[key], dtype=float),
            [str(c) for c in z[cols]],
            json.loads(str(z["info"])),
        )
