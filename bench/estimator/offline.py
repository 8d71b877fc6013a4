"""The external road load F_ext from a logged drive, offline (thesis 4.1, 5.1).

``T_ext = T_prop − T_brake − m·r·dv/dt`` (4.3–4.4), ``F_ext = T_ext / r`` (4.5),
``T_brake = c·p_brake`` (4.6), with ``m`` and ``r`` those of the *logged* vehicle.

Propulsion torque at the wheel axle
    * electric (4.9): ``T_prop = T_motor·g·η`` while motoring and ``T_motor·g/η``
      while regenerating: η is applied in the direction of power flow, so the
      gearbox always loses power (wheel power < motor power when driving, motor
      power < wheel power when braking on the motor).
    * diesel (4.7–4.8): the ECU's propulsion-torque signal, which is the crankshaft
      torque times the *measured* engine/wheel speed ratio and carries no clutch
      information (thesis 4.3.1, 5.1.4). :class:`DieselTorqueCorrector` fixes it,
      frame by frame, from the clutch switch and the speed ratio against the known
      gear ratios (Table 4.1); see its docstring for the rules and the reasons.

Offline processing (as the thesis did it, on a finer grid): every signal is put on
a uniform grid (``dt_s``, default 10 ms; linear interpolation, switches held), then
speed, T_prop and T_brake are all filtered with the *same* zero-phase Butterworth
filter (``filtfilt``) and the acceleration is the central difference of the filtered
speed. Because every term is filtered identically and the equation is linear, the
result is exactly the low-passed F_ext: no term leads or lags another, and a fast
torque change is never set against a smoothed acceleration.

Standing still (filtered speed ≤ 1 km/h) F_ext is 0 by definition: the brakes hold the
car, and the static brake torque (c·p of a driver waiting at a light) is no road load. For
the same reason c·p counts only while the logged speed is above zero: the deceleration
steps to zero when the wheels stop, and so must the brake torque, or the filter smears a
held pedal into the last moving samples of every stop.

Table 5.1 statistics (:func:`drive_stats`) are time statistics while moving
(speed > 1 km/h). ``sum_f_ext_mn`` is the thesis's ΣF_ext: the sum of F_ext over the
moving samples of a 0.1 s grid (its export rate, 4.3.4), i.e. ``∫F_ext dt / 0.1 s``;
this reading reproduces its magnitudes (6.03 MN at a mean of 476.9 N is 12,644 samples,
1,264 s at 67.7 km/h, ≈ 24 km; the N drives give ≈ 32 km on all three logs).
``wheel_energy_kwh`` is ∫max(T_prop, 0)·ω_wheel dt: positive torque only, as the thesis
did. The thesis's E values (12.9 kWh for drive S) are ≈ 4× what its own F_ext, speed
and battery ΔSOC allow (ΔSOC 13.76 % of 22.7 kWh ≈ 3.1 kWh), so ours will not match them.
"""

from __future__ import annotations

import dataclasses
import math
import os
import pathlib
from typing import Iterable, Sequence

import numpy as np

from bench.codec.decode import DecodeStats, FrameDecoder, SignalSeries, decode_log
from bench.core.errors import ParameterError, RecordingError

__all__ = [
    "ForceTrace",
    "DriveInertia",
    "standstill_offset",
    "DriveStats",
    "DieselTorqueCorrector",
    "forces_from_log",
    "drive_stats",
    "prop_torque_electric",
    "brake_torque_nm",
    "MotorGainCalibrator",
    "EngineGainCalibrator",
    "write_csv",
    "G_MPS2",
    "ROLLING_COEFF",
    "MOVING_KMH",
]

G_MPS2 = 9.81
#: Rolling-resistance coefficient used for mass compensation (thesis 5.1.2: asphalt, ≈ 0.013).
ROLLING_COEFF = 0.013
#: Speed above which the vehicle counts as moving for the Table 5.1 statistics [km/h].
MOVING_KMH = 1.0
#: Raw speed at or below which the wheels are taken as stopped (brake torque static) [km/h].
STOPPED_KMH = 0.05
#: Default low-pass cutoff of the offline zero-phase filter [Hz].
DEFAULT_CUTOFF_HZ = 1.0
#: Grid the thesis exported at (4.3.4); ΣF_ext is defined on it [s].
THESIS_DT_S = 0.1


def prop_torque_electric(t_motor_nm, gear_ratio: float, trans_eff: float):
    """Wheel-axle torque from motor torque (4.9), η in the direction of power flow [Nm].

    Motoring (``T_motor ≥ 0``): ``T·g·η``; regenerating: ``T·g/η``. Works on floats and arrays.
    """
    t = np.asarray(t_motor_nm, dtype=np.float64)
    out = np.where(t >= 0.0, t * gear_ratio * trans_eff, t * gear_ratio / trans_eff)
    return float(out) if out.ndim == 0 else out


def brake_torque_nm(p_bar, c_nm_per_bar: float, pushout_bar: float = 0.0):
    """Friction-brake torque ``c·max(0, p − p_pushout)`` [Nm] (4.6 with the push-out pressure).

    Below the push-out pressure the pistons only take up the pad clearance (and the sensor's
    noise around zero never becomes torque). Works on floats and arrays.
    """
    if isinstance(p_bar, float):
        return c_nm_per_bar * (p_bar - pushout_bar) if p_bar > pushout_bar else 0.0
    return c_nm_per_bar * np.maximum(np.asarray(p_bar, dtype=np.float64) - pushout_bar, 0.0)


class MotorGainCalibrator:
    """Self-calibration of the motor-torque signal's gain from the inverter's DC power (electric).

    The inverter's DC power is the machine's shaft power plus the motor's and the inverter's
    losses: ``V·I = τ·ω + L_m(τ, ω) + L_i(τ, ω)`` with the loss maps of the same machine
    (the profile's ``loss_maps``). With the signal ``T = k·τ`` (a gain error ``k``), the
    least-squares line ``p = x/k + b`` over ``x = T·ω``, ``p = V·I − L(T/k, ω)`` (losses taken at
    the current estimate, refined by iterating) gives ``k``; the intercept ``b`` takes a constant
    offset of the DC power (a current-sensor offset × the bus voltage), which would otherwise
    pull the motoring and the regenerating samples' gains apart. Only samples where the
    machine delivers or takes ``min_power_w`` at ``min_speed_radps`` or more are used (at low
    power the maps' error dominates). :meth:`add` is the causal, one-sample form (the
    real-time path), :meth:`fit` the batch form (offline).

    :raises ParameterError: unreadable or malformed loss-map files.
    """

    def __init__(self, loss_maps: dict, *, min_power_w: float = 5000.0, min_speed_radps: float = 100.0,
                 min_samples: int = 600, gain_range: tuple[float, float] = (0.9, 1.1)) -> None:
        from bench.plant.component_file import ComponentFile

        self.l_motor = ComponentFile(loss_maps["motor"], "motor").table("loss_w", 2)
        self.l_inv = ComponentFile(loss_maps["inverter"], "inverter").table("loss_w", 2)
        self.min_power_w = float(min_power_w)
        self.min_speed_radps = float(min_speed_radps)
        self.min_samples = int(min_samples)
        self.gain_range = gain_range
        self._k = 1.0  # estimate used for the loss lookup
        self._sxp = self._sxx = self._sx = self._sp = 0.0
        self.n = 0
        #: the gain in use once ``min_samples`` samples are in (None before)
        self.gain: float | None = None

    def _losses(self, tau, w):
        return self.l_motor(tau, w) + self.l_inv(tau, w)

    def add(self, t_signal_nm: float, w_radps: float, v_dc_v: float, i_dc_a: float) -> bool:
        """Take one sample (signal torque [Nm], motor speed [rad/s], DC voltage [V], current [A, + discharge])."""
        x = t_signal_nm * w_radps
        if abs(w_radps) < self.min_speed_radps or abs(x) < self.min_power_w:
            return False
        p = v_dc_v * i_dc_a - float(self._losses(t_signal_nm / self._k, w_radps))
        self._sxp += x * p
        self._sxx += x * x
        self._sx += x
        self._sp += p
        self.n += 1
        n = self.n
        if n >= self.min_samples:
            cov = self._sxp - self._sx * self._sp / n
            if cov <= 0:
                return True
            k = (self._sxx - self._sx * self._sx / n) / cov
            lo, hi = self.gain_range
            if lo <= k <= hi:
                self._k = self.gain = k
        return True

    def fit(self, t_signal_nm, w_radps, v_dc_v, i_dc_a, use=None, iterations: int = 3) -> dict:
        """Batch fit over arrays (``use``: bool mask of samples allowed); returns the figures.

        Keys: ``gain`` (None when too few samples or outside ``gain_range``), ``samples``, and the
        same fit on the motoring, regenerating, first- and second-half samples alone (its spread
        shows how robust the gain is), ``residual_w`` (RMS of the power balance).
        """
        t = np.asarray(t_signal_nm, dtype=np.float64)
        w = np.asarray(w_radps, dtype=np.float64)
        p_dc = np.asarray(v_dc_v, dtype=np.float64) * np.asarray(i_dc_a, dtype=np.float64)
        x = t * w
        sel = (np.abs(w) >= self.min_speed_radps) & (np.abs(x) >= self.min_power_w) & np.isfinite(p_dc)
        if use is not None:
            sel &= use
        idx = np.flatnonzero(sel)

        def one(ii):
            if len(ii) < self.min_samples:
                return None, None
            k, b = 1.0, 0.0
            xi = x[ii]
            xc = xi - xi.mean()
            if float(np.dot(xc, xc)) <= 0:
                return None, None
            for _ in range(iterations):
                p = p_dc[ii] - self._losses(t[ii] / k, w[ii])
                cov = float(np.dot(xc, p - p.mean()))
                if cov <= 0:
                    return None, None
                k = float(np.dot(xc, xc)) / cov
                b = float(p.mean() - xi.mean() / k)
            res = float(np.sqrt(np.mean((p_dc[ii] - self._losses(t[ii] / k, w[ii]) - xi / k - b) ** 2)))
            return k, (res, b)

        k, rb = one(idx)
        res, b = rb if rb is not None else (None, None)
        half = len(idx) // 2
        parts = {"motoring": idx[x[idx] > 0], "regenerating": idx[x[idx] < 0], "first_half": idx[:half], "second_half": idx[half:]}
        out = {"samples": int(len(idx)), "fitted": None if k is None else round(k, 5),
               "residual_w": None if res is None else round(res, 1),
               "offset_w": None if b is None else round(b, 1)}
        for name, ii in parts.items():
            kk, _ = one(ii)
            out[name] = None if kk is None else round(kk, 5)
        lo, hi = self.gain_range
        out["gain"] = k if k is not None and lo <= k <= hi else None
        if k is not None and out["gain"] is None:
            out["rejected"] = f"fitted gain {k:.4f} outside [{lo}, {hi}]"
        return out


class EngineGainCalibrator:
    """Self-calibration of a diesel ECM's crank-torque gain from the engine's own inertia.

    With the clutch open the engine's torque only accelerates its own crank and flywheel:
    ``T_crank = J_e·dω_e/dt``. The ECM's estimate reads ``T = k·T_crank + b``, so the slope of
    ``J_e·α`` against ``T`` over the samples with the clutch surely open is ``1/k`` (the offset
    ``b`` drops out). The pedal switch is "rough" (thesis 4.3.1): it reads pressed through part
    of the bite point, so only samples ``pre_s`` after the switch closed and ``post_s`` before it
    opens again count, and none once the car has stood still during the press (a launch from
    standstill slips for seconds with the switch still pressed: the driver holds the pedal at
    the bite point; the samples before the stop, coasting in, are kept). Torque and
    speed are averaged over ``window`` consecutive frames (centred) before ``α`` is taken as
    the central difference, which keeps the noise of the torque signal (the regressor) from
    biasing the slope. :meth:`add` is the causal form (a sample is used once ``post_s`` of
    pressed switch follow it), :meth:`fit` the batch form; both give the same numbers.

    :param j_engine_kgm2: crank + flywheel inertia of the logged engine [kg·m²] (the gain is as
        accurate as this figure).
    :param pre_s: skip this long after the switch closes: a slow press (0.3 s pedal travel) takes
        ≈ 0.1 s from the switch point through the bite zone, plus the engine's torque response
        to the lifted throttle and the averaging window.
    :param post_s: skip this long before the switch opens: a slow release (0.6 s) grips ≈ 0.2 s
        before the switch opens, a hesitant one longer.
    """

    def __init__(self, j_engine_kgm2: float, *, pre_s: float = 0.25, post_s: float = 0.6, window: int = 5,
                 min_samples: int = 300, gain_range: tuple[float, float] = (0.9, 1.1)) -> None:
        if not j_engine_kgm2 > 0:
            raise ParameterError(f"engine inertia must be > 0 for the gain calibration (got {j_engine_kgm2})")
        self.j = float(j_engine_kgm2)
        self.pre_s, self.post_s, self.window = float(pre_s), float(post_s), int(window)
        self.min_samples = int(min_samples)
        self.gain_range = gain_range
        self._sum = [0.0] * 5  # n, Σx, Σy, Σxy, Σx²
        self._buf: list[tuple[float, float, float]] = []  # (t, T, ω) of the current press
        self._next = 0
        self._t_press = 0.0
        self._trimmed = False
        self._stood = False
        self.stop_kmh = 2.0
        self.n = 0
        self.gain: float | None = None

    def _update(self, x: float, y: float) -> None:
        s = self._sum
        s[0] += 1.0
        s[1] += x
        s[2] += y
        s[3] += x * y
        s[4] += x * x
        self.n = int(s[0])
        if self.n >= self.min_samples:
            n, sx, sy, sxy, sxx = s
            var = sxx - sx * sx / n
            cov = sxy - sx * sy / n
            if var > 0 and cov > 0:
                k = var / cov
                if self.gain_range[0] <= k <= self.gain_range[1]:
                    self.gain = k

    def add(self, t_s: float, clutch_pressed: bool, torque_nm: float, engine_rpm: float,
            speed_kmh: float | None = None) -> None:
        """One ECM frame's torque and engine speed at ``t_s`` [s], with the clutch switch's state
        and the vehicle speed [km/h] (None: not known, never standing)."""
        buf = self._buf
        if not clutch_pressed:
            buf.clear()
            self._next = 0
            self._trimmed = False
            self._stood = False
            return
        if self._stood:
            return
        if speed_kmh is not None and speed_kmh < self.stop_kmh:
            self._stood = True
            return
        if not buf:
            self._t_press = t_s
        buf.append((t_s, torque_nm, engine_rpm * (math.pi / 30.0)))
        h = self.window // 2
        t_first = self._t_press
        while self._next + h + 1 < len(buf) and t_s - buf[self._next][0] >= self.post_s:
            i = self._next
            self._next += 1
            if (i - h - 1 < 0 and not self._trimmed) or buf[i][0] - t_first < self.pre_s:
                continue
            win = self.window
            x = sum(b[1] for b in buf[i - h:i + h + 1]) / win
            w_after = sum(b[2] for b in buf[i + 1 - h:i + h + 2]) / win
            w_before = sum(b[2] for b in buf[i - 1 - h:i + h]) / win
            y = self.j * (w_after - w_before) / (buf[i + 1][0] - buf[i - 1][0])
            self._update(x, y)
        if self._next > 4 * self.window and self._next > len(buf) // 2:
            drop = self._next - 2 * self.window
            del buf[:drop]
            self._next -= drop
            self._trimmed = True

    def samples(self, t_s, clutch_pressed, torque_nm, engine_rpm, speed_kmh=None) -> tuple[np.ndarray, np.ndarray]:
        """The (ECM torque, J_e·α) pairs of a drive's ECM frames that :meth:`fit` regresses [Nm]."""
        x_all, y_all, sel, _ = self._select(t_s, clutch_pressed, torque_nm, engine_rpm, speed_kmh)
        return x_all[sel], y_all[sel]

    def _select(self, t_s, clutch_pressed, torque_nm, engine_rpm, speed_kmh):
        t = np.asarray(t_s, dtype=np.float64)
        cs = np.asarray(clutch_pressed, dtype=bool)
        tq = np.asarray(torque_nm, dtype=np.float64)
        w = np.asarray(engine_rpm, dtype=np.float64) * (math.pi / 30.0)
        n = len(t)
        ker = np.ones(self.window) / self.window
        x_all = np.convolve(tq, ker, mode="same")
        w_ma = np.convolve(w, ker, mode="same")
        y_all = np.zeros(n)
        if n > 2:
            y_all[1:-1] = self.j * (w_ma[2:] - w_ma[:-2]) / (t[2:] - t[:-2])
        # time since the switch closed and until it opens, per sample
        edges = np.diff(np.concatenate([[0], cs.astype(np.int8), [0]]))
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
        sel = np.zeros(n, dtype=bool)
        h = self.window // 2
        stood = np.zeros(n, dtype=bool) if speed_kmh is None else np.asarray(speed_kmh, dtype=np.float64) < self.stop_kmh
        for a, b in zip(starts, ends):
            stop = np.flatnonzero(stood[a:b + 1])
            last = b if len(stop) == 0 else a + int(stop[0]) - 1  # the last sample before the car stood
            if last < a:
                continue
            ii = np.arange(a, last + 1)
            ok = (t[ii] - t[a] >= self.pre_s) & (t[last] - t[ii] >= self.post_s) & (ii - h - 1 >= a) & (ii + h + 1 <= last)
            sel[ii[ok]] = True
        return x_all, y_all, sel, t

    def fit(self, t_s, clutch_pressed, torque_nm, engine_rpm, speed_kmh=None) -> dict:
        """Batch fit over a drive's ECM frames; returns ``gain`` (None if not determined) and figures.

        ``speed_kmh``: the vehicle speed at the same instants (None: never standing).
        """
        x_all, y_all, sel, t = self._select(t_s, clutch_pressed, torque_nm, engine_rpm, speed_kmh)
        n = len(t)
        out = {"samples": int(np.count_nonzero(sel)), "clutch_open_s": round(float(np.count_nonzero(sel)) * (
            float(np.median(np.diff(t))) if n > 1 else 0.0), 1), "j_engine_kgm2": self.j}
        half = np.flatnonzero(sel)
        parts = {"all": half, "first_half": half[:len(half) // 2], "second_half": half[len(half) // 2:]}
        for name, ii in parts.items():
            k = _slope_gain(x_all[ii], y_all[ii]) if len(ii) >= self.min_samples else None
            out["fitted" if name == "all" else name] = None if k is None else round(k, 5)
        k = out["fitted"]
        lo, hi = self.gain_range
        out["gain"] = k if k is not None and lo <= k <= hi else None
        if k is not None and out["gain"] is None:
            out["rejected"] = f"fitted gain {k:.4f} outside [{lo}, {hi}]"
        return out


def _slope_gain(x: np.ndarray, y: np.ndarray) -> float | None:
    """``k`` from ``y ≈ x/k + b`` by least squares (None if x and y do not rise together)."""
    xc = x - x.mean()
    cov = float(np.dot(xc, y - y.mean()))
    return float(np.dot(xc, xc)) / cov if cov > 0 else None


def engine_gain_from_logs(paths_per_drive, profile, inertia: "DriveInertia | None" = None, *,
                          lenient: bool = False) -> dict:
    """The diesel ECM's crank-torque gain from the declutched engine over several drives of one car.

    Every drive's clutch-open samples (:class:`EngineGainCalibrator`) go into one regression: the
    gain is the car's ECM's, and one drive has only 7–23 s of such samples. Write the result into
    the profile as ``torque_gain`` (then ``self_calibrate`` has nothing left to fit). Each drive's
    own fit is returned beside it.

    :param paths_per_drive: one entry per drive: a recording path or a list of its files.
    :raises RecordingError: unreadable files, or a drive without the engine signals.
    :raises ParameterError: no engine inertia (profile ``inertia_kgm2.drive`` or ``inertia``).
    """
    inertia = inertia if inertia is not None else DriveInertia.of(profile)
    cal = EngineGainCalibrator(inertia.drive_kgm2)
    gain0 = float(getattr(profile, "torque_gain", 1.0) or 1.0)
    xs, ys, per = [], [], {}
    for entry in paths_per_drive:
        plist = _as_paths(entry)
        name = ",".join(p.name for p in plist)
        series, _, _ = _decode_files(plist, profile, lenient)
        missing = [r for r in ("engine_torque", "engine_speed", "clutch", "speed") if r not in series]
        if missing:
            raise RecordingError(f"{name}: cannot fit the ECM gain: no {', '.join(missing)} signal")
        te = series["engine_torque"]
        args = (te.t_s, _hold(series["clutch"], te.t_s) >= 0.5, te.values / gain0, _interp(series["engine_speed"], te.t_s),
                _interp(series["speed"], te.t_s))
        x, y = cal.samples(*args)
        xs.append(x)
        ys.append(y)
        per[name] = cal.fit(*args)
    x, y = np.concatenate(xs), np.concatenate(ys)
    k = _slope_gain(x, y) if len(x) >= cal.min_samples else None
    lo, hi = cal.gain_range
    gain = None if k is None or not lo <= k <= hi else k * gain0
    return {"torque_gain": None if gain is None else round(gain, 5), "samples": int(len(x)), "drives": per,
            "j_engine_kgm2": cal.j}


# --------------------------------------------------------------------------------------
# Diesel propulsion torque: clutch and neutral artefacts


#: Diesel corrector states (stored per sample in ForceTrace.diesel_state).
LOCKED, CLUTCH, SLIP, NEUTRAL, STANDSTILL, NO_RATIO = 0, 1, 2, 3, 4, 5
STATE_NAMES = {LOCKED: "locked", CLUTCH: "clutch_pressed", SLIP: "slip_reconstructed", NEUTRAL: "neutral",
               STANDSTILL: "standstill", NO_RATIO: "no_ratio_signal"}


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

    def __init__(self, gear_ratios: Sequence[float], final_drive: float, wheel_radius_m: float, *,
                 tol: float = 0.05, slip_hold_s: float = 1.5, launch_kmh: float = 12.0,
                 standstill_kmh: float = 1.0, engine_inertia_kgm2: float = 0.0,
                 lock_accel_tol_radps2: float = 100.0) -> None:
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

    def correct(self, t_s: float, signal_nm: float, speed_mps: float, clutch_pressed: bool,
                engine_rpm: float | None, engine_accel_radps2: float = 0.0,
                engine_torque_nm: float | None = None,
                wheel_accel_radps2: float | None = None) -> tuple[float, int]:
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
            state, ratio = self._balance_ratio(t_s, speed_mps, clutch_pressed, engine_rpm, engine_accel_radps2,
                                               wheel_accel_radps2)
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

    def _balance_ratio(self, t_s, speed_mps, clutch_pressed, engine_rpm, alpha_e, alpha_w=None) -> tuple[int, float]:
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

    def _correct(self, t_s, signal_nm, speed_mps, clutch_pressed, engine_rpm):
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
            for k, gk in enumerate(total):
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


# --------------------------------------------------------------------------------------
# The trace


@dataclasses.dataclass
class ForceTrace:
    """F_ext and its parts for one drive on a uniform grid (SI units unless named)."""

    t_s: np.ndarray  #: time since the first speed sample [s]
    dist_m: np.ndarray
    speed_mps: np.ndarray  #: filtered speed
    accel_mps2: np.ndarray
    t_prop_nm: np.ndarray  #: wheel-axle propulsion torque (filtered, corrected)
    t_brake_nm: np.ndarray
    t_ext_nm: np.ndarray
    f_ext_n: np.ndarray
    moving: np.ndarray  #: bool, speed > MOVING_KMH
    valid: np.ndarray  #: bool, every needed signal fresh (no gap over stale_factor cycles)
    i_aux_a: np.ndarray | None = None
    soc_logged: np.ndarray | None = None  #: 0..1
    batt_temp_logged_c: np.ndarray | None = None  #: the BMS's (maximum) cell temperature [°C], held
    batt_v_logged: np.ndarray | None = None
    batt_i_logged: np.ndarray | None = None  #: [A], + discharge
    fuel_ul: np.ndarray | None = None  #: cumulative since the start, counter resets handled [µl]
    t_prop_raw_nm: np.ndarray | None = None  #: unfiltered, corrected (diesel: after correction)
    t_prop_signal_nm: np.ndarray | None = None  #: diesel: the ECU's signal as logged, on the grid
    diesel_state: np.ndarray | None = None  #: int8 state codes of DieselTorqueCorrector
    source: list[str] = dataclasses.field(default_factory=list)
    t0_log_s: float = 0.0  #: log timestamp of t_s = 0 [s]
    profile: str = ""
    kind: str = ""
    dt_s: float = 0.01
    cutoff_hz: float = DEFAULT_CUTOFF_HZ
    mass_kg: float = 0.0
    wheel_radius_m: float = 0.0
    mass_compensation_n: float = 0.0  #: added to F_ext while moving (thesis 5.1.2)
    notes: dict = dataclasses.field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t_s)


def _as_paths(paths) -> list[pathlib.Path]:
    if isinstance(paths, (str, os.PathLike)):
        return [pathlib.Path(paths)]
    out = [pathlib.Path(p) for p in paths]
    if not out:
        raise RecordingError("no recording given")
    return out


def _required_roles(profile) -> list[str]:
    if profile.kind == "electric":
        return ["speed", "brake_pressure", "motor_torque"]
    if profile.kind == "diesel":
        return ["speed", "brake_pressure", "prop_torque"]
    raise ParameterError(f"{profile.path}: unknown vehicle kind {profile.kind!r} (electric or diesel)")


def _decode_files(paths: list[pathlib.Path], profile, lenient: bool) -> tuple[dict[str, SignalSeries], DecodeStats, list]:
    """Decode each file, shifting a file whose time restarts so the segments follow each other."""
    from bench.recording.reader import ReadStats, read_log

    merged: dict[str, list[SignalSeries]] = {}
    total = DecodeStats()
    read_stats = []
    t_end_prev = None
    for p in paths:
        dec = FrameDecoder(profile)
        rs = ReadStats()
        series = decode_log(read_log(p, lenient=lenient, stats=rs), dec)
        read_stats.append((str(p), rs))
        _add_stats(total, dec.stats)
        if not series:
            raise RecordingError(f"{p}: no frame of the profile {profile.name!r} in this recording "
                                 f"(ids {', '.join(f'0x{i:X}' for i in sorted(dec.frame_ids))})")
        t_first = min(s.t_s[0] for s in series.values())
        shift = 0.0
        if t_end_prev is not None and t_first <= t_end_prev:
            shift = t_end_prev + 0.01 - t_first
        for role, s in series.items():
            merged.setdefault(role, []).append(SignalSeries(role, s.t_s + shift, s.values))
        t_end_prev = max(s.t_s[-1] for s in series.values()) + shift
    out = {}
    for role, parts in merged.items():
        out[role] = SignalSeries(role, np.concatenate([s.t_s for s in parts]), np.concatenate([s.values for s in parts]))
    return out, total, read_stats


def _add_stats(total: DecodeStats, st: DecodeStats) -> None:
    total.decoded += st.decoded
    total.ignored += st.ignored
    total.wrong_length += st.wrong_length
    total.bad_value += st.bad_value
    for k, v in st.wrong_length_by_id.items():
        total.wrong_length_by_id[k] = total.wrong_length_by_id.get(k, 0) + v
    for k, v in st.bad_value_by_role.items():
        total.bad_value_by_role[k] = total.bad_value_by_role.get(k, 0) + v


def _interp(series: SignalSeries | None, t: np.ndarray) -> np.ndarray | None:
    if series is None or len(series) == 0:
        return None
    return np.interp(t, series.t_s, series.values)


def _hold(series: SignalSeries | None, t: np.ndarray) -> np.ndarray | None:
    """Zero-order hold of ``series`` on the grid ``t`` (first value before the first sample)."""
    if series is None or len(series) == 0:
        return None
    idx = np.searchsorted(series.t_s, t, side="right") - 1
    return series.values[np.clip(idx, 0, len(series) - 1)]


def _fresh(series: SignalSeries, t: np.ndarray, max_age_s: float) -> np.ndarray:
    """True where the last sample at or before each grid time is at most ``max_age_s`` old."""
    idx = np.searchsorted(series.t_s, t, side="right") - 1
    ok = idx >= 0
    age = np.where(ok, t - series.t_s[np.clip(idx, 0, None)], np.inf)
    return ok & (age <= max_age_s)


def cumulative_fuel(values_ul: np.ndarray) -> tuple[np.ndarray, int]:
    """Cumulative fuel [µl] from a counter that resets to zero at ignition on; and the reset count."""
    v = np.asarray(values_ul, dtype=np.float64)
    if v.size == 0:
        return v, 0
    d = np.diff(v, prepend=v[0])
    resets = d < 0
    d = np.where(resets, v, d)  # after a reset the counter restarted from 0
    return np.cumsum(d), int(np.count_nonzero(resets))


def forces_from_log(paths, profile, *, dt_s: float = 0.01, cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                    order: int = 2, lenient: bool = False, mass_compensate_kg: float | None = None,
                    stale_factor: float = 10.0, correct_diesel: bool = True,
                    inertia: "DriveInertia | None" = None, auto_zero: bool = True,
                    engine_balance: bool = True, self_calibrate: bool = True,
                    lookahead_shifts: bool = True) -> ForceTrace:
    """F_ext of one drive (one recording, or the consecutive files of one drive) [N].

    :param paths: a recording path or a list of them (read through :func:`bench.recording.reader.read_log`).
    :param profile: the logged vehicle (:class:`bench.codec.profile.VehicleProfile`).
    :param dt_s: grid step [s].
    :param cutoff_hz: cutoff of the zero-phase Butterworth filter applied to speed, T_prop, T_brake [Hz].
    :param order: Butterworth order (``filtfilt`` doubles it in effect).
    :param mass_compensate_kg: mass difference simulated − logged [kg]; adds the rolling
        resistance of that mass, ``f_r·g·Δm`` (thesis 5.1.2, f_r = 0.013), to F_ext while moving.
    :param stale_factor: a needed signal older than this many cycle times marks samples invalid.
    :param correct_diesel: apply :class:`DieselTorqueCorrector` (False passes the raw signal on,
        for comparison).
    :param inertia: rotating inertias of the logged car (:class:`DriveInertia`); None takes the
        profile's ``inertia_kgm2`` (none there: the thesis's body mass only).
    :param auto_zero: remove the torque signal's zero offset, read while standing still
        (see :func:`standstill_offset`).
    :param engine_balance: diesel with an engine-torque signal: rebuild the wheel torque from
        the engine's balance (:meth:`DieselTorqueCorrector.correct`) instead of the ECU's
        propulsion-torque signal.
    :param self_calibrate: electric with ``loss_maps`` in the profile: fit the motor-torque
        signal's gain from the inverter's DC power (:class:`MotorGainCalibrator`) and divide it out;
        diesel with an engine inertia (``inertia.drive_kgm2``) and engine torque, speed and clutch
        signals: fit the ECM torque's gain from the declutched engine (:class:`EngineGainCalibrator`).
    :param lookahead_shifts: diesel with the engine balance: regear every shift from the gear
        locked after it and add the synchroniser's impulse (:func:`shift_lookahead`; offline only,
        the real-time estimator cannot see the next lock).

    The profile's optional corrections (see :mod:`bench.codec.profile`): ``torque_gain`` divides the
    torque signals; ``brake_pushout_bar`` (brake torque ``c·max(0, p − p_0)``); the reduction's
    ``trans_eff_curve``; ``driveline_drag`` at the wheels and (diesel) ``gearbox_drag`` at the
    gearbox input are taken off T_prop, being losses of the logged car downstream of its torque
    signal rather than road load.
    :raises RecordingError: unreadable file, or no valid frames of a needed signal.
    :raises ParameterError: bad dt/cutoff or profile constants.
    """
    if not dt_s > 0:
        raise ParameterError(f"dt_s must be > 0 (got {dt_s})")
    if not 0 < cutoff_hz < 0.5 / dt_s:
        raise ParameterError(f"cutoff_hz must be within (0, {0.5 / dt_s:g}) Hz for dt_s={dt_s:g} s (got {cutoff_hz})")
    plist = _as_paths(paths)
    needed = _required_roles(profile)
    series, dstats, read_stats = _decode_files(plist, profile, lenient)
    where = ", ".join(str(p) for p in plist)
    for role in needed:
        if role not in series or len(series[role]) < 2:
            ref = profile.signals[role]
            raise RecordingError(f"{where}: no valid frames of {ref.message}.{ref.signal} "
                                 f"(0x{ref.frame_id:X}) for role {role!r}")
    sp = series["speed"]
    n = int(math.floor((sp.t_s[-1] - sp.t_s[0]) / dt_s)) + 1
    if n < 10:
        raise RecordingError(f"{where}: drive too short ({n} samples of {dt_s:g} s)")
    t_abs = sp.t_s[0] + np.arange(n) * dt_s

    r = float(profile.wheel_radius_m)
    m = float(profile.mass_kg)
    speed_mps_raw = _interp(sp, t_abs) / 3.6
    p_brake = _interp(series["brake_pressure"], t_abs)
    # brakes dissipate only while the wheels turn; at rest their torque is static (a driver
    # holding the pedal at a light) and steps to zero together with the deceleration
    pushout = float(getattr(profile, "brake_pushout_bar", 0.0) or 0.0)
    t_brake_raw = np.where(speed_mps_raw * 3.6 > STOPPED_KMH,
                           brake_torque_nm(p_brake, float(profile.brake_c_nm_per_bar), pushout), 0.0)
    gain = float(getattr(profile, "torque_gain", 1.0) or 1.0)
    if getattr(profile, "torque_gain_given", False):
        self_calibrate = False  # the profile's calibration (a dyno, bench fit-gain) is the one
    w_wheel = speed_mps_raw / r
    turning = speed_mps_raw * 3.6 > STOPPED_KMH

    valid = np.ones(n, dtype=bool)
    stale_counts = {}
    for role in needed:
        fresh = _fresh(series[role], t_abs, stale_factor * profile.signals[role].cycle_s)
        stale_counts[role] = int(n - np.count_nonzero(fresh))
        valid &= fresh

    notes: dict = {"decode": dstats.as_dict(), "stale_samples": stale_counts,
                   "read": {p: {"frames": rs.frames, "skipped": rs.skipped, "truncated": rs.truncated} for p, rs in read_stats}}
    diesel_state = None
    t_prop_signal = None
    sync_nm = None
    inertia = inertia if inertia is not None else DriveInertia.of(profile)
    m_eff = m + inertia.wheels_kgm2 / r ** 2
    stopped = speed_mps_raw * 3.6 <= STOPPED_KMH
    if profile.kind == "electric":
        t_motor = _interp(series["motor_torque"], t_abs) / gain
        m_eff += inertia.drive_kgm2 * (float(profile.gear_ratio) / r) ** 2
        mspd = _interp(series.get("motor_speed"), t_abs)
        if auto_zero:
            at_rest = stopped if mspd is None else stopped & (np.abs(mspd) < 10.0)
            off, why = standstill_offset(t_motor, at_rest, dt_s, _range_nm(profile, "motor_torque"))
            notes["torque_zero_offset_nm"] = off if why is None else why
            if why is None:
                t_motor = t_motor - off
        loss_maps = getattr(profile, "loss_maps", None)
        if self_calibrate and loss_maps and mspd is not None and "inv_voltage" in series and "inv_current" in series:
            cal = MotorGainCalibrator(loss_maps)
            fit = cal.fit(t_motor, mspd * (math.pi / 30.0), _interp(series["inv_voltage"], t_abs),
                          _interp(series["inv_current"], t_abs), use=~stopped & valid)
            notes["motor_gain_self_calibration"] = fit
            if fit["gain"] is not None:
                t_motor = t_motor / fit["gain"]
        eff = float(profile.trans_eff)
        curve = getattr(profile, "trans_eff_curve", None)
        if curve is not None:
            eff = curve.over(w_wheel)
        t_prop_raw = prop_torque_electric(t_motor, float(profile.gear_ratio), eff)
        notes["efficiency_rule"] = "motoring T·g·η, regenerating T·g/η" + (" (η vs wheel speed)" if curve is not None else "")
    else:
        t_prop_signal = _interp(series["prop_torque"], t_abs) / gain
        clutch = _hold(series.get("clutch"), t_abs)
        eng = _interp(series.get("engine_speed"), t_abs)
        if correct_diesel:
            offset = 0.0
            if auto_zero and "engine_torque" in series and eng is not None:
                idle = stopped & (eng > 500.0) & (eng < 1100.0)
                off, why = standstill_offset(_interp(series["engine_torque"], t_abs) / gain, idle, dt_s,
                                             _range_nm(profile, "engine_torque"))
                notes["torque_zero_offset_nm"] = off if why is None else why
                offset = off if why is None else 0.0
            alpha_e = None if eng is None else np.gradient(eng * (math.pi / 30.0), dt_s)
            t_eng = _interp(series.get("engine_torque"), t_abs) if engine_balance else None
            k_cal = 1.0
            if self_calibrate and inertia.drive_kgm2 > 0 and all(r in series for r in ("engine_torque", "engine_speed", "clutch")):
                te = series["engine_torque"]
                fit = EngineGainCalibrator(inertia.drive_kgm2).fit(
                    te.t_s, _hold(series["clutch"], te.t_s) >= 0.5, te.values / gain, _interp(series["engine_speed"], te.t_s),
                    _interp(series["speed"], te.t_s))
                notes["engine_gain_self_calibration"] = fit
                if fit["gain"] is not None:
                    k_cal = fit["gain"]
                    t_prop_signal = t_prop_signal / k_cal
                    offset = offset / k_cal
            if t_eng is not None:
                t_eng = t_eng / (gain * k_cal)
            notes["diesel_method"] = "engine balance (EngTrq − J_e·dω/dt) × gear" if t_eng is not None and eng is not None \
                else "propulsion-torque signal, clutch/slip/neutral rules"
            balance = t_eng is not None and eng is not None
            alpha_w = _smooth(np.gradient(speed_mps_raw, dt_s) / r, 5) if balance else None
            t_prop_raw, diesel_state, counts, ratio = _correct_diesel(profile, t_abs, t_prop_signal, speed_mps_raw, clutch,
                                                                      eng, alpha_e, inertia.drive_kgm2, offset, t_eng,
                                                                      alpha_w)
            notes["diesel_states_s"] = {k: round(v * dt_s, 2) for k, v in counts.items()}
            if balance and lookahead_shifts:
                la = shift_lookahead(diesel_state, ratio, t_eng - offset - inertia.drive_kgm2 * alpha_e, w_wheel, dt_s,
                                     [g * profile.final_drive for g in profile.gear_ratios],
                                     j_input_kgm2=inertia.gearbox_input_kgm2, input_drag=getattr(profile, "gearbox_drag", None))
                t_prop_raw, ratio, sync_nm = la["t_prop_nm"], la["gear_ratio"], la["sync_nm"]
                notes["shift_lookahead"] = {"runs": la["runs"], "samples_regeared": la["changed_samples"],
                                            "synchro_impulse_ns": round(float(np.sum(sync_nm)) * dt_s / r, 1)}
        else:
            t_prop_raw = t_prop_signal.copy()
            notes["diesel_states_s"] = "correction off"
        eff = getattr(profile, "trans_eff", None)
        if eff:
            # the ECU's signal is crankshaft torque × ratio: the gearbox losses are not in it (5.1.6)
            t_prop_raw = np.where(t_prop_raw >= 0, t_prop_raw * eff, t_prop_raw / eff)
            notes["efficiency_rule"] = f"signal × {eff} driving, ÷ {eff} overrun"
        gb = getattr(profile, "gearbox_drag", None)
        if gb is not None and diesel_state is not None:
            # spin losses at the gearbox input while a gear is in, carried to the wheels by its ratio
            t_gb = np.where((ratio > 0) & turning, gb.over(w_wheel * ratio) * ratio, 0.0)
            t_prop_raw = t_prop_raw - t_gb
            notes["gearbox_drag_mean_nm"] = round(float(np.mean(t_gb[turning])), 3) if np.any(turning) else 0.0
        if inertia.gearbox_input_kgm2 and diesel_state is not None:
            # the torque that spins the input shaft up with the car never reaches the road: taken off
            # T_prop before the filter (ratio steps at shifts, so not as a constant mass)
            dw_dt = np.gradient(speed_mps_raw, dt_s) / r
            # causal rules: only where the gear is known (locked), since a guessed ratio through a
            # shift, squared, adds more error than the term removes; with the look-ahead, the gear in
            # (none while the shaft is free) and the synchroniser's impulse at the new gear
            g_in = np.where(diesel_state == LOCKED, ratio, 0.0) if sync_nm is None else ratio
            t_prop_raw = t_prop_raw - inertia.gearbox_input_kgm2 * g_in * g_in * dw_dt
            if sync_nm is not None:
                t_prop_raw = t_prop_raw - sync_nm
    drag = getattr(profile, "driveline_drag", None)
    if drag is not None:
        # drag downstream of the torque signal (axle, reduction spin losses): the logged car's,
        # not the road's, so it leaves F_ext (the plant adds its own car's drag back)
        t_drag = np.where(turning, drag.over(w_wheel), 0.0)
        t_prop_raw = t_prop_raw - t_drag
        notes["driveline_drag_mean_nm"] = round(float(np.mean(t_drag[turning])), 3) if np.any(turning) else 0.0

    from scipy import signal as sps  # offline only: the real-time path must not pay its import

    from bench.estimator.butter import butter_lowpass_sos

    sos = np.asarray(butter_lowpass_sos(order, cutoff_hz, 1.0 / dt_s))  # the real-time estimator's design
    # odd-extension padding over two cutoff periods: scipy's default (a few samples) leaves a
    # transient of about one period at each end of the drive
    padlen = min(int(round(2.0 / (cutoff_hz * dt_s))), n - 1)
    v_f = sps.sosfiltfilt(sos, speed_mps_raw, padlen=padlen)
    tp_f = sps.sosfiltfilt(sos, t_prop_raw, padlen=padlen)
    tb_f = sps.sosfiltfilt(sos, t_brake_raw, padlen=padlen)
    accel = np.gradient(v_f, dt_s)
    speed_pos = np.maximum(v_f, 0.0)
    moving = speed_pos * 3.6 > MOVING_KMH
    # standing still, the brakes (and a creeping motor against them) hold the car: their
    # static torque is no road load, so F_ext is 0 there by definition
    t_ext = np.where(moving, tp_f - tb_f - m_eff * r * accel, 0.0)
    notes["effective_mass_kg"] = round(m_eff, 1)
    f_ext = t_ext / r
    comp_n = 0.0
    if mass_compensate_kg:
        comp_n = ROLLING_COEFF * G_MPS2 * float(mass_compensate_kg)
        f_ext = f_ext + np.where(moving, comp_n, 0.0)
        t_ext = f_ext * r
    dist = np.concatenate([[0.0], np.cumsum(0.5 * (speed_pos[1:] + speed_pos[:-1]) * dt_s)])

    trace = ForceTrace(
        t_s=np.arange(n) * dt_s, dist_m=dist, speed_mps=speed_pos, accel_mps2=accel, t_prop_nm=tp_f,
        t_brake_nm=tb_f, t_ext_nm=t_ext, f_ext_n=f_ext, moving=moving, valid=valid,
        t_prop_raw_nm=t_prop_raw, t_prop_signal_nm=t_prop_signal, diesel_state=diesel_state,
        source=[str(p) for p in plist], t0_log_s=float(t_abs[0]), profile=str(getattr(profile, "name", "")), kind=profile.kind,
        dt_s=dt_s, cutoff_hz=cutoff_hz, mass_kg=m, wheel_radius_m=r, mass_compensation_n=comp_n, notes=notes,
    )
    if profile.kind == "electric":
        ib, ii = _interp(series.get("batt_current"), t_abs), _interp(series.get("inv_current"), t_abs)
        trace.batt_i_logged = ib
        trace.batt_v_logged = _interp(series.get("batt_voltage"), t_abs)
        if ib is not None and ii is not None:
            trace.i_aux_a = ib - ii
        soc = _hold(series.get("soc"), t_abs)
        if soc is None and "dod" in series:
            soc = 100.0 - _hold(series["dod"], t_abs)
        trace.soc_logged = None if soc is None else soc / 100.0
        trace.batt_temp_logged_c = _hold(series.get("batt_temp"), t_abs)
    if "fuel" in series:
        cum, resets = cumulative_fuel(series["fuel"].values)
        trace.fuel_ul = np.interp(t_abs, series["fuel"].t_s, cum)
        notes["fuel_counter_resets"] = resets
    return trace


def _correct_diesel(profile, t_abs, t_sig, speed_mps, clutch, eng_rpm, alpha_e, j_engine, offset_nm, t_eng=None,
                    alpha_w=None):
    corr = DieselTorqueCorrector(profile.gear_ratios, profile.final_drive, profile.wheel_radius_m,
                                 engine_inertia_kgm2=j_engine)
    corr.crank_offset_nm = offset_nm
    out = np.empty_like(t_sig)
    ratio = np.zeros_like(t_sig)
    states = np.empty(len(t_sig), dtype=np.int8)
    n = len(t_sig)
    cl = clutch if clutch is not None else np.zeros(n)
    er = eng_rpm.tolist() if eng_rpm is not None else [None] * n
    al = alpha_e.tolist() if alpha_e is not None else [0.0] * n
    te = t_eng.tolist() if t_eng is not None else [None] * n
    aw = alpha_w.tolist() if alpha_w is not None else [None] * n
    correct = corr.correct
    for i, (t, x, v, c, e, a, q, w) in enumerate(zip(t_abs.tolist(), t_sig.tolist(), speed_mps.tolist(), cl.tolist(),
                                                     er, al, te, aw)):
        out[i], states[i] = correct(t, x, v, c >= 0.5, e, a, q, w)
        ratio[i] = corr.ratio_used
    return out, states, corr.counts, ratio


def _smooth(x: np.ndarray, k: int) -> np.ndarray:
    """Centred moving average over ``k`` samples (zero-phase, offline only)."""
    return np.convolve(x, np.ones(k) / k, mode="same") if len(x) >= k else x.copy()


def shift_lookahead(states: np.ndarray, ratio: np.ndarray, t_clutch_nm: np.ndarray, w_wheel_radps: np.ndarray,
                    dt_s: float, total_ratios, *, j_input_kgm2: float = 0.0, input_drag=None,
                    open_nm: float = 10.0, smooth_n: int = 5) -> dict:
    """Offline, the gears of every shift from both ends of it (the log's future is known).

    A *shift run* is a stretch of clutch-pressed / slip / neutral samples between two locked
    ones (slip alone between two locks in the same gear is no shift: that gear throughout). The causal corrector must guess the gear the clutch torque passes through while the
    clutch closes (the engine sweeps through the ratios between, and a skipped or a 2→1
    downshift engages a gear the rules cannot tell); offline the next lock names it. Within a
    run the *open stretch* is the longest one where the engine balance ``T_clutch`` (smoothed
    over ``smooth_n`` samples) stays within ``open_nm`` of zero (none: the sample closest to
    zero): before it the old gear is in, after it the new one, in it none. The gearbox input
    shaft (``j_input_kgm2``) is free in the open stretch, running down on ``input_drag``
    (the profile's ``gearbox_drag``, torque vs input speed), and the new gear's synchroniser
    brings it to ``G_new·ω_wheel`` at the stretch's end: the torque that takes at the wheels,
    ``J·G_new·(G_new·ω_wheel − ω_free)/dt`` in that one sample, is returned as
    ``sync_nm`` (to be taken off T_prop; momentum is what matters, so one sample is enough
    before the filter).

    :param ratio: total ratio per sample as the corrector used it (``ratio[k]`` at a lock is
        the measured engine/wheel ratio).
    :returns: ``{"gear_ratio": per-sample total ratio in (0 = none), "t_prop_nm": T_clutch × it,
        "sync_nm": …, "runs": shift runs regeared, "changed_samples": …}``.
    """
    n = len(states)
    tot = np.asarray(sorted(total_ratios, reverse=True), dtype=float)
    g = np.asarray(ratio, dtype=float).copy()  # the causal rules' ratio wherever no run is regeared
    keep = (states != CLUTCH) & (states != SLIP) & (states != NEUTRAL)
    sync = np.zeros(n)
    sm = np.abs(_smooth(t_clutch_nm, smooth_n))
    busy = ~keep
    edges = np.flatnonzero(np.diff(np.concatenate([[0], busy.astype(np.int8), [0]])))
    runs = 0
    changed = 0
    for a, b in zip(edges[0::2], edges[1::2]):
        old = tot[np.argmin(np.abs(tot - ratio[a - 1]))] if a > 0 and states[a - 1] == LOCKED else None
        new = tot[np.argmin(np.abs(tot - ratio[b]))] if b < n and states[b] == LOCKED else None
        if (old is None and new is None) or (old is None and a == 0):
            # nothing known before the log's first sample: the causal rules' gear stays
            continue
        if old is None:
            # from rest (a launch): first gear, or whatever locks at the end, all the way
            seg = np.full(b - a, new)
            changed += int(np.count_nonzero(seg != ratio[a:b]))
            g[a:b] = seg
            runs += 1
            continue
        st_run = states[a:b]
        if new is not None and new == old and not np.any((st_run == CLUTCH) | (st_run == NEUTRAL)):
            # slip between two locks in the same gear with the pedal never pressed (the clutch
            # slipping under a load step, or a lock sample failing the acceleration test): no shift
            changed += int(np.count_nonzero(ratio[a:b] != old))
            g[a:b] = old
            runs += 1
            continue
        quiet = sm[a:b] < open_nm
        o1 = o2 = None
        if quiet.any():
            d = np.flatnonzero(np.diff(np.concatenate([[0], quiet.astype(np.int8), [0]])))
            lens = d[1::2] - d[0::2]
            j = int(np.argmax(lens))
            o1, o2 = a + int(d[2 * j]), a + int(d[2 * j + 1]) - 1
        else:
            o1 = o2 = a + int(np.argmin(sm[a:b]))
        seg = np.zeros(b - a)
        seg[: o1 - a] = old
        if new is not None:
            seg[o2 - a + 1:] = new
        changed += int(np.count_nonzero(seg != ratio[a:b]))
        g[a:b] = seg
        runs += 1
        if new is not None and j_input_kgm2 > 0.0:
            w_free = old * w_wheel_radps[o1]
            if input_drag is not None:
                for _ in range(o2 - o1):
                    w_free = max(0.0, w_free - input_drag.at(w_free) / j_input_kgm2 * dt_s)
            sync[o2] = j_input_kgm2 * new * (new * w_wheel_radps[o2] - w_free) / dt_s
    return {"gear_ratio": g, "t_prop_nm": t_clutch_nm * g, "sync_nm": sync, "runs": runs, "changed_samples": changed}


@dataclasses.dataclass(frozen=True)
class DriveInertia:
    """Rotating inertias of the logged car, which the thesis's m·a leaves out [kg·m²].

    ``wheels_kgm2``: all wheels with tyres (adds J/r² to the mass). ``drive_kgm2``: electric,
    the motor rotor and reduction input (adds J·(g/r)²); diesel, the crankshaft and flywheel,
    whose torque ``J·dω_e/dt`` is in the ECU's crank torque but never reaches the wheels.
    """

    wheels_kgm2: float = 0.0
    drive_kgm2: float = 0.0
    #: diesel: gearbox input shaft with the clutch disc, spun with the wheels through the engaged
    #: gear whatever the clutch does: adds ``J·(G/r)²`` to the mass while gear ``G`` is in
    gearbox_input_kgm2: float = 0.0

    @classmethod
    def of(cls, profile) -> "DriveInertia":
        """The profile's ``inertia_kgm2`` (the logged car's), or none (the thesis's body mass only)."""
        ine = getattr(profile, "inertia_kgm2", None)
        return cls(*ine) if ine else cls()


def _range_nm(profile, role: str) -> float:
    ref = profile.signals[role]
    sig = profile.db.get_message_by_name(ref.message).get_signal_by_name(ref.signal)
    return max(abs(sig.minimum or 0.0), abs(sig.maximum or 0.0)) or 1000.0


def standstill_offset(values: np.ndarray, at_rest: np.ndarray, dt_s: float, range_nm: float,
                      *, min_s: float = 1.0, max_frac: float = 0.01) -> tuple[float, str | None]:
    """Zero offset of a torque signal from samples where the machine delivers none [Nm].

    At rest (car stopped, electric machine not turning; diesel idling at a standstill, whose
    governor holds the crank's net torque at zero) the signal should read 0, so its median
    there is its offset. Returns ``(offset, None)``, or ``(0.0, reason)`` when there is less
    than ``min_s`` of rest, or the reading exceeds ``max_frac`` of the signal's range (a
    creeping car, not an offset).
    """
    n = int(np.count_nonzero(at_rest))
    if n * dt_s < min_s:
        return 0.0, f"not applied: {n * dt_s:.1f} s at rest"
    off = float(np.median(values[at_rest]))
    if abs(off) > max_frac * range_nm:
        return 0.0, f"not applied: {off:.2f} Nm at rest exceeds {max_frac:.0%} of the range (creep torque?)"
    return off, None


# --------------------------------------------------------------------------------------
# Table 5.1


@dataclasses.dataclass
class DriveStats:
    """The thesis's Table 5.1 columns for one drive (time statistics while moving)."""

    name: str
    distance_m: float
    duration_s: float
    moving_s: float
    v_mean_kmh: float
    v_median_kmh: float
    a_abs_mean_mps2: float
    f_ext_mean_n: float
    f_ext_median_n: float
    f_ext_per_distance_n: float  #: ∫F_ext·v dt / ∫v dt
    sum_f_ext_mn: float  #: Σ F_ext over moving samples of a 0.1 s grid [MN]
    wheel_energy_kwh: float  #: ∫max(T_prop,0)·ω dt
    mass_compensation_n: float = 0.0
    valid_pct: float = 100.0
    rls: dict = dataclasses.field(default_factory=dict)

    def as_json(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("name")
        return d


def drive_stats(trace: ForceTrace, name: str | None = None, *, rls: dict | None = None) -> DriveStats:
    """Table 5.1 columns for ``trace`` (see the module docstring for ΣF_ext and E)."""
    mv = trace.moving & trace.valid
    if not np.any(mv):
        raise RecordingError(f"{', '.join(trace.source)}: the vehicle never moves (speed ≤ {MOVING_KMH} km/h)")
    dt = trace.dt_s
    v = trace.speed_mps
    f = trace.f_ext_n
    tp = trace.t_prop_raw_nm if trace.t_prop_raw_nm is not None else trace.t_prop_nm
    omega = v / trace.wheel_radius_m
    e_wheel_j = float(np.sum(np.maximum(tp, 0.0) * omega) * dt)
    vm = v[mv]
    return DriveStats(
        name=name or pathlib.Path(trace.source[0]).name,
        distance_m=float(trace.dist_m[-1]),
        duration_s=float(trace.t_s[-1]),
        moving_s=float(np.count_nonzero(mv) * dt),
        v_mean_kmh=float(np.mean(vm) * 3.6),
        v_median_kmh=float(np.median(vm) * 3.6),
        a_abs_mean_mps2=float(np.mean(np.abs(trace.accel_mps2[mv]))),
        f_ext_mean_n=float(np.mean(f[mv])),
        f_ext_median_n=float(np.median(f[mv])),
        f_ext_per_distance_n=float(np.sum(f[mv] * vm) / np.sum(vm)),
        sum_f_ext_mn=float(np.sum(f[mv]) * dt / THESIS_DT_S / 1e6),
        wheel_energy_kwh=e_wheel_j / 3.6e6,
        mass_compensation_n=trace.mass_compensation_n,
        valid_pct=float(100.0 * np.count_nonzero(trace.valid) / len(trace)),
        rls=dict(rls or {}),
    )


CSV_COLUMNS = ("time_s", "distance_m", "speed_kmh", "accel_mps2", "t_prop_nm", "t_brake_nm", "t_ext_nm", "f_ext_n")


def write_csv(trace: ForceTrace, path: str | os.PathLike, *, every: int = 1) -> None:
    """Write the trace as CSV with :data:`CSV_COLUMNS` (``every``-th sample)."""
    cols = np.column_stack([trace.t_s, trace.dist_m, trace.speed_mps * 3.6, trace.accel_mps2, trace.t_prop_nm,
                            trace.t_brake_nm, trace.t_ext_nm, trace.f_ext_n])[::every]
    try:
        np.savetxt(path, cols, delimiter=",", header=",".join(CSV_COLUMNS), comments="",
                   fmt=["%.3f", "%.2f", "%.3f", "%.4f", "%.2f", "%.2f", "%.2f", "%.2f"])
    except OSError as exc:
        raise RecordingError(f"{path}: cannot write CSV: {exc.strerror or exc}") from None


def series_1s(trace: ForceTrace, values: np.ndarray | None = None, window_s: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Window averages of ``values`` (default F_ext) over consecutive ``window_s`` windows: (t_mid, mean)."""
    x = trace.f_ext_n if values is None else values
    k = max(1, int(round(window_s / trace.dt_s)))
    m = len(x) // k
    xs = x[: m * k].reshape(m, k).mean(axis=1)
    ts = trace.t_s[: m * k].reshape(m, k).mean(axis=1)
    return ts, xs
