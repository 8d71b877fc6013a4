"""The plant's time-step equations, in one function the offline simulator and the real-time node share.

Everything the component modules describe (driver, motor+inverter, transmission, chassis,
battery, genset) is evaluated here per step with tables pre-resampled to uniform grids
(:mod:`bench.plant.tables`) and parameters unpacked into local variables, because a pure-Python
step must cost a few microseconds for a 30-minute drive at 10 ms to run in about a second.

Discrete-time energy books (why the balance closes to rounding error): torques and forces are
fixed over a step (computed from the state at its start); the body speed is advanced by
``v1 = v0 + dt·F_net/M_eq``; every mechanical power is evaluated at the mid-step speed
``vm = (v0 + v1)/2``. Then ``Σ F_i·vm·dt = M_eq·(v1 − v0)·vm = ½·M_eq·(v1² − v0²)`` exactly. The
inverter's DC power is ``T_m·ω_m(vm) + losses``; the battery current solves
``i_inv·(OCV − R·(i_inv + i_aux)) = P_dc`` exactly (a quadratic, where the thesis used the previous
step's voltage), so ``OCV·i = P_dc + V·i_aux + R·i²`` holds per step. The chemical energy out is
``OCV(SOC at step start)·i·dt``.

Optional RC polarisation branch (Thevenin model, :mod:`bench.plant.battery`): terminal
``V = OCV − v_rc − R0·i`` with ``v_rc`` held over the step at its start value, so the quadratic is
the same with ``OCV − v_rc`` in place of OCV and ``OCV·i = P_dc + V·i_aux + R0·i² + v_rc·i``
still holds per step; ``v_rc·i·dt`` is booked as ``battery_rc_loss_j`` (the R1 loss plus the
change of the branch capacitor's energy ½·C·v_rc²: nothing is stored at a start from rest, and
what is stored at the end is booked with the loss). After
the step ``v_rc ← v_rc·e + R1·i·(1 − e)``, ``e = exp(−dt/τ)`` (exact for the step's constant
current). ``r1 = 0`` keeps ``v_rc = 0``: the thesis's R-only model, bit for bit.

:func:`step_ext` is one step of the same equations with an external BMS's limits and/or an
external inverter's torque and DC current (hardware in the loop; pure Python only).

State list ``st``: [v_mps, soc, integ, v_batt_v, gen_on, dist_m, i_batt_a, t_motor_nm, u, f_brake_n, fault, v_rc_v].
Energy list ``acc`` [J]: see :data:`ACC_NAMES`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple, TypeAlias

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from bench.plant.params import PlantParams
    from bench.plant.tables import Uniform1D, Uniform2D

#: a table's values: a tuple (pure Python, :mod:`bench.plant.tables`) or a float64 array (numba, :mod:`bench.plant.accel`)
Values: TypeAlias = "tuple[float, ...] | NDArray[np.float64]"
#: a 1-D uniform table as the kernel reads it: (x0, 1/dx, n, values)
Lut1: TypeAlias = "tuple[float, float, int, Values]"
#: a 2-D uniform table: (x0, 1/dx, nx, y0, 1/dy, ny, values row-major)
Lut2: TypeAlias = "tuple[float, float, int, float, float, int, Values]"
#: the state and energy lists (a list in pure Python, a float64 array for numba)
Vec: TypeAlias = "list[float] | NDArray[np.float64]"
#: input series sampled every ``dt_in``
Series: TypeAlias = "Sequence[float] | NDArray[np.float64]"
#: the history rows ``run`` fills (a list of row lists, or a 2-D float64 array)
Rows: TypeAlias = "list[list[float]] | NDArray[np.float64]"

ACC_NAMES = (
    "batt_chem_j",
    "ext_work_j",
    "motor_loss_j",
    "inverter_loss_j",
    "transmission_loss_j",
    "battery_loss_j",
    "brake_loss_j",
    "drag_loss_j",
    "aux_j",
    "batt_terminal_j",
    "fuel_j",
    "engine_loss_j",
    "generator_loss_j",
    "fuel_g",
    "regen_dc_j",
    "motor_dc_j",
    "battery_rc_loss_j",
)
ST_NAMES = (
    "v_mps",
    "soc",
    "integ",
    "v_batt_v",
    "gen_on",
    "dist_m",
    "i_batt_a",
    "t_motor_nm",
    "u",
    "f_brake_n",
    "fault",
    "v_rc_v",
)
REC_NAMES = (
    "t_s",
    "v_mps",
    "v_ref_mps",
    "soc",
    "v_batt_v",
    "i_batt_a",
    "t_motor_nm",
    "u",
    "dist_m",
    "e_batt_j",
    "e_term_j",
    "gen_on",
)


class Packed(NamedTuple):
    """Flat parameters for :func:`run` (built by :func:`pack`)."""

    kp: float
    ki: float
    r_wheel: float
    m_eq: float
    f_brake_max: float
    ratio: float
    w_cut: float
    vmax: float
    dod: float
    r_pack: float
    q_as: float
    soc_min: float
    soc_max: float
    i_dis_max: float
    i_chg_max: float
    regen_full: float
    regen_none: float
    gen_present: float
    gen_soc_on: float
    gen_soc_off: float
    gen_pe: float
    gen_pm: float
    gen_fuel_gps: float
    gen_lhv: float
    ttrac: Lut2  # (x0, ix, nx, y0, iy, ny, values) motor speed × battery voltage
    treg: Lut2
    lmot: Lut2  # torque × speed
    linv: Lut2
    pdis: Lut1  # (x0, ix, n, values) vs SOC at the cell temperature
    pchg: Lut1
    eta: Lut1  # vs wheel speed
    drag: Lut1  # vs wheel speed
    r1: float = 0.0  # RC branch resistance [Ω] (0: none)
    tau_rc: float = 0.0  # RC branch time constant [s]


def _u1(t: Uniform1D) -> Lut1:
    return (t.x0, t.inv_dx, len(t.values), t.values)


def _u2(t: Uniform2D) -> Lut2:
    return (t.x0, t.inv_dx, t.nx, t.y0, t.inv_dy, t.ny, t.values)


def pack(p: PlantParams) -> Packed:
    """Flatten a :class:`bench.plant.params.PlantParams` for :func:`run`."""
    from bench.plant.tables import Table1D

    b = p.battery
    soc_ax = b.pwr_discharge_max_w.x
    pd = Table1D(soc_ax, b.pwr_discharge_max_w(soc_ax, b.cell_temp_c), x_name="soc", y_name="pwr_w").uniform()
    soc_ax = b.pwr_charge_max_w.x
    pc = Table1D(soc_ax, b.pwr_charge_max_w(soc_ax, b.cell_temp_c), x_name="soc", y_name="pwr_w").uniform()
    g = p.genset
    mo = p.motor
    return Packed(
        kp=p.driver.kp_per_radps,
        ki=p.driver.ki_per_rad,
        r_wheel=p.chassis.wheel_radius_m,
        m_eq=p.equivalent_mass_kg,
        f_brake_max=p.chassis.brake_force_max_n,
        ratio=p.transmission.ratio,
        w_cut=mo.loss_cutoff_speed_radps,
        vmax=b.v_ocv_max_v,
        dod=b.dod_fact_v,
        r_pack=b.r_pack_ohm,
        q_as=b.capacity_ah * 3600.0,
        soc_min=b.soc_min,
        soc_max=b.soc_max,
        i_dis_max=b.current_discharge_max_a,
        i_chg_max=b.current_charge_max_a,
        regen_full=float(mo.regen_soc_factor.x[0]),
        regen_none=float(mo.regen_soc_factor.x[-1]),
        gen_present=1.0 if g else 0.0,
        gen_soc_on=g.soc_on if g else 0.0,
        gen_soc_off=g.soc_off if g else 0.0,
        gen_pe=g.elec_power_w if g else 0.0,
        gen_pm=g.mech_power_w if g else 0.0,
        gen_fuel_gps=g.fuel_rate_gps if g else 0.0,
        gen_lhv=g.fuel_lhv_j_per_g if g else 0.0,
        ttrac=_u2(mo.torque_tractive_max_nm.uniform()),
        treg=_u2(mo.torque_regen_max_nm.uniform()),
        lmot=_u2(mo.loss_w.uniform()),
        linv=_u2(p.inverter.loss_w.uniform()),
        pdis=_u1(pd),
        pchg=_u1(pc),
        eta=_u1(p.transmission.efficiency.uniform()),
        drag=_u1(p.chassis.drag.torque_nm.uniform()),
        r1=b.r1_pack_ohm,
        tau_rc=b.rc_tau_s if b.rc_r1_ratio > 0.0 else 0.0,
    )


def initial_state(p: PlantParams) -> list[float]:
    """State list at rest with the plant's initial SOC."""
    b = p.battery
    ocv = b.ocv_v(b.soc_initial)
    return [0.0, b.soc_initial, 0.0, ocv, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]


def _l1(t: Lut1, x: float) -> float:
    x0, ix, n, v = t
    f = (x - x0) * ix
    if f <= 0.0:
        return v[0]
    if f >= n - 1:
        return v[n - 1]
    i = int(f)
    a = v[i]
    return a + (f - i) * (v[i + 1] - a)


def _l2(t: Lut2, x: float, y: float) -> float:
    x0, ix, nx, y0, iy, ny, v = t
    fx = (x - x0) * ix
    if fx <= 0.0:
        fx = 0.0
    elif fx >= nx - 1:
        fx = nx - 1.000000001
    fy = (y - y0) * iy
    if fy <= 0.0:
        fy = 0.0
    elif fy >= ny - 1:
        fy = ny - 1.000000001
    i = int(fx)
    j = int(fy)
    ax = fx - i
    ay = fy - j
    k = i * ny + j
    z00 = v[k]
    z01 = v[k + 1]
    z10 = v[k + ny]
    z11 = v[k + ny + 1]
    lo = z00 + ay * (z01 - z00)
    return lo + ax * (z10 + ay * (z11 - z10) - lo)


def run(
    pk: Packed,
    st: Vec,
    acc: Vec,
    vref: Series,
    fext: Series,
    iaux: Series,
    dt_in: float,
    t0_s: float,
    dt: float,
    n: int,
    rec_every: int,
    rec: Rows,
) -> int:
    """Advance the plant ``n`` steps of ``dt`` [s], updating ``st`` and ``acc`` in place.

    Inputs ``vref`` [m/s], ``fext`` [N], ``iaux`` [A] are sequences sampled every ``dt_in`` [s]
    from time 0; step k uses them linearly interpolated at ``t0_s + k·dt``, held after the end.
    Every ``rec_every`` steps (0: never) a row of :data:`REC_NAMES` values is written to the
    2-D array ``rec`` (rows ≥ n // rec_every + 1), after the global steps ``t0_s/dt + k`` that are
    multiples of ``rec_every``. Returns the number of rows written.
    Written so that numba can compile it unchanged (:mod:`bench.plant.accel`): plain indexing,
    no allocation, helpers resolved as module globals.
    """
    (
        kp,
        ki,
        r,
        m_eq,
        f_brake_max,
        ratio,
        w_cut,
        vmax,
        dod,
        r_pack,
        q_as,
        soc_min,
        soc_max,
        i_dis_max,
        i_chg_max,
        regen_full,
        regen_none,
        gen_present,
        gen_soc_on,
        gen_soc_off,
        gen_pe,
        gen_pm,
        gen_fuel_gps,
        gen_lhv,
        ttrac,
        treg,
        lmot,
        linv,
        pdis,
        pchg,
        eta_t,
        drag_t,
        r1,
        tau_rc,
    ) = pk
    v = st[0]
    soc = st[1]
    integ = st[2]
    vb = st[3]
    gen_on = st[4]
    dist = st[5]
    ib = st[6]
    tm = st[7]
    us = st[8]
    fb_act = st[9]
    fault = st[10]
    v_rc = st[11]
    e_chem = acc[0]
    e_ext = acc[1]
    e_mot = acc[2]
    e_inv = acc[3]
    e_tr = acc[4]
    e_bat = acc[5]
    e_brk = acc[6]
    e_drg = acc[7]
    e_aux = acc[8]
    e_term = acc[9]
    e_fuel = acc[10]
    e_eng = acc[11]
    e_gen = acc[12]
    fuel_g = acc[13]
    e_regen = acc[14]
    e_mdc = acc[15]
    e_rc = acc[16]
    n_in = len(vref)
    last = n_in - 1
    inv_dt_in = 1.0 / dt_in
    inv_r = 1.0 / r
    dt_over_m = dt / m_eq
    m_over_dt = m_eq / dt
    two_r = 2.0 * r_pack
    regen_span = 1.0 / (regen_none - regen_full)
    inv_q = dt / q_as
    rc_e = math.exp(-dt / tau_rc) if tau_rc > 0.0 else 0.0
    rc_b = r1 * (1.0 - rc_e)
    l1 = _l1
    l2 = _l2
    rows = 0
    # rows on the global step grid (step t0_s/dt + k), so a run split into segments records the
    # same rows as one call
    next_rec = (-int(math.floor(t0_s / dt + 0.5))) % rec_every if rec_every > 0 else -1
    for k in range(n):
        # inputs, linearly interpolated at this step's time
        f = (t0_s + k * dt) * inv_dt_in
        i = int(f)
        if i >= last:
            vr = vref[last]
            fe = fext[last]
            ia = iaux[last]
        else:
            a = f - i
            x = vref[i]
            vr = x + a * (vref[i + 1] - x)
            x = fext[i]
            fe = x + a * (fext[i + 1] - x)
            x = iaux[i]
            ia = x + a * (iaux[i + 1] - x)
        # driver: PI on the wheel-speed error [rad/s], conditional-integration anti-windup
        err = (vr - v) * inv_r
        u = kp * err + integ
        if u > 1.0:
            us = 1.0
            if err < 0.0:
                integ += ki * err * dt
        elif u < -1.0:
            us = -1.0
            if err > 0.0:
                integ += ki * err * dt
        else:
            us = u
            integ += ki * err * dt
        ww = v * inv_r
        wm = ww * ratio
        ocv = vmax - dod * (1.0 - soc)
        # genset on/off by SOC with hysteresis
        if gen_present > 0.0:
            if gen_on > 0.0:
                if soc >= gen_soc_off:
                    gen_on = 0.0
            elif soc <= gen_soc_on:
                gen_on = 1.0
        p_gen = gen_pe * gen_on
        p_aux = vb * ia
        # motor torque: throttle × max, limited by the battery's discharge power
        fb = 0.0
        if us > 0.0:
            tm = us * l2(ttrac, wm, vb)
            if soc > soc_min:
                p_dis = l1(pdis, soc)
                x = vb * i_dis_max
                if x < p_dis:
                    p_dis = x
            else:
                p_dis = 0.0
            p_av = p_dis + p_gen - p_aux
            if p_av <= 0.0:
                tm = 0.0
            elif wm > 1e-6:
                loss = (l2(lmot, tm, wm) + l2(linv, tm, wm)) if wm >= w_cut else 0.0
                if tm * wm + loss > p_av:
                    tm = (p_av - loss) / wm
                    if tm < 0.0:
                        tm = 0.0
        elif us < 0.0:
            b = -us
            if b >= 0.5:
                frac = 1.0
                fb = (b - 0.5) * 2.0 * f_brake_max
            else:
                frac = b * 2.0
            if soc <= regen_full:
                fac = 1.0
            elif soc >= regen_none:
                fac = 0.0
            else:
                fac = (regen_none - soc) * regen_span
            if wm < w_cut:
                fac *= wm / w_cut
            tm = -frac * fac * l2(treg, wm, vb)
            if tm < 0.0 and wm > 1e-6:
                if soc < soc_max:
                    p_chg = l1(pchg, soc)
                    x = vb * i_chg_max
                    if x < p_chg:
                        p_chg = x
                else:
                    p_chg = 0.0
                p_av = p_chg - p_gen + p_aux
                if p_av < 0.0:
                    p_av = 0.0
                loss = (l2(lmot, tm, wm) + l2(linv, tm, wm)) if wm >= w_cut else 0.0
                if -(tm * wm + loss) > p_av:
                    tm = -(p_av + loss) / wm
                    if tm > 0.0:
                        tm = 0.0
        else:
            tm = 0.0
        # transmission and chassis
        eta = l1(eta_t, ww)
        t_w = tm * ratio * eta if tm >= 0.0 else tm * ratio / eta
        f_drive = t_w * inv_r
        if v > 0.0:
            f_drag = l1(drag_t, ww) * inv_r
        else:
            f_drag = 0.0
            if fb > 0.0 and f_drive - fe <= fb:
                fb = 0.0  # at standstill the brakes only hold (handled below), they do no work
        f_oth = f_drive - fe - f_drag
        v1 = v + (f_oth - fb) * dt_over_m
        if v1 < 0.0:
            # the car cannot roll backwards (thesis: speed >= 0): brakes hold it, taking exactly the rest
            v1 = 0.0
            fb = f_oth + v * m_over_dt
        vm = 0.5 * (v + v1)
        wwm = vm * inv_r
        wmm = wwm * ratio
        # energy over the step at the mid-step speed (closes exactly, see module docstring)
        if wmm >= w_cut:
            lm = l2(lmot, tm, wmm)
            li = l2(linv, tm, wmm)
        else:
            lm = 0.0
            li = 0.0
        p_dc = tm * wmm + lm + li
        p_bus = p_dc - p_gen
        ocv_e = ocv - v_rc
        c = ocv_e - r_pack * ia
        disc = c * c - 2.0 * two_r * p_bus
        if disc < 0.0:
            disc = 0.0  # more power than the pack can pass: clamp at its maximum (never reached within limits)
            p_bus = c * c / (2.0 * two_r)
        i_inv = (c - math.sqrt(disc)) / two_r if r_pack > 0.0 else p_bus / c
        ib = i_inv + ia
        vb = ocv_e - r_pack * ib
        e_chem += ocv * ib * dt
        e_term += vb * ib * dt
        e_bat += r_pack * ib * ib * dt
        e_rc += v_rc * ib * dt
        v_rc = v_rc * rc_e + rc_b * ib
        e_aux += vb * ia * dt
        e_mot += lm * dt
        e_inv += li * dt
        if p_dc < 0.0:
            e_regen -= p_dc * dt
        else:
            e_mdc += p_dc * dt
        e_tr += (tm * ratio - t_w) * wwm * dt
        e_ext += fe * vm * dt
        e_brk += fb * vm * dt
        e_drg += f_drag * vm * dt
        if gen_on > 0.0:
            fg = gen_fuel_gps * dt
            fuel_g += fg
            e_fuel += fg * gen_lhv
            e_eng += fg * gen_lhv - gen_pm * dt
            e_gen += (gen_pm - gen_pe) * dt
        soc -= ib * inv_q
        dist += vm * dt
        v = v1
        fb_act = fb
        fault = 1.0 if soc <= soc_min else 0.0
        if next_rec >= 0:
            if next_rec == 0:
                row = rec[rows]
                row[0] = t0_s + (k + 1) * dt
                row[1] = v
                row[2] = vr
                row[3] = soc
                row[4] = vb
                row[5] = ib
                row[6] = tm
                row[7] = us
                row[8] = dist
                row[9] = e_chem
                row[10] = e_term
                row[11] = gen_on
                rows += 1
                next_rec = rec_every
            next_rec -= 1
    st[0] = v
    st[1] = soc
    st[2] = integ
    st[3] = vb
    st[4] = gen_on
    st[5] = dist
    st[6] = ib
    st[7] = tm
    st[8] = us
    st[9] = fb_act
    st[10] = fault
    st[11] = v_rc
    acc[0] = e_chem
    acc[1] = e_ext
    acc[2] = e_mot
    acc[3] = e_inv
    acc[4] = e_tr
    acc[5] = e_bat
    acc[6] = e_brk
    acc[7] = e_drg
    acc[8] = e_aux
    acc[9] = e_term
    acc[10] = e_fuel
    acc[11] = e_eng
    acc[12] = e_gen
    acc[13] = fuel_g
    acc[14] = e_regen
    acc[15] = e_mdc
    acc[16] = e_rc
    return rows


def step_ext(
    pk: Packed,
    st: list[float],
    acc: list[float],
    vr: float,
    fe: float,
    ia: float,
    dt: float,
    lim_dis_w: float,
    lim_chg_w: float,
    lim_dis_a: float,
    lim_chg_a: float,
    has_limits: bool,
    ext_torque_nm: float,
    ext_dc_a: float,
    has_motor: bool,
) -> float:
    """One step of ``dt`` [s] with external ECUs in the loop; returns the driver's torque request [Nm].

    The real-time path for hardware in the loop (pure Python; :func:`run` keeps the
    no-override path, and the numba/batch engines have no overrides). Same equations as
    :func:`run` with inputs held over the step, except:

    * ``has_limits`` (an external BMS): the discharge/charge power limits are ``lim_dis_w`` /
      ``lim_chg_w`` [W] and the current limits ``lim_dis_a`` / ``lim_chg_a`` [A] (``inf``: none)
      instead of the plant's tables, and the plant's own SOC window does not cut power.
    * ``has_motor`` (an external inverter): the torque on the shaft is ``ext_torque_nm`` and the
      inverter's DC current ``ext_dc_a`` [A, + drawn] is the battery's load current, so the DC
      power is ``V_batt·ext_dc_a`` with ``V_batt = OCV − R·(ext_dc_a + i_aux)``; its difference
      to the shaft power ``T·ω_m(mid-step)`` is booked as ``motor_loss_j`` (the external drive's
      motor+inverter loss, which can be transiently negative when the reported torque and
      current disagree) and ``inverter_loss_j`` gets nothing. The books still close exactly.
      The torque request (returned) is what the plant's own motor model would have given
      within the battery limits: that is what the inverter is asked for.
    """
    (
        kp,
        ki,
        r,
        m_eq,
        f_brake_max,
        ratio,
        w_cut,
        vmax,
        dod,
        r_pack,
        q_as,
        soc_min,
        soc_max,
        i_dis_max,
        i_chg_max,
        regen_full,
        regen_none,
        gen_present,
        gen_soc_on,
        gen_soc_off,
        gen_pe,
        gen_pm,
        gen_fuel_gps,
        gen_lhv,
        ttrac,
        treg,
        lmot,
        linv,
        pdis,
        pchg,
        eta_t,
        drag_t,
        r1,
        tau_rc,
    ) = pk
    v, soc, integ, vb, gen_on, v_rc = st[0], st[1], st[2], st[3], st[4], st[11]
    inv_r = 1.0 / r
    if has_limits:
        soc_lo, soc_hi = -1.0, 2.0
        i_dis_max = lim_dis_a
        i_chg_max = lim_chg_a
    else:
        soc_lo, soc_hi = soc_min, soc_max
    # driver
    err = (vr - v) * inv_r
    u = kp * err + integ
    if u > 1.0:
        us = 1.0
        if err < 0.0:
            integ += ki * err * dt
    elif u < -1.0:
        us = -1.0
        if err > 0.0:
            integ += ki * err * dt
    else:
        us = u
        integ += ki * err * dt
    ww = v * inv_r
    wm = ww * ratio
    ocv = vmax - dod * (1.0 - soc)
    if gen_present > 0.0:
        if gen_on > 0.0:
            if soc >= gen_soc_off:
                gen_on = 0.0
        elif soc <= gen_soc_on:
            gen_on = 1.0
    p_gen = gen_pe * gen_on
    p_aux = vb * ia
    fb = 0.0
    if us > 0.0:
        tm = us * _l2(ttrac, wm, vb)
        if soc > soc_lo:
            p_dis = lim_dis_w if has_limits else _l1(pdis, soc)
            x = vb * i_dis_max
            if x < p_dis:
                p_dis = x
        else:
            p_dis = 0.0
        p_av = p_dis + p_gen - p_aux
        if p_av <= 0.0:
            tm = 0.0
        elif wm > 1e-6:
            loss = (_l2(lmot, tm, wm) + _l2(linv, tm, wm)) if wm >= w_cut else 0.0
            if tm * wm + loss > p_av:
                tm = (p_av - loss) / wm
                if tm < 0.0:
                    tm = 0.0
    elif us < 0.0:
        b = -us
        if b >= 0.5:
            frac = 1.0
            fb = (b - 0.5) * 2.0 * f_brake_max
        else:
            frac = b * 2.0
        if soc <= regen_full:
            fac = 1.0
        elif soc >= regen_none:
            fac = 0.0
        else:
            fac = (regen_none - soc) / (regen_none - regen_full)
        if wm < w_cut:
            fac *= wm / w_cut
        tm = -frac * fac * _l2(treg, wm, vb)
        if tm < 0.0 and wm > 1e-6:
            if soc < soc_hi:
                p_chg = lim_chg_w if has_limits else _l1(pchg, soc)
                x = vb * i_chg_max
                if x < p_chg:
                    p_chg = x
            else:
                p_chg = 0.0
            p_av = p_chg - p_gen + p_aux
            if p_av < 0.0:
                p_av = 0.0
            loss = (_l2(lmot, tm, wm) + _l2(linv, tm, wm)) if wm >= w_cut else 0.0
            if -(tm * wm + loss) > p_av:
                tm = -(p_av + loss) / wm
                if tm > 0.0:
                    tm = 0.0
    else:
        tm = 0.0
    t_req = tm
    if has_motor:
        tm = ext_torque_nm
    eta = _l1(eta_t, ww)
    fb0 = fb
    # the limits were applied at the step's start; the books use the mid-step speed, which can
    # pass them by a fraction of a percent: an external BMS's limit is hard, so correct the torque
    for _it in range(4):
        fb = fb0
        t_w = tm * ratio * eta if tm >= 0.0 else tm * ratio / eta
        f_drive = t_w * inv_r
        if v > 0.0:
            f_drag = _l1(drag_t, ww) * inv_r
        else:
            f_drag = 0.0
            if fb > 0.0 and f_drive - fe <= fb:
                fb = 0.0
        f_oth = f_drive - fe - f_drag
        v1 = v + (f_oth - fb) * dt / m_eq
        if v1 < 0.0:
            v1 = 0.0
            fb = f_oth + v * m_eq / dt
        vm = 0.5 * (v + v1)
        wwm = vm * inv_r
        wmm = wwm * ratio
        ocv_e = ocv - v_rc
        c = ocv_e - r_pack * ia
        two_r = 2.0 * r_pack
        if has_motor:
            # the inverter draws ext_dc_a at the DC bus (= pack terminal) voltage vb1 = c − R·x, the
            # genset feeds p_gen, the pack gives x: (c − R·x)·(x − e) + p_gen = 0, the smaller root
            e = ext_dc_a
            if r_pack > 0.0:
                q = c + r_pack * e
                i_inv = (q - math.sqrt((c - r_pack * e) ** 2 + 4.0 * r_pack * p_gen)) / two_r
                if i_inv > c / two_r:
                    i_inv = c / two_r  # more than the pack can pass: clamp at its maximum power
            else:
                i_inv = e - p_gen / c
            p_dc = (c - r_pack * i_inv) * i_inv + p_gen  # the inverter's DC power (= V_batt·e unclamped)
            lm = p_dc - tm * wmm
            li = 0.0
            ib = i_inv + ia
            vb = ocv_e - r_pack * ib
        else:
            if wmm >= w_cut:
                lm = _l2(lmot, tm, wmm)
                li = _l2(linv, tm, wmm)
            else:
                lm = 0.0
                li = 0.0
            p_dc = tm * wmm + lm + li
            p_bus = p_dc - p_gen
            disc = c * c - 2.0 * two_r * p_bus
            if disc < 0.0:
                disc = 0.0
            i_inv = (c - math.sqrt(disc)) / two_r if r_pack > 0.0 else p_bus / c
            ib = i_inv + ia
            vb = ocv_e - r_pack * ib
        if not has_limits or has_motor or wmm < 1e-6 or _it == 3:
            break
        p_term = vb * ib
        if tm > 0.0:
            ex = p_term - lim_dis_w
            x = (ib - lim_dis_a) * vb
        elif tm < 0.0:
            ex = -lim_chg_w - p_term
            x = (-lim_chg_a - ib) * vb
        else:
            break
        if x > ex:
            ex = x
        if ex <= 0.0:
            break
        # dP/dT ≈ ω_m; aim 1e-6 below the limit
        d = (ex + 1e-6 * (lim_dis_w if tm > 0.0 else lim_chg_w) + 1e-3) / wmm
        tm = tm - d if tm > 0.0 else tm + d
        if (tm < 0.0) != (t_req < 0.0) or tm == 0.0:
            tm = 0.0
        t_req = tm
    acc[0] += ocv * ib * dt
    acc[9] += vb * ib * dt
    acc[5] += r_pack * ib * ib * dt
    acc[16] += v_rc * ib * dt
    acc[8] += vb * ia * dt
    acc[2] += lm * dt
    acc[3] += li * dt
    if p_dc < 0.0:
        acc[14] -= p_dc * dt
    else:
        acc[15] += p_dc * dt
    acc[4] += (tm * ratio - t_w) * wwm * dt
    acc[1] += fe * vm * dt
    acc[6] += fb * vm * dt
    acc[7] += f_drag * vm * dt
    if gen_on > 0.0:
        fg = gen_fuel_gps * dt
        acc[13] += fg
        acc[10] += fg * gen_lhv
        acc[11] += fg * gen_lhv - gen_pm * dt
        acc[12] += (gen_pm - gen_pe) * dt
    soc -= ib * dt / q_as
    st[0] = v1
    st[1] = soc
    st[2] = integ
    st[3] = vb
    st[4] = gen_on
    st[5] += vm * dt
    st[6] = ib
    st[7] = tm
    st[8] = us
    st[9] = fb
    st[10] = 1.0 if soc <= soc_min else 0.0
    if tau_rc > 0.0:
        e = math.exp(-dt / tau_rc)
        st[11] = v_rc * e + r1 * (1.0 - e) * ib
    return t_req
