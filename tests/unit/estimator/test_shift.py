"""bench.estimator.shift: the offline shift look-ahead."""

from __future__ import annotations

import numpy as np
import pytest

from bench.estimator.diesel import CLUTCH, LOCKED, SLIP
from bench.estimator.shift import shift_lookahead
from fext_synth import DIESEL_FINAL, DIESEL_GEARS


def _shift_case():
    """States of a 2->1 downshift at 4.5 m/s: locked 2nd, pressed (torque, open, torque), locked 1st."""
    g = sorted((x * DIESEL_FINAL for x in DIESEL_GEARS), reverse=True)
    st = np.array([LOCKED] * 5 + [CLUTCH] * 30 + [SLIP] * 5 + [LOCKED] * 5, dtype=np.int8)
    ratio = np.r_[np.full(5, g[1]), np.full(35, g[1]), np.full(5, g[0])]
    tcl = np.r_[np.full(5, 30.0), np.full(5, 20.0), np.zeros(20), np.full(10, -80.0), np.full(5, 10.0)]
    w = np.full(len(st), 4.5 / 0.3)
    return g, st, ratio, tcl, w


def test_shift_lookahead_regears_from_both_ends():
    from bench.codec.profile import Curve

    g, st, ratio, tcl, w = _shift_case()
    drag = Curve((0.0, 600.0), (0.5, 1.7))
    j, dt = 0.015, 0.01
    la = shift_lookahead(st, ratio, tcl, w, dt, g, j_input_kgm2=j, input_drag=drag, smooth_n=1)
    gr = la["gear_ratio"]
    assert np.all(gr[:10] == g[1])  # locked, then the clutch opening in 2nd
    assert np.all(gr[10:30] == 0.0)  # open: no gear, the input shaft is free
    assert np.all(gr[30:40] == g[0])  # the clutch closing in 1st, which locks next
    assert np.allclose(la["t_prop_nm"], tcl * gr)
    # the synchroniser brings the freed shaft (from 2nd's speed, run down on its drag over the
    # open stretch) to 1st's speed at the end of the open stretch: one sample, J*G*(G*w - w_free)/dt
    w_free = g[1] * w[10]
    for _ in range(19):
        w_free -= drag.at(w_free) / j * dt
    sync = la["sync_nm"]
    assert np.count_nonzero(sync) == 1 and sync[29] == pytest.approx(j * g[0] * (g[0] * w[29] - w_free) / dt)
    assert la["runs"] == 1


def test_shift_lookahead_leaves_slip_in_one_gear_and_launches():
    g, st, ratio, tcl, w = _shift_case()
    # slip between two locks in the same gear, the pedal never pressed: no shift, no synchroniser
    st2 = np.array([LOCKED] * 5 + [SLIP] * 10 + [LOCKED] * 5, dtype=np.int8)
    la = shift_lookahead(st2, np.full(20, g[2]), np.zeros(20), np.full(20, 50.0), 0.01, g, j_input_kgm2=0.015)
    assert np.all(la["gear_ratio"] == g[2]) and not la["sync_nm"].any()
    # from rest: the gear that locks at the end, all the way, no synchroniser
    from bench.estimator.diesel import STANDSTILL

    st3 = np.array([STANDSTILL] * 5 + [SLIP] * 10 + [LOCKED] * 5, dtype=np.int8)
    la = shift_lookahead(
        st3,
        np.r_[np.full(15, g[0]), np.full(5, g[0] * 1.01)],
        np.full(20, 40.0),
        np.full(20, 2.0),
        0.01,
        g,
        j_input_kgm2=0.015,
    )
    assert np.all(la["gear_ratio"][5:15] == g[0]) and not la["sync_nm"].any()
    # a log that starts inside a shift: nothing known before it, the causal gear stays
    st5 = np.array([CLUTCH] * 10 + [LOCKED] * 5, dtype=np.int8)
    r5 = np.r_[np.full(10, g[3]), np.full(5, g[2])]
    la = shift_lookahead(st5, r5, np.full(15, 20.0), np.full(15, 30.0), 0.01, g, j_input_kgm2=0.015)
    assert np.array_equal(la["gear_ratio"], r5) and la["runs"] == 0
    # a press that ends at a standstill: the old gear until the clutch opens, then none
    st4 = np.array([LOCKED] * 5 + [CLUTCH] * 10 + [STANDSTILL] * 5, dtype=np.int8)
    tcl4 = np.r_[np.full(5, 30.0), np.full(3, 25.0), np.zeros(12)]
    la = shift_lookahead(st4, np.full(20, g[1]), tcl4, np.full(20, 10.0), 0.01, g, j_input_kgm2=0.015, smooth_n=1)
    assert np.all(la["gear_ratio"][5:8] == g[1]) and np.all(la["gear_ratio"][8:15] == 0.0) and not la["sync_nm"].any()
