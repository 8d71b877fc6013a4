"""Truth model of the C30 D2 DRIVe: 1.6 l diesel, dry clutch, 6-speed manual (thesis Table 4.1).

Models:

- engine: full-load torque curve of the D2 (270 Nm 1750-2500 rpm, 84 kW at 3600 rpm),
  friction and pumping torque 10 + 0.035·ω + 2e-5·ω² Nm, accessories (alternator for
  the 12 V load, AC compressor above 18 °C), torque response lag 0.12 s, a droop idle
  governor at 800 rpm, overrun fuel cut above 1000 rpm, crank + dual-mass-flywheel
  inertia 0.20 kg·m²;
- fuel: a BSFC map from a Willans line (indicated efficiency 0.38-0.46 over speed;
  ≈ 205-215 g/kWh best, ≈ 0.5 l/h at idle), LHV 42.6 MJ/kg, density 828 g/l
  (9.8 kWh/l as thesis 5.2.4); the ECM counter integrates the pulses in whole µl and
  restarts at 0 at ignition on;
- clutch: pedal travel → engagement (bite between 55 % and 10 % travel), capacity
  400 Nm·e^1.5, slip/lock state machine (lock when the slip speed changes sign and the
  locked torque fits the capacity), the "rough" pedal switch at 20 % travel;
- gearbox: ratios and final drive of Table 4.1, 2.5 % torque loss plus spin loss,
  input-shaft inertia 0.015 kg·m²; out of gear the input shaft (with the clutch disc)
  spins on and runs down on its own spin loss, and the synchroniser of the next gear
  brings it to that gear's speed from where it is: angular momentum kept (the car is
  pulled back on a downshift, pushed a little on an upshift), the energy difference
  lost in the synchroniser cones;
- the driver's shifts (up at 1900-2500 rpm when accelerating, cruise in the highest gear
  above 1250 rpm, down under 1050-1250 rpm, clutch in 0.15-0.3 s, lever 0.25-0.5 s, clutch out
  0.3-0.6 s, throttle lifted while shifting; clutch in and neutral when stopping);
- the driver's launch in first (:class:`ClutchLaunch`, style drawn per driver): the clutch
  pedal let out quickly to where the driver believes the clutch passes the torque for the
  wanted acceleration (a_des from the driver, plus a guessed road load; a misjudged bite
  point, a gain error, foot lag and tremor), corrected from the acceleration felt, the
  engine held at 1050-1450 rpm with the throttle while the clutch slips, and the pedal let
  fully out once engine and input shaft meet; peak launch accelerations ≈ 1-2.5 m/s²;
- the ECM's propulsion torque signal (4.7-4.8): its crank-torque estimate (3 % gain
  error, +2 Nm) times ω_ICE/ω_wheel with ω_wheel from the ABS speed (floored at 2 rad/s),
  so it is wrong whenever the clutch slips or is open: negative when the driver lifts
  during a shift, spiky at launch and at idle while standing.

Left out: turbocharger boost dynamics beyond the lag, engine thermal warm-up effects on
friction, driveline torsional compliance (shuffle), reverse gear.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bench.synth.driver import DriverOutput, HumanDriver
from bench.synth.route import Route
from bench.synth.vehicle import Body, Books, BrakeDiscs, G, History, advance_body, road_loads
from bench.synth.weather import Weather

DT_S = 0.005
GEARS = (3.727, 2.048, 1.258, 0.919, 0.738, 0.622)  # thesis Table 4.1
FINAL_DRIVE = 3.611
LHV_J_PER_G = 42600.0
DENSITY_G_PER_L = 828.0
RPM = 30.0 / math.pi  # rad/s -> rpm

_TQ_RPM = (600, 800, 1000, 1250, 1500, 1750, 2500, 3000, 3600, 4200, 4600)
_TQ_NM = (60, 110, 150, 200, 250, 270, 270, 245, 222, 170, 0)

TERMS = (
    "indicated",
    "fuel_chemical",
    "engine_thermal",
    "engine_friction",
    "accessories",
    "clutch_slip",
    "gearbox",
    "synchro",
    "rolling",
    "aero",
    "grade_work",
    "brake_friction",
    "axle_drag",
    "kinetic",
    "potential_route",
)


def t_full_load_nm(w_radps: float) -> float:
    """Full-load brake torque of the D2 [Nm] at engine speed ``w`` [rad/s]."""
    rpm = w_radps * RPM
    if rpm <= _TQ_RPM[0]:
        return float(_TQ_NM[0])
    for i in range(1, len(_TQ_RPM)):
        if rpm <= _TQ_RPM[i]:
            f = (rpm - _TQ_RPM[i - 1]) / (_TQ_RPM[i] - _TQ_RPM[i - 1])
            return _TQ_NM[i - 1] + f * (_TQ_NM[i] - _TQ_NM[i - 1])
    return 0.0


def t_friction_nm(w: float) -> float:
    return 10.0 + 0.035 * w + 2e-5 * w * w if w > 1.0 else 0.0


def eta_indicated(w: float, t_ind: float) -> float:
    """Indicated efficiency of the Willans line: best mid-speed, lower at low load (pumping)."""
    base = 0.46 - 1.1e-7 * (w - 200.0) ** 2
    return max(0.30, base - 0.06 * math.exp(-max(t_ind, 0.0) / 40.0))


def fuel_rate_gps(w: float, t_ind: float) -> float:
    """Fuel mass flow [g/s] for indicated torque ``t_ind`` [Nm] at ``w`` [rad/s]."""
    if t_ind <= 0.0 or w <= 0.0:
        return 0.0
    return t_ind * w / (eta_indicated(w, t_ind) * LHV_J_PER_G)


def bsfc_g_per_kwh(w: float, t_brake: float, t_acc: float = 0.0) -> float:
    """The BSFC map [g/kWh] implied by the model (for documentation and tests)."""
    t_ind = t_brake + t_friction_nm(w) + t_acc
    return fuel_rate_gps(w, t_ind) * 3.6e6 / (t_brake * w)


BITE_TRAVEL = 0.55  # clutch pedal travel where the plates start to bite (1 = pressed)
FULL_TRAVEL = 0.10  # travel below which the clutch is fully engaged


def clutch_engagement(x: float) -> float:
    """Clutch engagement 0..1 (capacity = cap_max · engagement) at pedal travel ``x`` (1 = pressed)."""
    return min(1.0, max(0.0, (BITE_TRAVEL - x) / (BITE_TRAVEL - FULL_TRAVEL))) ** 1.5


@dataclass(frozen=True)
class LaunchStyle:
    """How one driver launches the car from standstill (seeded per driver)."""

    rpm_launch: float  # engine speed held with the throttle while the clutch slips [rpm]
    bite_err: float  # misjudged bite point [pedal travel; + = believed higher than it is]
    k_torque: float  # gain error of the driver's idea of the clutch torque needed
    tau_foot_s: float  # clutch-foot lag [s]
    slip_done_radps: float  # engine − input-shaft slip at which the pedal is let fully out [rad/s]
    t_out_s: float  # time to let the pedal fully out from there [s]
    tremor: float  # pedal tremor σ [travel]

    @classmethod
    def draw(cls, rng: np.random.Generator) -> LaunchStyle:
        return cls(
            rpm_launch=float(rng.uniform(1050, 1450)),
            bite_err=float(rng.uniform(-0.02, 0.02)),
            k_torque=float(rng.uniform(0.85, 1.15)),
            tau_foot_s=float(rng.uniform(0.12, 0.22)),
            slip_done_radps=float(rng.uniform(3.0, 8.0)),
            t_out_s=float(rng.uniform(0.3, 0.6)),
            tremor=float(rng.uniform(0.002, 0.006)),
        )


def synchronise(
    m_car_kg: float, v_mps: float, j_in_kgm2: float, g_new: float, w_free_radps: float, r_m: float
) -> tuple[float, float]:
    """A synchroniser bringing the free input shaft (at ``w_free_radps``) to the new gear.

    Angular momentum is kept, reflected to the wheels through the total ratio ``g_new``:
    ``m·v + J·g·ω_free/r = (m + J·g²/r²)·v'``. Returns the car's speed after it [m/s] and the
    energy the cones turn into heat [J] (≥ 0; 0 when the shaft already turned at ``g·v/r``).
    """
    m_new = m_car_kg + j_in_kgm2 * g_new**2 / r_m**2
    v_syn = (m_car_kg * v_mps + j_in_kgm2 * g_new * w_free_radps / r_m) / m_new
    loss = 0.5 * (m_car_kg * v_mps * v_mps + j_in_kgm2 * w_free_radps * w_free_radps - m_new * v_syn * v_syn)
    return v_syn, loss


class ClutchLaunch:
    """The driver's feet on clutch and throttle while launching in first gear.

    The clutch pedal goes quickly (rate-limited, with the foot's lag) to the travel where
    the driver believes the clutch passes T = k·(m·a + F_res,guess)·r/i (a = the driver's
    a_des, 0.4-2.5 m/s²; believed engagement curve with a misjudged bite point), a slow trim
    from the acceleration felt (0.3 s lag) corrects grade and misjudgement, and a pedal
    tremor (OU, τ 0.3 s) adds the unevenness. The throttle holds the engine at ``rpm_launch``
    (load it feels plus a proportional correction); the idle governor keeps it from stalling.
    Once the slip is below ``slip_done_radps`` the pedal is let fully out in ``t_out_s`` with
    the throttle giving the wanted acceleration through the locked driveline.
    """

    RATE_OUT = 2.0  # fastest pedal release [travel/s]
    TAU_FELT_S = 0.3
    TAU_TREMOR_S = 0.3

    def __init__(
        self, style: LaunchStyle, rng: np.random.Generator, mass_kg: float, r_m: float, j_e: float, cap_max_nm: float
    ):
        self.style, self.rng = style, rng
        self.m, self.r, self.j_e, self.cap_max = mass_kg, r_m, j_e, cap_max_nm
        self.start(1.0)

    def start(self, x_now: float) -> None:
        """A new launch from pedal travel ``x_now``: this launch's own small variation."""
        st, rng = self.style, self.rng
        self.k = st.k_torque * float(rng.uniform(0.93, 1.07))
        self.w_launch = (st.rpm_launch + float(rng.uniform(-60.0, 60.0))) / RPM
        self.x = x_now
        self.trim_nm = 0.0
        self.a_felt = 0.0
        self.tremor = 0.0
        self.releasing = False
        self.rate_out = 0.0

    def step(
        self,
        dt: float,
        a_des: float,
        v: float,
        a: float,
        w_e: float,
        w_in: float,
        g_tot: float,
        t_drag_nm: float,
        t_max_nm: float,
        thr_driver: float,
    ) -> tuple[float, float]:
        """One step [s]; returns (pedal travel, throttle 0..1).

        ``t_drag_nm`` = engine friction + accessories, ``t_max_nm`` = full-load + friction
        (what throttle 1 commands) at ``w_e``; ``thr_driver`` the throttle the driver's usual
        foot gives (taken over while the pedal is let fully out).
        """
        st = self.style
        a_tgt = min(2.5, max(0.4, a_des))
        k_r = self.r / g_tot
        t_ff = self.k * (self.m * a_tgt + 0.013 * self.m * G + 0.35 * v * v) * k_r
        self.a_felt += (a - self.a_felt) * dt / self.TAU_FELT_S
        if v > 0.0:  # nothing to feel before the car moves; slow (τ ≈ 3 s): grade and misjudgement
            self.trim_nm += (a_tgt - self.a_felt) * self.m * k_r * dt / 3.0
        lim = 0.6 * t_ff + 20.0
        self.trim_nm = min(lim, max(-lim, self.trim_nm))
        t_want = max(0.0, t_ff + self.trim_nm)
        if not self.releasing and w_e - w_in < st.slip_done_radps:
            self.releasing = True
            self.x_out = max(self.x, 0.05)
            self.rate_out = self.x_out / st.t_out_s
        if self.releasing:
            self.x = max(0.0, self.x - self.rate_out * dt)
            t_eng = t_want + self.j_e * a_tgt / k_r  # the engine now accelerates with the car
            f = 1.0 - self.x / self.x_out  # hand the throttle back to the driver's usual foot
            thr = (1.0 - f) * (t_eng + t_drag_nm) / t_max_nm + f * thr_driver
        else:
            span = BITE_TRAVEL - FULL_TRAVEL
            x_cmd = BITE_TRAVEL + st.bite_err - span * (min(t_want, self.cap_max) / self.cap_max) ** (2.0 / 3.0)
            step = (x_cmd - self.x) * dt / st.tau_foot_s
            self.x += max(step, -self.RATE_OUT * dt)
            kt = dt / self.TAU_TREMOR_S
            self.tremor += -self.tremor * kt + st.tremor * math.sqrt(2.0 * kt) * float(self.rng.standard_normal())
            x_out = min(1.0, max(0.0, self.x + self.tremor))
            t_cl = self.cap_max * clutch_engagement(x_out)
            thr = (t_cl + t_drag_nm) / t_max_nm + (self.w_launch - w_e) * RPM / 1500.0
            return x_out, min(0.8, max(0.0, thr))
        return self.x, min(0.8, max(0.0, thr))


class DieselTruth:
    """The C30 D2 on ``route`` in ``weather``, driven (and shifted) by a seeded human driver."""

    W_IDLE = 800.0 / RPM
    V_LAUNCH = 1.5  # [m/s] below this, first gear is engaged with a slipping launch (input shaft < idle)

    def __init__(
        self,
        route: Route,
        weather: Weather,
        rng: np.random.Generator,
        mass_kg: float = 1490.0,
        r_wheel_m: float = 0.2701,
    ):
        self.route, self.weather, self.rng = route, weather, rng
        self.body = Body(mass_kg=mass_kg, r_wheel_m=r_wheel_m, j_wheels_kgm2=3.0)
        self.brakes = BrakeDiscs(temp_c=weather.temp_c + 10.0)
        self.j_e = 0.20
        self.j_in = 0.015
        self.cap_max = 400.0
        self.dt = DT_S
        self.gear = 0
        self.ratio_now = 0.0
        self.w_heard = 0.0

    def feel(self, f_n: float, v: float):
        """The driver's idea of this car in the current gear."""
        if f_n >= 0:
            if self.gear == 0:
                return 0.15, 0.0
            g = GEARS[self.gear - 1] * FINAL_DRIVE
            r = self.body.r_wheel_m
            w_e = max(self.w_heard if self.w_heard > 0.0 else v / r * g, self.W_IDLE)  # the revs it hears
            # the car feels heavier in the low gears (engine and input shaft spun up through the ratio)
            heavy = 1.0 + (self.j_e + self.j_in) * g * g / (r * r * self.body.mass_kg)
            # throttle 1 commands full load + friction (see run); the driver allows ≈ 8 Nm for the accessories
            t_fr = t_friction_nm(w_e)
            t_need = heavy * f_n * r / (g * 0.97) + t_fr + 8.0
            return min(1.0, t_need / (max(t_full_load_nm(w_e), 60.0) + t_fr)), 0.0
        f_drag = 300.0 if (self.gear and v > 3) else 0.0
        if -f_n <= f_drag:
            return 0.0, 0.0
        return 0.0, min(1.0, (-f_n - f_drag) / (self.body.mass_kg * G))

    def _gear_for(self, v: float, rpm_floor: float) -> int:
        r = self.body.r_wheel_m
        best = 1
        for g in range(1, 7):
            if v / r * GEARS[g - 1] * FINAL_DRIVE * RPM >= rpm_floor:
                best = g
        return best

    def run(self, driver: HumanDriver, t_max_s: float = 7200.0) -> dict:
        b, w, route, rng = self.body, self.weather, self.route, self.rng
        tr = driver.t
        dt = self.dt
        r = b.r_wheel_m
        rho = w.rho_kgpm3
        books = Books(TERMS)
        hist = History(
            (
                "t",
                "s",
                "v",
                "a",
                "grade",
                "elev",
                "headwind",
                "f_roll",
                "f_aero",
                "f_grade",
                "w_e",
                "t_crank",
                "t_est",
                "prop_trq",
                "w_wheel",
                "p_brake",
                "clutch_sw",
                "clutch_x",
                "gear",
                "fuel_ul",
                "thr",
                "brk",
                "pedal_pct",
                "a_des",
            )
        )
        v = s = t = a = 0.0
        w_e = self.W_IDLE
        t_ind = t_friction_nm(w_e) + 5.0
        gear = 0
        locked = False
        x_clutch = 1.0  # pedal travel, 1 = pressed
        mode = "stopped"  # stopped | launch | drive | press | neutral | release | coast_in
        mode_t = 0.0
        target_gear = 1
        thr_scale = 1.0
        fuel_g = 0.0
        fuel_ul_counter = 0
        fuel_frac_ul = 0.0
        alt_w = float(rng.uniform(350, 600)) / 0.6  # 12 V load through a 60 % efficient alternator
        ac_w = 2500.0 if w.temp_c > 18.0 else 0.0
        # drawn after the accessory load, so the draws before it are those of the earlier model
        launch = ClutchLaunch(LaunchStyle.draw(rng), rng, b.mass_kg, r, self.j_e, self.cap_max)
        w_free = 0.0  # input-shaft speed while no gear is in [rad/s]
        h0 = route.elevation_at(0.0)
        out: DriverOutput | None = None
        n_max = int(t_max_s / dt)
        k = 0
        while k < n_max:
            if k % 2 == 0:
                self.gear = gear if mode in ("drive", "launch") else 0
                self.w_heard = w_e
                # the driver adapts the pedal to grade and load only while the driveline answers it
                driver.adapting = mode in ("drive", "coast_in")
                out = driver.step(v, a, s)
                if out.done:
                    break
            assert out is not None  # the driver steps at k = 0
            thr_cmd, brk = out.throttle, out.brake
            grade = route.grade_at(s)
            i = route.at(s)
            v_head = w.headwind_mps(t, route.heading_deg[i], route.exposure[i])
            g_tot = GEARS[gear - 1] * FINAL_DRIVE if gear else 0.0
            w_in = v / r * g_tot
            # ---- the driver's clutch and lever (state machine)
            mode_t += dt
            rpm_e = w_e * RPM
            decel = out.a_des_mps2 < -0.2 or brk > 0.0
            if mode == "stopped":
                x_clutch = 1.0
                gear = 0
                if thr_cmd > 0.0 and not out.holding:
                    gear, mode, mode_t = 1, "launch", 0.0
                    # first gear at rest: the synchroniser stops what is left of the shaft's spin
                    books.add("synchro", 0.5 * self.j_in * w_free * w_free / dt, dt)
                    w_free = 0.0
                    launch.start(x_clutch)
            elif mode == "launch":
                t_fr = t_friction_nm(w_e)
                x_clutch, thr_cmd = launch.step(
                    dt,
                    out.a_des_mps2,
                    v,
                    a,
                    w_e,
                    w_in,
                    GEARS[0] * FINAL_DRIVE,
                    t_fr + (alt_w + ac_w) / max(w_e, 30.0),
                    t_full_load_nm(w_e) + t_fr,
                    thr_cmd,
                )
                if x_clutch <= 0.0 and locked:
                    mode = "drive"
                if decel:
                    mode, mode_t = "coast_in", 0.0
            elif mode == "drive":
                x_clutch = 0.0
                if gear <= 2 and rpm_e < 1000.0 and decel:
                    mode, mode_t = "coast_in", 0.0
                elif gear and rpm_e < tr.shift_down_rpm and gear > 1:
                    target_gear, mode, mode_t = max(1, self._gear_for(v, tr.shift_down_rpm * 1.15)), "press", 0.0
                    target_gear = min(target_gear, gear - 1)
                elif gear < 6 and not decel:
                    accel = out.a_des_mps2 > 0.25
                    floor = max(1300.0, tr.shift_down_rpm * 1.2)  # never upshift into an immediate downshift
                    rpm_next = rpm_e * GEARS[gear] / GEARS[gear - 1]
                    cruise_gear = self._gear_for(v, floor)
                    if accel and rpm_e > tr.shift_up_rpm and rpm_next > floor:
                        target_gear, mode, mode_t = gear + 1, "press", 0.0
                    elif not accel and cruise_gear > gear and rpm_e > 1700.0 and rpm_next > floor:
                        target_gear, mode, mode_t = cruise_gear, "press", 0.0
                elif thr_cmd > 0.9 and gear > 2 and rpm_e < 1500.0:
                    target_gear, mode, mode_t = gear - 1, "press", 0.0
            elif mode == "press":
                x_clutch = min(1.0, mode_t / tr.clutch_in_s)
                thr_scale = max(0.0, 1.0 - (mode_t - 0.04) / 0.15) if mode_t > 0.04 else 1.0
                if x_clutch >= 1.0:
                    mode, mode_t = "neutral", 0.0
                    # the input shaft leaves the driveline spinning and runs down on its own drag
                    w_free = w_in
                    gear = 0
            elif mode == "neutral":
                x_clutch = 1.0
                thr_scale = 0.0
                if mode_t >= tr.shift_s:
                    gear = target_gear if v > 1.0 else 1
                    g_new = GEARS[gear - 1] * FINAL_DRIVE
                    # the synchroniser brings the free input shaft to the new gear's speed against
                    # the car: angular momentum kept (reflected through g_new), energy lost
                    v, e_syn = synchronise(b.mass_kg + b.j_wheels_kgm2 / r**2, v, self.j_in, g_new, w_free, r)
                    books.add("synchro", e_syn / dt, dt)
                    w_free = 0.0
                    mode, mode_t = "release", 0.0
                    if gear == 1 and v < self.V_LAUNCH:  # nearly stopped: the engine would stall, slip it
                        mode = "launch"
                        launch.start(x_clutch)
            elif mode == "release":
                x_clutch = max(0.0, 1.0 - mode_t / tr.clutch_out_s)
                thr_scale = min(1.0, mode_t / tr.clutch_out_s)
                if x_clutch <= 0.0:
                    mode = "drive"
                    thr_scale = 1.0
            elif mode == "coast_in":
                x_clutch = 1.0
                if gear:
                    w_free = w_in  # declutched into neutral: the input shaft spins on
                gear = 0
                if v < 0.05:
                    mode = "stopped"
                elif thr_cmd > 0.05 and not decel:
                    target_gear = self._gear_for(v, 1300.0)
                    mode, mode_t = "neutral", tr.shift_s
            if mode in ("press", "neutral", "release"):
                thr = thr_cmd * thr_scale
            else:
                thr = thr_cmd
            if gear == 0:
                locked = False
                if w_free > 0.0:
                    # the free input shaft runs down on the gearbox's spin loss (booked there)
                    w_run = max(0.0, w_free - (0.5 + 0.002 * w_free) / self.j_in * dt)
                    books.add("gearbox", 0.5 * self.j_in * (w_free * w_free - w_run * w_run) / dt, dt)
                    w_free = w_run
            g_tot = GEARS[gear - 1] * FINAL_DRIVE if gear else 0.0
            w_in = v / r * g_tot
            e_cl = clutch_engagement(x_clutch) if gear else 0.0
            cap = self.cap_max * e_cl
            # ---- engine torque
            t_fr = t_friction_nm(w_e)
            t_acc = (alt_w + ac_w) / max(w_e, 30.0)
            t_cmd = thr * (t_full_load_nm(w_e) + t_fr)
            if thr <= 0.0 and w_e > 1000.0 / RPM:
                t_cmd = 0.0  # overrun fuel cut
            if w_e < 950.0 / RPM:
                t_cmd = max(t_cmd, min(160.0, t_fr + t_acc + 6.0 * (self.W_IDLE - w_e)))
            t_ind += (t_cmd - t_ind) * min(1.0, dt / 0.12)
            t_ind = max(0.0, t_ind)
            t_crank = t_ind - t_fr - t_acc
            # ---- body forces
            f_roll, f_aero, f_grade = road_loads(b, rho, v, v_head, grade)
            p_master = (
                (brk * b.mass_kg * G * r / self.brakes.c_nom_nm_per_bar + self.brakes.p_pushout_bar) if brk > 0 else 0.0
            )
            f_brake = self.brakes.torque_nm(p_master) / r
            w_wh = v / r
            f_axle = (1.5 + 0.02 * w_wh) / r if v > 0 else 0.0
            f_res = f_brake + f_roll + f_axle
            m_v = b.mass_kg + b.j_wheels_kgm2 / r**2 + (self.j_in * g_tot**2 / r**2 if gear else 0.0)
            t_spin = (0.5 + 0.002 * w_in) if gear and w_in > 0 else 0.0
            if locked:
                t_cl_prev = getattr(self, "_t_cl", t_crank)
                t_loss = 0.025 * abs(t_cl_prev) + t_spin
                m_tot = m_v + self.j_e * g_tot**2 / r**2
                f_eng = (t_crank - t_loss) * g_tot / r
                v_new, v_mid, lam = advance_body(m_tot, v, dt, f_eng - f_grade - f_aero, f_res)
                w_e_new = v_new / r * g_tot
                t_cl = t_crank - self.j_e * (w_e_new - w_e) / dt
                self._t_cl = t_cl
                w_e_mid = v_mid / r * g_tot
                books.add("gearbox", t_loss * w_e_mid, dt)
                if abs(t_cl) > cap or w_e_new < 600.0 / RPM and mode != "launch":
                    locked = False
                if w_e_new < 500.0 / RPM:  # the driver would stall: declutch
                    locked = False
                    x_clutch = 1.0
            else:
                dw = w_e - w_in
                t_cl = cap * (1.0 if dw > 0 else -1.0) if gear and abs(dw) > 1e-9 else 0.0
                if gear == 0:
                    t_cl = 0.0
                t_loss = 0.025 * abs(t_cl) + t_spin if gear else 0.0
                f_eng = (t_cl - t_loss) * g_tot / r if gear else 0.0
                v_new, v_mid, lam = advance_body(m_v, v, dt, f_eng - f_grade - f_aero, f_res)
                w_e_new = max(0.0, w_e + (t_crank - t_cl) * dt / self.j_e)
                w_e_mid = 0.5 * (w_e + w_e_new)
                w_in_mid = v_mid / r * g_tot
                books.add("clutch_slip", t_cl * (w_e_mid - w_in_mid), dt)
                books.add("gearbox", t_loss * w_in_mid, dt)
                w_in_new = v_new / r * g_tot
                if gear and cap > 0 and (w_e_new - w_in_new) * dw <= 0.0:
                    # slip speed changed sign: the plates lock; sync energy goes to the clutch
                    books.add("clutch_slip", 0.5 * self.j_e * (w_e_new**2 - w_in_new**2) / dt, dt)
                    w_e_new = w_in_new
                    locked = True
                    self._t_cl = t_cl
            # ---- books and fuel
            books.add("indicated", t_ind * w_e_mid, dt)
            books.add("engine_friction", t_fr * w_e_mid, dt)
            books.add("accessories", t_acc * w_e_mid, dt)
            mf = fuel_rate_gps(w_e_mid, t_ind)
            fuel_g += mf * dt
            books.add("fuel_chemical", mf * LHV_J_PER_G, dt)
            books.add("rolling", lam * f_roll * v_mid, dt)
            books.add("brake_friction", lam * f_brake * v_mid, dt)
            books.add("axle_drag", lam * f_axle * v_mid, dt)
            books.add("aero", f_aero * v_mid, dt)
            books.add("grade_work", f_grade * v_mid, dt)
            fuel_frac_ul += mf * dt / DENSITY_G_PER_L * 1e6
            whole = int(fuel_frac_ul)
            fuel_ul_counter += whole
            fuel_frac_ul -= whole
            # ---- states
            s += v_mid * dt
            a = (v_new - v) / dt
            v = v_new
            w_e = w_e_new
            self.brakes.heat(lam * f_brake * v_mid, v, w.temp_c, dt)
            t += dt
            k += 1
            # the ECM's propulsion torque (4.7-4.8)
            t_est = 1.03 * t_crank + 2.0
            v_abs = v / (1.0 + b.r_growth_per_mps2 * v * v)
            prop = t_est * (w_e / max(v_abs / r, 2.0))
            hist.append(
                t=t,
                s=s,
                v=v,
                a=a,
                grade=grade,
                elev=route.elevation_at(s),
                headwind=v_head,
                f_roll=f_roll if v > 0 else 0.0,
                f_aero=f_aero,
                f_grade=f_grade,
                w_e=w_e,
                t_crank=t_crank,
                t_est=t_est,
                prop_trq=prop,
                w_wheel=v_abs / r,
                p_brake=p_master,
                clutch_sw=1.0 if x_clutch > 0.2 else 0.0,
                clutch_x=x_clutch,
                gear=float(gear),
                fuel_ul=float(fuel_ul_counter),
                thr=thr,
                brk=brk,
                pedal_pct=thr * 100.0,
                a_des=out.a_des_mps2,
            )
        m_v = (
            b.mass_kg
            + b.j_wheels_kgm2 / r**2
            + (self.j_in * (GEARS[gear - 1] * FINAL_DRIVE) ** 2 / r**2 if gear else 0.0)
        )
        books.e["kinetic"] = (
            0.5 * m_v * v * v
            + 0.5 * self.j_e * (w_e**2 - self.W_IDLE**2)
            + (0.5 * self.j_in * w_free * w_free if not gear else 0.0)
        )
        books.e["potential_route"] = b.mass_kg * G * (route.elevation_at(s) - h0)
        books.e["engine_thermal"] = books.e["fuel_chemical"] - books.e["indicated"]
        self.fuel_g = fuel_g
        self.books = books.e
        return hist.arrays()

    def balance(self) -> dict:
        """Indicated engine work vs where it went [J]; ``residual_rel`` to close."""
        e = self.books
        sinks = (
            "kinetic",
            "potential_route",
            "rolling",
            "aero",
            "brake_friction",
            "axle_drag",
            "engine_friction",
            "accessories",
            "clutch_slip",
            "gearbox",
            "synchro",
        )
        total = sum(e[k] for k in sinks)
        scale = sum(abs(e[k]) for k in sinks)
        return {
            "source_j": e["indicated"],
            "sinks_j": total,
            "residual_j": e["indicated"] - total,
            "residual_rel": (e["indicated"] - total) / scale,
            "fuel_chemical_j": e["fuel_chemical"],
            "grade_work_vs_potential_j": e["grade_work"] - e["potential_route"],
        }
