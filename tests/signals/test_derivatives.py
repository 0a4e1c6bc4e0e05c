import numpy as np
import pytest

from flexid.errors import OptionError
from flexid.signals import (
    Derivatives,
    central_difference,
    derivatives,
    filtered_derivative,
    gear5,
    savgol_derivative,
)

FS = 100.0
W = 2 * np.pi * 2.0  # 2 Hz sine, 50 samples per period
T = np.arange(400) / FS
Y = np.sin(W * T)
V = W * np.cos(W * T)
A = -W * W * np.sin(W * T)


def test_gear5_is_eq_8_4():
    y = np.random.default_rng(0).standard_normal(50)
    d = gear5(y, FS)
    k = np.arange(5, 50)
    ref = (137 * y[k] - 300 * y[k - 1] + 300 * y[k - 2] - 200 * y[k - 3] + 75 * y[k - 4] - 12 * y[k - 5]) * FS / 60
    np.testing.assert_allclose(d[5:], ref, rtol=1e-12, atol=1e-9)


def test_gear5_sine_error_is_fifth_order():
    # truncation error h^5/6 y^(6): relative error (w h)^5 / 6 = 5.2e-6 here
    err = np.max(np.abs(gear5(Y, FS) - V)) / W
    bound = (W / FS) ** 5 / 6
    assert err < 1.1 * bound
    assert err > 0.5 * bound  # the stated order is the real one
    # halving h divides the error by ~32
    t2 = np.arange(800) / (2 * FS)
    err2 = np.max(np.abs(gear5(np.sin(W * t2), 2 * FS) - W * np.cos(W * t2))) / W
    assert 25 < err / err2 < 40


def test_gear5_exact_on_quintic_including_start():
    t = np.arange(30) / FS
    y = 1 + t - 2 * t**3 + t**5
    np.testing.assert_allclose(gear5(y, FS), 1 - 6 * t**2 + 5 * t**4, atol=1e-8)


def test_central_difference_second_order():
    v = central_difference(Y, FS, order=1)
    a = central_difference(Y, FS, order=2)
    h = 1 / FS
    # interior truncation h^2/6 w^3 and h^2/12 w^4
    assert np.max(np.abs(v[1:-1] - V[1:-1])) < 1.01 * h**2 / 6 * W**3
    assert np.max(np.abs(a[1:-1] - A[1:-1])) < 1.01 * h**2 / 12 * W**4
    # one-sided ends: second order too (h^2/3 w^3, 11/12 h^2 w^4)
    assert np.max(np.abs(v - V)) < 1.01 * h**2 / 3 * W**3
    assert np.max(np.abs(a - A)) < 1.01 * 11 / 12 * h**2 * W**4
    # exact on quadratics (velocity) and cubics (acceleration, interior)
    t = np.arange(20) / FS
    np.testing.assert_allclose(central_difference(3 * t**2 - t, FS), 6 * t - 1, atol=1e-9)
    np.testing.assert_allclose(central_difference(t**3, FS, order=2), 6 * t, atol=1e-6)


def test_axis_handling():
    y2 = np.stack([Y, 2 * Y])
    np.testing.assert_allclose(gear5(y2, FS)[1], 2 * gear5(Y, FS))
    np.testing.assert_allclose(gear5(y2.T, FS, axis=0).T, gear5(y2, FS))
    np.testing.assert_allclose(central_difference(y2.T, FS, order=2, axis=0).T[0], central_difference(Y, FS, order=2))


def test_filtered_and_savgol_on_sine():
    # 2 Hz is well below the 20 Hz cut-off: zero-phase gain ~1 - 1.6e-4
    v = filtered_derivative(Y, FS, cutoff_hz=20.0)
    assert np.max(np.abs(v - V)[20:-20]) / W < 3e-3
    a = filtered_derivative(Y, FS, cutoff_hz=20.0, n=2)
    assert np.max(np.abs(a - A)[20:-20]) / W**2 < 2e-3
    vs = savgol_derivative(Y, FS, window=11, polyorder=5)
    assert np.max(np.abs(vs - V)[10:-10]) / W < 1e-5


def test_quantised_encoder_bounded_error():
    # 2000-count encoder on a 1 rad, 1 Hz motion at 1 kHz: quantum q = 2 pi / 2000
    fs, w = 1000.0, 2 * np.pi * 1.0
    t = np.arange(3000) / fs
    q = 2 * np.pi / 2000
    y = np.round(np.sin(w * t) / q) * q
    v_true = w * np.cos(w * t)
    # raw differentiators: error bounded by the weights' noise gain, q fs sum|w_i|
    e_g = np.max(np.abs(gear5(y, fs) - v_true))
    assert e_g <= q * fs * (137 + 300 + 300 + 200 + 75 + 12) / 60 / 2 + 1e-6
    e_c = np.max(np.abs(central_difference(y, fs) - v_true))
    assert e_c <= q * fs / 2 * 2 / 2 + 1e-3
    # smoothing brings the error to a few percent of the peak velocity
    e_f = np.max(np.abs(filtered_derivative(y, fs, cutoff_hz=10.0) - v_true)[100:-100])
    assert e_f < 0.02 * w
    assert e_f < e_c / 5


def test_dispatcher():
    d = derivatives(Y, FS)
    assert isinstance(d, Derivatives) and d.method == "gear5"
    assert np.max(np.abs(d.velocity - V)) / W < 1e-5
    # gear5 applied twice: 1.1e-5 relative past the start, 7e-5 where the start stencils meet
    assert np.max(np.abs(d.acceleration - A)[10:]) / W**2 < 1.5e-5
    assert np.max(np.abs(d.acceleration - A)) / W**2 < 1e-4
    d = derivatives(Y, FS, method="central")
    np.testing.assert_allclose(d.acceleration, central_difference(Y, FS, order=2))
    d = derivatives(Y, FS, method="filtered", cutoff_hz=20.0, order=2)
    assert np.max(np.abs(d.velocity - V)[20:-20]) / W < 3e-3
    d = derivatives(Y, FS, method="savgol", window=15, polyorder=5)
    assert np.max(np.abs(d.acceleration - A)[20:-20]) / W**2 < 1e-3


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: gear5(np.ones(5), FS), r"gear5: y needs at least 6 samples along axis -1, got 5"),
        (lambda: gear5(np.ones(10), 0.0), r"gear5: fs must be a finite sample rate > 0 Hz, got 0"),
        (lambda: gear5(np.ones(10), FS, axis=3), r"axis=3 is out of range"),
        (lambda: central_difference(np.ones(10), FS, order=3), r"order must be 1 or 2, got 3"),
        (lambda: central_difference(np.ones(3), FS, order=2), r"at least 4 samples"),
        (lambda: filtered_derivative(np.ones(100), FS, cutoff_hz=60.0), r"cutoff_hz=60 must be below the Nyquist"),
        (lambda: filtered_derivative(np.ones(100), FS, cutoff_hz=10.0, n=3), r"n must be 1 or 2, got 3"),
        (lambda: savgol_derivative(np.ones(100), FS, window=10), r"window must be an odd integer >= 3"),
        (lambda: savgol_derivative(np.ones(100), FS, window=5, polyorder=5), r"polyorder must be an integer"),
        (lambda: derivatives(Y, FS, method="spline"), r"method must be one of"),
        (lambda: derivatives(Y, FS, method="gear5", cutoff_hz=3.0), r"does not take option\(s\) cutoff_hz"),
        (lambda: derivatives(Y, FS, method="filtered"), r"needs cutoff_hz"),
        (lambda: derivatives(Y, FS, method="savgol"), r"needs window"),
    ],
)
def test_rejects(call, match):
    with pytest.raises(OptionError, match=match):
        call()
