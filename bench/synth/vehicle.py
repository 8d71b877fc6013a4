"""Shared parts of the truth vehicles: body, road loads, brakes, history and energy books."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

G = 9.81
CD = 0.28  # thesis 4.2.1
AREA_M2 = 2.18  # thesis 4.2.1
F_R = 0.013  # thesis 5.1.2


@dataclass
class Body:
    """The C30 body on its tyres: mass as driven, rolling radius, rotating inertias."""

    mass_kg: float
    r_wheel_m: float
    j_wheels_kgm2: float = 3.6  # four wheels with tyres
    cd: float = CD
    area_m2: float = AREA_M2
    f_r: float = F_R
    # rolling radius grows with speed (centrifugal growth of the tread); ABS assumes the static one
    r_growth_per_mps2: float = 2.5e-6


@dataclass
class BrakeDiscs:
    """Friction brakes: torque = c_nom * mu(T)/mu_nom * (p - p_pushout); lumped disc temperature."""

    c_nom_nm_per_bar: float = 64.9
    p_pushout_bar: float = 0.3
    temp_c: float = 30.0
    mu_temp_coeff: float = -0.0004  # pad mu falls 4 % per 100 K above 50 degC
    heat_cap_j_per_k: float = 4 * 5500.0
    cool_w_per_k_at_0: float = 8.0
    cool_w_per_k_per_mps: float = 2.5

    def torque_nm(self, p_bar: float) -> float:
        if p_bar <= self.p_pushout_bar:
            return 0.0
        mu = 1.0 + self.mu_temp_coeff * (self.temp_c - 50.0)
        return self.c_nom_nm_per_bar * mu * (p_bar - self.p_pushout_bar)

    def heat(self, p_w: float, v_mps: float, amb_c: float, dt: float) -> None:
        h = self.cool_w_per_k_at_0 + self.cool_w_per_k_per_mps * v_mps
        self.temp_c += (p_w - h * (self.temp_c - amb_c)) * dt / self.heat_cap_j_per_k


class Books:
    """Energy books [J]: every power term integrated with the step's mid-point speed."""

    def __init__(self, names):
        self.e = {n: 0.0 for n in names}

    def add(self, name: str, p_w: float, dt: float) -> None:
        self.e[name] += p_w * dt


@dataclass
class History:
    """Per-step time series of the truth model (lists while running, arrays after)."""

    names: tuple
    cols: dict = field(default_factory=dict)

    def __post_init__(self):
        self.cols = {n: [] for n in self.names}

    def append(self, **kw) -> None:
        for k, v in kw.items():
            self.cols[k].append(v)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v, dtype=float) for k, v in self.cols.items()}


def road_loads(body: Body, rho: float, v: float, v_head: float, grade: float) -> tuple[float, float, float]:
    """(F_roll, F_aero, F_grade) [N] at speed v [m/s], head wind v_head [m/s], grade dh/ds (2.7-2.9)."""
    cos_a = math.sqrt(max(0.0, 1.0 - grade * grade))
    f_roll = body.f_r * body.mass_kg * G * cos_a if v > 0.0 else 0.0
    va = v + v_head
    f_aero = 0.5 * rho * body.cd * body.area_m2 * va * abs(va)
    f_grade = body.mass_kg * G * grade
    return f_roll, f_aero, f_grade


def advance_body(m_eff: float, v: float, dt: float, f_push: float, f_resist: float) -> tuple[float, float, float]:
    """Semi-implicit step of the body with no reverse motion.

    ``f_push`` drives (traction − grade − aero); ``f_resist`` ≥ 0 only opposes motion
    (brakes, rolling, axle drag). Returns (v_new, v_mid, lam) where ``lam`` ∈ [0, 1] is the
    fraction of ``f_resist`` actually acting (1 when moving; less in the step that
    stops the car or while it stands still), so the books stay exact.
    """
    if v <= 0.0:
        if f_push <= f_resist:
            return 0.0, 0.0, (f_push / f_resist if f_resist > 0 and f_push > 0 else 0.0)
        v_new = (f_push - f_resist) * dt / m_eff
        return v_new, 0.5 * v_new, 1.0
    v_new = v + (f_push - f_resist) * dt / m_eff
    if v_new >= 0.0:
        return v_new, 0.5 * (v + v_new), 1.0
    # the car stops within this step: scale the resisting forces so that v_new = 0 exactly
    lam = (f_push + m_eff * v / dt) / f_resist if f_resist > 0 else 1.0
    lam = min(1.0, max(0.0, lam))
    v_new = max(0.0, v + (f_push - lam * f_resist) * dt / m_eff)
    return v_new, 0.5 * (v + v_new), lam
