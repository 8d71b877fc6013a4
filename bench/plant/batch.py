"""Many plant variants along one drive at once: :func:`bench.plant.kernel.run_batch`.

Every variant runs the plant's one step function (:func:`bench.plant.kernel.step`); compiled,
the variants are spread over the cores (numba ``prange``), so a batch costs what its variants
cost one by one divided by the cores numba may use. Variants may differ in anything: plant,
component files, scalars and table values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from bench.core.errors import ParameterError
from bench.plant import kernel
from bench.plant.offline import _check_inputs, at_cell_temp, temperature_segments
from bench.plant.params import PlantParams
from bench.plant.tables import FloatArray


@dataclass
class BatchResult:
    """Per-variant final figures (arrays of length N)."""

    energies_j: dict[str, FloatArray]
    soc_initial: FloatArray
    soc_final: FloatArray
    dist_m: FloatArray
    speed_rms_kmh: FloatArray
    n_steps: int
    dt_s: float

    @property
    def balance_error_pct(self) -> FloatArray:
        from bench.plant.offline import LOSS_KEYS

        e = self.energies_j
        out = e["ext_work_j"] + e["kinetic_change_j"] + sum(e[k] for k in LOSS_KEYS)
        gross = np.abs(e["batt_chem_j"]) + e["fuel_j"] + e["regen_dc_j"] + e["motor_dc_j"]
        pct: FloatArray = 100.0 * np.abs(e["batt_chem_j"] + e["fuel_j"] - out) / np.where(gross > 0, gross, 1.0)
        return pct


def simulate_batch(
    variants: list[PlantParams],
    t_s: ArrayLike,
    v_ref_mps: ArrayLike,
    f_ext_n: ArrayLike,
    i_aux_a: ArrayLike | None = None,
    *,
    dt_s: float = 0.01,
    soc_initial: ArrayLike | None = None,
    cell_temp_c: ArrayLike | None = None,
) -> BatchResult:
    """Simulate every plant in ``variants`` along the same drive; figures per variant.

    Each variant's figures are those :func:`bench.plant.offline.simulate_arrays` gives it alone
    (the same step function), with ``speed_rms_kmh`` over every step.

    :param soc_initial: start SOC, one number or one per variant (default: each plant's).
    :param cell_temp_c: the cell temperature [°C] per input sample for every variant (a held
        logged value), or None (each plant's); as :func:`bench.plant.offline.simulate_arrays`.
    :raises ParameterError: as :func:`bench.plant.offline.simulate_arrays`.
    """
    if not variants:
        raise ParameterError("batch: no variants")
    if not (0 < dt_s <= 1.0):
        raise ParameterError(f"batch: dt_s = {dt_s} must be in (0, 1] s")
    vr_in, fe_in, ia_in, dt_in = _check_inputs(t_s, v_ref_mps, f_ext_n, i_aux_a)
    n = int(round((vr_in.size - 1) * dt_in / dt_s))
    N = len(variants)
    packed: dict[tuple[int, float | None], kernel.Packed] = {}  # a variant listed several times is packed once

    def packs(temp: float | None) -> list[kernel.Packed]:
        out = []
        for p in variants:
            key = (id(p), temp)
            if key not in packed:
                packed[key] = kernel.pack(p if temp is None else at_cell_temp(p, temp))
            out.append(packed[key])
        return out

    if cell_temp_c is None:
        segs = [(0, packs(None))]
    else:
        tc = np.broadcast_to(np.asarray(cell_temp_c, dtype=float), vr_in.shape)
        segs = [(k0, packs(temp)) for k0, temp in temperature_segments(tc, dt_in, dt_s, n)]
    if soc_initial is None:
        soc0 = np.array([p.battery.soc_initial for p in variants], dtype=float)
    else:
        soc0 = np.broadcast_to(np.asarray(soc_initial, dtype=float), (N,)).astype(float)
    st = np.stack([kernel.initial_state(pk, float(s)) for pk, s in zip(segs[0][1], soc0, strict=True)])
    st[:, kernel.S_SPEED_MPS] = v0 = float(vr_in[0])
    acc = np.zeros((N, kernel.N_ACC))
    for q, (k0, pks) in enumerate(segs):
        k1 = segs[q + 1][0] if q + 1 < len(segs) else n
        kernel.run_batch(pks, st, acc, vr_in, fe_in, ia_in, dt_in, k0 * dt_s, dt_s, k1 - k0)
    energies = {k: acc[:, i].copy() for i, k in enumerate(kernel.ACC_NAMES)}
    m_eq = np.array([pk[kernel.P_M_EQ_KG] for pk in segs[0][1]])
    v1 = st[:, kernel.S_SPEED_MPS]
    energies["kinetic_change_j"] = 0.5 * m_eq * (v1**2 - v0 * v0)
    return BatchResult(
        energies_j=energies,
        soc_initial=soc0,
        soc_final=st[:, kernel.S_SOC].copy(),
        dist_m=st[:, kernel.S_DIST_M].copy(),
        speed_rms_kmh=np.sqrt(st[:, kernel.S_SPEED_ERR2_SUM] / max(n, 1)) * 3.6,
        n_steps=n,
        dt_s=dt_s,
    )
