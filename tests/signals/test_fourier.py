import numpy as np
import pytest

from flexid.errors import OptionError
from flexid.signals import fourier_coefficient, integer_periods, per_period_coefficients

FS = 200.0


def _sine(n, f, amp=1.0, phi=0.0, fs=FS):
    t = np.arange(n) / fs
    return amp * np.sin(2 * np.pi * f * t + phi)


def test_sine_convention_exact_integer_periods():
    c = fourier_coefficient(_sine(400, 5.0, 2.0, 0.3), 5.0, FS)
    assert isinstance(c, complex)
    assert c == pytest.approx(2.0 * np.exp(1j * (0.3 - np.pi / 2)), abs=1e-12)
    # a cos - b sin  ->  a + j b
    t = np.arange(400) / FS
    x = 0.7 * np.cos(2 * np.pi * 5 * t) - 0.2 * np.sin(2 * np.pi * 5 * t)
    assert fourier_coefficient(x, 5.0, FS) == pytest.approx(0.7 + 0.2j, abs=1e-12)


def test_matches_direct_sum_definition():
    x = np.random.default_rng(0).standard_normal(12345)
    start, stop = 100, 12000
    k = np.arange(stop - start)
    ref = 2 / k.size * np.sum(x[start:stop] * np.exp(-2j * np.pi * 3.7 / FS * k))
    c = fourier_coefficient(x, 3.7, FS, start=start, stop=stop, whole_periods=False)
    assert c == pytest.approx(ref, rel=1e-12)


def test_harmonics_and_batch_shape():
    t = np.arange(1000) / FS
    x = 1.5 * np.sin(2 * np.pi * 4 * t) + 0.25 * np.cos(2 * np.pi * 8 * t) + 0.1 * np.sin(2 * np.pi * 12 * t + 1)
    c = fourier_coefficient(x, 4.0, FS, harmonics=(1, 2, 3))
    np.testing.assert_allclose(c, [-1.5j, 0.25, 0.1 * np.exp(1j * (1 - np.pi / 2))], atol=1e-12)
    xb = np.stack([x, 2 * x, -x])
    cb = fourier_coefficient(xb, 4.0, FS, harmonics=[1, 2])
    assert cb.shape == (3, 2)
    np.testing.assert_allclose(cb, np.outer([1, 2, -1], c[:2]), atol=1e-12)
    assert fourier_coefficient(xb, 4.0, FS).shape == (3,)


def test_frf_ratio_of_known_system():
    # y = |G| sin(wt + phi + angle G): ratio is G regardless of the time origin
    g = 0.4 * np.exp(-0.9j)
    x_u = _sine(3000, 6.25, 1.0, 0.2)
    x_y = _sine(3000, 6.25, abs(g), 0.2 + np.angle(g))
    for start in (0, 137):
        ratio = fourier_coefficient(x_y, 6.25, FS, start=start) / fourier_coefficient(x_u, 6.25, FS, start=start)
        assert ratio == pytest.approx(g, abs=1e-12)


def test_integer_periods():
    assert integer_periods(1000, 5.0, FS) == 1000
    assert integer_periods(1010, 5.0, FS) == 1000  # 40 samples per period
    assert integer_periods(1000, 7.3, FS) == 986  # 36 periods = 986.3 samples
    assert integer_periods(28, 7.3, FS) == 27  # one period = 27.4 samples


def test_leakage_bound_non_integer_period():
    # 7.3 Hz: 27.397 samples per period, window misses 36 periods by delta = -0.3 sample
    f = 7.3
    for phi in np.linspace(0, np.pi, 7):
        x = _sine(1000, f, 1.0, phi)
        m = integer_periods(1000, f, FS)
        err = abs(fourier_coefficient(x, f, FS) - np.exp(1j * (phi - np.pi / 2)))
        assert err <= 1 / (2 * m * np.cos(np.pi * f / FS))
    # whole_periods=False on 1010 samples (36.87 periods) leaks much more
    x = _sine(1010, f, 1.0, 0.0)
    m = integer_periods(1010, f, FS)
    assert abs(fourier_coefficient(x, f, FS) + 1j) <= 1 / (2 * m * np.cos(np.pi * f / FS))
    assert abs(fourier_coefficient(x, f, FS, whole_periods=False) + 1j) > 5 / (2 * m)


def test_per_period_coefficients():
    x = _sine(800, 5.0, 2.0, 0.3)  # 40 samples per period
    c = per_period_coefficients(x, 5.0, FS, 0, 800)
    assert c.shape == (20,)
    np.testing.assert_allclose(c, 2.0 * np.exp(1j * (0.3 - np.pi / 2)), atol=1e-12)
    # same time origin as fourier_coefficient
    c2 = per_period_coefficients(x, 5.0, FS, 13, 800)
    assert c2[0] == pytest.approx(fourier_coefficient(x, 5.0, FS, start=13), abs=1e-12)
    # a settling response: coefficients converge to the steady-state value
    t = np.arange(2000) / FS
    y = (1 - np.exp(-t / 0.5)) * np.sin(2 * np.pi * 5 * t)
    cy = per_period_coefficients(y, 5.0, FS)
    assert abs(cy[-1] + 1j) < 1e-6 < abs(cy[0] + 1j)
    assert np.all(np.diff(np.abs(cy + 1j)) < 0)
    # non-integer period (27.4 samples): each period within A/m_i, m_i in {27, 28}
    cz = per_period_coefficients(_sine(1000, 7.3, 1.0), 7.3, FS)
    assert cz.shape == (36,)
    assert np.max(np.abs(cz + 1j)) <= 1 / 27


def test_variance_from_periods():
    rng = np.random.default_rng(3)
    x = _sine(40 * 100, 5.0) + 0.5 * rng.standard_normal(4000)
    c = per_period_coefficients(x, 5.0, FS)
    # white noise sigma: per-period coefficient std = sigma * sqrt(2/N) per complex component pair
    assert np.std(c) == pytest.approx(0.5 * np.sqrt(4 / 40), rel=0.2)
    assert abs(c.mean() - fourier_coefficient(x, 5.0, FS)) < 1e-12


def test_input_not_modified_and_int_input():
    x = np.round(100 * _sine(400, 5.0)).astype(np.int64)
    x0 = x.copy()
    assert abs(fourier_coefficient(x, 5.0, FS)) == pytest.approx(100, abs=0.5)
    np.testing.assert_array_equal(x, x0)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: fourier_coefficient(np.ones(100), 120.0, FS), r"freq_hz=120 must be above 0 and below the Nyquist frequency 100 Hz \(fs=200 Hz\)"),
        (lambda: fourier_coefficient(np.ones(100), 0.0, FS), r"freq_hz=0 must be above 0"),
        (lambda: fourier_coefficient(np.ones(100), 40.0, FS, harmonics=(1, 3)), r"harmonic 3 of 40 Hz \(120 Hz\) must be below"),
        (lambda: fourier_coefficient(np.ones(100), 4.0, FS, harmonics=0), r"harmonics must be an integer >= 1"),
        (lambda: fourier_coefficient(np.ones(100), 4.0, FS, start=50, stop=20), r"need 0 <= start < stop <= 100"),
        (lambda: fourier_coefficient(np.ones(100), 4.0, FS, stop=200), r"got start=0, stop=200"),
        (lambda: fourier_coefficient(np.ones(10), 4.0, FS), r"10 samples hold less than one period of 4 Hz"),
        (lambda: fourier_coefficient(np.float64(1.0), 4.0, FS), r"must have a time axis"),
        (lambda: fourier_coefficient(np.ones(100), 4.0, -FS), r"fs must be a finite sample rate > 0 Hz"),
        (lambda: integer_periods(0, 4.0, FS), r"n_samples must be an integer >= 1, got 0"),
        (lambda: per_period_coefficients(np.ones(100), 1.0, FS), r"window of 100 samples holds less than one period"),
        (lambda: per_period_coefficients(np.ones(100), 5.0, FS, harmonic=0), r"harmonic must be an integer >= 1"),
    ],
)
def test_rejects(call, match):
    with pytest.raises(OptionError, match=match):
        call()
