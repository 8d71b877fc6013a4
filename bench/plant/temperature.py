"""Logged battery cell temperatures: which readings are valid, and the series with the bad ones held over."""

from __future__ import annotations

import numpy as np


#: a logged cell temperature outside this open range [°C] is no reading: a BMS sends its raw 0
#: (−40 °C in the C30's DBC) or its maximum before it has measured, and NaN when a frame was bad
CELL_TEMP_VALID_C = (-40.0, 80.0)


def _valid_cell_temp(t) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    lo, hi = CELL_TEMP_VALID_C
    return np.isfinite(t) & (t > lo) & (t < hi)


def held_cell_temp_c(series) -> tuple[np.ndarray | None, int]:
    """A logged cell-temperature series [°C] with its invalid readings (:data:`CELL_TEMP_VALID_C`)
    replaced by the last valid one (the first valid one before any); None if none is valid.
    Also returns how many were invalid."""
    series = np.asarray(series, dtype=float)
    ok = _valid_cell_temp(series)
    bad = int(np.count_nonzero(~ok))
    if not ok.any():
        return None, bad
    if not bad:
        return series, 0
    idx = np.where(ok, np.arange(series.size), 0)
    np.maximum.accumulate(idx, out=idx)
    first = int(np.argmax(ok))
    return np.where(np.arange(series.size) < first, series[first], series[idx]), bad


def logged_cell_temp_c(trace) -> float | None:
    """The drive's mean logged battery (cell) temperature [°C] over its valid readings (see
    :data:`CELL_TEMP_VALID_C`), or None if the log has none."""
    t = getattr(trace, "batt_temp_logged_c", None)
    if t is None:
        return None
    t = np.asarray(t, dtype=float)
    t = t[_valid_cell_temp(t)]
    return float(t.mean()) if t.size else None
