"""Many plant variants along one drive at once: the step equations of :mod:`bench.plant.kernel`, vectorised.

Each numpy operation works on all N variants (different plants or parameter overrides), so the
per-step interpreter cost is shared: ~100 array operations per step whatever N is. The
equations are those of :func:`bench.plant.kernel.run`, branch for branch (``np.where``);
tests check both give the same results. Variants must share table grids (the same component
files, scaled or not); they may differ in every scalar parameter and in table values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bench.errors import ParameterError
from bench.plant import kernel
from bench.plant.offline import _check_inputs
from bench.plant.params import PlantParams

_SCALARS = ("kp", "ki", "r_wheel", "m_eq", "f_brake_max", "ratio", "w_cut", "vmax", "dod", "r_pack", "q_as",
            "soc_min", "soc_max", "i_dis_max", "i_chg_max", "regen_full", "regen_none", "gen_present", "gen_soc_on",
            "gen_soc_off", "gen_pe", "gen_pm", "gen_fuel_gps", "gen_lhv")
_T2 = ("ttrac", "treg", "lmot", "linv")
_T1 = ("pdis", "pchg", "eta", "drag")


@dataclass
class BatchResult:
    """Per-variant final figures (arrays of length N)."""

    energies_j: dict[str, np.ndarray]
    soc_initial: np.ndarray
    soc_final: np.ndarray
    dist_m: np.ndarray
    speed_rms_kmh: np.ndarray
    n_steps: int
    dt_s: float

    @property
    def balance_error_pct(self) -> np.ndarray:
        from bench.plant.offline import LOSS_KEYS

        e = self.energies_j
        out = e["ext_work_j"] + e["kinetic_change_j"] + sum(e[k] for k in LOSS_KEYS)
        gross = np.abs(e["batt_chem_j"]) + e["fuel_j"] + e["regen_dc_j"] + e["motor_dc_j"]
        return 100.0 * np.abs(e["batt_chem_j"] + e["fuel_j"] - out) / np.where(gross > 0, gross, 1.0)


def _dedupe(values: list[tuple], size: int) -> tuple[np.ndarray, np.ndarray]:
    """One flat copy of each distinct table and each variant's offset into it (shared tables stay in cache)."""
    ids: dict[tuple, int] = {}
    off = np.empty(len(values), dtype=np.intp)
    for n, vals in enumerate(values):
        off[n] = ids.setdefault(vals, len(ids)) * size
    flat = np.empty(len(ids) * size)
    for vals, k in ids.items():
        flat[k * size:(k + 1) * size] = vals
    return flat, off


class _T2v:
    def __init__(self, tabs: list[tuple], name: str) -> None:
        grid = {t[:6] for t in tabs}
        if len(grid) != 1:
            raise ParameterError(f"batch: variants use different '{name}' table grids; simulate them in separate batches")
        self.x0, self.ix, self.nx, self.y0, self.iy, self.ny = tabs[0][:6]
        self.hi_x = self.nx - 1.000000001
        self.hi_y = self.ny - 1.000000001
        self.v, self.off = _dedupe([t[6] for t in tabs], self.nx * self.ny)

    def __call__(self, x, y):
        fx = (x - self.x0) * self.ix
        np.clip(fx, 0.0, self.hi_x, out=fx)
        fy = (y - self.y0) * self.iy
        np.clip(fy, 0.0, self.hi_y, out=fy)
        i = fx.astype(np.intp)
        j = fy.astype(np.intp)
        fx -= i
        fy -= j
        k = i * self.ny
        k += j
        k += self.off
        v = self.v
        z00 = v.take(k)
        z01 = v.take(k + 1)
        k += self.ny
        z10 = v.take(k)
        z11 = v.take(k + 1)
        lo = z00 + fy * (z01 - z00)
        return lo + fx * (z10 + fy * (z11 - z10) - lo)


class _T1v:
    def __init__(self, tabs: list[tuple], name: str) -> None:
        grid = {t[:3] for t in tabs}
        if len(grid) != 1:
            raise ParameterError(f"batch: variants use different '{name}' table grids; simulate them in separate batches")
        self.x0, self.ix, self.n = tabs[0][:3]
        self.hi = self.n - 1.000000001
        self.v, self.off = _dedupe([t[3] for t in tabs], self.n)

    def __call__(self, x):
        f = (x - self.x0) * self.ix
        np.clip(f, 0.0, self.hi, out=f)
        i = f.astype(np.intp)
        f -= i
        i += self.off
        a = self.v.take(i)
        return a + f * (self.v.take(i + 1) - a)


def simulate_batch(variants: list[PlantParams], t_s, v_ref_mps, f_ext_n, i_aux_a=None, *, dt_s: float = 0.01,
                   soc_initial=None, engine: str = "numpy") -> BatchResult:
    """Simulate every plant in ``variants`` along the same drive; figures per variant.

    :param soc_initial: start SOC, one number or one per variant (default: each plant's).
    :param engine: ``"numpy"`` (vectorised over variants, the default) or ``"numba"`` (each
        variant through the compiled step function, the optional ``fast`` extra).
    :raises ParameterError: as :func:`bench.plant.offline.simulate_arrays`, or mismatched table grids.
    """
    if not variants:
        raise ParameterError("batch: no variants")
    vr_in, fe_in, ia_in, dt_in = _check_inputs(t_s, v_ref_mps, f_ext_n, i_aux_a)
    if engine == "numba":
        return _batch_numba(variants, vr_in, fe_in, ia_in, dt_in, dt_s, soc_initial)
    if engine != "numpy":
        raise ParameterError(f"batch: engine must be 'numpy' or 'numba' (got {engine!r})")
    pks = [kernel.pack(p) for p in variants]
    N = len(pks)
    P = {k: np.array([getattr(pk, k) for pk in pks], dtype=float) for k in _SCALARS}
    T2 = {k: _T2v([getattr(pk, k) for pk in pks], k) for k in _T2}
    T1 = {k: _T1v([getattr(pk, k) for pk in pks], k) for k in _T1}
    ttrac, treg, lmot, linv = (T2[k] for k in _T2)
    pdis, pchg, eta_t, drag_t = (T1[k] for k in _T1)
    kp, ki, r, m_eq, f_brake_max, ratio, w_cut = (P[k] for k in ("kp", "ki", "r_wheel", "m_eq", "f_brake_max", "ratio", "w_cut"))
    vmax, dod, r_pack, q_as = P["vmax"], P["dod"], P["r_pack"], P["q_as"]
    soc_min, soc_max, i_dis_max, i_chg_max = P["soc_min"], P["soc_max"], P["i_dis_max"], P["i_chg_max"]
    regen_full, regen_none = P["regen_full"], P["regen_none"]
    gen_present, gen_soc_on, gen_soc_off = P["gen_present"] > 0, P["gen_soc_on"], P["gen_soc_off"]
    gen_pe, gen_pm, gen_fuel, gen_lhv = P["gen_pe"], P["gen_pm"], P["gen_fuel_gps"], P["gen_lhv"]
    inv_r = 1.0 / r
    dt = dt_s
    dt_over_m = dt / m_eq
    m_over_dt = m_eq / dt
    two_r = 2.0 * r_pack
    regen_span = 1.0 / (regen_none - regen_full)
    inv_q = dt / q_as

    soc = np.array([p.battery.soc_initial for p in variants], dtype=float)
    if soc_initial is not None:
        soc = np.broadcast_to(np.asarray(soc_initial, dtype=float), (N,)).copy()
    soc0 = soc.copy()
    v = np.full(N, float(vr_in[0]))
    v_start = v.copy()
    integ = np.zeros(N)
    vb = vmax - dod * (1.0 - soc)
    gen_on = np.zeros(N, dtype=bool)
    dist = np.zeros(N)
    names = kernel.ACC_NAMES
    acc = {k: np.zeros(N) for k in names}
    sq_err = np.zeros(N)
    n = int(round((vr_in.size - 1) * dt_in / dt))
    last = vr_in.size - 1
    for k in range(n):
        f = k * dt / dt_in
        i = int(f)
        if i >= last:
            vr, fe, ia = vr_in[last], fe_in[last], ia_in[last]
        else:
            a = f - i
            vr = vr_in[i] + a * (vr_in[i + 1] - vr_in[i])
            fe = fe_in[i] + a * (fe_in[i + 1] - fe_in[i])
            ia = ia_in[i] + a * (ia_in[i + 1] - ia_in[i])
        err = (vr - v) * inv_r
        u = kp * err + integ
        us = np.clip(u, -1.0, 1.0)
        grow = (us == u) | ((u > 1.0) & (err < 0.0)) | ((u < -1.0) & (err > 0.0))
        integ = integ + np.where(grow, ki * err * dt, 0.0)
        ww = v * inv_r
        wm = ww * ratio
        ocv = vmax - dod * (1.0 - soc)
        gen_on = gen_present & np.where(gen_on, soc < gen_soc_off, soc <= gen_soc_on)
        p_gen = np.where(gen_on, gen_pe, 0.0)
        p_aux = vb * ia
        moving_m = wm > 1e-6
        above_cut = wm >= w_cut
        # traction
        t_tr = np.maximum(us, 0.0) * ttrac(wm, vb)
        p_dis = np.where(soc > soc_min, np.minimum(pdis(soc), vb * i_dis_max), 0.0)
        p_av = p_dis + p_gen - p_aux
        loss_tr = np.where(above_cut, lmot(t_tr, wm) + linv(t_tr, wm), 0.0)
        over = moving_m & (t_tr * wm + loss_tr > p_av)
        t_tr = np.where(p_av <= 0.0, 0.0, np.where(over, np.maximum((p_av - loss_tr) / np.where(moving_m, wm, 1.0), 0.0), t_tr))
        # regeneration and friction brakes
        b = np.maximum(-us, 0.0)
        frac = np.minimum(b * 2.0, 1.0)
        fb = np.where(b >= 0.5, (b - 0.5) * 2.0 * f_brake_max, 0.0)
        fac = np.clip((regen_none - soc) * regen_span, 0.0, 1.0)
        fac = np.where(wm < w_cut, fac * wm / w_cut, fac)
        t_rg = -frac * fac * treg(wm, vb)
        p_chg = np.where(soc < soc_max, np.minimum(pchg(soc), vb * i_chg_max), 0.0)
        p_avr = np.maximum(p_chg - p_gen + p_aux, 0.0)
        loss_rg = np.where(above_cut, lmot(t_rg, wm) + linv(t_rg, wm), 0.0)
        over = (t_rg < 0.0) & moving_m & (-(t_rg * wm + loss_rg) > p_avr)
        t_rg = np.where(over, np.minimum(-(p_avr + loss_rg) / np.where(moving_m, wm, 1.0), 0.0), t_rg)
        tm = np.where(us > 0.0, t_tr, np.where(us < 0.0, t_rg, 0.0))
        fb = np.where(us < 0.0, fb, 0.0)
        # transmission and chassis
        eta = eta_t(ww)
        t_w = np.where(tm >= 0.0, tm * ratio * eta, tm * ratio / eta)
        f_drive = t_w * inv_r
        moving = v > 0.0
        f_drag = np.where(moving, drag_t(ww) * inv_r, 0.0)
        fb = np.where(~moving & (fb > 0.0) & (f_drive - fe <= fb), 0.0, fb)
        f_oth = f_drive - fe - f_drag
        v1 = v + (f_oth - fb) * dt_over_m
        stop = v1 < 0.0
        fb = np.where(stop, f_oth + v * m_over_dt, fb)
        v1 = np.where(stop, 0.0, v1)
        vm = 0.5 * (v + v1)
        wwm = vm * inv_r
        wmm = wwm * ratio
        cut = wmm >= w_cut
        lm = np.where(cut, lmot(tm, wmm), 0.0)
        li = np.where(cut, linv(tm, wmm), 0.0)
        p_dc = tm * wmm + lm + li
        p_bus = p_dc - p_gen
        c = ocv - r_pack * ia
        disc = c * c - 2.0 * two_r * p_bus
        neg = disc < 0.0
        disc = np.where(neg, 0.0, disc)
        i_inv = (c - np.sqrt(disc)) / two_r
        ib = i_inv + ia
        vb = ocv - r_pack * ib
        acc["batt_chem_j"] += ocv * ib * dt
        acc["batt_terminal_j"] += vb * ib * dt
        acc["battery_loss_j"] += r_pack * ib * ib * dt
        acc["aux_j"] += vb * ia * dt
        acc["motor_loss_j"] += lm * dt
        acc["inverter_loss_j"] += li * dt
        acc["regen_dc_j"] += np.where(p_dc < 0.0, -p_dc * dt, 0.0)
        acc["motor_dc_j"] += np.where(p_dc < 0.0, 0.0, p_dc * dt)
        acc["transmission_loss_j"] += (tm * ratio - t_w) * wwm * dt
        acc["ext_work_j"] += fe * vm * dt
        acc["brake_loss_j"] += fb * vm * dt
        acc["drag_loss_j"] += f_drag * vm * dt
        if gen_on.any():
            fg = np.where(gen_on, gen_fuel * dt, 0.0)
            acc["fuel_g"] += fg
            acc["fuel_j"] += fg * gen_lhv
            acc["engine_loss_j"] += np.where(gen_on, fg * gen_lhv - gen_pm * dt, 0.0)
            acc["generator_loss_j"] += np.where(gen_on, (gen_pm - gen_pe) * dt, 0.0)
        soc = soc - ib * inv_q
        dist += vm * dt
        v = v1
        sq_err += (v - vr) ** 2
    acc["kinetic_change_j"] = 0.5 * m_eq * (v * v - v_start * v_start)
    return BatchResult(energies_j=acc, soc_initial=soc0, soc_final=soc, dist_m=dist,
                       speed_rms_kmh=np.sqrt(sq_err / max(n, 1)) * 3.6, n_steps=n, dt_s=dt_s)


def _batch_numba(variants, vr_in, fe_in, ia_in, dt_in, dt_s, soc_initial) -> BatchResult:
    from bench.plant import accel

    N = len(variants)
    n = int(round((vr_in.size - 1) * dt_in / dt_s))
    socs = np.broadcast_to(np.asarray(soc_initial if soc_initial is not None else np.nan, dtype=float), (N,))
    names = kernel.ACC_NAMES
    acc_all = {k: np.zeros(N) for k in names}
    acc_all["kinetic_change_j"] = np.zeros(N)
    soc0, soc1, dist, rms = (np.zeros(N) for _ in range(4))
    rec = np.zeros((n + 1, len(kernel.REC_NAMES)))
    for j, p in enumerate(variants):
        pk = kernel.pack(p)
        pka = accel.pack_arrays(pk)
        st = np.array(kernel.initial_state(p), dtype=float)
        if np.isfinite(socs[j]):
            st[1] = socs[j]
            st[3] = pk.vmax - pk.dod * (1.0 - st[1])
        st[0] = vr_in[0]
        soc0[j] = st[1]
        acc = np.zeros(len(names))
        rows = accel.run(pka, st, acc, vr_in, fe_in, ia_in, dt_in, 0.0, dt_s, n, 1, rec)
        for i, k in enumerate(names):
            acc_all[k][j] = acc[i]
        acc_all["kinetic_change_j"][j] = 0.5 * pk.m_eq * (st[0] ** 2 - vr_in[0] ** 2)
        soc1[j] = st[1]
        dist[j] = st[5]
        h = rec[:rows]
        rms[j] = np.sqrt(np.mean((h[:, 1] - h[:, 2]) ** 2)) * 3.6 if rows else 0.0
    return BatchResult(energies_j=acc_all, soc_initial=soc0, soc_final=soc1, dist_m=dist, speed_rms_kmh=rms,
                       n_steps=n, dt_s=dt_s)
