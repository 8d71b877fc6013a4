"""The plant at a logged cell temperature that changes along the drive (segments of constant temperature)."""

from __future__ import annotations

import numpy as np
import pytest

from bench.core.errors import ParameterError
from bench.plant import kernel
from bench.plant.batch import simulate_batch
from bench.plant.offline import at_cell_temp, simulate_arrays, temperature_segments
from plain_kernel import plain_kernel
from plant_files import cycle

RC = {"battery.rc_r1_ratio": 0.5, "battery.rc_tau_s": 30.0}


def drive(duration_s=90.0, dt=0.1):
    return cycle(duration_s, 30.0, 15.0, 2.5, 30.0, 4.0, f_extra_n=600.0, dt=dt)


def test_segments_where_the_held_temperature_changes():
    tc = np.array([19.0] * 10 + [20.0] * 3 + [19.0] * 2 + [21.0] * 5)  # inputs every 0.1 s
    assert temperature_segments(tc, 0.1, 0.01, 200) == [(0, 19.0), (100, 20.0), (130, 19.0), (150, 21.0)]
    assert temperature_segments(np.full(5, 25.0), 0.1, 0.01, 40) == [(0, 25.0)]
    with pytest.raises(ParameterError, match="cell_temp_c is NaN or infinite at sample 3"):
        temperature_segments(np.array([20.0, 20.0, 20.0, np.nan]), 0.1, 0.01, 30)


def test_history_decimation_does_not_move_a_temperature_change(c30):
    """A change off the history's grid takes effect at its own step whatever record_dt_s is."""
    p = c30.with_overrides(RC)
    t = np.arange(0.0, 16.0, 0.001)  # inputs every 1 ms: the change at 8.033 s falls between rows
    v = np.where(t < 8.0, np.minimum(t * 2.5, 20.0), np.maximum(20.0 - (t - 8.0) * 3.0, 0.0))
    f = np.where(v > 0.05, 850.0 + 0.4 * v * v, 0.0)
    tc = np.where(t < 8.033, 0.0, 40.0)
    runs = [
        simulate_arrays(p, t, v, f, 5.0, soc_initial=0.6, dt_s=0.001, record_dt_s=rd, cell_temp_c=tc)
        for rd in (0.1, 0.01, 0.0)
    ]
    b = simulate_batch([p], t, v, f, 5.0, soc_initial=0.6, dt_s=0.001, cell_temp_c=tc)
    for r in runs[1:]:
        assert r.soc_final == runs[0].soc_final and r.energies_j == runs[0].energies_j
    assert b.soc_final[0] == pytest.approx(runs[0].soc_final, abs=1e-12)
    assert b.energies_j["battery_loss_j"][0] == pytest.approx(runs[0].energies_j["battery_loss_j"], rel=1e-9)
    # the rows stay on the global grid of record_dt_s
    assert np.allclose(np.diff(runs[0].history["t_s"]), 0.1) and np.allclose(runs[0].history["t_s"][0], 0.001)


def test_a_constant_series_is_the_plant_at_that_temperature(c30):
    p = c30.with_overrides(RC)
    t, v, f = drive()
    a = simulate_arrays(at_cell_temp(p, 17.0), t, v, f, 5.0, soc_initial=0.6)
    b = simulate_arrays(p, t, v, f, 5.0, soc_initial=0.6, cell_temp_c=np.full(t.size, 17.0))
    assert a.soc_final == b.soc_final and a.energies_j == b.energies_j
    assert all(np.array_equal(a.history[k], b.history[k]) for k in a.history)


def test_each_step_runs_at_its_samples_temperature(c30):
    # reference: one kernel call per step with the plant packed at that step's held temperature
    p = c30.with_overrides(RC)
    t, v, f = drive(60.0)
    tc = np.where(t < 20.0, 5.0, np.where(t < 41.05, 15.0, 30.0))
    dt = 0.01
    r = simulate_arrays(p, t, v, f, 5.0, soc_initial=0.6, dt_s=dt, record_dt_s=dt, cell_temp_c=tc)
    packs = {x: kernel.pack(at_cell_temp(p, x)) for x in (5.0, 15.0, 30.0)}
    st = kernel.initial_state(packs[5.0], 0.6)
    st[kernel.S_SPEED_MPS] = v[0]
    acc = np.zeros(kernel.N_ACC)
    il = np.full(t.size, 5.0)
    no_rec = np.zeros((1, len(kernel.REC_NAMES)))
    for k in range(r.n_steps):
        kernel.run(packs[float(tc[int(k * dt / 0.1 + 1e-9)])], st, acc, v, f, il, 0.1, k * dt, dt, 1, 0, no_rec)
    assert r.soc_final == pytest.approx(st[kernel.S_SOC], abs=1e-12)
    for name, x in zip(kernel.ACC_NAMES, acc):
        assert r.energies_j[name] == pytest.approx(x, rel=1e-9, abs=1e-6), name
    assert r.balance_error_pct < 1e-9
    # the cold start shows: more i²R per ampere in the first 20 s than at 30 °C
    assert packs[5.0][kernel.P_R_PACK_OHM] > 1.2 * packs[30.0][kernel.P_R_PACK_OHM]


def test_batch_with_a_temperature_series_same_as_scalar(c30):
    variants = [c30, c30.with_overrides(RC), c30.with_overrides({"motor.torque_scale": 2.0})]
    t, v, f = drive()
    tc = np.where(t < 30.0, -5.0, np.where(t < 55.0, 10.0, 25.0))  # cold limits bind early
    b = simulate_batch(variants, t, v, f, 6.0, soc_initial=0.6, dt_s=0.02, cell_temp_c=tc)
    for j, p in enumerate(variants):
        r = simulate_arrays(p, t, v, f, 6.0, soc_initial=0.6, dt_s=0.02, cell_temp_c=tc)
        assert b.soc_final[j] == pytest.approx(r.soc_final, abs=1e-12)
        for k in kernel.ACC_NAMES:
            assert b.energies_j[k][j] == pytest.approx(r.energies_j[k], rel=1e-9, abs=1e-6), k
    assert b.balance_error_pct.max() < 1e-6


def test_compiled_and_plain_python_with_a_temperature_series(c30):
    p = c30.with_overrides(RC)
    t, v, f = drive()
    tc = np.where(t < 45.0, 10.0, 20.0)
    a = simulate_arrays(p, t, v, f, 6.0, soc_initial=0.6, cell_temp_c=tc)
    nb = simulate_batch([p, c30], t, v, f, 6.0, soc_initial=0.6, cell_temp_c=tc)
    with plain_kernel():
        b = simulate_arrays(p, t, v, f, 6.0, soc_initial=0.6, cell_temp_c=tc)
        pb = simulate_batch([p, c30], t, v, f, 6.0, soc_initial=0.6, cell_temp_c=tc)
    assert b.soc_final == a.soc_final and b.energies_j == a.energies_j
    assert np.array_equal(a.history["v_batt_v"], b.history["v_batt_v"])
    assert np.array_equal(nb.soc_final, pb.soc_final)
    assert nb.soc_final[0] == pytest.approx(a.soc_final, abs=1e-12)
