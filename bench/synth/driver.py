"""A human-like driver that follows a route's limits (seeded variability).

Not a PI speed controller. The driver:

- picks a cruise speed per road as ``limit * k_cruise + drift`` (``k_cruise`` per driver
  1.00-1.09, drift an Ornstein-Uhlenbeck process ±≈4 km/h, τ 40 s), and follows slower
  traffic for random stretches (a lead car at 65-90 % of the limit for 200-900 m);
- anticipates lower limits, roundabouts and stops by looking ahead (replanned every
  0.1 s) and braking with the deceleration the remaining distance requires, shaped by a
  comfortable deceleration ``b_comf`` (per driver 1.1-2.0 m/s²), IDM-style;
- accelerates with a preferred ``a_max`` (1.0-2.0 m/s², falling with speed), only after
  passing the sign of a higher limit;
- stops at red lights and junctions (drawn per stop from its probability) and waits a
  random dwell, holding the brake;
- perceives speed with a reaction delay (0.3-0.7 s), turns the demanded acceleration into
  pedal travel through an imperfect internal model of the car (mass and resistance
  guessed ±10 %), trims it slowly from the acceleration error it feels, moves the pedal
  with a neuromuscular lag (0.15-0.25 s) and needs 0.25 s to move the foot between pedals.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from bench.synth.route import Route

G = 9.81


@dataclass
class DriverTraits:
    k_cruise: float
    a_max_mps2: float
    b_comf_mps2: float
    reaction_s: float
    pedal_lag_s: float
    mass_guess_factor: float
    res_guess_factor: float
    shift_up_rpm: float  # diesel: preferred upshift engine speed
    shift_down_rpm: float  # diesel: downshift below this engine speed
    clutch_in_s: float  # diesel: clutch press time at a shift
    shift_s: float  # diesel: time in neutral moving the lever
    clutch_out_s: float  # diesel: clutch release time at a shift

    @classmethod
    def draw(cls, rng: np.random.Generator) -> DriverTraits:
        return cls(
            k_cruise=float(rng.uniform(1.0, 1.09)),
            a_max_mps2=float(rng.uniform(1.0, 2.0)),
            b_comf_mps2=float(rng.uniform(1.1, 2.0)),
            reaction_s=float(rng.uniform(0.3, 0.7)),
            pedal_lag_s=float(rng.uniform(0.15, 0.25)),
            mass_guess_factor=float(rng.uniform(0.9, 1.1)),
            res_guess_factor=float(rng.uniform(0.8, 1.2)),
            shift_up_rpm=float(rng.uniform(1900, 2500)),
            shift_down_rpm=float(rng.uniform(1050, 1250)),
            clutch_in_s=float(rng.uniform(0.15, 0.3)),
            shift_s=float(rng.uniform(0.25, 0.5)),
            clutch_out_s=float(rng.uniform(0.3, 0.6)),
        )


@dataclass
class DriverOutput:
    throttle: float  # 0..1
    brake: float  # 0..1 brake effort
    a_des_mps2: float
    v_target_mps: float
    holding: bool  # standing at a stop, foot on the brake
    done: bool  # reached the end and stopped


class HumanDriver:
    """Seeded human driver along ``route``; call :meth:`step` every ``dt_s``.

    ``feel`` is the driver's internal model of the car: a callable
    ``(force_n, speed_mps) -> (throttle, brake)`` giving the pedals the driver believes
    produce a wheel force; the truth vehicle supplies an approximate one.
    """

    REPLAN_S = 0.1
    LOOKAHEAD_M = 450

    def __init__(
        self,
        route: Route,
        rng: np.random.Generator,
        mass_kg: float,
        feel,
        dt_s: float = 0.01,
        traits: DriverTraits | None = None,
    ):
        self.route = route
        self.rng = rng
        self.t = traits or DriverTraits.draw(rng)
        self.mass_guess = mass_kg * self.t.mass_guess_factor
        self.feel = feel
        self.dt = dt_s
        self.vcap = self._speed_caps(route, rng)
        # per stop: must the driver stop, and for how long
        self.stops = [
            (st.s_m, st.kind == "end" or rng.random() < st.p_stop, float(rng.uniform(*st.dwell_s)))
            for st in route.stops
        ]
        self.stop_i = 0
        self.wait_left = 0.0
        self.waiting = False
        self.done = False
        n_delay = max(1, int(round(self.t.reaction_s / dt_s)))
        self.hist = deque([(0.0, 0.0, 0.0)] * n_delay, maxlen=n_delay)  # (v, a, s) perceived with delay
        self.drift = 0.0
        self.drift_tau = 40.0
        self.drift_sigma = 1.1  # m/s
        self.a_plan = 0.0
        self.v_tgt = 0.0
        self.t_plan = 0.0
        self.trim = 0.0
        self.thr = 0.0
        self.brk = 0.0
        self.foot_busy = 0.0
        self.time = 0.0
        self.start_wait = 2.0
        #: False while the car cannot answer the pedal (a manual car's launch or shift): no trim then
        self.adapting = True

    @staticmethod
    def _speed_caps(route: Route, rng: np.random.Generator) -> np.ndarray:
        """Speed cap along the route [m/s]: limits, pass speeds, and slow traffic stretches."""
        vcap = route.limit_kmh / 3.6
        vcap = vcap.copy()
        for st in route.stops:
            if st.kind in ("roundabout", "junction", "light") and st.v_pass_kmh > 0:
                i = int(st.s_m)
                lo, hi = max(0, i - 25), min(len(vcap), i + 25)
                vcap[lo:hi] = np.minimum(vcap[lo:hi], st.v_pass_kmh / 3.6)
        s = 0.0
        L = route.length_m
        while s < L:
            s += float(rng.exponential(9000.0))
            if s >= L:
                break
            n = int(rng.uniform(200, 900))
            i = int(s)
            vcap[i : i + n] = np.minimum(vcap[i : i + n], route.limit_kmh[i] / 3.6 * float(rng.uniform(0.65, 0.9)))
            s += n
        return vcap

    def _replan(self, v: float, s: float) -> None:
        i = int(s)
        vc = self.vcap
        n = len(vc)
        v_cruise = vc[min(i, n - 1)] * self.t.k_cruise + self.drift * (vc[min(i, n - 1)] / 25.0)
        v_cruise = max(v_cruise, 0.0)
        # free-road acceleration (IDM, exponent 4), preferred acceleration falls with speed
        a_max = self.t.a_max_mps2 * max(0.35, 1.0 - v / 45.0)
        b = self.t.b_comf_mps2
        if v_cruise > 0.1:
            a_free = a_max * (1.0 - (v / v_cruise) ** 4)
            a_free = max(a_free, -b)
        else:
            a_free = -b
        # anticipation of lower caps ahead (the sign of a higher limit is obeyed only when passed)
        a_con = math.inf
        j1 = min(n, i + self.LOOKAHEAD_M)
        if j1 > i + 5:
            d = np.arange(5, j1 - i, 5, dtype=float)
            cap = vc[i + 5 : j1 : 5][: len(d)] * self.t.k_cruise
            b_req = (v * v - cap * cap) / (2.0 * np.maximum(d - 8.0, 2.0))
            b_max = float(b_req.max()) if len(b_req) else 0.0
            if b_max > 0.15:
                a_con = -b * (b_max / b) ** 1.6 if b_max < b else -b_max
        # the next stop the driver must make
        while self.stop_i < len(self.stops) and not self.stops[self.stop_i][1] and self.stops[self.stop_i][0] < s:
            self.stop_i += 1
        if self.stop_i < len(self.stops):
            s_stop, must, _ = self.stops[self.stop_i]
            if must:
                dist = s_stop - s - 1.5
                if dist < 250:
                    b_stop = v * v / (2.0 * max(dist, 0.3))
                    if b_stop > 0.15 or dist < 3:
                        a_stop = -b * (b_stop / b) ** 1.6 if b_stop < b else -b_stop
                        if dist < 1.0:
                            a_stop = min(a_stop, -1.5)
                        a_con = min(a_con, a_stop)
            elif s_stop < s:
                self.stop_i += 1
        self.a_plan = min(a_free, a_con)
        self.v_tgt = v_cruise

    def step(self, v_mps: float, a_mps2: float, s_m: float) -> DriverOutput:
        """Advance the driver by dt with the true speed, acceleration and position."""
        dt = self.dt
        self.time += dt
        self.hist.append((v_mps, a_mps2, s_m))
        v, a, s = self.hist[0]
        # cruise-speed drift (OU)
        k = dt / self.drift_tau
        self.drift += -self.drift * k + self.drift_sigma * math.sqrt(2 * k) * float(self.rng.standard_normal())
        holding = False
        if self.start_wait > 0:
            self.start_wait -= dt
            return self._pedals(0.0, 0.25, -1.0, True)
        if self.waiting:
            self.wait_left -= dt
            if self.wait_left <= 0:
                self.waiting = False
                if self.stops[self.stop_i][0] >= self.route.length_m - 1:
                    self.done = True
                self.stop_i += 1
            return self._pedals(0.0, 0.3, -1.0, True)
        if v_mps < 0.05 and self.stop_i < len(self.stops):
            s_stop, must, dwell = self.stops[self.stop_i]
            if must and s_stop - s_m < 6.0:
                self.waiting = True
                self.wait_left = dwell if s_stop < self.route.length_m - 1 else 2.0
                return self._pedals(0.0, 0.3, -1.0, True)
        if self.time - self.t_plan >= self.REPLAN_S:
            self.t_plan = self.time
            self._replan(v, s)
        a_des = self.a_plan
        # slow trim from the felt acceleration error (humans adapt to grade and load)
        if self.adapting:
            self.trim += (a_des - a) * self.mass_guess * dt / 3.0
        self.trim *= math.exp(-dt / 20.0)
        self.trim = max(-2500.0, min(2500.0, self.trim))
        f_res_guess = self.t.res_guess_factor * (0.013 * self.mass_guess * G + 0.35 * v * v)
        f_dem = self.mass_guess * a_des + f_res_guess + self.trim
        thr, brk = self.feel(f_dem, v)
        return self._pedals(thr, brk, a_des, holding)

    def _pedals(self, thr: float, brk: float, a_des: float, holding: bool) -> DriverOutput:
        dt = self.dt
        if holding:
            self.trim = 0.0
        # foot moves between pedals in 0.25 s
        if thr > 0.0 and self.brk > 0.02:
            thr = 0.0
            self.foot_busy = 0.25
        if brk > 0.0 and self.thr > 0.02:
            brk = 0.0
            self.foot_busy = 0.25
        if self.foot_busy > 0:
            self.foot_busy -= dt
            thr = 0.0 if self.thr <= 0.02 else thr
            brk = 0.0 if self.brk <= 0.02 else brk
        k = dt / self.t.pedal_lag_s
        self.thr += (min(max(thr, 0.0), 1.0) - self.thr) * k
        self.brk += (min(max(brk, 0.0), 1.0) - self.brk) * k
        thr_o = self.thr if self.thr > 0.005 else 0.0
        brk_o = self.brk if self.brk > 0.005 else 0.0
        return DriverOutput(thr_o, brk_o, a_des, self.v_tgt, holding, self.done)
