"""Logged battery cell temperatures: which readings are valid, and the series with the bad ones held over."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bench.plant.tables import FloatArray

#: a logged cell temperature outside this open range [°C] is no reading: a BMS sends its raw 0
#: (−40 °C in the C30's DBC) or its maximum before it has measured, and NaN when a frame was bad
CELL_TEMP_VALID_C = (-40.0, 80.0)


def _valid_cell_temp(t: ArrayLike) -> NDArray[np.bool_]:
    a = np.asarray(t, dtype=float)
    lo, hi = CELL_TEMP_VALID_C
    ok: NDArray[np.bool_] = np.isfinite(a) & (a > lo) & (a < hi)
    return ok


def held_cell_temp_c(series: ArrayLike) -> tuple[FloatArray | None, int]:
    """A logged cell-temperature series [°C] with its invalid readings (:data:`CELL_TEMP_VALID_C`)
    replaced by the last valid one (the first valid one before any); None if none is valid.
    Also returns how many were invalid."""
    s = np.asarray(series, dtype=float)
    ok = _valid_cell_temp(s)
    bad = int(np.count_nonzero(~ok))
    if not ok.any():
        return None, bad
    if not bad:
        return s, 0
    idx = np.where(ok, np.arange(s.size), 0)
    np.maximum.accumulate(idx, out=idx)
    first = int(np.argmax(ok))
    held: FloatArray = np.where(np.arange(s.size) < first, s[first], s[idx])
    return held, bad


def logged_cell_temp_c(series: ArrayLike | None) -> float | None:
    """The mean of a logged battery (cell) temperature series [°C] over its valid readings (see
    :data:`CELL_TEMP_VALID_C`), or None if there is no series or no valid reading."""
    if series is None:
        return None
    t = np.asarray(series, dtype=float)
    t = t[_valid_cell_temp(t)]
    return float(t.mean()) if t.size else None
