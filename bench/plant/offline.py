"""Fast offline simulation of a plant along a drive given as plain arrays.

:func:`simulate_arrays` runs the plant's step function (:func:`bench.plant.kernel.step`, looped
by :func:`bench.plant.kernel.run`) over a uniform input grid (time, reference speed, F_ext, auxiliary current) in one call, recording a
decimated history; :class:`OfflineResult` holds the energy books by component and checks that
they balance.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from bench.core.errors import ParameterError
from bench.plant import kernel
from bench.plant.params import PlantParams
from bench.plant.tables import FloatArray

#: loss categories reported (the energy balance sums exactly these)
LOSS_KEYS = (
    "motor_loss_j",
    "inverter_loss_j",
    "transmission_loss_j",
    "battery_loss_j",
    "brake_loss_j",
    "drag_loss_j",
    "aux_j",
    "engine_loss_j",
    "generator_loss_j",
    "battery_rc_loss_j",
)


@dataclass
class OfflineResult:
    """Result of one offline run: energies [J], final state, decimated history (numpy columns)."""

    energies_j: dict[str, float]
    history: dict[str, FloatArray]
    soc_initial: float
    soc_final: float
    duration_s: float
    dist_m: float
    n_steps: int
    dt_s: float
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def balance_error_j(self) -> float:
        """Chemical (+ fuel) energy in minus everything it went to [J]."""
        e = self.energies_j
        out = e["ext_work_j"] + e["kinetic_change_j"] + sum(e[k] for k in LOSS_KEYS)
        return e["batt_chem_j"] + e["fuel_j"] - out

    @property
    def balance_error_pct(self) -> float:
        """:attr:`balance_error_j` relative to the gross energy throughput [%]."""
        e = self.energies_j
        gross = abs(e["batt_chem_j"]) + e["fuel_j"] + e["regen_dc_j"] + e["motor_dc_j"]
        return 100.0 * abs(self.balance_error_j) / gross if gross > 0 else 0.0

    @property
    def speed_rms_kmh(self) -> float:
        h = self.history
        if h["t_s"].size == 0:
            return 0.0
        return float(np.sqrt(np.mean((h["v_mps"] - h["v_ref_mps"]) ** 2)) * 3.6)


def _check_inputs(
    t_s: ArrayLike, v_ref: ArrayLike, f_ext: ArrayLike, i_aux: ArrayLike | None
) -> tuple[FloatArray, FloatArray, FloatArray, float]:
    t = np.asarray(t_s, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ParameterError("simulate: t_s must be a 1-D array of at least 2 samples")
    dt_in = float(t[1] - t[0])
    if dt_in <= 0 or not np.allclose(np.diff(t), dt_in, rtol=1e-6, atol=1e-9):
        raise ParameterError("simulate: t_s must be a uniform, increasing grid")
    cols = []
    for name, a in (("v_ref_mps", v_ref), ("f_ext_n", f_ext), ("i_aux_a", i_aux)):
        a = np.zeros_like(t) if a is None else np.broadcast_to(np.asarray(a, dtype=float), t.shape)
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise ParameterError(f"simulate: {name} is NaN or infinite at sample {int(bad[0])} (t = {t[bad[0]]:.3f} s)")
        cols.append(a)
    return cols[0], cols[1], cols[2], dt_in


def at_cell_temp(params: PlantParams, temp_c: float) -> PlantParams:
    """``params`` with the battery at ``temp_c`` [°C] (R(T) and the power-limit tables follow)."""
    return dataclasses.replace(params, battery=dataclasses.replace(params.battery, cell_temp_c=float(temp_c)))


def temperature_segments(cell_temp_c: ArrayLike, dt_in: float, dt_s: float, n: int) -> list[tuple[int, float]]:
    """Where a held cell temperature changes, as ``[(first step, °C), ...]`` (the first at step 0).

    Step k runs at the temperature of input sample ``floor(k·dt_s/dt_in)``; a change takes effect at
    the first step at or after it (the kernel keeps its history rows on the global step grid, so a
    segment may start anywhere).

    :raises ParameterError: a NaN or infinite temperature (names the sample).
    """
    tc = np.asarray(cell_temp_c, dtype=float)
    bad = np.flatnonzero(~np.isfinite(tc))
    if bad.size:
        raise ParameterError(f"simulate: cell_temp_c is NaN or infinite at sample {int(bad[0])}")
    segs = [(0, float(tc[0]))]
    for j in np.flatnonzero(np.diff(tc) != 0.0) + 1:
        k = int(np.ceil(j * dt_in / dt_s - 1e-9))
        if k >= n:
            break
        temp = float(tc[j])
        if k == segs[-1][0]:
            segs[-1] = (k, temp)
        else:
            segs.append((k, temp))
    out = [segs[0]]
    for k, temp in segs[1:]:
        if temp != out[-1][1]:
            out.append((k, temp))
    return out


def simulate_arrays(
    params: PlantParams,
    t_s: ArrayLike,
    v_ref_mps: ArrayLike,
    f_ext_n: ArrayLike,
    i_aux_a: ArrayLike | None = None,
    *,
    dt_s: float = 0.01,
    record_dt_s: float = 0.1,
    soc_initial: float | None = None,
    cell_temp_c: ArrayLike | None = None,
) -> OfflineResult:
    """Drive ``params`` along ``v_ref_mps`` against ``f_ext_n`` (+ ``i_aux_a`` from the pack).

    :param t_s: uniform time grid of the inputs [s] (any start; only its spacing is used).
    :param dt_s: simulation step [s].
    :param record_dt_s: history decimation [s] (0: record nothing).
    :param cell_temp_c: the cell temperature [°C] per input sample (a held logged value), or None
        (the plant's). The drive runs in segments of constant temperature, the step function
        unchanged, the plant repacked at each (:func:`temperature_segments`); one segment is the
        same run as the plant at that temperature, to the bit.
    :raises ParameterError: non-uniform grid, NaN in an input, bad step.
    """
    if not (0 < dt_s <= 1.0):
        raise ParameterError(f"simulate: dt_s = {dt_s} must be in (0, 1] s")
    v, fe, ia, dt_in = _check_inputs(t_s, v_ref_mps, f_ext_n, i_aux_a)
    duration = (v.size - 1) * dt_in
    n = int(round(duration / dt_s))
    pk = kernel.pack(params)
    soc0 = params.battery.soc_initial if soc_initial is None else float(soc_initial)
    st = kernel.initial_state(pk, soc0)
    st[kernel.S_SPEED_MPS] = v0 = float(v[0])
    acc = np.zeros(kernel.N_ACC)
    every = max(1, int(round(record_dt_s / dt_s))) if record_dt_s else 0
    n_rows = n // every + 1 if every else 0
    if cell_temp_c is None:
        segs = [(0, pk)]
    else:
        tc = np.broadcast_to(np.asarray(cell_temp_c, dtype=float), v.shape)
        packs: dict[float, kernel.Packed] = {}  # a quantised temperature comes back: pack it once
        segs = []
        for k0, temp in temperature_segments(tc, dt_in, dt_s, n):
            if temp not in packs:
                packs[temp] = kernel.pack(at_cell_temp(params, temp))
            segs.append((k0, packs[temp]))
    rec = np.zeros((max(n_rows, 1), len(kernel.REC_NAMES)))
    rows = 0
    for q, (k0, p) in enumerate(segs):
        k1 = segs[q + 1][0] if q + 1 < len(segs) else n
        rows += kernel.run(p, st, acc, v, fe, ia, dt_in, k0 * dt_s, dt_s, k1 - k0, every, rec[rows:])
    cols = rec[:rows].T
    energies = dict(zip(kernel.ACC_NAMES, acc.tolist(), strict=True))
    v1 = float(st[kernel.S_SPEED_MPS])
    energies["kinetic_change_j"] = 0.5 * pk[kernel.P_M_EQ_KG] * (v1**2 - v0 * v0)
    hist = {k: np.ascontiguousarray(c) for k, c in zip(kernel.REC_NAMES, cols, strict=True)}
    return OfflineResult(
        energies_j=energies,
        history=hist,
        soc_initial=soc0,
        soc_final=float(st[kernel.S_SOC]),
        duration_s=n * dt_s,
        dist_m=float(st[kernel.S_DIST_M]),
        n_steps=n,
        dt_s=dt_s,
    )
