"""Weather of one drive: mean wind (speed, direction), gusts, air temperature, pressure, density.

The wind at the car is ``U(t, s) = (U_mean + u_gust(t)) * exposure(s)`` from compass
direction ``dir_from``; its head-wind component (positive against the car) is
``U * cos(dir_from - heading(s))`` (thesis 2.7: F_w = ½ρA C_D (v + v_w)²). Gusts are an
Ornstein-Uhlenbeck process (σ = 0.25·U_mean, τ = 15 s) sampled at 1 s and interpolated,
so they are time-correlated like anemometer traces. Cross-wind effects on C_D are not
modelled. Drawn per drive from a seed, with ranges like the Onsala observatory data the
thesis used for its spring-2013 drives (5.1.3): 1-9 m/s, prevailing from south-west.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

R_AIR_J_PER_KGK = 287.05


@dataclass
class Weather:
    wind_mean_mps: float
    wind_dir_from_deg: float
    temp_c: float
    pressure_pa: float
    gust_sigma_mps: float
    gust_tau_s: float
    gust_t_s: np.ndarray  # 1 s grid
    gust_mps: np.ndarray

    @property
    def rho_kgpm3(self) -> float:
        """Dry-air density [kg/m³] from pressure and temperature."""
        return self.pressure_pa / (R_AIR_J_PER_KGK * (self.temp_c + 273.15))

    def gust_at(self, t_s: float) -> float:
        """Gust deviation from the mean wind at time ``t_s`` [m/s]."""
        i = int(t_s)
        if i >= len(self.gust_mps) - 1:
            return float(self.gust_mps[-1])
        f = t_s - i
        return float(self.gust_mps[i] * (1 - f) + self.gust_mps[i + 1] * f)

    def headwind_mps(self, t_s: float, heading_deg: float, exposure: float) -> float:
        """Head-wind component at the car [m/s], positive when the wind blows against it."""
        u = max(0.0, self.wind_mean_mps + self.gust_at(t_s)) * exposure
        return u * np.cos(np.radians(self.wind_dir_from_deg - heading_deg))


def draw_weather(
    rng: np.random.Generator,
    duration_s: float = 7200.0,
    wind_mean_mps: float | None = None,
    wind_dir_from_deg: float | None = None,
) -> Weather:
    """Draw the weather of one drive from ``rng`` (optionally fixing the mean wind)."""
    u = float(rng.uniform(1.0, 9.0)) if wind_mean_mps is None else float(wind_mean_mps)
    d = float(rng.normal(225.0, 50.0) % 360.0) if wind_dir_from_deg is None else float(wind_dir_from_deg)
    temp = float(rng.uniform(-1.0, 12.0))
    p = float(rng.uniform(99500.0, 102500.0))
    sigma, tau = 0.25 * u, 15.0
    n = int(duration_s) + 2
    a = np.exp(-1.0 / tau)
    e = rng.normal(0.0, sigma * np.sqrt(1 - a * a), n)
    g = np.empty(n)
    g[0] = rng.normal(0.0, sigma)
    for i in range(1, n):
        g[i] = a * g[i - 1] + e[i]
    return Weather(u, d, temp, p, sigma, tau, np.arange(n, dtype=float), g)
