"""The one total-least-squares solve (``flexid.identify._linalg.total_least_squares``)."""

from __future__ import annotations

import numpy as np
import pytest

from flexid.errors import IdentificationError
from flexid.identify._linalg import total_least_squares, tsqr_r


def _problem(seed: int = 0, m: int = 400, noise: float = 0.0):
    rng = np.random.default_rng(seed)
    # columns in very different units, each contributing about equally to b
    x = np.array([1.5, -0.007, 300.0])
    a0 = rng.standard_normal((m, 3)) * [1.0, 100.0, 0.01]
    b0 = a0 @ x
    a = a0 + noise * rng.standard_normal(a0.shape) * [1.0, 100.0, 0.01]
    b = b0 + noise * rng.standard_normal(m) * np.std(b0)
    return a, b, x


@pytest.mark.parametrize("scale", [False, True])
def test_exact_system_is_solved_exactly(scale):
    a, b, x = _problem()
    sol = total_least_squares(np.column_stack([a, b]), scale_columns=scale)
    np.testing.assert_allclose(sol.x, x, rtol=1e-10)
    assert sol.singular_values[-1] < 1e-10 * sol.singular_values[0]


def test_r_factor_gives_the_same_solution_as_the_full_matrix():
    a, b, _ = _problem(noise=0.01)
    ab = np.column_stack([a, b])
    full = total_least_squares(ab)
    from_r = total_least_squares(tsqr_r([ab[:150], ab[150:]]))
    np.testing.assert_allclose(from_r.x, full.x, rtol=1e-10)
    np.testing.assert_allclose(from_r.cov_unscaled, full.cov_unscaled, rtol=1e-8)
    # column scaling is also the same on the R factor (its column norms are those of [A | b])
    np.testing.assert_allclose(total_least_squares(tsqr_r([ab]), scale_columns=True).x,
                               total_least_squares(ab, scale_columns=True).x, rtol=1e-10)


def test_noisy_columns_in_other_units_are_recovered_with_scaling():
    """Errors in every column at 1 % of its scale: the scaled TLS is consistent (2 % here)."""
    a, b, x = _problem(seed=3, m=20000, noise=0.01)
    sol = total_least_squares(np.column_stack([a, b]), scale_columns=True)
    np.testing.assert_allclose(sol.x, x, rtol=0.02)
    assert sol.cov_unscaled is None


def test_no_solution_is_refused_with_the_context():
    """A column of A that is (numerically) zero is the smallest singular direction: it holds no b."""
    q, _ = np.linalg.qr(np.random.default_rng(1).standard_normal((20, 3)))
    ab = np.column_stack([q[:, 0], 1e-15 * q[:, 1], q[:, 2]])
    with pytest.raises(IdentificationError, match="^fit_arx: solver 'tls': the smallest singular vector has no "
                                                  "right-hand-side component"):
        total_least_squares(ab, context="fit_arx: solver 'tls'")
