"""The slow-render warning: an estimate from the first frames' time, given in the run's notes."""

from __future__ import annotations

import warnings

from stages.validate.render import SLOW_RENDER_S, _warn_if_slow


def test_slow_render_warns_with_the_estimate_and_the_fix() -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _warn_if_slow(0.5, 345, 15.0)  # 23 s at 15 fps, 0.5 s a frame
        _warn_if_slow(SLOW_RENDER_S / 1000 / 2, 1000, 15.0)  # half the threshold: quiet
    assert len(caught) == 1
    text = str(caught[0].message)
    assert "about 172 s" in text and "video_fps (now 15)" in text
