"""Offline, the gears of every diesel shift from both ends of it (:func:`shift_lookahead`).

The causal :class:`~bench.estimator.diesel.DieselTorqueCorrector` must guess the gear the
clutch torque passes through while the clutch closes; offline the log's next lock names it.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from bench.estimator.diesel import CLUTCH, LOCKED, NEUTRAL, SLIP

if TYPE_CHECKING:
    from bench.codec.profile import Curve

__all__ = ["shift_lookahead", "moving_average"]

Array = npt.NDArray[np.float64]


def moving_average(x: Array, k: int) -> Array:
    """Centred moving average over ``k`` samples (zero-phase, offline only)."""
    return np.convolve(x, np.ones(k) / k, mode="same") if len(x) >= k else x.copy()


def shift_lookahead(
    states: npt.NDArray[np.int8],
    ratio: Array,
    t_clutch_nm: Array,
    w_wheel_radps: Array,
    dt_s: float,
    total_ratios: Iterable[float],
    *,
    j_input_kgm2: float = 0.0,
    input_drag: Curve | None = None,
    open_nm: float = 10.0,
    smooth_n: int = 5,
) -> dict[str, Any]:
    """Offline, the gears of every shift from both ends of it (the log's future is known).

    A *shift run* is a stretch of clutch-pressed / slip / neutral samples between two locked
    ones (slip alone between two locks in the same gear is no shift: that gear throughout). The
    causal corrector must guess the gear the clutch torque passes through while the clutch closes (the engine sweeps through the ratios between, and a skipped or a 2→1
    downshift engages a gear the rules cannot tell); offline the next lock names it. Within a
    run the *open stretch* is the longest one where the engine balance ``T_clutch`` (smoothed
    over ``smooth_n`` samples) stays within ``open_nm`` of zero (none: the sample closest to
    zero): before it the old gear is in, after it the new one, in it none. The gearbox input
    shaft (``j_input_kgm2``) is free in the open stretch, running down on ``input_drag``
    (the profile's ``gearbox_drag``, torque vs input speed), and the new gear's synchroniser
    brings it to ``G_new·ω_wheel`` at the stretch's end: the torque that takes at the wheels,
    ``J·G_new·(G_new·ω_wheel − ω_free)/dt`` in that one sample, is returned as
    ``sync_nm`` (to be taken off T_prop; momentum is what matters, so one sample is enough
    before the filter).

    :param ratio: total ratio per sample as the corrector used it (``ratio[k]`` at a lock is
        the measured engine/wheel ratio).
    :returns: ``{"gear_ratio": per-sample total ratio in (0 = none), "t_prop_nm": T_clutch × it,
        "sync_nm": …, "runs": shift runs regeared, "changed_samples": …}``.
    """
    n = len(states)
    tot = np.asarray(sorted(total_ratios, reverse=True), dtype=float)
    g = np.asarray(ratio, dtype=float).copy()  # the causal rules' ratio wherever no run is regeared
    keep = (states != CLUTCH) & (states != SLIP) & (states != NEUTRAL)
    sync = np.zeros(n)
    sm = np.abs(moving_average(t_clutch_nm, smooth_n))
    busy = ~keep
    edges = np.flatnonzero(np.diff(np.concatenate([[0], busy.astype(np.int8), [0]])))
    runs = 0
    changed = 0
    for a, b in zip(edges[0::2], edges[1::2], strict=False):
        old = tot[np.argmin(np.abs(tot - ratio[a - 1]))] if a > 0 and states[a - 1] == LOCKED else None
        new = tot[np.argmin(np.abs(tot - ratio[b]))] if b < n and states[b] == LOCKED else None
        if (old is None and new is None) or (old is None and a == 0):
            # nothing known before the log's first sample: the causal rules' gear stays
            continue
        if old is None:
            # from rest (a launch): first gear, or whatever locks at the end, all the way
            seg = np.full(b - a, new)
            changed += int(np.count_nonzero(seg != ratio[a:b]))
            g[a:b] = seg
            runs += 1
            continue
        st_run = states[a:b]
        if new is not None and new == old and not np.any((st_run == CLUTCH) | (st_run == NEUTRAL)):
            # slip between two locks in the same gear with the pedal never pressed (the clutch
            # slipping under a load step, or a lock sample failing the acceleration test): no shift
            changed += int(np.count_nonzero(ratio[a:b] != old))
            g[a:b] = old
            runs += 1
            continue
        quiet = sm[a:b] < open_nm
        o1 = o2 = None
        if quiet.any():
            d = np.flatnonzero(np.diff(np.concatenate([[0], quiet.astype(np.int8), [0]])))
            lens = d[1::2] - d[0::2]
            j = int(np.argmax(lens))
            o1, o2 = a + int(d[2 * j]), a + int(d[2 * j + 1]) - 1
        else:
            o1 = o2 = a + int(np.argmin(sm[a:b]))
        seg = np.zeros(b - a)
        seg[: o1 - a] = old
        if new is not None:
            seg[o2 - a + 1 :] = new
        changed += int(np.count_nonzero(seg != ratio[a:b]))
        g[a:b] = seg
        runs += 1
        if new is not None and j_input_kgm2 > 0.0:
            w_free = old * w_wheel_radps[o1]
            if input_drag is not None:
                for _ in range(o2 - o1):
                    w_free = max(0.0, w_free - input_drag.at(w_free) / j_input_kgm2 * dt_s)
            sync[o2] = j_input_kgm2 * new * (new * w_wheel_radps[o2] - w_free) / dt_s
    return {"gear_ratio": g, "t_prop_nm": t_clutch_nm * g, "sync_nm": sync, "runs": runs, "changed_samples": changed}
