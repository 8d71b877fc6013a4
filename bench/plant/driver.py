"""The driver: a PI controller on the speed error in rad/s at the wheel (thesis 3.2).

Output u in [−1, 1]: throttle = max(u, 0), brake pedal = min(u, 0). Anti-windup by conditional
integration: the integrator stops while the output is saturated and the error would push it
further into saturation.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Driver:
    kp_per_radps: float
    ki_per_rad: float

    def step(self, integ: float, err_radps: float, dt_s: float) -> tuple[float, float]:
        """One controller update: returns (u in [−1, 1], new integrator state)."""
        u = self.kp_per_radps * err_radps + integ
        if u > 1.0:
            us = 1.0
        elif u < -1.0:
            us = -1.0
        else:
            us = u
        if us == u or (u > 1.0 and err_radps < 0.0) or (u < -1.0 and err_radps > 0.0):
            integ += self.ki_per_rad * err_radps * dt_s
        return us, integ
