"""Regression figures on the committed thesis drives (recordings/) against their ground truth."""

from __future__ import annotations

import datetime
import itertools
import json

import numpy as np
import pytest

from bench.codec.profile import load_profile
from bench.estimator.drivestats import series_1s
from bench.estimator.fext import DriveInertia
from bench.estimator.offline import forces_from_log
from bench.estimator.realtime import RealtimeEstimator, run_on_frames
from bench.recording.reader import read_log
from fext_synth import ROOT

REC = ROOT / "recordings"
INERTIA = {"electric": DriveInertia(3.6, 0.041), "diesel": DriveInertia(3.0, 0.20, 0.015)}  # the profiles' inertia_kgm2


def _load(name):
    if not (REC / f"{name}.blf").exists():
        pytest.skip(f"recordings/{name}.blf not present")
    tj = json.loads((REC / f"{name}.truth.json").read_text())
    return tj, np.load(REC / f"{name}.truth.npz"), load_profile(ROOT / "dbc" / f"c30_{tj['vehicle']}.yaml")


def _errors(trace, tj, npz):
    t0 = datetime.datetime.fromisoformat(tj["start_utc"].replace("Z", "+00:00")).timestamp()
    f_true = np.interp(trace.t_s + trace.t0_log_s - t0, npz["t"], npz["f_ext"])
    mv = trace.moving
    _, e = series_1s(trace)
    _, t = series_1s(trace, f_true)
    _, m = series_1s(trace, mv.astype(float))
    keep = m == 1.0
    mean_t = f_true[mv].mean()
    return 100 * (trace.f_ext_n[mv].mean() / mean_t - 1), 100 * np.sqrt(np.mean((e[keep] - t[keep]) ** 2)) / mean_t


@pytest.mark.slow
def test_electric_drive_against_truth():
    tj, npz, prof = _load("S")
    mean_err, rms = _errors(forces_from_log(REC / "S.blf", prof, inertia=INERTIA["electric"]), tj, npz)
    # measured 2026-12-15: +0.01 %, 1.3 % (drag, push-out, gain fitted from V·I); 2026-12-14: +1.2 %, 3.8 %
    assert abs(mean_err) < 1.0 and rms < 3.0


@pytest.mark.slow
def test_diesel_drive_against_truth():
    tj, npz, prof = _load("S2")
    mean_err, rms = _errors(forces_from_log(REC / "S2.blf", prof, inertia=INERTIA["diesel"]), tj, npz)
    raw_err, raw_rms = _errors(
        forces_from_log(REC / "S2.blf", prof, correct_diesel=False, auto_zero=False, inertia=DriveInertia()), tj, npz
    )
    causal_err, causal_rms = _errors(
        forces_from_log(REC / "S2.blf", prof, inertia=INERTIA["diesel"], lookahead_shifts=False), tj, npz
    )
    # measured 2026-12-15 (S2 with the free-running input shaft): −1.0 % / 2.8 % with the shift
    # look-ahead, −0.6 % / 6.4 % with the causal rules alone; raw signal over +20 % / 60 %
    assert abs(mean_err) < 2.0 and rms < 4.0
    assert causal_rms > 1.5 * rms
    assert raw_rms > 2 * rms and abs(raw_err) > 2 * abs(mean_err)


@pytest.mark.slow
def test_realtime_matches_offline_on_a_real_drive():
    _, _, prof = _load("S")
    frames = list(
        itertools.takewhile(
            lambda m, t0=[None]: (
                t0.__setitem__(0, t0[0] if t0[0] is not None else m.timestamp) or m.timestamp - t0[0] < 120.0
            ),
            read_log(REC / "S.blf"),
        )
    )
    off = forces_from_log(REC / "S.blf", prof, inertia=INERTIA["electric"])
    est = RealtimeEstimator(prof, inertia=INERTIA["electric"])
    t, f, v, ok = run_on_frames(iter(frames), est)
    sel = ok & (v > 1.0)
    f_off = np.interp(t - est.delay_s - off.t0_log_s, off.t_s, off.f_ext_n)
    assert f[sel].mean() == pytest.approx(f_off[sel].mean(), rel=0.01)
    assert est.counts.stale_events == {r: 0 for r in est.needed}


def test_electric_trace_carries_the_logged_cell_temperature(root):
    """The C30 Electric profile's batt_temp role (BMS_Pack.BattTempMax) reaches the trace, held per sample."""
    from bench.codec.profile import load_profile
    from bench.estimator.offline import forces_from_log

    tr = forces_from_log([root / "recordings" / "N.blf"], load_profile(root / "dbc" / "c30_electric.yaml"))
    temp = tr.batt_temp_logged_c
    assert temp is not None and temp.shape == tr.t_s.shape
    assert np.all(np.isfinite(temp))
    # the synthetic N drive's pack sits ~8 K above a mild morning; BattTempMax has 1 degC steps
    assert 5.0 < float(temp.mean()) < 35.0
    assert np.allclose(temp, np.round(temp))


@pytest.mark.slow
def test_the_profiles_inertias_are_the_default(root):
    """With no inertia given, forces_from_log and the real-time estimator take the profile's."""
    for kind in ("electric", "diesel"):
        prof = load_profile(root / "dbc" / f"c30_{kind}.yaml")
        assert DriveInertia.of(prof) == INERTIA[kind]
    prof = load_profile(root / "dbc" / "c30_electric.yaml")
    a = forces_from_log(REC / "N.blf", prof)
    b = forces_from_log(REC / "N.blf", prof, inertia=INERTIA["electric"])
    c = forces_from_log(REC / "N.blf", prof, inertia=DriveInertia())
    assert np.array_equal(a.f_ext_n, b.f_ext_n) and not np.array_equal(a.f_ext_n, c.f_ext_n)
    assert a.notes["effective_mass_kg"] == b.notes["effective_mass_kg"] > c.notes["effective_mass_kg"]
    assert RealtimeEstimator(prof).m_eff == RealtimeEstimator(prof, inertia=INERTIA["electric"]).m_eff


@pytest.mark.slow
def test_engine_gain_over_the_cars_drives_and_as_the_profiles_torque_gain(root, capsys):
    """bench fit-gain: every drive's clutch-open samples in one regression; a given torque_gain is used as is."""
    import dataclasses

    from bench.cli import main
    from bench.estimator.calibration import engine_gain_from_logs

    prof = load_profile(root / "dbc" / "c30_diesel.yaml")
    recs = [REC / "N1.blf", REC / "S2.blf"]
    fit = engine_gain_from_logs(recs, prof)
    per = fit["drives"]
    assert fit["samples"] == sum(d["samples"] for d in per.values())
    w = sum(d["gain"] * d["samples"] for d in per.values()) / fit["samples"]
    assert fit["torque_gain"] == pytest.approx(w, rel=0.005)
    assert main(["fit-gain", *map(str, recs), "--vehicle", str(root / "dbc" / "c30_diesel.yaml")]) == 0
    assert f"torque_gain: {fit['torque_gain']}" in capsys.readouterr().out
    # the profile's torque_gain is the calibration: no per-drive fit, the signal divided by it
    given = dataclasses.replace(prof, torque_gain=fit["torque_gain"], torque_gain_given=True)
    tr = forces_from_log(REC / "S2.blf", given)
    assert "engine_gain_self_calibration" not in tr.notes
    assert RealtimeEstimator(given).engine_calibrator is None
    # an electric profile is refused in one line
    assert main(["fit-gain", str(REC / "N.blf"), "--vehicle", str(root / "dbc" / "c30_electric.yaml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs a diesel profile" in err[0]
