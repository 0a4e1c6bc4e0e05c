import numpy as np
import pytest

from flexid.errors import OptionError
from flexid.signals import PolyTrajectory, TrajectorySamples, line_profile, poly5, poly5_limited, poly9, poly_limited


def _fd(f, t, h=1e-5):
    return (f(t + h) - f(t - h)) / (2 * h)


def test_poly5_closed_form_and_boundaries():
    q0, q1, T = 0.2, 1.4, 2.0
    tr = poly5(q0, q1, T)
    t = np.linspace(0, T, 41)
    s = t / T
    d = q1 - q0
    # eq. C.2: p = 6 s^5 - 15 s^4 + 10 s^3
    np.testing.assert_allclose(tr.position(t), q0 + d * (6 * s**5 - 15 * s**4 + 10 * s**3), atol=1e-14)
    np.testing.assert_allclose(tr.velocity(t), d * (30 * s**4 - 60 * s**3 + 30 * s**2) / T, atol=1e-13)
    np.testing.assert_allclose(tr.acceleration(t), d * (120 * s**3 - 180 * s**2 + 60 * s) / T**2, atol=1e-12)
    np.testing.assert_allclose(tr.jerk(t), d * (360 * s**2 - 360 * s + 60) / T**3, atol=1e-12)
    for f in (tr.velocity, tr.acceleration):
        assert f(0.0) == pytest.approx(0.0, abs=1e-14) and f(T) == pytest.approx(0.0, abs=1e-12)
    assert tr.jerk(0.0) != 0  # order 5 does step in jerk
    assert tr.position(T / 2) == pytest.approx((q0 + q1) / 2)


def test_poly9_closed_form_and_boundaries():
    q0, q1, T = -1.0, 0.5, 1.0
    tr = poly9(q0, q1, T)
    t = np.linspace(0, T, 33)
    s = t / T
    # eq. C.3: p = 70 s^9 - 315 s^8 + 540 s^7 - 420 s^6 + 126 s^5
    p = 70 * s**9 - 315 * s**8 + 540 * s**7 - 420 * s**6 + 126 * s**5
    np.testing.assert_allclose(tr.position(t), q0 + (q1 - q0) * p, atol=1e-13)
    assert tr.position(0.0) == pytest.approx(q0) and tr.position(T) == pytest.approx(q1)
    for f in (tr.velocity, tr.acceleration, tr.jerk, tr.snap):
        assert f(0.0) == pytest.approx(0.0, abs=1e-10)
        assert f(T) == pytest.approx(0.0, abs=1e-10)
    # fifth derivative is the first nonzero one at the ends: 126*120 (q1-q0)/T^5
    assert tr.derivative(0.0, 5) == pytest.approx(126 * 120 * (q1 - q0))


def test_derivatives_consistent_with_finite_differences():
    tr = poly9(0.0, 2.0, 1.5)
    t = np.linspace(0.1, 1.4, 9)
    funcs = [tr.position, tr.velocity, tr.acceleration, tr.jerk, tr.snap]
    for lo, hi in zip(funcs[:-1], funcs[1:]):
        np.testing.assert_allclose(_fd(lo, t), hi(t), rtol=1e-6, atol=1e-6)


def test_constant_outside_and_multi_axis():
    q0, q1 = np.array([0.0, 1.0, -2.0]), np.array([1.0, 1.0, 3.0])
    tr = poly5(q0, q1, 2.0)
    t = np.array([-1.0, 0.0, 1.0, 2.0, 3.0])
    pos = tr.position(t)
    assert pos.shape == (5, 3)
    np.testing.assert_allclose(pos[0], q0)
    np.testing.assert_allclose(pos[-1], q1)
    np.testing.assert_allclose(pos[-2], q1)
    for k in (1, 2, 3, 4):
        d = tr.derivative(t, k)
        np.testing.assert_array_equal(d[0], 0.0)
        np.testing.assert_array_equal(d[-1], 0.0)
    np.testing.assert_array_equal(tr.velocity(t)[:, 1], 0.0)  # axis that does not move
    assert tr.n_axes == 3 and poly5(0.0, 1.0, 1.0).n_axes is None
    assert np.shape(poly5(0.0, 1.0, 1.0).position(0.3)) == ()


def test_peaks_and_limited():
    # closed-form peaks: order 5 v = 15/8 d/T at T/2, a = 10/sqrt(3) d/T^2
    tr = poly5(0.0, 3.0, 2.0)
    assert tr.peak(1) == pytest.approx(15 / 8 * 3 / 2)
    assert tr.peak(2) == pytest.approx(10 / np.sqrt(3) * 3 / 4)
    t = np.linspace(0, 2, 20001)
    assert np.max(np.abs(tr.acceleration(t))) == pytest.approx(tr.peak(2), rel=1e-6)
    # velocity-bound move
    lim = poly5_limited(0.0, 1.0, vmax=0.5, amax=100.0)
    assert lim.T == pytest.approx(15 / 8 / 0.5)
    # acceleration-bound move
    lim = poly5_limited(0.0, 1.0, vmax=100.0, amax=2.0)
    assert lim.T == pytest.approx(np.sqrt(10 / np.sqrt(3) / 2.0))
    # multi-axis: shared T, every axis within its limits, one at a limit
    q0, q1 = np.array([0.0, 0.0]), np.array([1.0, -2.0])
    vmax, amax = np.array([1.0, 3.0]), np.array([2.0, 2.0])
    lim = poly5_limited(q0, q1, vmax=vmax, amax=amax)
    t = np.linspace(0, lim.T, 4001)
    v = np.max(np.abs(lim.velocity(t)), axis=0)
    a = np.max(np.abs(lim.acceleration(t)), axis=0)
    assert np.all(v <= vmax * (1 + 1e-9)) and np.all(a <= amax * (1 + 1e-9))
    assert np.any(np.isclose(v, vmax, rtol=1e-5) | np.isclose(a, amax, rtol=1e-5))
    # order 9 needs longer for the same limits (thesis 5.4.3)
    assert poly_limited(0.0, 1.0, vmax=1.0, amax=1.0, order=9).T > poly5_limited(0.0, 1.0, vmax=1.0, amax=1.0).T


def test_line_profile_on_the_line():
    p0, p1 = np.array([0.5, 0.1]), np.array([0.2, 0.7])
    tr = line_profile(p0, p1, 1.0, order=9)
    assert isinstance(tr, PolyTrajectory) and tr.order == 9
    pts = tr.position(np.linspace(0, 1, 50))
    d = (pts - p0) / (p1 - p0)
    np.testing.assert_allclose(d[:, 0], d[:, 1], atol=1e-13)  # same path parameter in x and y
    assert np.all((d[:, 0] >= -1e-15) & (d[:, 0] <= 1 + 1e-15))
    smp = tr.sample(100.0)
    assert isinstance(smp, TrajectorySamples) and smp.t.shape == (101,) and smp.snap.shape == (101, 2)
    np.testing.assert_allclose(smp.position[-1], p1)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: poly5(0.0, 1.0, 0.0), r"poly5: T must be a finite duration > 0 s, got 0"),
        (lambda: poly9([0.0, 1.0], [1.0], 1.0), r"poly9: q0 and q1 must be scalars or 1-D arrays of the same shape"),
        (lambda: poly5(np.nan, 1.0, 1.0), r"q0 and q1 must be finite"),
        (lambda: poly5_limited(0.0, 1.0, vmax=0.0, amax=1.0), r"vmax must be > 0"),
        (lambda: poly5_limited([0.0, 0.0], [1.0, 1.0], vmax=[1.0, 1.0, 1.0], amax=1.0), r"vmax must be > 0, one value or one per axis"),
        (lambda: poly5_limited(1.0, 1.0, vmax=1.0, amax=1.0), r"q1 equals q0"),
        (lambda: poly_limited(0.0, 1.0, vmax=1.0, amax=1.0, order=7), r"order must be 5 or 9, got 7"),
        (lambda: line_profile(0.0, 1.0, 1.0), r"line_profile: p0 and p1 must be points"),
        (lambda: line_profile([0.0, 0.0], [1.0, 1.0], 1.0, order=3), r"order must be 5 or 9, got 3"),
        (lambda: poly5(0.0, 1.0, 1.0).derivative(0.5, -1), r"derivative order n must be an integer >= 0"),
        (lambda: poly5(0.0, 1.0, 1.0).sample(0.0), r"fs must be a finite sample rate > 0 Hz"),
    ],
)
def test_rejects(call, match):
    with pytest.raises(OptionError, match=match):
        call()
