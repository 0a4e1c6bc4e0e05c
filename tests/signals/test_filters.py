import numpy as np
import pytest
from scipy import signal

from flexid.errors import OptionError
from flexid.lti import TransferFunction
from flexid.signals import Prefilter, butterworth, parse_prefilter


def test_eq_6_5_coefficients():
    # thesis eq. 6.5 (with the printed 6.41 read as 0.641): 2nd order, 10 Hz, fs = 200 Hz
    f = butterworth(2, 10.0, 200.0)
    np.testing.assert_allclose(f.b, [0.0201, 0.0402, 0.0201], atol=5e-5)
    np.testing.assert_allclose(f.a, [1.0, -1.561, 0.641], atol=5e-4)
    assert f.order == 2 and f.cutoff_hz == 10.0 and f.fs == 200.0


def test_transfer_function_matches_filter_and_cutoff():
    f = butterworth(2, 10.0, 200.0)
    tf = f.transfer_function(input="theta", output="theta_f")
    assert isinstance(tf, TransferFunction) and tf.dt == pytest.approx(1 / 200)
    assert tf.dcgain() == pytest.approx(1.0, abs=1e-12)
    assert abs(tf.freqresp(np.array([10.0]))[0]) == pytest.approx(1 / np.sqrt(2), rel=1e-9)
    # the TF filters like the filter: lfilter(num, den) == apply()
    x = np.random.default_rng(0).standard_normal(500)
    np.testing.assert_allclose(signal.lfilter(tf.num, tf.den, x), f.apply(x), atol=1e-12)
    # appending it to a model multiplies the responses
    model = TransferFunction([0.0, 0.5], [1.0, -0.5], dt=1 / 200)
    both = model.series(tf)
    w = np.array([1.0, 5.0, 30.0])
    np.testing.assert_allclose(both.freqresp(w), model.freqresp(w) * tf.freqresp(w), rtol=1e-10)


def test_zero_phase_has_no_lag_and_squared_gain():
    fs, f0 = 200.0, 2.0
    f = butterworth(2, 10.0, fs)
    t = np.arange(2000) / fs
    x = np.sin(2 * np.pi * f0 * t)
    y = f.apply(x, zero_phase=True)
    g = abs(f.freqresp(np.array([f0]))[0]) ** 2
    e = f.edge_samples()
    np.testing.assert_allclose(y[e:-e], g * x[e:-e], atol=1e-3)


def test_apply_axis_and_input_untouched():
    f = butterworth(3, 20.0, 500.0)
    x = np.random.default_rng(1).standard_normal((3, 400))
    x0 = x.copy()
    y0 = f.apply(x, axis=-1)
    y1 = f.apply(x.T, axis=0).T
    np.testing.assert_allclose(y0, y1)
    np.testing.assert_array_equal(x, x0)


def test_edge_samples_bounds_impulse_tail():
    f = butterworth(2, 10.0, 200.0)
    n = f.edge_samples()
    imp = np.zeros(400)
    imp[0] = 1
    h = np.abs(signal.lfilter(f.b, f.a, imp))
    assert np.all(h[n:] < 1e-3 * h.max())
    assert h[n - 1] >= 1e-3 * h.max()
    assert butterworth(2, 2.0, 200.0).edge_samples() > n  # lower cut-off settles slower


def test_highpass_and_bandpass():
    hp = butterworth(2, 5.0, 100.0, btype="high")
    assert hp.transfer_function().dcgain() == pytest.approx(0.0, abs=1e-12)
    bp = butterworth(2, (5.0, 15.0), 100.0, btype="bandpass")
    assert abs(bp.freqresp(np.array([np.sqrt(75.0)]))[0]) == pytest.approx(1.0, abs=0.02)


@pytest.mark.parametrize(
    "args, kw, match",
    [
        ((2, 120.0, 200.0), {}, r"cutoff_hz=120 must be below the Nyquist frequency 100 Hz \(fs=200 Hz\)"),
        ((2, 0.0, 200.0), {}, r"cutoff_hz=0 must be above 0 Hz"),
        ((0, 10.0, 200.0), {}, r"order must be an integer >= 1, got 0"),
        ((2.5, 10.0, 200.0), {}, r"order must be an integer >= 1, got 2.5"),
        ((2, 10.0, -1.0), {}, r"fs must be a finite sample rate > 0 Hz, got -1"),
        ((2, 10.0, 200.0), {"btype": "notch"}, r"btype must be one of"),
        ((2, (15.0, 5.0), 200.0), {"btype": "bandpass"}, r"increasing pair"),
        ((2, (5.0, 15.0), 200.0), {}, r"one frequency"),
    ],
)
def test_butterworth_rejects(args, kw, match):
    with pytest.raises(OptionError, match=match):
        butterworth(*args, **kw)


def test_zero_phase_too_short():
    with pytest.raises(OptionError, match=r"zero-phase filtering needs more than \d+ samples"):
        butterworth(2, 10.0, 200.0).apply(np.ones(5), zero_phase=True)


def test_parse_prefilter():
    assert parse_prefilter("2:10") == (2, 10.0)
    assert parse_prefilter(" 4:2.5 ") == (4, 2.5)
    f = butterworth(*parse_prefilter("2:10"), 200.0)
    assert isinstance(f, Prefilter)


@pytest.mark.parametrize(
    "text, match",
    [
        ("2", r"expected 'ORDER:CUTOFF_HZ' such as '2:10', got '2'"),
        ("2:10:3", r"expected 'ORDER:CUTOFF_HZ'"),
        ("two:10", r"order in 'two:10' must be an integer"),
        ("2:ten", r"cutoff in '2:ten' must be a frequency in Hz"),
        ("0:10", r"order in '0:10' must be an integer >= 1, got 0"),
        ("2:-5", r"cutoff in '2:-5' must be > 0 Hz"),
    ],
)
def test_parse_prefilter_rejects(text, match):
    with pytest.raises(OptionError, match=match):
        parse_prefilter(text)
