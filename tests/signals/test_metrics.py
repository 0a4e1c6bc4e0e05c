"""The simulation fit: one convention (initial state estimated) for every caller.

Data from a generator written here (not flexid's simulator): a lightly damped 2nd-order
discrete system driven by noise, recorded from the middle of its motion (it does not
start at rest, and its output does not start at zero), with white noise on the output.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from flexid.errors import OptionError
from flexid.signals.metrics import fit_percent, simulate_response

# resonance at 2 Hz with zeta 0.05, fs = 100 Hz; a gain of ~1 at DC
_R, _W = np.exp(-0.05 * 2 * np.pi * 2.0 / 100.0), 2 * np.pi * 2.0 / 100.0 * np.sqrt(1 - 0.05**2)
DEN = np.array([1.0, -2 * _R * np.cos(_W), _R**2])
NUM = np.array([0.0, 0.5, 0.5]) * DEN.sum()


def test_fit_percent_definition():
    y = np.array([1.0, 2.0, 3.0, 4.0])
    assert fit_percent(y, y) == 100.0
    assert fit_percent(y, np.full(4, 2.5)) == pytest.approx(0.0)
    assert fit_percent(y, y + 1.0) == pytest.approx(100 * (1 - 2 / np.sqrt(5)))
    assert np.isnan(fit_percent(np.ones(5), np.zeros(5)))


def test_estimated_initial_state_recovers_a_record_that_does_not_start_at_rest():
    rng = np.random.default_rng(4)
    u = rng.standard_normal(5000)
    y_true = lfilter(NUM, DEN, u)[3000:]
    u = u[3000:]
    e = 0.02 * rng.standard_normal(u.size)
    y = y_true + e
    best = fit_percent(y, y_true)  # the exact model's fit: limited by the noise alone
    est = fit_percent(y, simulate_response(NUM, DEN, u, y))
    zero = fit_percent(y, simulate_response(NUM, DEN, u, y, initial="zero"))
    # the fitted initial state absorbs a 2-parameter share of the noise: at most a hair better
    assert best - 0.1 < est < best + 0.1
    assert zero < best - 1.0, "a zero initial state is charged for the transient"


def test_validate_model_uses_the_estimated_initial_state():
    from flexid.data import Experiment, Signal
    from flexid.lti import TransferFunction
    from flexid.validate.model import validate_model

    rng = np.random.default_rng(5)
    u = rng.standard_normal(5000)
    y_true = lfilter(NUM, DEN, u)[3000:]
    u = u[3000:]
    y = y_true + 0.02 * rng.standard_normal(u.size)
    e = Experiment("mid", "random", [Signal("u", u, "N*m"), Signal("y", y, "rad")], 100.0)
    tf = TransferFunction(NUM, DEN, 0.01, input="u", output="y")
    res = validate_model(tf, e)
    assert res.fit["simulation_fit_pct"] == pytest.approx(fit_percent(y, y_true), abs=0.1)


def test_simulate_response_refuses_an_unknown_initial_condition():
    with pytest.raises(ValueError, match="initial must be 'estimate' or 'zero', got 'first'"):
        simulate_response(NUM, DEN, np.zeros(10), np.zeros(10), initial="first")


# ----------------------------------------------------------------------------- residual tests
from flexid.signals.metrics import residual_tests  # noqa: E402


def test_residual_tests_band_is_the_stated_level():
    rng = np.random.default_rng(0)
    t = residual_tests([rng.standard_normal(2500)], [rng.standard_normal(2500)], 20)
    assert t.bound == pytest.approx(2.5758293 / 50.0, rel=1e-6) and t.level == 0.99
    assert residual_tests([rng.standard_normal(2500)], [rng.standard_normal(2500)], 20, residual_test_level=0.95).bound == \
        pytest.approx(1.959964 / 50.0, rel=1e-6)


def test_white_residuals_are_rejected_about_one_time_in_a_hundred():
    """Seeded Monte Carlo: 400 white records, independent of their input; at 99 % the tests
    reject about 4 of them each (binomial: 0-12 holds with probability > 0.999)."""
    rng = np.random.default_rng(7)
    rej_w = rej_i = 0
    for _ in range(400):
        t = residual_tests([rng.standard_normal(600) + 3.0], [rng.standard_normal(600)], 15)  # offset: demeaned
        rej_w += not t.white
        rej_i += not t.independent
    assert rej_w <= 12 and rej_i <= 12


def test_coloured_or_input_dependent_residuals_are_rejected():
    rng = np.random.default_rng(8)
    u = rng.standard_normal(3000)
    e = lfilter([1.0], [1.0, -0.3], rng.standard_normal(3000))          # AR(1) residual
    t = residual_tests([e], [u], 20)
    assert not t.white and t.autocorr_outside >= 1 and t.independent
    t2 = residual_tests([rng.standard_normal(3000) + 0.3 * np.roll(u, 2)], [u], 20)  # input leaks in at lag 2
    assert t2.white and not t2.independent
    assert t2.input_xcorr[20 + 2] == pytest.approx(0.3 / np.sqrt(1.09), abs=0.05)


def test_residual_tests_refuse_bad_options():
    with pytest.raises(ValueError, match=r"^residual_tests: residual_test_level must be in \(0, 1\), got 99$"):
        residual_tests([np.zeros(10)], [np.zeros(10)], 3, residual_test_level=99)
    # the old name meant the confidence level of intervals elsewhere: refused, naming the new one
    with pytest.raises(OptionError, match=r"^residual_tests: unknown option\(s\) level \(options: "
                                          r"residual_test_level\); did you mean 'residual_test_level'\?$"):
        residual_tests([np.zeros(10)], [np.zeros(10)], 3, level=0.95)
    with pytest.raises(ValueError, match="max_lag must be >= 1, got 0"):
        residual_tests([np.zeros(10)], [np.zeros(10)], 0)


def test_fit_from_pooled_sums_equals_the_fit_of_the_concatenated_records():
    from flexid.signals.metrics import fit_percent_from_sums

    rng = np.random.default_rng(9)
    parts = [(rng.standard_normal(n) + 2.0, rng.standard_normal(n) * 0.3) for n in (500, 800)]
    y = np.concatenate([a for a, _ in parts])
    e = np.concatenate([b for _, b in parts])
    sums = sum(np.array([a.size, a.sum(), a @ a, b @ b]) for a, b in parts)
    assert fit_percent_from_sums(*sums) == pytest.approx(fit_percent(y, y - e), rel=1e-12)
