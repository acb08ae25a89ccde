"""When two frame rates are the same rate, and the exact rate a file's frame time means.

Files store a rate through a rounded number: BVH ``Frame Time: 0.033333`` is 1/30 s
printed to 6 decimals (30.0003 fps when taken literally), ``0.0083333`` is 1/120 s. Taken
literally, resampling "30.0003 fps" to 30 fps would drop the last frame of a long clip and
interpolate every other one by a rounding error. So:

* two rates within ``SAME_RATE_RTOL`` (relative) are the same rate: no resampling;
* a file's rate within that tolerance of a whole number of frames per second, or of an
  NTSC rate (n x 1000/1001, e.g. 29.97), is that rate (``nominal_rate``).

``SAME_RATE_RTOL = 1e-4`` covers a frame time printed to 6 decimals (error <= 5e-7 s) up to
200 fps; a true rate that far from a nominal one drifts by one frame in 10 000.
"""

from __future__ import annotations

SAME_RATE_RTOL = 1e-4
NTSC = 1000.0 / 1001.0


def same_rate(fps_a: float, fps_b: float) -> bool:
    """True when ``fps_a`` and ``fps_b`` differ by at most ``SAME_RATE_RTOL`` of ``fps_b``."""
    return abs(fps_a - fps_b) <= SAME_RATE_RTOL * fps_b


def nominal_rate(fps: float) -> float:
    """``fps`` snapped to the whole or NTSC rate it rounds from, else ``fps`` unchanged."""
    for scale in (1.0, NTSC):
        n = round(fps / scale)
        if n >= 1 and same_rate(fps, n * scale):
            return float(n) if scale == 1.0 else n * 1000 / 1001
    return fps
