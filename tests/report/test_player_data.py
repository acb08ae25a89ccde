"""The player's data: int16 arrays decode to the values within half a step, and the figures
stand side by side across the clip's direction of travel."""

from __future__ import annotations

import base64

import numpy as np
import pytest

from stages.report.player_data import _travel_direction, angles16, q16


def _decode(a: dict) -> np.ndarray:
    raw = np.frombuffer(base64.b64decode(a["b64"]), "<i2").reshape(a["shape"])
    return raw / a["scale"]


def test_int16_round_trip_within_half_a_step() -> None:
    rng = np.random.default_rng(0)
    pos = rng.uniform(-30, 30, (50, 3))
    assert np.abs(_decode(q16(pos, 1e3)) - pos).max() <= 0.5e-3 + 1e-12
    small = rng.uniform(-3.1, 3.1, (40, 7))
    a = angles16(small)
    assert a["scale"] == 1e4 and np.abs(_decode(a) - small).max() <= 0.5e-4 + 1e-12
    wide = rng.uniform(-6.0, 6.0, (40, 7))
    assert angles16(wide)["scale"] == 5e3  # a wrist beyond pi still fits, at 2e-4 rad steps
    with pytest.raises(ValueError, match="do not fit int16"):
        q16(np.array([40.0]), 1e3)


def test_travel_direction() -> None:
    t = np.linspace(0, 1, 30)[:, None]
    walk = np.hstack([0.2 * t, -4.0 * t])  # mostly along -y
    d = _travel_direction(walk)
    assert np.allclose(d, np.array([0.2, -4.0]) / np.hypot(0.2, 4.0))
    still = np.zeros((30, 2)) + 0.1 * t
    assert np.allclose(_travel_direction(still), [1.0, 0.0])  # within 0.5 m: the motion's forward
    out_and_back = np.hstack([2.0 * np.sin(np.pi * t), 0 * t])  # 2 m out along +x and back
    assert np.allclose(_travel_direction(out_and_back), [1.0, 0.0], atol=1e-3)
