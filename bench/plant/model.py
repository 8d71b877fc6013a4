"""The plant as a stepper: a state dataclass, ``step(dt, ...)`` and a recorded history.

Used by the real-time node (one step per tick); the offline simulator runs the same equations
(:func:`bench.plant.kernel.run`) over a whole drive in one call.
"""

from __future__ import annotations

from dataclasses import dataclass

from bench.plant import kernel
from bench.plant.external import BatteryLimits, MotorActuals
from bench.plant.params import PlantParams


@dataclass
class PlantState:
    """Plant state after a step (SI units, battery current + discharging)."""

    t_s: float = 0.0
    v_mps: float = 0.0
    soc: float = 0.0
    v_batt_v: float = 0.0
    i_batt_a: float = 0.0
    t_motor_nm: float = 0.0
    motor_speed_radps: float = 0.0
    pedal: float = 0.0  # driver output: > 0 throttle, < 0 brake pedal
    f_brake_n: float = 0.0
    dist_m: float = 0.0
    genset_on: bool = False
    soc_low_fault: bool = False


@dataclass
class Plant:
    """One simulated vehicle stepping in time; :meth:`recorded` has a row per ``record_every`` steps (0: none)."""

    params: PlantParams
    record_every: int = 0

    def __post_init__(self) -> None:
        self._pk = kernel.pack(self.params)
        self._st = kernel.initial_state(self.params)
        self._acc = [0.0] * len(kernel.ACC_NAMES)
        self._t = 0.0
        self._v0 = 0.0
        self._rec: tuple[list[float], ...] | None = tuple([] for _ in kernel.REC_NAMES) if self.record_every else None
        self._no_rec: list[list[float]] = []
        self._k = 0
        self._vr = [0.0, 0.0]
        self._fe = [0.0, 0.0]
        self._ia = [0.0, 0.0]
        self.torque_request_nm = 0.0

    def step(
        self,
        dt_s: float,
        v_ref_mps: float,
        f_ext_n: float,
        i_aux_a: float = 0.0,
        *,
        limits: BatteryLimits | None = None,
        motor: MotorActuals | None = None,
    ) -> PlantState:
        """Advance ``dt_s`` with the inputs held over the step; returns the new state.

        :param limits: an external BMS's limits: obeyed for this step instead of the plant's
            own power tables and SOC window.
        :param motor: an external inverter's actuals: its torque drives the transmission and its
            DC current loads the battery, in place of the motor and inverter model
            (:func:`bench.plant.kernel.step_ext`; the energy books still close).
        With neither, the step is :func:`bench.plant.kernel.run` (the offline path). The
        driver's torque request is :attr:`torque_request_nm` after the step.
        """
        if limits is None and motor is None:
            self._vr[0] = self._vr[1] = v_ref_mps
            self._fe[0] = self._fe[1] = f_ext_n
            self._ia[0] = self._ia[1] = i_aux_a
            kernel.run(self._pk, self._st, self._acc, self._vr, self._fe, self._ia, 1e9, 0.0, dt_s, 1, 0, self._no_rec)
            self.torque_request_nm = self._st[7]
        else:
            lim = limits
            self.torque_request_nm = kernel.step_ext(
                self._pk,
                self._st,
                self._acc,
                v_ref_mps,
                f_ext_n,
                i_aux_a,
                dt_s,
                lim.max_discharge_w if lim else 0.0,
                lim.max_charge_w if lim else 0.0,
                lim.max_discharge_a if lim else 0.0,
                lim.max_charge_a if lim else 0.0,
                lim is not None,
                motor.torque_nm if motor else 0.0,
                motor.dc_current_a if motor else 0.0,
                motor is not None,
            )
        self._t += dt_s
        self._k += 1
        if self._rec is not None and self._k % self.record_every == 0:
            st = self._st
            for col, x in zip(
                self._rec,
                (
                    self._t,
                    st[0],
                    v_ref_mps,
                    st[1],
                    st[3],
                    st[6],
                    st[7],
                    st[8],
                    st[5],
                    self._acc[0],
                    self._acc[9],
                    st[4],
                ),
                strict=True,
            ):
                col.append(x)
        return self.state

    def safe_step(self, dt_s: float) -> PlantState:
        """A step in the safe state: zero motor torque, no load, the driver integrator reset."""
        st = self._st
        st[2] = 0.0
        pk = self._pk._replace(kp=0.0, ki=0.0)  # pedal 0 → zero torque, no friction brake
        self._vr[0] = self._vr[1] = st[0]
        self._fe[0] = self._fe[1] = 0.0
        self._ia[0] = self._ia[1] = 0.0
        kernel.run(pk, st, self._acc, self._vr, self._fe, self._ia, 1e9, 0.0, dt_s, 1, 0, self._no_rec)
        self.torque_request_nm = 0.0
        self._t += dt_s
        return self.state

    @property
    def state(self) -> PlantState:
        v, soc, _integ, vb, gen_on, dist, ib, tm, u, fb, fault = self._st[:11]
        return PlantState(
            t_s=self._t,
            v_mps=v,
            soc=soc,
            v_batt_v=vb,
            i_batt_a=ib,
            t_motor_nm=tm,
            motor_speed_radps=v / self._pk.r_wheel * self._pk.ratio,
            pedal=u,
            f_brake_n=fb,
            dist_m=dist,
            genset_on=gen_on > 0.0,
            soc_low_fault=fault > 0.0,
        )

    @property
    def energies_j(self) -> dict[str, float]:
        """Cumulative energies by name (:data:`bench.plant.kernel.ACC_NAMES`) plus kinetic change [J]."""
        d = dict(zip(kernel.ACC_NAMES, self._acc, strict=True))
        d["kinetic_change_j"] = 0.5 * self._pk.m_eq * (self._st[0] ** 2 - self._v0**2)
        return d

    def recorded(self) -> dict[str, list[float]]:
        """History columns (:data:`bench.plant.kernel.REC_NAMES`), one row per ``record_every`` steps."""
        return dict(zip(kernel.REC_NAMES, self._rec, strict=True)) if self._rec is not None else {}
