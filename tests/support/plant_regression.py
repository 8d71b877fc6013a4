"""The plant's regression figures: six drives × three plants, the batch engine and the real-time step.

``python tests/support/plant_regression.py`` writes ``tests/data/plant_regression.json``;
``tests/unit/plant/test_regression.py`` recomputes the figures and compares them with it. The
inputs are each recording's ground truth (``recordings/<drive>.truth.npz``: the reference speed,
the true F_ext and, for the electric drives, the auxiliary current ``i_batt − i_inv``), not an
estimate from the log, so the figures change only when the plant does.

The figures were stored before the plant's step became one function (issue 17): they pin the
results of the step as it was.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "tests" / "data" / "plant_regression.json"
DRIVES = ("N", "N1", "N2", "S", "S1", "S2")
PLANTS = ("c30_electric", "c30_range_extender", "v60_ev")
#: the short drives: the first SHORT_S seconds of each (the pure-Python fallback's check)
SHORT_S = 120.0


def drive_inputs(drive: str, duration_s: float | None = None) -> tuple[np.ndarray, ...]:
    """``(t [s], v_ref [m/s], F_ext [N], i_aux [A])`` of a recording's ground truth (cut to ``duration_s``)."""
    d = np.load(ROOT / "recordings" / f"{drive}.truth.npz")
    t = np.asarray(d["t"], dtype=float)
    t = t - t[0]
    v = np.asarray(d["v"], dtype=float)
    f = np.asarray(d["f_ext"], dtype=float)
    if "i_batt" in d.files and "i_inv" in d.files:
        ia = np.asarray(d["i_batt"], dtype=float) - np.asarray(d["i_inv"], dtype=float)
    else:
        ia = np.zeros_like(t)
    # the truth grid is 0.1 s; make it exactly uniform (the plant wants a uniform grid)
    dt_in = float(np.round(np.median(np.diff(t)), 6))
    t = np.arange(t.size) * dt_in
    if duration_s is not None:
        k = int(round(duration_s / dt_in)) + 1
        t, v, f, ia = t[:k], v[:k], f[:k], ia[:k]
    return t, v, f, ia


def offline_figures(drive: str, plant: str, duration_s: float | None = None) -> dict[str, float]:
    """One drive on one plant (:func:`bench.plant.offline.simulate_arrays`, 10 ms steps)."""
    from bench.plant.offline import simulate_arrays
    from bench.plant.params import load_plant

    t, v, f, ia = drive_inputs(drive, duration_s)
    r = simulate_arrays(load_plant(plant), t, v, f, ia, dt_s=0.01, record_dt_s=0.1)
    out = {k: float(x) for k, x in r.energies_j.items()}
    out.update(
        soc_initial=float(r.soc_initial),
        soc_final=float(r.soc_final),
        delta_soc=float(r.soc_initial - r.soc_final),
        speed_rms_kmh=float(r.speed_rms_kmh),
        dist_m=float(r.dist_m),
        n_steps=float(r.n_steps),
        history_rows=float(r.history["t_s"].size),
        history_v_mps_sum=float(np.sum(r.history["v_mps"])),
        history_i_batt_a_sum=float(np.sum(r.history["i_batt_a"])),
    )
    return out


def batch_variants() -> list[Any]:
    from bench.plant.params import load_plant

    c30 = load_plant("c30_electric")
    return [
        c30,
        c30.with_overrides({"chassis.mass_extra_kg": 250.0}),
        c30.with_overrides({"motor.torque_scale": 0.8}),
        c30.with_overrides({"battery.r0_scale": 1.5, "battery.rc_r1_ratio": 0.4, "battery.rc_tau_s": 30.0}),
        load_plant("c30_range_extender"),
    ]


def batch_figures(engine: str | None) -> dict[str, list[float]]:
    """Five variants along the first 300 s of drive N (:func:`bench.plant.batch.simulate_batch`, 10 ms)."""
    from bench.plant.batch import simulate_batch

    t, v, f, ia = drive_inputs("N", 300.0)
    kw = {} if engine is None else {"engine": engine}
    b = simulate_batch(batch_variants(), t, v, f, ia, dt_s=0.01, soc_initial=0.7, **kw)
    out = {k: [float(x) for x in a] for k, a in b.energies_j.items()}
    out["soc_final"] = [float(x) for x in b.soc_final]
    out["dist_m"] = [float(x) for x in b.dist_m]
    out["speed_rms_kmh"] = [float(x) for x in b.speed_rms_kmh]
    return out


def realtime_figures() -> dict[str, dict[str, float]]:
    """The real-time step (:class:`bench.plant.model.Plant`) over the first 200 s of drive N at 10 ms:
    plain, with an external BMS's limits, with an external inverter, and with safe steps."""
    from bench.hil.hil_plant import HilPlant
    from bench.plant.external import BatteryLimits, MotorActuals
    from bench.plant.model import Plant
    from bench.plant.params import load_plant

    t, v, f, ia = drive_inputs("N", 200.0)
    p = load_plant("c30_electric")
    n = int(round(t[-1] / 0.01))
    ts = np.arange(n) * 0.01
    vr, fe, iax = (np.interp(ts, t, x).tolist() for x in (v, f, ia))
    out: dict[str, dict[str, float]] = {}
    limits = BatteryLimits(max_discharge_w=30e3, max_charge_w=12e3, max_discharge_a=120.0, max_charge_a=60.0)
    for case in ("plain", "bms", "inverter", "safe"):
        pl = Plant(p, record_every=10)
        hp = HilPlant(pl, external_motor=True)
        req = 0.0
        for k in range(n):
            if case == "plain":
                s = pl.step(0.01, vr[k], fe[k], iax[k])
            elif case == "bms":
                s = pl.step(0.01, vr[k], fe[k], iax[k], limits=limits)
            elif case == "inverter":
                # an inverter that gives 97 % of the torque asked one step late and draws 6 % above the shaft power
                st = pl.state
                w = st.motor_speed_radps
                tq = 0.97 * req
                i_dc = (tq * w * (1.06 if tq >= 0 else 0.94)) / max(st.v_batt_v, 1.0)
                s = pl.step(0.01, vr[k], fe[k], iax[k], motor=MotorActuals(tq, w * 30.0 / np.pi, i_dc))
                req = pl.torque_request_nm
            else:
                s = pl.safe_step(0.01) if 5000 <= k < 5300 else pl.step(0.01, vr[k], fe[k], iax[k])
        fig = {k: float(x) for k, x in pl.energies_j.items()}
        fig.update(
            soc=float(s.soc),
            v_mps=float(s.v_mps),
            v_batt_v=float(s.v_batt_v),
            i_batt_a=float(s.i_batt_a),
            t_motor_nm=float(s.t_motor_nm),
            dist_m=float(s.dist_m),
            torque_request_nm=float(pl.torque_request_nm),
            rec_v_mps_sum=float(np.sum(pl.recorded()["v_mps"])),
            rec_i_batt_a_sum=float(np.sum(pl.recorded()["i_batt_a"])),
        )
        sig = hp.signals()
        fig["signal_torque_req_nm"] = float(sig.torque_req_nm)
        out[case] = fig
    return out


def all_figures(full: bool = True) -> dict[str, Any]:
    offline = {}
    short = {}
    for d in DRIVES:
        for pl in PLANTS:
            if full:
                offline[f"{d}/{pl}"] = offline_figures(d, pl)
            short[f"{d}/{pl}"] = offline_figures(d, pl, SHORT_S)
    return {
        "about": (
            "regression figures of the plant (tests/support/plant_regression.py): energies [J], SOC, "
            "speed RMS [km/h], distance [m] of six drives x three plants at 10 ms (the recordings' ground "
            "truth as input), their first 120 s, a batch of five variants and the real-time step"
        ),
        "offline": offline,
        "offline_short": short,
        "batch": batch_figures(None),
        "realtime": realtime_figures(),
    }


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    figs = all_figures()
    OUT.write_text(json.dumps(figs, indent=1, sort_keys=True) + "\n")
    print(f"wrote {OUT.relative_to(ROOT)}")
