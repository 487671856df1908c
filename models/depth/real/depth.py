"""Raw sensor depth (16-bit units, or float metres) -> metres with a validity mask (no file access).

A sensor writes 0 where it has no measurement and saturates at 65535; readings outside its range
are noise too. All of them are masked (NaN in the metres, False in the mask), never read as far.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

NO_MEASUREMENT = 0
SATURATED = 65535
DEFAULT_RANGE_M = (0.0, 10.0)
"""Readings outside ``[lo, hi]`` metres are masked; real sensors report noise beyond about 10 m."""


def decode_depth(
    raw: npt.NDArray[np.uint16], units_per_m: float, range_m: tuple[float, float] = DEFAULT_RANGE_M
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.bool_]]:
    """``(depth_m, valid)``: float32 metres (NaN where masked) and the mask of valid readings."""
    if units_per_m <= 0:
        raise ValueError(f"depth units per metre must be > 0, got {units_per_m}")
    r = np.asarray(raw)
    metres = r.astype(np.float32) / np.float32(units_per_m)
    valid = (r != NO_MEASUREMENT) & (r != SATURATED) & (metres >= range_m[0]) & (metres <= range_m[1])
    return np.where(valid, metres, np.float32(np.nan)).astype(np.float32), valid


def mask_metres(
    metres: npt.ArrayLike, range_m: tuple[float, float] = DEFAULT_RANGE_M
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.bool_]]:
    """Float depth already in metres (a 32FC1 image) -> ``(depth_m, valid)`` as :func:`decode_depth` gives:
    NaN, infinite, zero or negative readings and those outside ``range_m`` are masked."""
    m = np.asarray(metres, dtype=np.float32)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(m) & (m > 0) & (m >= range_m[0]) & (m <= range_m[1])
    return np.where(valid, m, np.float32(np.nan)).astype(np.float32), valid
