"""Digital Butterworth low-pass design in second-order sections, without scipy.

The real-time estimator needs one filter design and its group delay at start-up; importing
``scipy.signal`` for that costs 0.7 s on a desktop and ~17 s in the QEMU test guest. The
design here is the textbook one (and scipy's): the analog prototype's poles on the left unit
half-circle, the cutoff pre-warped, the bilinear transform, all zeros at z = −1, unit gain at
DC (in the first section, as ``scipy.signal.zpk2sos`` puts it). ``tests/test_butter.py`` checks
the frequency response and group delay against scipy's to 1e-9.
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Sequence

from bench.core.errors import ParameterError


def butter_lowpass_sos(order: int, cutoff_hz: float, fs_hz: float) -> list[list[float]]:
    """Sections ``[b0, b1, b2, a0, a1, a2]`` (a0 = 1) of an ``order``-pole Butterworth low-pass.

    :param order: number of poles (≥ 1).
    :param cutoff_hz: −3 dB frequency [Hz], within (0, fs/2).
    :param fs_hz: sampling rate [Hz].
    :raises ParameterError: order < 1 or the cutoff outside (0, fs/2).
    """
    if not (isinstance(order, int) and order >= 1):
        raise ParameterError(f"Butterworth order must be an integer >= 1 (got {order!r})")
    if not 0.0 < cutoff_hz < 0.5 * fs_hz:
        raise ParameterError(f"cutoff must be within (0, {0.5 * fs_hz:g}) Hz at {fs_hz:g} Hz (got {cutoff_hz})")
    k2 = 2.0 * fs_hz
    wc = k2 * math.tan(math.pi * cutoff_hz / fs_hz)  # pre-warped analog cutoff [rad/s]
    poles = []
    for k in range(order):
        s = wc * cmath.exp(1j * math.pi * (2 * k + order + 1) / (2 * order))
        poles.append((k2 + s) / (k2 - s))
    # conjugate pairs (upper half) and, for an odd order, the one real pole; sections ordered
    # with the poles farthest from the unit circle first, as scipy does
    pairs = sorted((p for p in poles if p.imag > 1e-12), key=lambda p: abs(p))
    real = [p.real for p in poles if abs(p.imag) <= 1e-12]
    sections: list[list[float]] = []
    for pr in real:
        sections.append([1.0, 1.0, 0.0, 1.0, -pr, 0.0])
    for p in pairs:
        sections.append([1.0, 2.0, 1.0, 1.0, -2.0 * p.real, abs(p) ** 2])
    # unit gain at DC: H(1) = prod (b0+b1+b2)/(1+a1+a2)
    dc = 1.0
    for b0, b1, b2, _a0, a1, a2 in sections:
        dc *= (b0 + b1 + b2) / (1.0 + a1 + a2)
    first = sections[0]
    first[0], first[1], first[2] = first[0] / dc, first[1] / dc, first[2] / dc
    return sections


def sos_response(sos: Sequence[Sequence[float]], f_hz: float, fs_hz: float) -> complex:
    """Frequency response H(e^{jω}) of the cascade at ``f_hz`` [Hz]."""
    z1 = cmath.exp(-2j * math.pi * f_hz / fs_hz)
    h = 1.0 + 0j
    for b0, b1, b2, a0, a1, a2 in sos:
        h *= (b0 + b1 * z1 + b2 * z1 * z1) / (a0 + a1 * z1 + a2 * z1 * z1)
    return h


def sos_group_delay_samples(sos: Sequence[Sequence[float]], f_hz: float, fs_hz: float) -> float:
    """Group delay of the cascade at ``f_hz`` [samples]: Σ over sections of τ(B) − τ(A)."""
    z1 = cmath.exp(-2j * math.pi * f_hz / fs_hz)

    def tau(c0: float, c1: float, c2: float) -> float:
        p = c0 + c1 * z1 + c2 * z1 * z1
        dp = c1 * z1 + 2.0 * c2 * z1 * z1
        return (dp / p).real

    return sum(tau(b0, b1, b2) - tau(a0, a1, a2) for b0, b1, b2, a0, a1, a2 in sos)
