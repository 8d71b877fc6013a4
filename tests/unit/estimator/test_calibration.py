"""bench.estimator.calibration: the torque gains' self-calibrations and the zero offset at rest."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench.estimator.calibration import EngineGainCalibrator, MotorGainCalibrator, standstill_offset
from fext_synth import load_profile


def test_auto_zero_offset():
    x = np.r_[np.full(200, 0.4), np.full(100, 50.0)]
    rest = np.r_[np.ones(200, bool), np.zeros(100, bool)]
    assert standstill_offset(x, rest, 0.01, 500.0) == (pytest.approx(0.4), None)
    off, why = standstill_offset(np.full(300, 12.0), np.ones(300, bool), 0.01, 500.0)
    assert off == 0.0 and "creep" in why
    assert standstill_offset(x, rest & (np.arange(300) < 50), 0.01, 500.0)[1].startswith("not applied")


def test_motor_calibrator_online_matches_batch():
    """add() one sample at a time ends where fit() does (same data, no noise)."""
    prof = load_profile("electric")
    cal = MotorGainCalibrator(prof.loss_maps, min_samples=50)
    rng = np.random.default_rng(3)
    tau = rng.uniform(-150, 200, 400)
    w = rng.uniform(150, 900, 400)
    p_dc = tau * w + cal._losses(tau, w) + 60.0  # a 60 W offset of the DC power
    t_sig = 1.015 * tau
    for i in range(400):
        cal.add(float(t_sig[i]), float(w[i]), float(p_dc[i]), 1.0)
    fit = MotorGainCalibrator(prof.loss_maps, min_samples=50).fit(t_sig, w, p_dc, np.ones(400))
    assert fit["gain"] == pytest.approx(1.015, abs=1e-4) and fit["offset_w"] == pytest.approx(60.0, abs=2.0)
    assert cal.gain == pytest.approx(1.015, abs=2e-3)


def _engine_log(k=1.03, b=2.0, seed=0):
    """ECM frames at 10 ms of an engine that is declutched for 1.2 s every 4 s.

    Clutch open: T_crank = J·α exactly. The first 0.1 s and the last 0.45 s of each press
    the clutch still grips (the switch reads pressed through the bite point): there the
    engine follows the wheels instead, which a calibration must not take for J·α.
    """
    rng = np.random.default_rng(seed)
    dt, j = 0.01, 0.2
    t = np.arange(0.0, 200.0, dt)
    phase = t % 4.0
    pressed = phase < 1.2
    open_ = (phase >= 0.1) & (phase < 0.75)
    # a smooth torque (the engine's 0.12 s response): revs falling after a lift, then a blip
    t_true = np.where(open_, -20.0 + 45.0 * np.sin(2 * np.pi * t / 3.3), 40.0 * np.sin(t / 2.0))
    w = np.empty_like(t)
    w[0] = 200.0
    for i in range(1, len(t)):
        if open_[i - 1]:
            w[i] = w[i - 1] + t_true[i - 1] / j * dt
        else:
            w[i] = w[i - 1] + (220.0 - w[i - 1]) * 0.05  # held by the driveline
    sig = k * t_true + b + rng.normal(0, 0.8, len(t))
    rpm = w * 30 / math.pi + rng.normal(0, 2.0, len(t))
    return t, pressed, sig, rpm


def test_engine_gain_from_the_declutched_engine():
    t, pressed, sig, rpm = _engine_log(k=1.03)
    fit = EngineGainCalibrator(0.2, post_s=0.6).fit(t, pressed, sig, rpm)
    assert fit["gain"] == pytest.approx(1.03, abs=0.01)
    online = EngineGainCalibrator(0.2, post_s=0.6)
    for ti, c, x, r in zip(t.tolist(), pressed.tolist(), sig.tolist(), rpm.tolist()):
        online.add(ti, c, x, r)
    assert online.n == fit["samples"]
    assert online.gain == pytest.approx(fit["gain"], abs=1e-5)
    # trusting the switch up to its release takes the gripping clutch for engine inertia
    naive = EngineGainCalibrator(0.2, pre_s=0.0, post_s=0.0).fit(t, pressed, sig, rpm)
    assert naive["fitted"] is None or abs(naive["fitted"] - 1.03) > 0.03


def test_engine_gain_ignores_presses_once_the_car_stood():
    """A launch slips with the switch still pressed: from a standstill on, a press is not used."""
    t, pressed, sig, rpm = _engine_log(k=1.03)
    launch = (t % 12.0) < 4.0  # every third press starts from a standstill ...
    slip = launch & pressed & ((t % 4.0) >= 0.1)
    sig = np.where(slip, 1.03 * 80.0 + 2.0, sig)  # ... and the clutch passes 80 Nm while the engine is held
    speed = np.where(launch, 0.0, 30.0)
    fit = EngineGainCalibrator(0.2).fit(t, pressed, sig, rpm, speed)
    assert fit["gain"] == pytest.approx(1.03, abs=0.01)
    online = EngineGainCalibrator(0.2)
    for ti, c, x, r, v in zip(t.tolist(), pressed.tolist(), sig.tolist(), rpm.tolist(), speed.tolist()):
        online.add(ti, c, x, r, v)
    assert online.n == fit["samples"] and online.gain == pytest.approx(fit["gain"], abs=1e-5)
    blind = EngineGainCalibrator(0.2).fit(t, pressed, sig, rpm)
    assert blind["samples"] > fit["samples"]
    assert blind["gain"] is None or abs(blind["gain"] - 1.03) > 0.01
