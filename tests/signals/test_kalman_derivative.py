"""Kalman (RTS) smoother derivatives (issue 18): agreement with filterpy's time-varying
smoother, accuracy against the other estimators on an independent generator, variances,
bad input. The generator is written here (a multi-sine position, encoder quantisation and
extra noise), not flexid's simulator."""

import numpy as np
import pytest

from flexid.errors import OptionError
from flexid.signals import derivatives, kalman_derivative

RES = 2 * np.pi / 1024000  # the two-link's motor-1 encoder step [rad]
#: (amplitude [rad], frequency [Hz], phase): a slow swing and a 5 Hz flexible mode
COMPONENTS = [(0.4, 0.3, 0.0), (0.15, 1.1, 1.0), (0.05, 2.3, 2.0), (0.01, 5.0, 0.5)]


def encoder_record(fs, seconds, seed, noise_counts=0.5, sign=1.0):
    """Quantised multi-sine angle with 0.5 count of Gaussian noise before the rounding, and
    its true velocity and acceleration."""
    t = np.arange(int(round(seconds * fs))) / fs
    p = sign * sum(a * np.sin(2 * np.pi * f * t + ph) for a, f, ph in COMPONENTS) + 0.3
    v = sign * sum(a * 2 * np.pi * f * np.cos(2 * np.pi * f * t + ph) for a, f, ph in COMPONENTS)
    acc = sign * sum(-a * (2 * np.pi * f) ** 2 * np.sin(2 * np.pi * f * t + ph) for a, f, ph in COMPONENTS)
    rng = np.random.default_rng(seed)
    y = np.round((p + rng.normal(0.0, noise_counts * RES, t.size)) / RES) * RES
    return y, v, acc


def rel_rms(est, ref, edge):
    s = slice(edge, -edge)
    return float(np.sqrt(np.mean((est[s] - ref[s]) ** 2)) / np.std(ref))


@pytest.mark.parametrize("model", ["jerk", "acceleration"])
def test_steady_state_smoother_agrees_with_filterpy_rts(model):
    y, _, _ = encoder_record(100.0, 15.0, seed=3)
    fast = kalman_derivative(y, 100.0, resolution=RES, model=model)
    exact = kalman_derivative(y, 100.0, resolution=RES, model=model, q=float(fast.details.q[0]), exact=True)
    ref = kalman_derivative(y, 100.0, resolution=RES, model=model, q=float(fast.details.q[0]))
    for a, b in ((ref.velocity, exact.velocity), (ref.acceleration, exact.acceleration),
                 (ref.position, exact.position)):
        assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(b))
    for a, b in ((ref.velocity_variance, exact.velocity_variance),
                 (ref.acceleration_variance, exact.acceleration_variance)):
        np.testing.assert_allclose(a, b, rtol=1e-9)


def test_kalman_beats_gear_central_and_filtered_at_100_hz():
    errs = {}
    y, v, a = encoder_record(100.0, 20.0, seed=1)
    for name, kw in [("gear5", {"method": "gear5"}), ("central", {"method": "central"}),
                     ("filtered", {"method": "filtered", "cutoff_hz": 10.0}),
                     ("kalman", {"method": "kalman", "resolution": RES})]:
        d = derivatives(y, 100.0, **kw)
        errs[name] = (rel_rms(d.velocity, v, 50), rel_rms(d.acceleration, a, 50))
    kv, ka = errs["kalman"]
    for name in ("gear5", "central", "filtered"):
        assert kv < 0.5 * errs[name][0], (name, errs)
        assert ka < errs[name][1], (name, errs)
    # the measured errors (docs/methods.md table): velocity below 0.1 %, acceleration below 1 %
    assert kv < 1e-3 and ka < 1e-2


def test_kalman_both_directions_and_axis():
    y, v, a = encoder_record(100.0, 10.0, seed=2, sign=-1.0)
    d = kalman_derivative(np.stack([y, -y])[:, None, :], 100.0, resolution=RES, axis=-1)
    assert d.velocity.shape == (2, 1, y.size)
    assert rel_rms(d.velocity[0, 0], v, 50) < 2e-3 and rel_rms(d.velocity[1, 0], -v, 50) < 2e-3
    dt = kalman_derivative(np.stack([y, -y]).T, 100.0, resolution=RES, axis=0)
    np.testing.assert_allclose(dt.velocity[:, 0], d.velocity[0, 0], rtol=1e-12, atol=1e-12)


def test_variance_matches_the_error_on_a_white_jerk_process():
    """On data from the model itself (white jerk, white measurement noise) the reported
    standard deviation of the velocity is the actual error's (chi-square, 1000 samples)."""
    rng = np.random.default_rng(7)
    fs, n, q, r = 200.0, 6000, 50.0, 1e-6
    h = 1 / fs
    F = np.array([[1, h, h * h / 2], [0, 1, h], [0, 0, 1]])
    Q = q * np.array([[h ** 5 / 20, h ** 4 / 8, h ** 3 / 6], [h ** 4 / 8, h ** 3 / 3, h ** 2 / 2],
                      [h ** 3 / 6, h ** 2 / 2, h]])
    w = rng.multivariate_normal(np.zeros(3), Q, n)
    x = np.zeros((n, 3))
    for k in range(1, n):
        x[k] = F @ x[k - 1] + w[k]
    vel = x[:, 1]
    y = x[:, 0] + rng.normal(0, np.sqrt(r), n)
    d = kalman_derivative(y, fs, q=q * 1.0, resolution=np.sqrt(12 * r), model="acceleration")
    z = ((d.velocity - vel) / np.sqrt(d.velocity_variance))[500:-500]
    assert 0.8 < float(np.std(z)) < 1.25
    # and the ML estimate of q is within a factor 2 of the truth
    e = kalman_derivative(y, fs, resolution=np.sqrt(12 * r), model="acceleration")
    assert 0.5 < e.details.q[0] / q < 2.0 and e.details.r_source == ("resolution",)


def test_kalman_noise_above_the_quantisation_floor_is_estimated():
    y, _, _ = encoder_record(100.0, 10.0, seed=4, noise_counts=5.0)
    d = kalman_derivative(y, 100.0, resolution=RES)
    true_r = RES ** 2 / 12 + (5.0 * RES) ** 2
    assert d.details.r_source == ("ml",) and 0.5 < d.details.r[0] / true_r < 2.0


def test_processing_accepts_kalman():
    from flexid.identify.regression.stages import Processing

    assert Processing(derivative="kalman").to_dict()["derivative"] == "kalman"


@pytest.mark.parametrize("kw, match", [
    ({"resolution": -1.0}, "resolution must be a finite step > 0"),
    ({"resolution": [RES, RES]}, "resolution has 2 entries for 1 signals"),
    ({"q": 0.0}, "q must be a finite noise PSD > 0"),
    ({"q": 1.0}, "q given needs the resolution"),
    ({"model": "singer"}, "model must be one of"),
    ({"ml_samples": 10}, "ml_samples must be an integer >= 100"),
])
def test_kalman_bad_options(kw, match):
    y, _, _ = encoder_record(100.0, 2.0, seed=0)
    with pytest.raises(OptionError, match=match):
        kalman_derivative(y, 100.0, **kw)


def test_kalman_rejects_non_finite_and_unknown_options():
    y, _, _ = encoder_record(100.0, 2.0, seed=0)
    y[5] = np.nan
    with pytest.raises(OptionError, match="signal 0 has non-finite samples"):
        kalman_derivative(y, 100.0, resolution=RES)
    with pytest.raises(OptionError, match="does not take option"):
        derivatives(y, 100.0, method="kalman", cutoff_hz=5.0)
