"""bench.estimator.diesel: the diesel corrector's clutch, slip, neutral and engine-balance rules."""

from __future__ import annotations

import math

import pytest

from bench.estimator.diesel import CLUTCH, LOCKED, NEUTRAL, SLIP, DieselTorqueCorrector
from fext_synth import DIESEL_FINAL, DIESEL_GEARS


def test_corrector_rules():
    r = 0.3
    c = DieselTorqueCorrector(DIESEL_GEARS, DIESEL_FINAL, r)
    g3 = DIESEL_GEARS[2] * DIESEL_FINAL
    v = 15.0
    rpm_locked = v / r * g3 * 30 / math.pi
    assert c.correct(0.0, 500.0, v, False, rpm_locked) == (500.0, LOCKED)
    assert c.correct(0.1, -300.0, v, True, rpm_locked * 0.8) == (0.0, CLUTCH)
    # slipping 10 % after the press: the signal used a ratio 10 % too high
    t, st = c.correct(0.2, 550.0, v, False, rpm_locked * 1.1)
    assert st == SLIP and t == pytest.approx(500.0)
    # unmatched ratio for longer than the slip allowance: neutral, no torque
    assert c.correct(5.0, 80.0, v, False, 800.0) == (0.0, NEUTRAL)


def test_engine_balance():
    r = 0.3
    j = 0.2
    c = DieselTorqueCorrector(DIESEL_GEARS, DIESEL_FINAL, r, engine_inertia_kgm2=j)
    g1 = DIESEL_GEARS[0] * DIESEL_FINAL
    # starting off, switch still pressed: the clutch passes T_crank - J*alpha through first gear
    t, st = c.correct(0.0, 9999.0, 0.5, True, 1500.0, 200.0, 100.0)
    assert t == pytest.approx((100.0 - j * 200.0) * g1)
    # clutch open in a shift: the free engine's torque all goes into its own acceleration
    v = 15.0
    g3 = DIESEL_GEARS[2] * DIESEL_FINAL
    rpm3 = v / r * g3 * 30 / math.pi
    assert c.correct(1.0, 500.0, v, False, rpm3, 0.0, 120.0) == (pytest.approx(120.0 * g3, rel=0.002), LOCKED)
    t, st = c.correct(1.1, -300.0, v, True, rpm3 * 1.3, -150.0, -30.0)
    assert st == CLUTCH and t == pytest.approx(0.0, abs=1e-9)
    # a ratio that matches a gear overrides the rough switch
    assert c.correct(1.2, 0.0, v, True, rpm3, 0.0, 80.0)[1] == LOCKED
    # the offset learnt at idle comes off the crank torque
    c.crank_offset_nm = 2.0
    assert c.correct(1.3, 0.0, v, False, rpm3, 0.0, 82.0)[0] == pytest.approx(80.0 * g3, rel=0.002)


def test_lock_needs_the_engine_to_turn_with_the_wheels():
    """A 2->1 downshift: the closing clutch drags the engine up through 2nd's ratio; no lock there."""
    r, j = 0.3, 0.2
    g1, g2 = (g * DIESEL_FINAL for g in DIESEL_GEARS[:2])
    v = 4.5
    rpm2 = v / r * g2 * 30 / math.pi
    c = DieselTorqueCorrector(DIESEL_GEARS, DIESEL_FINAL, r, engine_inertia_kgm2=j)
    # engine at 2nd's speed but accelerating at 700 rad/s² while the car decelerates: a sweep
    t, st = c.correct(0.0, 0.0, v, True, rpm2, 700.0, -60.0, -10.0)
    assert st == CLUTCH
    t, st = c.correct(0.01, 0.0, v, False, rpm2, 700.0, -60.0, -10.0)
    assert st == SLIP
    # the same sample without the wheel acceleration: the ratio test alone calls it locked
    c2 = DieselTorqueCorrector(DIESEL_GEARS, DIESEL_FINAL, r, engine_inertia_kgm2=j)
    assert c2.correct(0.0, 0.0, v, False, rpm2, 700.0, -60.0)[1] == LOCKED
    # a real lock: the engine decelerates with the car through the ratio
    t, st = c.correct(0.02, 0.0, v, False, v / r * g1 * 30 / math.pi, g1 * -1.0, 40.0, -1.0)
    assert st == LOCKED and t == pytest.approx((40.0 + j * g1) * g1, rel=0.01)
