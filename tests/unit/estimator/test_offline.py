"""forces_from_log against synthetic drives with a known road load; Table 5.1 statistics."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from bench.core.errors import ParameterError, RecordingError
from bench.estimator.offline import (
    CLUTCH,
    LOCKED,
    NEUTRAL,
    SLIP,
    DieselTorqueCorrector,
    cumulative_fuel,
    drive_stats,
    forces_from_log,
    prop_torque_electric,
    series_1s,
    shift_lookahead,
    write_csv,
)

from fext_synth import DIESEL_FINAL, DIESEL_GEARS, make_drive
from fext_synth import load_profile as _fext_profile


@pytest.fixture(scope="module")
def electric(tmp_path_factory):
    p = tmp_path_factory.mktemp("fe") / "e.blf"
    prof, truth = make_drive(p, "electric", duration_s=200, seed=4)
    return p, prof, truth


@pytest.fixture(scope="module")
def diesel(tmp_path_factory):
    p = tmp_path_factory.mktemp("fd") / "d.blf"
    prof, truth = make_drive(p, "diesel", duration_s=200, seed=5)
    return p, prof, truth


def _rms_1s(trace, est, ref):
    """RMS difference of 1-s window means over windows where the car moves throughout [N]."""
    _, e = series_1s(trace, est)
    _, r = series_1s(trace, ref)
    _, mv = series_1s(trace, trace.moving.astype(float))
    keep = mv == 1.0
    return float(np.sqrt(np.mean((e[keep] - r[keep]) ** 2)))


def _truth_on(trace, truth):
    return np.interp(trace.t_s + trace.t0_log_s, truth.t_s, truth.f_ext_n)


def test_electric_mean_and_1s_f_ext_match_truth(electric):
    path, prof, truth = electric
    tr = forces_from_log(path, prof)
    f_true = _truth_on(tr, truth)
    mv = tr.moving
    assert tr.f_ext_n[mv].mean() == pytest.approx(f_true[mv].mean(), rel=0.01)
    assert _rms_1s(tr, tr.f_ext_n, f_true) < 0.03 * f_true[mv].mean()
    # T_ext = T_prop - T_brake - m r a holds sample by sample while moving (4.4)
    lhs = tr.t_ext_nm[mv]
    rhs = (tr.t_prop_nm - tr.t_brake_nm - tr.mass_kg * tr.wheel_radius_m * tr.accel_mps2)[mv]
    np.testing.assert_allclose(lhs, rhs, atol=1e-6)
    np.testing.assert_allclose(tr.f_ext_n, tr.t_ext_nm / tr.wheel_radius_m)
    assert tr.i_aux_a is not None and np.median(tr.i_aux_a) == pytest.approx(8.0, abs=0.2)
    assert tr.soc_logged is not None and 0.5 < tr.soc_logged[0] <= 1.0


def test_standstill_is_zero_force(electric):
    path, prof, _ = electric
    tr = forces_from_log(path, prof)
    assert np.all(tr.f_ext_n[~tr.moving] == 0.0)


def test_efficiency_in_direction_of_power_flow():
    assert prop_torque_electric(100.0, 8.0, 0.95) == pytest.approx(760.0)
    assert prop_torque_electric(-100.0, 8.0, 0.95) == pytest.approx(-800.0 / 0.95)


def test_diesel_correction_beats_raw_signal(diesel):
    path, prof, truth = diesel
    # this generator's engine has no inertia dynamics, so test the signal rules here and the
    # engine balance on its own (test_engine_balance) and on bench synth drives (benchmark)
    raw = forces_from_log(path, prof, correct_diesel=False)
    cor = forces_from_log(path, prof, engine_balance=False)
    f_true = _truth_on(cor, truth)
    rms_c = _rms_1s(cor, cor.f_ext_n, f_true)
    rms_r = _rms_1s(cor, raw.f_ext_n, f_true)
    assert rms_c < 0.6 * rms_r
    assert cor.f_ext_n[cor.moving].mean() == pytest.approx(f_true[cor.moving].mean(), rel=0.02)
    states = cor.notes["diesel_states_s"]
    assert states["clutch_pressed"] > 0 and states["slip_reconstructed"] > 0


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
    assert np.all(gr[:10] == g[1])            # locked, then the clutch opening in 2nd
    assert np.all(gr[10:30] == 0.0)           # open: no gear, the input shaft is free
    assert np.all(gr[30:40] == g[0])          # the clutch closing in 1st, which locks next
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
    from bench.estimator.offline import STANDSTILL

    st3 = np.array([STANDSTILL] * 5 + [SLIP] * 10 + [LOCKED] * 5, dtype=np.int8)
    la = shift_lookahead(st3, np.r_[np.full(15, g[0]), np.full(5, g[0] * 1.01)], np.full(20, 40.0), np.full(20, 2.0), 0.01, g,
                         j_input_kgm2=0.015)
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


def test_auto_zero_offset():
    from bench.estimator.offline import standstill_offset

    x = np.r_[np.full(200, 0.4), np.full(100, 50.0)]
    rest = np.r_[np.ones(200, bool), np.zeros(100, bool)]
    assert standstill_offset(x, rest, 0.01, 500.0) == (pytest.approx(0.4), None)
    off, why = standstill_offset(np.full(300, 12.0), np.ones(300, bool), 0.01, 500.0)
    assert off == 0.0 and "creep" in why
    assert standstill_offset(x, rest & (np.arange(300) < 50), 0.01, 500.0)[1].startswith("not applied")


def test_mass_compensation_adds_rolling_resistance(electric):
    path, prof, _ = electric
    base = drive_stats(forces_from_log(path, prof))
    comp = drive_stats(forces_from_log(path, prof, mass_compensate_kg=357.0))
    assert comp.mass_compensation_n == pytest.approx(0.013 * 9.81 * 357.0)
    assert comp.f_ext_mean_n - base.f_ext_mean_n == pytest.approx(comp.mass_compensation_n, rel=1e-6)


def test_stats_definitions(electric):
    path, prof, _ = electric
    tr = forces_from_log(path, prof)
    st = drive_stats(tr)
    mv = tr.moving
    assert st.distance_m == pytest.approx(np.trapezoid(tr.speed_mps, dx=tr.dt_s), rel=1e-6)
    assert st.sum_f_ext_mn == pytest.approx(tr.f_ext_n[mv].sum() * tr.dt_s / 0.1 / 1e6)
    assert st.v_mean_kmh == pytest.approx(tr.speed_mps[mv].mean() * 3.6)
    assert 0 < st.wheel_energy_kwh
    d = st.as_json()
    for key in ("distance_m", "v_mean_kmh", "v_median_kmh", "a_abs_mean_mps2", "f_ext_mean_n", "f_ext_median_n",
                "f_ext_per_distance_n", "sum_f_ext_mn", "wheel_energy_kwh"):
        assert isinstance(d[key], float)
    json.dumps(d)


def test_csv_columns(electric, tmp_path):
    path, prof, _ = electric
    tr = forces_from_log(path, prof)
    out = tmp_path / "f.csv"
    write_csv(tr, out, every=10)
    lines = out.read_text().splitlines()
    assert lines[0] == "time_s,distance_m,speed_kmh,accel_mps2,t_prop_nm,t_brake_nm,t_ext_nm,f_ext_n"
    assert len(lines) == 1 + math.ceil(len(tr) / 10)


def test_fuel_counter_resets():
    cum, resets = cumulative_fuel(np.array([0, 10, 25, 3, 8, 20.0]))
    assert resets == 1
    np.testing.assert_allclose(cum, [0, 10, 25, 28, 33, 45])


def test_corrupt_frames_are_counted(tmp_path):
    p = tmp_path / "c.blf"
    prof, _ = make_drive(p, "electric", duration_s=30, seed=2, corrupt_every=50)
    tr = forces_from_log(p, prof)
    assert tr.notes["decode"]["wrong_length"] > 0


def test_gap_marks_invalid(tmp_path):
    p = tmp_path / "g.blf"
    prof, _ = make_drive(p, "electric", duration_s=30, seed=2, drop={"MCU_Torque": (10.0, 12.0)})
    tr = forces_from_log(p, prof)
    assert tr.notes["stale_samples"]["motor_torque"] > 150
    assert not tr.valid[int(11.5 / tr.dt_s)]


def test_bad_parameters_and_missing_signal(tmp_path, electric):
    path, prof, _ = electric
    with pytest.raises(ParameterError, match="cutoff_hz"):
        forces_from_log(path, prof, cutoff_hz=80.0)
    p = tmp_path / "nomotor.blf"
    make_drive(p, "electric", duration_s=10, seed=2, drop={"MCU_Torque": (-1.0, 1e9)})
    with pytest.raises(RecordingError, match="motor_torque"):
        forces_from_log(p, prof)
    with pytest.raises(RecordingError):
        forces_from_log(tmp_path / "missing.blf", prof)


# ---- the profile's corrections: drag, push-out, gains (bench.codec.profile optional keys)

import dataclasses  # noqa: E402

from bench.estimator.offline import EngineGainCalibrator, MotorGainCalibrator, brake_torque_nm  # noqa: E402


@pytest.fixture(scope="module")
def electric_gain(tmp_path_factory):
    """An EV drive whose motor-torque signal reads 2 % high."""
    p = tmp_path_factory.mktemp("fg") / "g.blf"
    prof, truth = make_drive(p, "electric", duration_s=200, seed=4, motor_gain=1.02)
    return p, prof, truth


def _mean_err(tr, truth):
    f_true = _truth_on(tr, truth)
    return tr.f_ext_n[tr.moving].mean() / f_true[tr.moving].mean() - 1.0


def test_brake_torque_has_no_torque_below_the_pushout():
    assert brake_torque_nm(0.25, 64.9, 0.3) == 0.0
    assert brake_torque_nm(1.3, 64.9, 0.3) == pytest.approx(64.9)
    np.testing.assert_allclose(brake_torque_nm(np.array([0.0, 0.3, 2.3]), 10.0, 0.3), [0.0, 0.0, 20.0])
    assert brake_torque_nm(2.0, 10.0) == pytest.approx(20.0)


def test_driveline_drag_is_taken_off_by_its_amount(electric):
    path, prof, truth = electric
    assert prof.driveline_drag is not None
    tr = forces_from_log(path, prof)
    bare = forces_from_log(path, dataclasses.replace(prof, driveline_drag=None))
    mv = tr.moving
    drag_n = prof.driveline_drag.over(tr.speed_mps / prof.wheel_radius_m) / prof.wheel_radius_m
    # without the table the logged car's drag stays inside F_ext, by exactly its size
    assert (bare.f_ext_n - tr.f_ext_n)[mv].mean() == pytest.approx(drag_n[mv].mean(), rel=0.03)
    assert drag_n[mv].mean() > 3.0
    assert abs(_mean_err(tr, truth)) < 0.005
    assert tr.notes["driveline_drag_mean_nm"] > 0


def test_pushout_pressure_gives_no_brake_torque(electric):
    path, prof, truth = electric
    assert prof.brake_pushout_bar == pytest.approx(0.3)
    tr = forces_from_log(path, prof)
    no_po = forces_from_log(path, dataclasses.replace(prof, brake_pushout_bar=0.0))
    braking = tr.moving & (tr.t_brake_nm > 1.0)
    assert np.any(braking)
    # taken as torque, the push-out pressure is c·0.3 bar of brake torque too many while braking
    extra = (no_po.t_brake_nm - tr.t_brake_nm)[braking]
    assert np.median(extra) == pytest.approx(prof.brake_c_nm_per_bar * 0.3, rel=0.05)
    assert _mean_err(no_po, truth) < _mean_err(tr, truth) - 0.001


def test_motor_gain_self_calibrated_from_dc_power(electric_gain):
    path, prof, truth = electric_gain
    tr = forces_from_log(path, prof)
    cal = tr.notes["motor_gain_self_calibration"]
    assert cal["gain"] == pytest.approx(1.02, abs=0.002)
    for part in ("motoring", "regenerating", "first_half", "second_half"):
        assert cal[part] == pytest.approx(1.02, abs=0.004), part
    assert abs(_mean_err(tr, truth)) < 0.005
    raw = forces_from_log(path, prof, self_calibrate=False)
    assert "motor_gain_self_calibration" not in raw.notes
    assert _mean_err(raw, truth) > 0.01


def test_profile_torque_gain_divides_the_signal(electric_gain):
    path, prof, truth = electric_gain
    dyno = dataclasses.replace(prof, torque_gain=1.02, loss_maps=None)
    assert abs(_mean_err(forces_from_log(path, dyno), truth)) < 0.005


def test_motor_calibrator_online_matches_batch():
    """add() one sample at a time ends where fit() does (same data, no noise)."""
    prof = _fext_profile("electric")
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


def test_diesel_gearbox_drag_taken_off_while_in_gear(diesel):
    path, prof, truth = diesel
    assert prof.gearbox_drag is not None
    tr = forces_from_log(path, prof)
    bare = forces_from_log(path, dataclasses.replace(prof, gearbox_drag=None))
    diff = (bare.f_ext_n - tr.f_ext_n)[tr.moving].mean()
    assert tr.notes["gearbox_drag_mean_nm"] > 0
    assert diff == pytest.approx(tr.notes["gearbox_drag_mean_nm"] / prof.wheel_radius_m, rel=0.2)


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
