"""bench.estimator.butter against scipy.signal's Butterworth design."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal as sps

from bench.core.errors import ParameterError
from bench.estimator.butter import butter_lowpass_sos, sos_group_delay_samples, sos_response


@pytest.mark.parametrize("order", [1, 2, 3, 4, 5, 6])
@pytest.mark.parametrize("cutoff_hz,fs_hz", [(2.0, 100.0), (1.0, 100.0), (0.3, 50.0), (20.0, 100.0)])
def test_matches_scipy(order, cutoff_hz, fs_hz):
    ours = np.asarray(butter_lowpass_sos(order, cutoff_hz, fs_hz))
    ref = sps.butter(order, cutoff_hz, fs=fs_hz, output="sos")
    assert ours.shape == ref.shape
    f = np.linspace(0.0, 0.45 * fs_hz, 60)
    _, h_ref = sps.sosfreqz(ref, worN=f, fs=fs_hz)
    h = np.array([sos_response(ours, x, fs_hz) for x in f])
    assert np.allclose(h, h_ref, rtol=0, atol=1e-9)
    # a filtered step agrees sample by sample
    x = np.r_[np.zeros(10), np.ones(300)]
    assert np.allclose(sps.sosfilt(ours, x), sps.sosfilt(ref, x), atol=1e-9)
    # group delay against the phase slope of scipy's own sections (its tf-based group_delay is
    # ill-conditioned for high orders at low cutoffs)
    for w in (0.05, 0.2 * cutoff_hz):
        d = 1e-4 * cutoff_hz
        _, hh = sps.sosfreqz(ref, worN=[w - d, w + d], fs=fs_hz)
        slope = -np.diff(np.unwrap(np.angle(hh)))[0] / (2 * np.pi * 2 * d / fs_hz)
        assert sos_group_delay_samples(ours, w, fs_hz) == pytest.approx(slope, rel=1e-5)


def test_estimator_delay_is_the_documented_one():
    # README: 112.5 ms at 2 Hz and 100 Hz, 2nd order
    assert sos_group_delay_samples(butter_lowpass_sos(2, 2.0, 100.0), 0.05, 100.0) / 100.0 == pytest.approx(
        0.1125, abs=5e-4
    )


@pytest.mark.parametrize("args", [(0, 2.0, 100.0), (2, 0.0, 100.0), (2, 50.0, 100.0), (2.5, 2.0, 100.0)])
def test_bad_design_is_refused(args):
    with pytest.raises(ParameterError):
        butter_lowpass_sos(*args)
