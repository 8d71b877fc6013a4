"""The driver: a PI controller on the speed error in rad/s at the wheel (thesis 3.2).

Output u in [−1, 1]: throttle = max(u, 0), brake pedal = min(u, 0). Anti-windup by conditional
integration: the integrator stops while the output is saturated and the error would push it
further into saturation.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Driver:
    """The PI gains (the controller itself is evaluated in :func:`bench.plant.kernel.step`)."""

    kp_per_radps: float
    ki_per_rad: float
