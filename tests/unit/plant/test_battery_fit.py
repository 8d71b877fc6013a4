"""Identifying the plant battery (R0 scale, RC branch) from logged voltage and current."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench.core.errors import ParameterError
from bench.plant.battery_fit import FIT_KEYS, fit_arrays, load_fit


def pack_log(
    plant,
    *,
    r0_scale,
    r1_ratio,
    tau_s,
    temp_c,
    ocv_err=lambda soc: 0.0 * soc,
    soc0=0.8,
    seed=2,
    dt=0.1,
    duration_s=1800.0,
):
    """Terminal voltage of a Thevenin pack (the plant's OCV + ``ocv_err``) under a random pulsed current."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration_s, dt)
    i = np.zeros(t.size)
    k = 0
    while k < t.size:
        n = int(rng.uniform(2, 40) / dt)
        i[k : k + n] = rng.choice([-60.0, -20.0, 0.0, 10.0, 30.0, 80.0, 140.0])
        k += n
    b = plant.battery
    r0 = float(b.r_cell_ohm(temp_c)) * b.cells_series / b.cells_parallel * r0_scale
    e = math.exp(-dt / tau_s)
    v_rc = np.zeros(t.size)
    for k in range(1, t.size):
        v_rc[k] = v_rc[k - 1] * e + r1_ratio * r0 * (1 - e) * i[k - 1]
    charge = np.concatenate([[0.0], np.cumsum(0.5 * (i[1:] + i[:-1]) * dt)])
    soc = soc0 - charge / (b.capacity_ah * 3600.0)
    v = b.ocv_v(soc) + ocv_err(soc) - r0 * i - v_rc
    return t, v, i


def test_recovers_a_known_pack(c30):
    t, v, i = pack_log(c30, r0_scale=1.15, r1_ratio=0.45, tau_s=25.0, temp_c=12.0)
    f = fit_arrays(t, v, i, np.full(t.size, 12.0), 0.8, c30, source="synthetic")
    assert f.r0_scale == pytest.approx(1.15, rel=1e-3)
    assert f.rc_r1_ratio == pytest.approx(0.45, rel=1e-3)
    assert f.rc_tau_s == pytest.approx(25.0, rel=1e-2)
    assert f.rms_v < 1e-3 < f.rms_r_only_v
    assert f.temp_c == 12.0
    assert set(f.overrides()) == {f"battery.{k}" for k in FIT_KEYS}


def test_ocv_shape_and_initial_soc_error_stay_out_of_the_resistances(c30):
    # a real OCV is not (2.15): a smooth curve off it and a BMS start SOC 1 % off only move the nuisance terms
    err = lambda soc: -0.9 + 6.0 * (soc - 0.8) ** 2  # noqa: E731
    t, v, i = pack_log(c30, r0_scale=0.9, r1_ratio=0.6, tau_s=40.0, temp_c=20.0, ocv_err=err)
    f = fit_arrays(t, v, i, 20.0, 0.81, c30)
    assert f.r0_scale == pytest.approx(0.9, rel=0.01)
    assert f.rc_r1_ratio == pytest.approx(0.6, rel=0.03)
    assert f.rc_tau_s == pytest.approx(40.0, rel=0.05)
    assert f.ocv_offset_v == pytest.approx(-0.9 - c30.battery.dod_fact_v * 0.01, abs=0.3)  # (+ the curve's mean)


def test_the_fit_file_round_trips_into_plant_overrides(c30, tmp_path):
    t, v, i = pack_log(c30, r0_scale=1.1, r1_ratio=0.5, tau_s=30.0, temp_c=18.0, duration_s=900.0)
    f = fit_arrays(t, v, i, 18.0, 0.8, c30)
    p = tmp_path / "pack.yaml"
    f.write(p)
    ov = load_fit(p)
    assert ov == pytest.approx(f.overrides(), rel=1e-5)
    b = c30.with_overrides(ov).battery
    assert b.rc_tau_s == pytest.approx(f.rc_tau_s, rel=1e-5)
    assert b.r_pack_ohm == pytest.approx(
        c30.with_overrides({"battery.cell_temp_c": 25.0}).battery.r_pack_ohm * f.r0_scale, rel=1e-5
    )


@pytest.mark.parametrize(
    "text, match",
    [
        ("format: other/1\nbattery: {r0_scale: 1}\n", "key 'format' must be"),
        ("format: xev-bench-battery-fit/1\n", "missing section 'battery'"),
        ("format: xev-bench-battery-fit/1\nbattery: {r0: 1}\n", r"battery.r0: unknown key"),
        ("format: xev-bench-battery-fit/1\nbattery: {rc_tau_s: .nan}\n", r"battery.rc_tau_s: must be a finite number"),
        ("format: [\n", r"pack.yaml:\d+: invalid YAML"),
    ],
)
def test_bad_fit_files_named(tmp_path, text, match):
    p = tmp_path / "pack.yaml"
    p.write_text(text)
    with pytest.raises(ParameterError, match=match):
        load_fit(p)


def test_unidentifiable_logs_refused(c30):
    t = np.arange(0.0, 100.0, 0.1)
    with pytest.raises(ParameterError, match="varies too little"):
        fit_arrays(t, np.full(t.size, 370.0), np.full(t.size, 10.0), 20.0, 0.8, c30, source="flat.blf")
    with pytest.raises(ParameterError, match="NaN almost everywhere"):
        fit_arrays(t, np.full(t.size, np.nan), np.ones(t.size), 20.0, 0.8, c30)
    with pytest.raises(ParameterError, match="non-physical"):
        tt, v, i = pack_log(c30, r0_scale=1.0, r1_ratio=0.5, tau_s=30.0, temp_c=20.0, duration_s=600.0)
        fit_arrays(tt, v, -i, 20.0, 0.8, c30)  # current sign reversed


def test_a_temperature_per_sample_is_followed_through_r_of_t(c30):
    # the pack warms 10 -> 20 degC over the log: R0(t), R1(t) follow the table; the fit gives the mean's
    b = c30.battery
    t, _, i = pack_log(c30, r0_scale=1.0, r1_ratio=0.5, tau_s=30.0, temp_c=15.0)
    temp = 10.0 + 10.0 * t / t[-1]
    r0 = 1.1 * np.asarray(b.r_cell_ohm(temp)) * b.cells_series / b.cells_parallel
    e = math.exp(-0.1 / 30.0)
    v_rc = np.zeros(t.size)
    for k in range(1, t.size):
        v_rc[k] = v_rc[k - 1] * e + 0.5 * r0[k - 1] * (1 - e) * i[k - 1]
    charge = np.concatenate([[0.0], np.cumsum(0.5 * (i[1:] + i[:-1]) * 0.1)])
    v = b.ocv_v(0.8 - charge / (b.capacity_ah * 3600.0)) - r0 * i - v_rc
    f = fit_arrays(t, v, i, temp, 0.8, c30)
    assert f.temp_c == pytest.approx(15.0, abs=0.01)
    assert f.r0_scale == pytest.approx(1.1, rel=2e-3)
    assert f.rc_r1_ratio == pytest.approx(0.5, rel=0.02)
    const = fit_arrays(t, v, i, float(np.mean(temp)), 0.8, c30)  # one temperature for the log fits worse
    assert f.rms_v < 0.5 * const.rms_v
