import numpy as np
import pytest
from scipy import signal

from flexid.errors import OptionError
from flexid.signals import (
    SteppedSinePlan,
    band_limited_noise,
    fourier_coefficient,
    multisine,
    ramp,
    stepped_sine_plan,
    stepped_sine_signal,
    steps,
)

FS = 200.0


def test_band_limited_noise_rms_band_and_reproducible():
    u = band_limited_noise(20000, FS, cutoff_hz=20.0, rms=0.3, rng=np.random.default_rng(1))
    assert u.shape == (20000,)
    assert np.sqrt(np.mean(u**2)) == pytest.approx(0.3, rel=1e-12)
    f, p = signal.welch(u, fs=FS, nperseg=1024)
    inband = p[(f > 1) & (f < 10)].mean()
    assert p[(f > 60)].mean() < 1e-4 * inband  # 4th order: -24 dB/octave past 20 Hz
    again = band_limited_noise(20000, FS, cutoff_hz=20.0, rms=0.3, rng=np.random.default_rng(1))
    np.testing.assert_array_equal(u, again)
    v = band_limited_noise(1000, FS, cutoff_hz=20.0, rms=1.0, rng=7, mean=2.0)
    assert v.mean() == pytest.approx(2.0, abs=1e-12)


def test_multisine():
    n = 2000
    freqs = np.array([1.0, 2.0, 5.0, 7.0]) * FS / n * 10
    x = multisine(n, FS, freqs_hz=freqs, rms=1.0)
    assert np.sqrt(np.mean(x**2)) == pytest.approx(1.0)
    amps = [abs(fourier_coefficient(x, f, FS)) for f in freqs]
    np.testing.assert_allclose(amps, amps[0], rtol=1e-10)
    assert amps[0] == pytest.approx(np.sqrt(2 / len(freqs)))


def test_stepped_sine_plan_grid_and_layout():
    plan = stepped_sine_plan(1.0, 50.0, fs=FS, n_base=12, resonances=[6.5], antiresonances=[8.4],
                             dense_width=0.15, n_dense=7, periods=8, settle_periods=4)
    assert isinstance(plan, SteppedSinePlan)
    seg = plan.segments
    f = seg.freq_hz
    assert np.all(np.diff(f) > 0)
    assert f[0] == pytest.approx(1.0, rel=1e-3) and f[-1] == pytest.approx(50.0, rel=1e-3)
    # denser near the given modes: more points within +-15 % of 6.5 Hz than a 12-point log grid has
    near = np.sum(np.abs(f / 6.5 - 1) <= 0.15 + 2e-3)
    base_spacing = np.log(50.0) / 11
    assert near >= 7 and near > 2 * 0.3 / base_spacing
    # contiguous table, exclusive stop
    assert seg.start[0] == 0
    np.testing.assert_array_equal(seg.start[1:], seg.stop[:-1])
    assert np.all(seg.start < seg.measure_start) and np.all(seg.measure_start < seg.stop)
    # measured part holds exactly `periods` periods; settle >= requested
    np.testing.assert_allclose((seg.stop - seg.measure_start) * f / FS, seg.periods, atol=1e-9)
    assert np.all(seg.periods == 8) and np.all(seg.settle_periods >= 4)
    # snapping moved no frequency by more than freq_tol (2e-3) or 1/(2m)
    assert np.all(np.abs(f / plan.requested_hz - 1) <= 2e-3 + 1 / (2 * (seg.stop - seg.measure_start)))
    assert plan.duration_s == pytest.approx(seg.n_samples / FS)
    assert set(seg.to_dict()) >= {"freq_hz", "start", "stop", "measure_start"}


def test_stepped_sine_settle_time_and_measure_time():
    plan = stepped_sine_plan(2.0, 40.0, fs=FS, n_base=5, periods=4, measure_time=1.0, settle_time=0.5)
    seg = plan.segments
    assert np.all(seg.periods >= np.ceil(1.0 * plan.requested_hz - 1e-9))
    assert np.all(seg.periods >= 4)
    assert np.all(seg.settle_periods >= np.ceil(0.5 * plan.requested_hz - 1e-9))
    assert np.all((seg.stop - seg.measure_start) / FS >= 1.0 - 1e-9)


def test_stepped_sine_signal_exact_coefficients_and_continuity():
    plan = stepped_sine_plan(1.0, 60.0, fs=FS, n_base=15, resonances=[12.0], periods=6, settle_periods=2)
    sig = stepped_sine_signal(plan, amplitude=0.5, fs=FS)
    seg = sig.segments
    assert sig.u.shape == (seg.n_samples,)
    for f, a, b, s0 in zip(seg.freq_hz, seg.measure_start, seg.stop, seg.start):
        # each segment starts at phase 0: u = 0.5 sin(w (k - start)/fs)
        assert sig.u[s0] == 0.0
        c = fourier_coefficient(sig.u, f, FS, start=int(a), stop=int(b), whole_periods=False)
        assert abs(c) == pytest.approx(0.5, abs=1e-12)
    # continuity: at exact segments the sine is back at phase 0 where the next one starts
    for i in np.flatnonzero(seg.continuous):
        n_per = (seg.stop[i] - seg.start[i]) * seg.freq_hz[i] / FS
        assert n_per == pytest.approx(round(n_per), abs=1e-9)
    # the others miss a whole number of periods by at most half a sample
    n_per = (seg.stop - seg.start) * seg.freq_hz / FS
    assert np.all(np.abs(n_per - np.round(n_per)) <= 0.5 * seg.freq_hz / FS + 1e-9)
    assert seg.continuous.sum() >= len(seg) // 2
    # the largest sample-to-sample step is the sine's own slope, no jumps at boundaries
    assert np.max(np.abs(np.diff(sig.u))) <= 0.5 * 2 * np.sin(np.pi * seg.freq_hz.max() / FS) + 1e-12


def test_stepped_sine_per_segment_amplitude():
    plan = stepped_sine_plan(2.0, 20.0, fs=FS, n_base=3, periods=3, settle_periods=0)
    amp = np.array([1.0, 0.5, 0.25])
    sig = stepped_sine_signal(plan, amplitude=amp)
    seg = sig.segments
    got = [abs(fourier_coefficient(sig.u, f, FS, start=int(a), stop=int(b)))
           for f, a, b in zip(seg.freq_hz, seg.measure_start, seg.stop)]
    np.testing.assert_allclose(got, amp, atol=1e-12)


def test_ramp_shape():
    u = ramp(100.0, peak=2.0, rise_time=1.0, hold_time=0.5, pause_time=0.2)
    # per direction: 101 up + 50 hold + 100 down + 20 pause
    assert u.size == 2 * 271
    assert u.max() == pytest.approx(2.0) and u.min() == pytest.approx(-2.0)
    assert u[0] == 0 and u[-1] == 0
    np.testing.assert_allclose(np.diff(u[:101]), 0.02)  # slope peak/rise_time [unit/s] / fs
    assert np.all(u[:271] >= 0) and np.all(u[271:] <= 0)
    assert ramp(100.0, peak=1.0, rise_time=0.1, directions=(-1,), offset=3.0).max() == pytest.approx(3.0)


def test_steps_shape():
    u = steps(10.0, step=0.5, n_steps=3, hold_time=1.0)
    levels = u[::10]
    np.testing.assert_allclose(levels, 0.5 * np.array([0, 1, 2, 3, 2, 1, 0, -1, -2, -3, -2, -1, 0]))
    assert np.all(np.abs(np.diff(u)) <= 0.5 + 1e-12)
    one = steps(10.0, step=-1.0, n_steps=2, hold_time=0.5, both_directions=False)
    np.testing.assert_allclose(one[::5], [0, -1, -2, -1, 0])


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: band_limited_noise(100, FS, cutoff_hz=150.0, rms=1.0, rng=0), r"cutoff_hz=150 must be below the Nyquist frequency 100 Hz"),
        (lambda: band_limited_noise(100, FS, cutoff_hz=10.0, rms=0.0, rng=0), r"rms must be a finite number > 0, got 0"),
        (lambda: band_limited_noise(100, FS, cutoff_hz=10.0, rms=1.0, rng=None), r"rng must be a numpy.random.Generator or a seed"),
        (lambda: multisine(100, FS, freqs_hz=[10.0, 120.0], rms=1.0), r"freqs_hz must be .* in \(0, 100\) Hz"),
        (lambda: multisine(100, FS, freqs_hz=[10.0], rms=1.0, phases="random"), r"phases='random' needs rng"),
        (lambda: stepped_sine_plan(10.0, 5.0, fs=FS), r"f_min=10 Hz must be below f_max=5 Hz"),
        (lambda: stepped_sine_plan(1.0, 100.0, fs=FS), r"f_max=100 must be below the Nyquist frequency 100 Hz \(fs=200 Hz\)"),
        (lambda: stepped_sine_plan(1.0, 50.0, fs=FS, resonances=[70.0]), r"resonances must lie in the band \[1, 50\] Hz, got 70"),
        (lambda: stepped_sine_plan(1.0, 50.0, fs=FS, settle_periods=2, settle_time=1.0), r"give settle_periods or settle_time, not both"),
        (lambda: stepped_sine_plan(1.0, 50.0, fs=FS, dense_width=1.5), r"dense_width must be a relative width in \(0, 1\), got 1.5"),
        (lambda: stepped_sine_plan(1.0, 50.0, fs=FS, periods=0), r"periods must be an integer >= 1, got 0"),
        (lambda: stepped_sine_plan(1.0, 50.0, fs=FS, n_base=1), r"n_base must be an integer >= 2, got 1"),
        (lambda: stepped_sine_signal(stepped_sine_plan(1.0, 50.0, fs=FS, n_base=3), amplitude=[1.0, 2.0]), r"one per segment"),
        (lambda: stepped_sine_signal(stepped_sine_plan(1.0, 50.0, fs=FS, n_base=3), amplitude=1.0, fs=100.0), r"fs=100.0 Hz differs from the plan's fs=200 Hz"),
        (lambda: ramp(FS, peak=1.0, rise_time=0.0), r"rise_time must be a finite number > 0, got 0"),
        (lambda: ramp(FS, peak=1.0, rise_time=1.0, directions=(2,)), r"directions must be a non-empty sequence of 1 and -1"),
        (lambda: steps(FS, step=0.0, n_steps=2, hold_time=1.0), r"step must be a finite nonzero number, got 0"),
        (lambda: steps(FS, step=1.0, n_steps=0, hold_time=1.0), r"n_steps must be an integer >= 1, got 0"),
    ],
)
def test_rejects(call, match):
    with pytest.raises(OptionError, match=match):
        call()
