"""flexid.signals.preprocess.detrend against scipy.signal.detrend and known trends."""

import numpy as np
import pytest
from scipy import signal

from flexid.errors import OptionError
from flexid.signals import detrend


def test_linear_matches_scipy_and_returns_the_trend():
    rng = np.random.default_rng(3)
    n = 5001
    x = 0.03 + 2e-5 * np.arange(n) + 1e-3 * rng.standard_normal(n)
    y, tr = detrend(x, "linear")
    np.testing.assert_allclose(y, signal.detrend(x, type="linear"), atol=1e-12)
    assert tr.offset == pytest.approx(0.03, abs=1e-4)
    assert tr.slope == pytest.approx(2e-5, rel=1e-2)
    np.testing.assert_allclose(y + tr.values(n), x, atol=1e-12)


def test_constant_and_none():
    x = np.array([1.0, 2.0, 6.0])
    y, tr = detrend(x, "constant")
    np.testing.assert_allclose(y, [-2.0, -1.0, 3.0])
    assert (tr.offset, tr.slope) == (3.0, 0.0)
    y0, tr0 = detrend(x, "none")
    np.testing.assert_array_equal(y0, x)
    assert y0 is not x and tr0.offset == 0.0


def test_bad_kind_and_shape():
    with pytest.raises(OptionError, match=r"^fit_arx: detrend must be one of none, constant, linear; got 'quadratic'"):
        detrend([1.0, 2.0], "quadratic", who="fit_arx")
    with pytest.raises(OptionError, match=r"needs a 1-D signal; got shape \(2, 2\)"):
        detrend(np.ones((2, 2)))
