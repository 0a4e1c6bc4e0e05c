"""The broadband FRF kernels (flexid.signals.frf) and the odd multisine generator, against
independent computations written here (a direct complex least-squares LPM, scipy's F
quantile, a Monte Carlo of the Welch variance)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal, stats

from flexid.errors import IdentificationError, OptionError
from flexid.signals import random_odd_multisine
from flexid.signals.frf import ci_radius, lpm_frf, periodic_frf, welch_frf


def _record(N=3000, seed=0):
    rng = np.random.default_rng(seed)
    b, a = signal.butter(2, 0.2)
    u = rng.standard_normal(N) + 0.5
    y = signal.lfilter(b, a, u) + 0.05 * rng.standard_normal(N)
    return u, y


def _direct_lpm(U, Y, k, n, R, nl):
    """G, T, sigma^2 at line index k by complex least squares on the 2(R+1) unknowns (window shifted at the ends)."""
    W = 2 * n + 1
    st = min(max(k - n, 0), nl - W)
    r = np.arange(st, st + W) - k
    s = r / max(1, np.max(np.abs(r)))
    Vd = np.vander(s, R + 1, increasing=True)
    K = np.hstack([U[st:st + W, None] * Vd, Vd])
    theta, *_ = np.linalg.lstsq(K, Y[st:st + W], rcond=None)
    e = Y[st:st + W] - K @ theta
    q = W - 2 * (R + 1)
    sig2 = np.sum(np.abs(e) ** 2) / q
    var = sig2 * np.real(np.linalg.inv(K.conj().T @ K)[0, 0])
    r0 = int(np.argmin(np.abs(r)))
    return (Vd[r0] @ theta[:R + 1]), (Vd[r0] @ theta[R + 1:]), sig2, var


@pytest.mark.parametrize("R, n", [(2, 4), (1, 3), (2, 6)])
def test_lpm_equals_a_direct_complex_least_squares_fit(R, n):
    u, y = _record()
    r = lpm_frf(u, y, 50.0, degree=R, half_width=n)
    N = u.size
    nl = N // 2 - 1
    U = np.fft.rfft(u)[1:nl + 1]
    Y = np.fft.rfft(y)[1:nl + 1]
    for k in (0, 1, n, 100, 731, nl - n - 1, nl - 2, nl - 1):   # both ends, the first centred lines, the middle
        G, T, s2, var = _direct_lpm(U, Y, k, n, R, nl)
        assert r.freq_hz[k] == pytest.approx((k + 1) * 50.0 / N)
        assert r.response[k] == pytest.approx(G, rel=1e-8)
        assert r.transient[k] == pytest.approx(T, rel=1e-7, abs=1e-9 * abs(Y[k]))
        assert r.noise_variance[k] == pytest.approx(s2, rel=1e-6)
        assert r.variance[k] == pytest.approx(var, rel=1e-6)
    assert np.all(r.dof == 2 * n + 1 - 2 * (R + 1))


def test_ci_radius_is_the_f_quantile_of_an_estimated_complex_variance():
    for d in (1, 3, 7, 40):
        assert ci_radius(2.0, d, 0.95) ** 2 == pytest.approx(2.0 * stats.f.ppf(0.95, 2, 2 * d), rel=1e-10)
    assert ci_radius(2.0, np.inf, 0.9) ** 2 == pytest.approx(-2.0 * np.log(0.1), rel=1e-14)
    with pytest.raises(OptionError, match=r"ci_radius: level must be in \(0, 1\), got 1.0"):
        ci_radius(1.0, 3, 1.0)


def test_welch_variance_predicts_the_spread_over_realisations():
    b, a = signal.butter(2, 0.3)
    f_eval = None
    errs, preds = [], []
    for seed in range(40):
        rng = np.random.default_rng(seed)
        u = rng.standard_normal(8192)
        y = signal.lfilter(b, a, u) + 0.3 * rng.standard_normal(u.size)
        w = welch_frf(u, y, 1.0, segment_length=256)
        f_eval = w.freq_hz
        G = signal.freqz(b, a, worN=f_eval, fs=1.0)[1]
        sel = (f_eval > 0.02) & (f_eval < 0.12)
        errs.append(np.abs(w.response[sel] - G[sel]) ** 2)
        preds.append(w.variance[sel])
    ratio = np.mean(errs) / np.mean(preds)
    assert 0.7 < ratio < 1.3, ratio


def test_random_odd_multisine_excites_odd_lines_and_leaves_one_in_three_out():
    m = random_odd_multisine(1024, 1000.0, f_min=5.0, f_max=200.0, rms=0.3, periods=3, rng=2)
    X = np.fft.rfft(m.values[:1024])
    lines = np.nonzero(np.abs(X) > 1e-8 * np.abs(X).max())[0]
    np.testing.assert_array_equal(lines, m.excited_lines)
    assert np.all(lines % 2 == 1) and m.values.std() == pytest.approx(0.3, rel=1e-12)
    odd_in_band = np.arange(1, 512, 2)
    odd_in_band = odd_in_band[(odd_in_band * 1000 / 1024 >= 5) & (odd_in_band * 1000 / 1024 <= 200)]
    assert m.detection_lines.size == odd_in_band.size // 3
    assert np.all(np.isin(m.detection_lines, odd_in_band)) and not np.any(np.isin(m.detection_lines, lines))
    np.testing.assert_allclose(m.values[:1024], m.values[2048:], atol=1e-15)
    np.testing.assert_allclose(np.abs(X[lines]), np.abs(X[lines]).mean(), rtol=1e-9)   # equal amplitudes
    with pytest.raises(OptionError, match=r"random_odd_multisine: need 0 < f_min <= f_max < fs/2 = 500 Hz"):
        random_odd_multisine(1024, 1000.0, f_min=5.0, f_max=600.0, rms=1.0, rng=0)


def test_kernel_errors_name_the_option_and_the_value():
    u, y = _record(400)
    with pytest.raises(OptionError, match=r"lpm_frf: half_width=2 with degree=2 leaves q = 2n\+1-2\(R\+1\) = -1"):
        lpm_frf(u, y, 1.0, half_width=2)
    with pytest.raises(OptionError, match=r"u and y must be 1-D arrays of one length, got shapes \(400,\) and \(399,\)"):
        lpm_frf(u, y[:-1], 1.0)
    with pytest.raises(IdentificationError, match=r"400 samples hold 3 period\(s\) of 128 samples; need at least 4"):
        periodic_frf(u, y, 1.0, period_samples=128, discard_periods=2)
    with pytest.raises(OptionError, match=r"excited_lines must be DFT line numbers in 1 .. 63"):
        periodic_frf(u, y, 1.0, period_samples=128, excited_lines=[0, 3])
    with pytest.raises(OptionError, match=r"welch_frf: overlap must be a fraction in \[0, 1\), got 1.0"):
        welch_frf(u, y, 1.0, overlap=1.0)
