"""Tests of tsmc.io.filters: OpenSim's kinematics filter against OpenSim itself, against
scipy's Butterworth design and against its own frequency response."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from tsmc.errors import InputError
from tsmc.io.filters import MIN_SAMPLES, lowpass_iir
from tsmc.io.storage import write_storage

RATE = 64.0  # [Hz] steps k/64 s are exact in binary and in the file's decimal text


def _signals(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Gait-like coordinates: a slow swing, a 9 Hz component and noise, three columns."""
    rng = np.random.default_rng(seed)
    t = 0.25 + np.arange(n) / RATE
    x = np.column_stack([
        20.0 * np.sin(2 * np.pi * 0.9 * t + k) + 2.0 * np.sin(2 * np.pi * 9.0 * t)
        + 0.3 * rng.normal(size=n) for k in range(3)])
    return t, x


@pytest.mark.parametrize("n", [77, 80])
def test_equals_opensims_pad_and_lowpass_iir(opensim, tmp_path, n):
    """``Storage.pad(n // 2)`` then ``Storage.lowpassIIR(6)``, OpenSim 4.6, on the same
    uniformly sampled file (odd and even lengths): equal to 1e-9 of the signal's range."""
    t, x = _signals(n, seed=n)
    path = tmp_path / "coordinates.sto"
    write_storage(path, pd.DataFrame(x, index=pd.Index(t, name="time"),
                                     columns=["a", "b", "c"]), name="coordinates")
    storage = opensim.Storage(str(path))
    storage.pad(storage.getSize() // 2)
    storage.lowpassIIR(6.0)
    pad = n // 2
    rows = []
    for i in range(pad, pad + n):
        vector = storage.getStateVector(i)
        assert abs(vector.getTime() - t[i - pad]) <= 1e-12
        data = vector.getData()
        rows.append([data.get(j) for j in range(data.getSize())])
    np.testing.assert_allclose(lowpass_iir(t, x, 6.0), np.array(rows),
                               rtol=0.0, atol=1e-9 * np.ptp(x))


@pytest.mark.parametrize(("cutoff", "rate"), [(6.0, 60.0), (6.0, 100.0), (15.0, 1000.0)])
def test_is_scipys_third_order_butterworth_forward_and_backward(cutoff, rate):
    """The filter rebuilt from ``scipy.signal.butter(3, fc, fs)``: the odd reflection of
    half the samples at each end, then ``lfilter`` forward and backward, each pass started
    with its first three outputs equal to its inputs (``lfiltic``)."""
    from scipy import signal

    n = 91
    t = np.arange(n) / rate
    x = np.cumsum(np.random.default_rng(5).normal(size=n))
    b, a = signal.butter(3, cutoff, fs=rate)
    pad = n // 2
    padded = np.concatenate([2 * x[0] - x[pad:0:-1], x, 2 * x[-1] - x[-2:-pad - 2:-1]])

    def one_pass(u):
        zi = signal.lfiltic(b, a, u[2::-1], u[2::-1])
        return np.concatenate([u[:3], signal.lfilter(b, a, u[3:], zi=zi)[0]])

    expected = one_pass(one_pass(padded)[::-1])[::-1][pad:pad + n]
    # the two recursions round differently, and their rounding grows as the poles approach
    # z = 1 (f_c / f_s = 1.5 % gives 3e-11 of the range): 1e-9 of the range
    np.testing.assert_allclose(lowpass_iir(t, x, cutoff), expected, rtol=0.0,
                               atol=1e-9 * np.ptp(x))


@pytest.mark.parametrize(("ratio", "gain"), [(1.0, 0.5), (2.0, 1.0 / 65.0), (0.25, 1.0)])
def test_zero_lag_gain(ratio, gain):
    """A sine at f = ratio · f_c, far from the ends: amplitude × |H|² of one pass,
    1 / (1 + (tan(π f / f_s) / tan(π f_c / f_s))⁶), no phase lag."""
    rate, cutoff = 1000.0, 6.0
    t = np.arange(8000) / rate
    f = ratio * cutoff
    out = lowpass_iir(t, np.sin(2 * np.pi * f * t), cutoff)
    middle = slice(2000, 6000)
    warped = (np.tan(np.pi * f / rate) / np.tan(np.pi * cutoff / rate)) ** 6
    expected = 1.0 / (1.0 + warped)
    assert expected == pytest.approx(gain, rel=0.02)
    np.testing.assert_allclose(out[middle], expected * np.sin(2 * np.pi * f * t[middle]),
                               atol=2e-3 * max(expected, 0.05))


def test_rounded_times_count_as_their_grid():
    """Times rounded to 1 ms at 60 Hz (the walk1 TRC's) filter as the exact grid does."""
    t, x = _signals(70, seed=3)
    exact = 0.4 + np.arange(70) / 60.0
    rounded = np.round(exact, 3)
    np.testing.assert_array_equal(lowpass_iir(rounded, x, 6.0), lowpass_iir(exact, x, 6.0))


def test_irregular_times_are_resampled():
    """Irregular times: filtered on the uniform grid and interpolated back, so a slow
    signal passes through within the interpolation error."""
    rng = np.random.default_rng(4)
    t = np.sort(rng.uniform(0.0, 2.0, 300))
    slow = np.sin(2 * np.pi * 0.5 * t)
    np.testing.assert_allclose(lowpass_iir(t, slow, 6.0), slow, atol=2e-3)


@pytest.mark.parametrize(("args", "message"), [
    ((np.arange(10) / 60.0, np.zeros(10), 30.0), "Nyquist frequency of 60 Hz"),
    ((np.arange(10) / 60.0, np.zeros(10), 0.0), "must be in (0, 30) Hz"),
    ((np.arange(MIN_SAMPLES - 1) / 60.0, np.zeros(MIN_SAMPLES - 1), 6.0), "too few"),
    ((np.array([0.0, 0.1, 0.1, 0.2]), np.zeros(4), 6.0), "strictly increasing"),
    ((np.arange(5) / 60.0, np.array([0.0, np.nan, 0.0, 0.0, 0.0]), 6.0), "finite"),
])
def test_bad_input(args, message):
    with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        lowpass_iir(*args)
