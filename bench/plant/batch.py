"""Many plant variants along one drive at once: the step equations of :mod:`bench.plant.kernel`, vectorised.

Each numpy operation works on all N variants (different plants or parameter overrides), so the
per-step interpreter cost is shared: ~190 array operations per step whatever N is (about half
of a step's cost at N = 1,000, so larger batches run faster). The equations are those of
:func:`bench.plant.kernel.run`, branch for branch (sign arithmetic, ``np.where``, masks), on the
same operands in the same order; tests check both give the same results. Variants must share
table grids (the same component files, scaled or not); they may differ in every scalar
parameter and in table values.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, TypeAlias

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bench.core.errors import ParameterError
from bench.plant import kernel
from bench.plant.offline import _check_inputs, at_cell_temp, temperature_segments
from bench.plant.params import PlantParams
from bench.plant.tables import FloatArray

IntArray: TypeAlias = NDArray[np.intp]
#: one variant's table as :class:`bench.plant.kernel.Packed` holds it (grid numbers, then the values)
_Tab: TypeAlias = "kernel.Lut1 | kernel.Lut2"
#: the tables of a kind (traction and regeneration torque, ...) share a grid: one :class:`_Lut` or two
_Luts: TypeAlias = "tuple[_Lut] | tuple[_Lut, _Lut]"
_Outs: TypeAlias = "tuple[FloatArray | None, ...]"

_SCALARS = (
    "kp",
    "ki",
    "r_wheel",
    "m_eq",
    "f_brake_max",
    "ratio",
    "w_cut",
    "vmax",
    "dod",
    "r_pack",
    "q_as",
    "soc_min",
    "soc_max",
    "i_dis_max",
    "i_chg_max",
    "regen_full",
    "regen_none",
    "gen_present",
    "gen_soc_on",
    "gen_soc_off",
    "gen_pe",
    "gen_pm",
    "gen_fuel_gps",
    "gen_lhv",
    "r1",
    "tau_rc",
)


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


_clip: Callable[..., Any]
try:  # the clip ufunc itself: np.clip's Python wrapper costs more than the clipping on 1,000 numbers
    from numpy._core import umath

    _clip = umath.clip  # type: ignore[attr-defined]  # a ufunc numpy's stubs do not list
except (ImportError, AttributeError):  # pragma: no cover - other numpy layouts
    _clip = np.clip


class _Lut:
    """Uniform-grid lookups of one or two tables sharing a grid, for N variants at once.

    A table is stored as cell coefficients, one row per cell: 1-D ``(v[i], v[i+1]−v[i])`` (plus a
    last row ``(v[n−1], 0)``, so the upper clamp is exact), 2-D ``(z00, z01−z00, z10, z11−z10)`` at
    row ``i·ny + j``; one ``take`` fetches a cell's numbers and the interpolation is the scalar
    kernel's expression (:func:`bench.plant.kernel._l1` / ``_l2``) on the same operands, so the
    results are the same to the last bit. The kinds share the cell index (computed once).
    ``paired``: both kinds are needed at once (losses of motor and inverter): a row holds both
    tables' cells and ``off[0]`` is each variant's first row; else (traction or regeneration
    torque, picked per variant) each kind has its rows and ``off[q]``. Equal tables share rows.
    """

    def __init__(self, kinds: Sequence[Sequence[_Tab]], dim: int, paired: bool = False) -> None:
        self.dim = dim
        self.w = 2 * dim  # coefficients per cell and table
        t0: Any = kinds[0][0]
        if dim == 1:
            self.x0, self.ix, self.nx = t0[:3]
            self.hi_x = float(self.nx - 1)
            cells = self.nx
        else:
            self.x0, self.ix, self.nx, self.y0, self.iy, self.ny = t0[:6]
            self.hi_x = self.nx - 1.000000001  # the scalar kernel's clamp
            self.hi_y = self.ny - 1.000000001
            cells = self.nx * self.ny
        # per kind: smallest and largest value over the variants' tables
        vals_by_id = {id(t[-1]): t[-1] for kind in kinds for t in kind}
        ext = {k: (float(min(v)), float(max(v))) for k, v in vals_by_id.items()}
        self.lo = [min(ext[id(t[-1])][0] for t in kind) for kind in kinds]
        self.hi = [max(ext[id(t[-1])][1] for t in kind) for kind in kinds]
        groups: list[list[tuple[_Tab, ...]]] = (
            [list(zip(*kinds, strict=True))] if paired else [[(t,) for t in kind] for kind in kinds]
        )
        by_id: dict[tuple[int, ...], int] = {}  # equal tables are usually one object (the uniform-grid cache)
        ids: dict[tuple[Any, ...], int] = {}
        rows: list[FloatArray] = []
        self.off: list[IntArray] = []
        for group in groups:
            off = np.empty(len(group), dtype=np.intp)
            for n, tabs in enumerate(group):
                key = tuple(id(t[-1]) for t in tabs)
                q = by_id.get(key)
                if q is None:
                    vals = tuple(t[-1] for t in tabs)
                    q = ids.get(vals)
                    if q is None:
                        q = ids[vals] = len(rows)
                        rows.append(np.hstack([self._cells(np.asarray(v, dtype=float)) for v in vals]))
                    by_id[key] = q
                off[n] = q * cells
            self.off.append(off)
        self.c = np.concatenate(rows)

    def _cells(self, v: FloatArray) -> FloatArray:
        if self.dim == 1:
            c = np.zeros((self.nx, 2))
            c[:, 0] = v
            c[:-1, 1] = v[1:] - v[:-1]
            return c
        z = v.reshape(self.nx, self.ny)
        c = np.zeros((self.nx, self.ny, 4))
        c[:-1, :-1, 0] = z[:-1, :-1]
        c[:-1, :-1, 1] = z[:-1, 1:] - z[:-1, :-1]
        c[:-1, :-1, 2] = z[1:, :-1]
        c[:-1, :-1, 3] = z[1:, 1:] - z[1:, :-1]
        return c.reshape(-1, 4)

    def index(self, x: FloatArray, y: FloatArray | None = None) -> tuple[IntArray, FloatArray, FloatArray | None]:
        """Cell row (without the table offset) and fractions: ``(k, fx)`` in 1-D, ``(k, fx, fy)`` in 2-D."""
        if self.x0 != 0.0:
            fx = x - self.x0
            fx *= self.ix
        else:
            fx = x * self.ix
        _clip(fx, 0.0, self.hi_x, out=fx)
        i = np.floor(fx)
        fx -= i
        i = i.astype(np.intp)
        if self.dim == 1:
            return i, fx, None
        assert y is not None
        if self.y0 != 0.0:
            fy = y - self.y0
            fy *= self.iy
        else:
            fy = y * self.iy
        _clip(fy, 0.0, self.hi_y, out=fy)
        j = np.floor(fy)
        fy -= j
        i *= self.ny
        i += j.astype(np.intp)
        return i, fx, fy

    def values(
        self, k: IntArray, fx: FloatArray, fy: FloatArray | None = None, outs: _Outs = (None, None)
    ) -> list[FloatArray]:
        """Interpolated values of every table in a row (one per kind if paired) at rows ``k``."""
        z = self.c.take(k, axis=0)
        res: list[FloatArray] = []
        for q in range(z.shape[1] // self.w):
            c = q * self.w
            if self.dim == 1:
                res.append(np.add(z[:, c], np.multiply(fx, z[:, c + 1]), out=outs[q]))
                continue
            assert fy is not None
            lo = z[:, c + 1] * fy
            lo += z[:, c]
            hi = z[:, c + 3] * fy
            hi += z[:, c + 2]
            hi -= lo
            hi *= fx
            res.append(np.add(lo, hi, out=outs[q]))
        return res

    def at(
        self, off: IntArray, x: FloatArray, y: FloatArray | None = None, outs: _Outs = (None, None)
    ) -> list[FloatArray]:
        """:meth:`values` at ``x`` (, ``y``) for table rows ``off`` (one entry per variant)."""
        idx = self.index(x, y)
        k, fx, fy = idx
        k += off
        return self.values(k, fx, fy, outs=outs)


def _luts(pks: Sequence[kernel.Packed], a: str, b: str, dim: int, paired: bool) -> _Luts:
    """Tables ``a`` and ``b`` of every variant: one :class:`_Lut` if they share a grid, else one each.

    :raises ParameterError: the variants' ``a`` (or ``b``) tables have different grids.
    """
    ta: list[_Tab] = [getattr(pk, a) for pk in pks]
    tb: list[_Tab] = [getattr(pk, b) for pk in pks]
    for name, tabs in ((a, ta), (b, tb)):
        if len({t[:-1] for t in tabs}) != 1:
            raise ParameterError(
                f"batch: variants use different '{name}' table grids; simulate them in separate batches"
            )
    if ta[0][:-1] == tb[0][:-1]:
        return (_Lut([ta, tb], dim, paired),)
    return _Lut([ta], dim), _Lut([tb], dim)


def _pick(luts: _Luts, pos: NDArray[np.bool_], x: FloatArray, y: FloatArray | None = None) -> FloatArray:
    """Table ``a`` where ``pos``, else ``b`` (see :func:`_luts`), at ``x`` (, ``y``)."""
    if len(luts) == 1:
        lut = luts[0]
        return lut.at(np.where(pos, lut.off[0], lut.off[1]), x, y)[0]
    both: FloatArray = np.where(pos, luts[0].at(luts[0].off[0], x, y)[0], luts[1].at(luts[1].off[0], x, y)[0])
    return both


def _both(
    luts: _Luts, x: FloatArray, y: FloatArray | None = None, outs: _Outs = (None, None), sel: IntArray | None = None
) -> list[FloatArray]:
    """Tables ``a`` and ``b`` (see :func:`_luts`) at ``x`` (, ``y``), of variants ``sel`` (default all)."""
    if len(luts) == 1:
        off = luts[0].off[0]
        return luts[0].at(off if sel is None else off[sel], x, y, outs)
    res: list[FloatArray] = []
    for lut, out in zip(luts, outs, strict=False):
        off = lut.off[0]
        res += lut.at(off if sel is None else off[sel], x, y, (out,))
    return res


def simulate_batch(
    variants: list[PlantParams],
    t_s: ArrayLike,
    v_ref_mps: ArrayLike,
    f_ext_n: ArrayLike,
    i_aux_a: ArrayLike | None = None,
    *,
    dt_s: float = 0.01,
    soc_initial: ArrayLike | None = None,
    engine: str = "numpy",
    cell_temp_c: ArrayLike | None = None,
) -> BatchResult:
    """Simulate every plant in ``variants`` along the same drive; figures per variant.

    :param soc_initial: start SOC, one number or one per variant (default: each plant's).
    :param cell_temp_c: the cell temperature [°C] per input sample for every variant (a held
        logged value), or None (each plant's); as :func:`bench.plant.offline.simulate_arrays`.
    :param engine: ``"numpy"`` (vectorised over variants, the default) or ``"numba"`` (each
        variant through the compiled step function, the optional ``fast`` extra).
    :raises ParameterError: as :func:`bench.plant.offline.simulate_arrays`, or mismatched table grids.
    """
    if not variants:
        raise ParameterError("batch: no variants")
    vr_in, fe_in, ia_in, dt_in = _check_inputs(t_s, v_ref_mps, f_ext_n, i_aux_a)
    if engine not in ("numpy", "numba"):
        raise ParameterError(f"batch: engine must be 'numpy' or 'numba' (got {engine!r})")
    n = int(round((vr_in.size - 1) * dt_in / dt_s))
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
    if engine == "numba":
        return _batch_numba(variants, segs, vr_in, fe_in, ia_in, dt_in, dt_s, soc_initial)
    pks = segs[0][1]
    soc = np.array([p.battery.soc_initial for p in variants], dtype=float)
    if soc_initial is not None:
        soc = np.broadcast_to(np.asarray(soc_initial, dtype=float), (len(pks),)).copy()
    with np.errstate(divide="ignore", invalid="ignore"):
        return _run_numpy(pks, soc, vr_in, fe_in, ia_in, dt_in, dt_s, segs[1:])


def _run_numpy(
    pks: list[kernel.Packed],
    soc: FloatArray,
    vr_in: FloatArray,
    fe_in: FloatArray,
    ia_in: FloatArray,
    dt_in: float,
    dt_s: float,
    segments: Sequence[tuple[int, list[kernel.Packed]]] = (),
) -> BatchResult:
    """The numpy engine: :func:`bench.plant.kernel.run`'s step for all variants, ~190 array operations a step.

    Traction and regeneration are one path with a sign ``s`` (+1 traction, −1 regeneration):
    the maximum-torque and power-limit tables are picked per variant by the sign (one lookup
    each, not two), and the loss maps at the start of the step are only looked up for the
    variants whose torque could exceed the battery's power limit given the maps' largest loss
    (a bound, so the result is the scalar kernel's). Energies are summed as powers × dt in one
    stacked array, one in-place add per step. ``segments``: ``[(first step, packs), ...]`` where the
    cell temperature changes; the battery's resistances and power-limit tables switch there.
    """
    N = len(pks)
    P = {k: np.array([getattr(pk, k) for pk in pks], dtype=float) for k in _SCALARS}
    kp, ki, r, m_eq, f_brake_max, ratio, w_cut = (
        P[k] for k in ("kp", "ki", "r_wheel", "m_eq", "f_brake_max", "ratio", "w_cut")
    )
    vmax, dod, r_pack, q_as = P["vmax"], P["dod"], P["r_pack"], P["q_as"]
    soc_min, soc_max, i_dis_max, i_chg_max = P["soc_min"], P["soc_max"], P["i_dis_max"], P["i_chg_max"]
    regen_none = P["regen_none"]
    gen_present = P["gen_present"] > 0
    any_gen = bool(gen_present.any())
    gen_soc_on, gen_soc_off, gen_pe = P["gen_soc_on"], P["gen_soc_off"], P["gen_pe"]
    # RC polarisation branch (only computed when a variant has one: the R-only model stays as it was)
    any_rc = any(pk.r1 > 0.0 for pks_t in [pks] + [sg[1] for sg in segments] for pk in pks_t)
    tau_rc = P["tau_rc"]
    rc_e = np.array([math.exp(-dt_s / x) if x > 0.0 else 0.0 for x in tau_rc])  # math.exp as the scalar kernel
    v_rc = np.zeros(N)

    def battery_at(
        pks_t: list[kernel.Packed],
    ) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.bool_], bool, FloatArray, _Luts]:
        """What the cell temperature sets: R0, R1 (as rc_b) and the power-limit lookups."""
        r0 = np.array([pk.r_pack for pk in pks_t], dtype=float)
        z = r0 <= 0.0
        return (
            r0,
            2.0 * r0,
            2.0 * (2.0 * r0),
            z,
            bool(z.any()),
            np.array([pk.r1 for pk in pks_t], dtype=float) * (1.0 - rc_e),
            _luts(pks_t, "pdis", "pchg", 1, False),
        )

    r_pack, two_r, four_r, zero_r, any_zero_r, rc_b, lp = battery_at(pks)
    seg_at = [sg[0] for sg in segments] + [-1]
    seg_q = 0
    inv_r = 1.0 / r
    dt = dt_s
    dt_over_m = dt / m_eq
    m_over_dt = m_eq / dt
    regen_span = 1.0 / (P["regen_none"] - P["regen_full"])
    inv_q = dt / q_as
    # lookups: maximum torque (traction | regeneration) on (motor speed, battery voltage),
    # power limit (discharge | charge) on SOC, losses (motor, inverter) on (torque, speed),
    # transmission efficiency and drag torque on wheel speed
    lt = _luts(pks, "ttrac", "treg", 2, False)
    ll = _luts(pks, "lmot", "linv", 2, True)
    lw = _luts(pks, "eta", "drag", 1, True)
    # the loss at the step start matters only where the torque might exceed the power limit: a bound
    # (motor + inverter loss lies between the sums of the maps' extremes; a margin for rounding)
    l_hi = sum(h for x in ll for h in x.hi)
    l_lo = sum(h for x in ll for h in x.lo)
    l_hi = max(l_hi, 0.0) * (1 + 1e-9) + 1e-6
    l_lo = min(l_lo, 0.0) * (1 + 1e-9) - 1e-6

    v = np.full(N, float(vr_in[0]))
    v_start = v.copy()
    soc0 = soc.copy()
    integ = np.zeros(N)
    vb = vmax - dod * (1.0 - soc)
    gen_on = np.zeros(N, dtype=bool)
    p_gen: float | FloatArray = 0.0
    on_steps = np.zeros(N)
    # powers summed every step (× dt each, as the scalar kernel): rows of one array, one add per step
    W = np.zeros((14, N))
    A = np.zeros((14, N))
    (w_chem, w_term, w_bat, w_aux, w_mot, w_inv, w_regen, w_mdc, w_tr, w_ext, w_brk, w_drg, w_dist, w_rc) = W
    sq_err = np.zeros(N)
    n = int(round((vr_in.size - 1) * dt_in / dt))
    last = vr_in.size - 1
    inv_dt_in = 1.0 / dt_in
    for k in range(n):
        if k == seg_at[seg_q]:
            r_pack, two_r, four_r, zero_r, any_zero_r, rc_b, lp = battery_at(segments[seg_q][1])
            seg_q += 1
        f = (k * dt) * inv_dt_in  # as the scalar kernel, to the bit
        i = int(f)
        if i >= last:
            vr, fe, ia = vr_in[last], fe_in[last], ia_in[last]
        else:
            a = f - i
            vr = vr_in[i] + a * (vr_in[i + 1] - vr_in[i])
            fe = fe_in[i] + a * (fe_in[i + 1] - fe_in[i])
            ia = ia_in[i] + a * (ia_in[i + 1] - ia_in[i])
        # driver: PI with conditional integration (grow unless saturated and the error pushes further)
        err = vr - v
        err *= inv_r
        u = kp * err
        u += integ
        us = _clip(u, -1.0, 1.0)
        grow = us == u
        u *= err
        grow |= u < 0.0
        inc = ki * err
        inc *= dt
        inc *= grow
        integ += inc
        ww = v * inv_r
        wm = ww * ratio
        ocv = 1.0 - soc
        ocv *= dod
        np.subtract(vmax, ocv, out=ocv)
        if any_gen:
            gen_on = gen_present & np.where(gen_on, soc < gen_soc_off, soc <= gen_soc_on)
            p_gen = np.where(gen_on, gen_pe, 0.0)
            on_steps += gen_on
        p_aux = vb * ia
        pos = us > 0.0
        s = np.copysign(1.0, us)  # us == ±0 gives zero torque on either path
        # maximum torque (traction or regeneration table by the sign)
        t_max = _pick(lt, pos, wm, vb)
        # battery power limit at the terminals: discharge (traction) or charge (regeneration)
        p_lim = _pick(lp, pos, soc)
        x = vb * np.where(pos, i_dis_max, i_chg_max)
        np.minimum(p_lim, x, out=p_lim)
        p_lim *= np.where(pos, soc > soc_min, soc < soc_max)
        # available: traction (p_dis + p_gen) − p_aux; regeneration max((p_chg − p_gen) + p_aux, 0)
        p_av = p_lim + s * p_gen if any_gen else p_lim
        p_av -= s * p_aux
        p_avc = np.maximum(p_av, 0.0)
        drive = p_av > 0.0
        drive &= pos
        # regeneration: pedal fraction (−0.5..0 scaled, beyond full) × SOC factor × low-speed fade
        us2 = us * 2.0
        sc = _clip(us2, -1.0, 0.0)
        fac = regen_none - soc
        fac *= regen_span
        _clip(fac, 0.0, 1.0, out=fac)
        fac *= np.fmin(wm / w_cut, 1.0)
        sc *= fac
        tm = np.where(drive, us, sc)
        tm *= t_max
        # power limit: only where the torque with the maps' largest loss could exceed it
        moving_m = wm > 1e-6
        x = tm * wm
        x += np.where(pos, l_hi, l_lo)
        x *= s
        cand = x > p_avc
        cand &= moving_m
        if cand.any():
            _limit(np.flatnonzero(cand), tm, wm, s, p_avc, w_cut, ll)
        # friction brakes beyond half pedal
        fb = np.subtract(-1.0, us2)
        np.maximum(fb, 0.0, out=fb)
        fb *= f_brake_max
        # transmission and chassis
        eta, drag = _both(lw, ww)
        tr = tm * ratio
        t_w = np.where(tm >= 0.0, tr * eta, tr / eta)
        f_drive = t_w * inv_r
        f_drag = drag
        f_drag *= inv_r
        fd = f_drive - fe
        moving = v > 0.0
        if not moving.all():
            f_drag *= moving
            hold = fd > fb  # at standstill the brakes only hold (below), they do no work
            hold |= moving
            fb *= hold
        f_oth = fd
        f_oth -= f_drag
        v1 = f_oth - fb
        v1 *= dt_over_m
        v1 += v
        stop = v1 < 0.0
        if stop.any():
            # the car cannot roll backwards: brakes hold it, taking exactly the rest
            fb = np.where(stop, f_oth + v * m_over_dt, fb)
            v1[stop] = 0.0
        vm = np.add(v, v1, out=w_dist)
        vm *= 0.5
        wwm = vm * inv_r
        wmm = wwm * ratio
        # losses over the step at the mid-step speed
        lm, li = _both(ll, tm, wmm, (w_mot, w_inv))
        cut = wmm >= w_cut
        lm *= cut
        li *= cut
        p_dc = tm * wmm
        p_dc += lm
        p_dc += li
        p_bus = p_dc - p_gen if any_gen else p_dc
        ocv_e = ocv - v_rc if any_rc else ocv
        c = ocv_e - r_pack * ia
        disc = c * c
        disc -= four_r * p_bus
        np.maximum(disc, 0.0, out=disc)
        i_inv = np.sqrt(disc)
        np.subtract(c, i_inv, out=i_inv)
        i_inv /= two_r
        if any_zero_r:
            i_inv = np.where(zero_r, p_bus / c, i_inv)
        ib = i_inv
        ib += ia
        vb = r_pack * ib
        np.subtract(ocv_e, vb, out=vb)
        np.multiply(ocv, ib, out=w_chem)
        np.multiply(vb, ib, out=w_term)
        np.multiply(r_pack, ib, out=w_bat)
        w_bat *= ib
        np.multiply(vb, ia, out=w_aux)
        np.minimum(p_dc, 0.0, out=w_regen)
        np.maximum(p_dc, 0.0, out=w_mdc)
        np.subtract(tr, t_w, out=w_tr)
        w_tr *= wwm
        np.multiply(fe, vm, out=w_ext)
        np.multiply(fb, vm, out=w_brk)
        np.multiply(f_drag, vm, out=w_drg)
        if any_rc:
            np.multiply(v_rc, ib, out=w_rc)
            v_rc *= rc_e
            v_rc += rc_b * ib
        W *= dt
        A += W
        x = ib * inv_q
        soc -= x
        v = v1
        x = v1 - vr
        x *= x
        sq_err += x
    names = (
        "batt_chem_j",
        "batt_terminal_j",
        "battery_loss_j",
        "aux_j",
        "motor_loss_j",
        "inverter_loss_j",
        "regen_dc_j",
        "motor_dc_j",
        "transmission_loss_j",
        "ext_work_j",
        "brake_loss_j",
        "drag_loss_j",
    )
    # (row 12 is the distance, row 13 the RC branch)
    acc = {k: A[q].copy() for q, k in enumerate(names)}
    acc["regen_dc_j"] = -acc["regen_dc_j"]
    dist = A[12].copy()
    acc["battery_rc_loss_j"] = A[13].copy()
    fg = P["gen_fuel_gps"] * dt
    acc["fuel_g"] = on_steps * fg
    acc["fuel_j"] = on_steps * (fg * P["gen_lhv"])
    acc["engine_loss_j"] = on_steps * (fg * P["gen_lhv"] - P["gen_pm"] * dt)
    acc["generator_loss_j"] = on_steps * ((P["gen_pm"] - P["gen_pe"]) * dt)
    acc = {k: acc[k] for k in kernel.ACC_NAMES}
    acc["kinetic_change_j"] = 0.5 * m_eq * (v * v - v_start * v_start)
    return BatchResult(
        energies_j=acc,
        soc_initial=soc0,
        soc_final=soc,
        dist_m=dist,
        speed_rms_kmh=np.sqrt(sq_err / max(n, 1)) * 3.6,
        n_steps=n,
        dt_s=dt_s,
    )


def _limit(
    idx: IntArray, tm: FloatArray, wm: FloatArray, s: FloatArray, p_av: FloatArray, w_cut: FloatArray, ll: _Luts
) -> None:
    """Cap the torque ``tm`` (in place, variants ``idx``) so the DC power with losses stays within ``p_av``.

    Traction: ``tm·wm + loss > p_av`` → ``max((p_av − loss)/wm, 0)``; regeneration (s = −1):
    ``−(tm·wm + loss) > p_av`` → ``min(−(p_av + loss)/wm, 0)``; no losses below the cut-off speed.
    """
    t = tm[idx]
    w = wm[idx]
    ss = s[idx]
    pa = p_av[idx]
    lm, li = _both(ll, t, w, sel=idx)
    loss = lm + li
    loss *= w >= w_cut[idx]
    x = t * w
    x += loss
    x *= ss
    over = x > pa
    x = ss * pa
    x -= loss
    x /= w
    x *= ss
    np.maximum(x, 0.0, out=x)
    x *= ss
    tm[idx] = np.where(over, x, t)


def _batch_numba(
    variants: list[PlantParams],
    segs: list[tuple[int, list[kernel.Packed]]],
    vr_in: FloatArray,
    fe_in: FloatArray,
    ia_in: FloatArray,
    dt_in: float,
    dt_s: float,
    soc_initial: ArrayLike | None,
) -> BatchResult:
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
        pk = segs[0][1][j]
        st = np.array(kernel.initial_state(p), dtype=float)
        if np.isfinite(socs[j]):
            st[1] = socs[j]
            st[3] = pk.vmax - pk.dod * (1.0 - st[1])
        st[0] = vr_in[0]
        soc0[j] = st[1]
        acc = np.zeros(len(names))
        rows = 0
        for q, (k0, pks_t) in enumerate(segs):
            k1 = segs[q + 1][0] if q + 1 < len(segs) else n
            rows += accel.run(
                accel.pack_arrays(pks_t[j]),
                st,
                acc,
                vr_in,
                fe_in,
                ia_in,
                dt_in,
                k0 * dt_s,
                dt_s,
                k1 - k0,
                1,
                rec[rows:],
            )
        for i, k in enumerate(names):
            acc_all[k][j] = acc[i]
        acc_all["kinetic_change_j"][j] = 0.5 * pk.m_eq * (st[0] ** 2 - vr_in[0] ** 2)
        soc1[j] = st[1]
        dist[j] = st[5]
        h = rec[:rows]
        rms[j] = np.sqrt(np.mean((h[:, 1] - h[:, 2]) ** 2)) * 3.6 if rows else 0.0
    return BatchResult(
        energies_j=acc_all, soc_initial=soc0, soc_final=soc1, dist_m=dist, speed_rms_kmh=rms, n_steps=n, dt_s=dt_s
    )
