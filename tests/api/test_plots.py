"""Issue 19, point 2: figures from the API (matplotlib), checked for what they draw.

The uncertainty band and the pole ellipses are checked against a seeded Monte Carlo of the
parameter distribution (the delta method must agree with sampling to first order), and
the figures for their labels, the unit circle and the shaded regions.
"""

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from scipy import signal  # noqa: E402

from flexid.data import Experiment  # noqa: E402
from flexid.errors import OptionError  # noqa: E402
from flexid.identify.arx import fit_arx  # noqa: E402
from flexid.plot import (  # noqa: E402
    model_response_stderr,
    plot_bode,
    plot_compare,
    plot_pzmap,
    plot_residuals,
    pole_covariances,
)


def _resonant(n=4000, fs=200.0, seed=1, noise=0.02):
    """A lightly damped 2nd-order ARX system at 12 Hz (independent generator)."""
    rng = np.random.default_rng(seed)
    w, z = 2 * np.pi * 12.0, 0.05
    r = np.exp(-z * w / fs)
    den = [1.0, -2 * r * np.cos(w * np.sqrt(1 - z * z) / fs), r * r]
    u = rng.standard_normal(n)
    clean = signal.lfilter([0.0, 0.02, 0.015], den, u)
    y = clean + signal.lfilter([1.0], den, noise * rng.standard_normal(n))
    fit_true = 100 * (1 - np.linalg.norm(y - clean) / np.linalg.norm(y - y.mean()))
    return Experiment.from_arrays({"torque": u, "theta_m": y}, units={"torque": "N*m", "theta_m": "rad"},
                                  sample_rate=fs, name="val"), den, fit_true


@pytest.fixture(scope="module")
def fitted():
    e, den, fit_true = _resonant()
    r = fit_arx(e, input="torque", output="theta_m", na=2, nb=2, nk=0)
    return r, e, den, fit_true


def test_band_agrees_with_sampling_the_parameters(fitted):
    r = fitted[0]
    f = np.array([2.0, 11.0, 12.0, 13.0, 40.0])
    G, sd = model_response_stderr(r, f)
    rng = np.random.default_rng(7)
    draws = rng.multivariate_normal(r.values, r.covariance, size=4000)
    mags = []
    for th in draws:
        a, b = th[:2], th[2:]
        zi = np.exp(-2j * np.pi * f / 200.0)
        mags.append(np.abs(np.polyval(b[::-1], zi) / np.polyval(np.r_[1.0, a][::-1], zi)))
    mc = np.std(mags, axis=0)
    # delta method against 4000 draws: equal to 10 % (sampling error of a std from 4000 draws is ~1 %;
    # the rest is the curvature of |G| near the resonance)
    np.testing.assert_allclose(sd[0], mc, rtol=0.10)


def test_pole_ellipses_agree_with_sampling(fitted):
    r, _, den, _ = fitted
    covs = pole_covariances(r)
    assert covs is not None and len(covs) == 2
    rng = np.random.default_rng(8)
    draws = rng.multivariate_normal(r.values, r.covariance, size=4000)
    roots = np.array([np.sort_complex(np.roots(np.r_[1.0, th[:2]])) for th in draws])
    order = np.argsort(np.roots(r.model.den).imag)
    for k, i in enumerate(order):
        z = roots[:, k]
        mc = np.cov(np.vstack([z.real, z.imag]))
        np.testing.assert_allclose(np.sqrt(np.diag(covs[i])), np.sqrt(np.diag(mc)), rtol=0.10)
    # and the estimated poles sit where the generator put them (within 4 standard errors)
    true = np.roots(den)
    for p, S in zip(np.roots(r.model.den), covs):
        t = true[np.argmin(np.abs(true - p))]
        assert abs(t.real - p.real) < 4 * np.sqrt(S[0, 0]) and abs(t.imag - p.imag) < 4 * np.sqrt(S[1, 1])


def test_figures_draw_what_they_say(fitted):
    r, e, _, fit_true = fitted
    fig = plot_bode(r)
    am, ap = fig.axes[:2]
    assert am.get_ylabel() == "|theta_m/torque| [dB]" and ap.get_ylabel() == "phase [deg]"
    assert any(c.__class__.__name__ in ("PolyCollection", "FillBetweenPolyCollection") for c in am.collections)
    assert any("delta method" in t.get_text() for t in am.get_legend().get_texts())
    fig = plot_pzmap(r)
    (x,) = fig.axes
    circle = [ln for ln in x.lines if ln.get_label() == "unit circle"][0]
    np.testing.assert_allclose(np.hypot(*circle.get_data()), 1.0, atol=1e-12)
    assert any("ellipse" in t.get_text() for t in x.get_legend().get_texts())
    fig = plot_compare(r, e)
    assert fig.axes[0].get_ylabel() == "theta_m [rad]"
    label = [t.get_text() for t in fig.axes[0].get_legend().get_texts()][1]
    # the fit of the true system's noise-free response is the ceiling (ARX noise through the
    # lightly damped 1/A is large at the resonance): the estimated model is within 2 points of it
    assert label.startswith("model arx (fit: ")
    assert float(label.split("fit: ")[1].split(" %")[0]) == pytest.approx(fit_true, abs=2.0)
    fig = plot_residuals(r)
    lags = fig.axes[0].lines[0].get_xdata()
    assert lags[0] == -lags[-1] and 0 in lags  # symmetric
    assert fig.axes[0].get_ylim()[1] < 0.5  # lag 0 (= 1) is left out of the scale
    assert r.plot().axes[0].get_ylabel().endswith("[dB]")


def test_plot_bad_input(fitted):
    r, e, _, fit_true = fitted
    from flexid.results import Result

    bare = Result(method="friction.breakaway", names=("F",), values=[1.0])
    with pytest.raises(OptionError, match=r"plot_bode: result 'friction_breakaway' \(method 'friction.breakaway'\) holds no model and no FRF"):
        plot_bode(bare)
    with pytest.raises(OptionError, match=r"plot_pzmap: result 'friction_breakaway' .* holds no LTI model"):
        plot_pzmap(bare)
    with pytest.raises(OptionError, match=r"plot_bode: level must be in \(0, 1\), got 95"):
        plot_bode(r, level=95)
    with pytest.raises(OptionError, match=r"plot: ax must hold 2 axes for this figure, got 1"):
        import matplotlib.pyplot as plt

        _, ax = plt.subplots()
        plot_bode(r, ax=ax)
    assert bare.plot().axes  # parameters with intervals


def test_repeated_root_gets_no_region_and_no_warning():
    # the beam's known double integrator 1 -2 1 (thesis 6.3.2) as a fixed denominator: the
    # roots at z = 1 are repeated and fixed, so no first-order region exists for them
    rng = np.random.default_rng(3)
    u = rng.standard_normal(2000)
    y = signal.lfilter([0.0, 1e-3], [1.0, -2.0, 1.0], u) + 1e-6 * rng.standard_normal(2000)
    e = Experiment.from_arrays({"eps": u, "theta": y}, units={"eps": "1", "theta": "rad"}, sample_rate=100.0)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        warnings.simplefilter("ignore", UserWarning)
        r = fit_arx(e, input="eps", output="theta", na=2, nb=1, nk=1, fixed_den=[1, -2, 1])
        assert pole_covariances(r) in (None, [None, None])
        plot_pzmap(r)
