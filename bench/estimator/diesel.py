"""Diesel propulsion torque: the ECU signal's clutch, slip and neutral artefacts (thesis 4.3.1, 5.1.4).

The ECU's propulsion-torque signal is the crankshaft torque times the *measured*
engine/wheel speed ratio and carries no clutch information. :class:`DieselTorqueCorrector`
fixes it sample by sample from the clutch switch and the speed ratio against the known gear
ratios (Table 4.1); every rule is causal, so the offline driver (:func:`correct_series`) and the
real-time estimator run the same class.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from bench.core.errors import ParameterError

__all__ = [
    "DieselTorqueCorrector",
    "correct_series",
    "LOCKED",
    "CLUTCH",
    "SLIP",
    "NEUTRAL",
    "STANDSTILL",
    "NO_RATIO",
    "STATE_NAMES",
]

#: Diesel corrector states (stored per sample in ForceTrace.diesel_state).
LOCKED, CLUTCH, SLIP, NEUTRAL, STANDSTILL, NO_RATIO = 0, 1, 2, 3, 4, 5
STATE_NAMES = {
    LOCKED: "locked",
    CLUTCH: "clutch_pressed",
    SLIP: "slip_reconstructed",
    NEUTRAL: "neutral",
    STANDSTILL: "standstill",
    NO_RATIO: "no_ratio_signal",
}


class DieselTorqueCorrector:
    """Correct a diesel ECU's propulsion-torque signal sample by sample (thesis 4.3.1, 5.1.4).

    The signal is ``T_crank · ω_engine/ω_wheel``: right while a gear is engaged and the
    clutch closed, wrong otherwise. With the engine/wheel speed ratio
    ``g_act = ω_engine / (v / r)`` compared with each total ratio ``G_k = gear_k · final_drive``:

    * **clutch pedal pressed** (switch): the drivetrain transmits no torque, ``T_prop = 0``
      (the signal goes negative here in the thesis's Fig. 5.8: engine drag × a bogus ratio);
    * **locked**: ``g_act`` within ``tol`` of some ``G_k`` → the signal is right, passed on,
      and ``k`` remembered;
    * **slip** (ratio matches no gear, clutch switch released, within ``slip_hold_s`` of the
      last locked sample or of the clutch release, or launching below ``launch_kmh``): the
      clutch is closing or not yet open. A slipping clutch passes the crankshaft torque, so
      the wheel torque is ``T_crank·G_k``, while the signal used ``g_act > G_k`` (the
      over-estimate just before a clutch press, Fig. 5.9). Reconstructed as
      ``signal · G_k / g_act``, with ``k`` the last locked gear before a clutch press, the
      nearest ratio below ``g_act`` after one (the gear being engaged), first gear when launching;
    * **neutral** (no gear matches for longer than ``slip_hold_s``): ``T_prop = 0``;
    * **standstill** (speed below ``standstill_kmh``; the ratio is undefined and the thesis
      notes an idle error in the signal): ``T_prop = 0``.

    Every rule is causal, so the real-time estimator uses this same class. Without an
    engine-speed signal only the clutch rule applies (state ``no_ratio_signal``).

    :param gear_ratios: forward gear ratios (Table 4.1), any order.
    :param final_drive: final-drive ratio.
    :param wheel_radius_m: logged wheel radius [m].
    """

    def __init__(
        self,
        gear_ratios: Sequence[float] | None,
        final_drive: float | None,
        wheel_radius_m: float,
        *,
        tol: float = 0.05,
        slip_hold_s: float = 1.5,
        launch_kmh: float = 12.0,
        standstill_kmh: float = 1.0,
        engine_inertia_kgm2: float = 0.0,
        lock_accel_tol_radps2: float = 100.0,
    ) -> None:
        if not gear_ratios or final_drive is None or not final_drive > 0:
            raise ParameterError("diesel torque correction needs gear_ratios and a positive final_drive")
        self.total = sorted((float(g) * float(final_drive) for g in gear_ratios), reverse=True)
        self.r = float(wheel_radius_m)
        self.tol = tol
        self.slip_hold_s = slip_hold_s
        self.launch_mps = launch_kmh / 3.6
        self.standstill_mps = standstill_kmh / 3.6
        self.gear = 0  # index into self.total of the last locked gear (0 = first)
        self.t_locked = -math.inf
        self.shifted = False  # the clutch was pressed since the last locked sample
        self.j_engine = float(engine_inertia_kgm2)
        self.lock_tol = 0.01  # ratio match that overrides a pressed clutch switch
        #: a locked engine turns with the wheels: |dω_e/dt − G·dω_wheel/dt| within this [rad/s²],
        #: or the ratio match is an engine sweeping through G_k while the clutch slips
        self.lock_accel_tol = float(lock_accel_tol_radps2)
        self.crank_offset_nm = 0.0  #: zero offset of the ECU's crank torque (auto-zero at idle)
        self.ratio_used = 0.0  #: total ratio the last sample's torque was carried through (0: none)
        self.counts = {name: 0 for name in STATE_NAMES.values()}

    def reset(self) -> None:
        self.gear = 0
        self.t_locked = -math.inf
        self.shifted = False

    def correct(
        self,
        t_s: float,
        signal_nm: float,
        speed_mps: float,
        clutch_pressed: bool,
        engine_rpm: float | None,
        engine_accel_radps2: float = 0.0,
        engine_torque_nm: float | None = None,
        wheel_accel_radps2: float | None = None,
    ) -> tuple[float, int]:
        """Corrected wheel-axle torque [Nm] and the state code for one sample at ``t_s`` [s].

        ``engine_accel_radps2`` (dω_e/dt) removes the torque that accelerates the engine's own
        inertia (``engine_inertia_kgm2``) from what reaches the wheels; the ECU's signal keeps it.

        With ``engine_torque_nm`` (the ECU's crank-torque estimate) the torque is rebuilt by the
        engine's own balance instead: the clutch passes ``T_crank − J_e·dω_e/dt`` whatever the
        pedal switch says (an open clutch passes ≈ 0 by that balance, a slipping one its
        capacity, a closed one everything), times the ratio of the engaged gear: the matched
        one, first gear when starting off, the held or next gear through a shift (rules as
        above), none in neutral. This also covers the bite point the "rough" switch still
        reports as pressed, and starting off, where the speed ratio is meaningless.

        With ``wheel_accel_radps2`` (dω_wheel/dt) a ratio match only counts as locked while the
        engine also accelerates with the wheels through that ratio (within
        ``lock_accel_tol_radps2``): when the clutch closes after a shift, the engine's speed
        sweeps through the ratios of the gears between (a 2→1 downshift passes 2nd's) for a few
        samples, and such a match is no lock.
        """
        self.ratio_used = 0.0
        if engine_torque_nm is not None and engine_rpm is not None and engine_rpm == engine_rpm:
            state, ratio = self._balance_ratio(
                t_s, speed_mps, clutch_pressed, engine_rpm, engine_accel_radps2, wheel_accel_radps2
            )
            self.counts[STATE_NAMES[state]] += 1
            self.ratio_used = ratio
            t_clutch = engine_torque_nm - self.crank_offset_nm - self.j_engine * engine_accel_radps2
            return t_clutch * ratio, state
        state, out = self._correct(t_s, signal_nm, speed_mps, clutch_pressed, engine_rpm)
        self.counts[STATE_NAMES[state]] += 1
        if self.ratio_used:
            # out was T_est·G; take off the offset and the engine's inertia torque, both at the crank
            out -= (self.crank_offset_nm + self.j_engine * engine_accel_radps2) * self.ratio_used
        return out, state

    def _turns_with(self, gk: float, alpha_e: float, alpha_w: float | None) -> bool:
        return alpha_w is None or abs(alpha_e - gk * alpha_w) <= self.lock_accel_tol

    def _balance_ratio(
        self,
        t_s: float,
        speed_mps: float,
        clutch_pressed: bool,
        engine_rpm: float,
        alpha_e: float,
        alpha_w: float | None = None,
    ) -> tuple[int, float]:
        """State and the total ratio the clutch torque reaches the wheels through (engine balance)."""
        total = self.total
        w_e = engine_rpm * (math.pi / 30.0)
        if speed_mps < self.launch_mps:
            g_act = w_e * self.r / speed_mps if speed_mps > 0.05 else math.inf
            if abs(g_act - total[0]) <= self.tol * total[0] and self._turns_with(total[0], alpha_e, alpha_w):
                self._lock(t_s, 0)
                return LOCKED, g_act
            # starting off (or creeping) in first; an open clutch passes ~0 by the balance itself
            self.gear, self.shifted, self.t_locked = 0, False, t_s
            return (STANDSTILL if speed_mps < self.standstill_mps else SLIP), total[0]
        g_act = w_e * self.r / speed_mps
        for k, gk in enumerate(total):
            if abs(g_act - gk) <= self.tol * gk and self._turns_with(gk, alpha_e, alpha_w):
                self._lock(t_s, k)
                return LOCKED, g_act
        if clutch_pressed:
            self.shifted = True
            self.t_locked = t_s
        if (t_s - self.t_locked) <= self.slip_hold_s:
            if self.shifted:
                # the gear being engaged pulls the engine towards its ratio: up (a downshift,
                # engine too slow: the ratio above g_act) or down (an upshift: the one below)
                below = next((i for i, gk in enumerate(total) if gk <= g_act), len(total) - 1)
                above = max(0, below - 1) if total[below] < g_act else below
                if alpha_e > 20.0:
                    k = above
                elif alpha_e < -20.0:
                    k = below
                else:
                    k = below if math.log(g_act / total[below]) <= math.log(total[above] / g_act) else above
            else:
                k = self.gear
            return (CLUTCH if clutch_pressed else SLIP), total[k]
        return NEUTRAL, 0.0

    def _lock(self, t_s: float, k: int) -> None:
        self.gear = k
        self.t_locked = t_s
        self.shifted = False

    def _correct(
        self, t_s: float, signal_nm: float, speed_mps: float, clutch_pressed: bool, engine_rpm: float | None
    ) -> tuple[int, float]:
        if engine_rpm is None or engine_rpm != engine_rpm:
            if clutch_pressed:
                return CLUTCH, 0.0
            return NO_RATIO, signal_nm
        if speed_mps < self.standstill_mps:
            return STANDSTILL, 0.0
        g_act = (engine_rpm * (math.pi / 30.0)) * self.r / speed_mps
        total = self.total
        tol = self.tol
        if clutch_pressed:
            # the switch is rough (thesis 4.3.1): it reads pressed through part of the bite
            # point. A ratio that matches a gear means the plates grip; else torque is 0.
            for gk in total:
                if abs(g_act - gk) <= self.lock_tol * gk:
                    self.ratio_used = g_act
                    return LOCKED, signal_nm
            self.shifted = True  # a gear change may follow: the held gear is no longer known
            self.t_locked = t_s  # the slip allowance counts from the clutch release
            return CLUTCH, 0.0
        for k, gk in enumerate(total):
            if abs(g_act - gk) <= tol * gk:
                self.gear = k
                self.t_locked = t_s
                self.shifted = False
                self.ratio_used = g_act
                return LOCKED, signal_nm
        launching = speed_mps < self.launch_mps and g_act > total[0]
        if launching:
            self.gear, self.shifted, self.t_locked = 0, False, t_s
        if launching or (t_s - self.t_locked) <= self.slip_hold_s:
            if self.shifted:
                # after a clutch press the engaged gear is the one the engine speed is
                # converging on: the nearest ratio below g_act (slip makes the engine faster)
                k = next((i for i, gk in enumerate(total) if gk <= g_act), len(total) - 1)
            else:
                k = self.gear  # slip before a clutch press: still the gear last locked
            self.ratio_used = total[k]
            return SLIP, signal_nm * total[k] / g_act
        return NEUTRAL, 0.0


def correct_series(
    corr: DieselTorqueCorrector,
    t_abs: npt.NDArray[np.float64],
    t_sig: npt.NDArray[np.float64],
    speed_mps: npt.NDArray[np.float64],
    clutch: npt.NDArray[np.float64] | None,
    eng_rpm: npt.NDArray[np.float64] | None,
    alpha_e: npt.NDArray[np.float64] | None,
    t_eng: npt.NDArray[np.float64] | None = None,
    alpha_w: npt.NDArray[np.float64] | None = None,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int8], npt.NDArray[np.float64]]:
    """Run ``corr`` over a drive's grid (:meth:`DieselTorqueCorrector.correct` per sample).

    Returns the corrected wheel-axle torque [Nm], the state code and the total ratio used per sample.
    """
    out = np.empty_like(t_sig)
    ratio = np.zeros_like(t_sig)
    states = np.empty(len(t_sig), dtype=np.int8)
    n = len(t_sig)
    cl = clutch if clutch is not None else np.zeros(n)
    er: list[float | None] = eng_rpm.tolist() if eng_rpm is not None else [None] * n
    al: list[float] = alpha_e.tolist() if alpha_e is not None else [0.0] * n
    te: list[float | None] = t_eng.tolist() if t_eng is not None else [None] * n
    aw: list[float | None] = alpha_w.tolist() if alpha_w is not None else [None] * n
    correct = corr.correct
    for i, (t, x, v, c, e, a, q, w) in enumerate(
        zip(t_abs.tolist(), t_sig.tolist(), speed_mps.tolist(), cl.tolist(), er, al, te, aw, strict=False)
    ):
        out[i], states[i] = correct(t, x, v, c >= 0.5, e, a, q, w)
        ratio[i] = corr.ratio_used
    return out, states, ratio
