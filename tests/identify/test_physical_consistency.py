"""Physically consistent inertial parameters by LMI (cvxpy, Wensing et al. 2018) on a
rigid body generated here: Newton-Euler wrench, linear in the ten parameters, with noise
on the measured wrench and on the measured motion (errors in the regressor)."""

import numpy as np
import pytest

from flexid.errors import OptionError
from flexid.identify.regression.physical import LinkInertia, consistency, solve_physical

NAMES = ["m", "mx", "my", "mz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz"]
LINK = LinkInertia("body", "m", "mx", "my", "mz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")


def skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def true_params():
    """A 2 kg box 0.3 x 0.1 x 0.05 m, centre of mass at (0.1, 0.02, 0), tensor about the origin."""
    m, c = 2.0, np.array([0.1, 0.02, 0.0])
    a, bb, cc = 0.3, 0.1, 0.05
    Ic = m / 12 * np.diag([bb * bb + cc * cc, a * a + cc * cc, a * a + bb * bb])
    I = Ic + m * (c @ c * np.eye(3) - np.outer(c, c))  # parallel axis
    h = m * c
    return np.array([m, *h, I[0, 0], I[0, 1], I[0, 2], I[1, 1], I[1, 2], I[2, 2]])


def wrench(theta, w, dw, acc):
    """Force and moment about the origin (link frame): f = m a + dw x h + w x (w x h),
    n = I dw + w x (I w) + h x a (a includes gravity)."""
    m, h = theta[0], theta[1:4]
    I = np.array([[theta[4], theta[5], theta[6]], [theta[5], theta[7], theta[8]], [theta[6], theta[8], theta[9]]])
    f = m * acc + np.cross(dw, h) + np.cross(w, np.cross(w, h))
    n = I @ dw + np.cross(w, I @ w) + np.cross(h, acc)
    return np.concatenate([f, n])


def regressor(w, dw, acc):
    return np.column_stack([wrench(e, w, dw, acc) for e in np.eye(10)])


def record(n, rng, motion_noise, wrench_noise):
    """n poses of random motion; measured regressor (noisy motion) and measured wrench."""
    theta = true_params()
    A, b = [], []
    for _ in range(n):
        w, dw = rng.normal(0, 2.0, 3), rng.normal(0, 8.0, 3)
        acc = rng.normal(0, 3.0, 3) + np.array([0, 0, 9.81])
        b.append(wrench(theta, w, dw, acc) + rng.normal(0, wrench_noise, 6))
        A.append(regressor(w + rng.normal(0, motion_noise, 3), dw + rng.normal(0, 4 * motion_noise, 3),
                           acc + rng.normal(0, motion_noise, 3)))
    return np.vstack(A), np.concatenate(b)


def test_true_parameters_are_consistent_and_a_negative_mass_is_not():
    th = true_params()
    assert consistency(th, NAMES, [LINK])["body"] > 0
    bad = th.copy()
    bad[4] = -0.01  # Ixx < 0 violates the triangle inequalities
    assert consistency(bad, NAMES, [LINK])["body"] < 0


def test_constrained_estimate_is_consistent_with_lower_error_on_short_records():
    rng = np.random.default_rng(11)
    th = true_params()
    Av, _ = record(200, np.random.default_rng(99), 0.0, 0.0)  # noise-free validation motion
    n_inconsistent, err_u, err_c = 0, [], []
    for _ in range(8):
        A, b = record(4, rng, motion_noise=0.05, wrench_noise=0.3)  # 24 equations, 10 unknowns
        sol = solve_physical(A, b, NAMES, links=[LINK])
        n_inconsistent += not sol.consistent_unconstrained
        assert sol.min_eig["body"] >= -1e-8
        assert sol.cost >= sol.cost_unconstrained * (1 - 1e-9)
        err_u.append(np.mean((Av @ (sol.theta_unconstrained - th)) ** 2))
        err_c.append(np.mean((Av @ (sol.theta - th)) ** 2))
        if sol.consistent_unconstrained:
            np.testing.assert_allclose(sol.theta, sol.theta_unconstrained, rtol=1e-5, atol=1e-7)
    # measured (seed 11): 8 of 8 unconstrained estimates inconsistent; mean squared wrench
    # prediction error on the validation motion 0.131 (unconstrained) vs 0.051 (constrained)
    # [N^2 and N^2 m^2 mixed]; over 100 runs: 96 inconsistent, 0.121 vs 0.050, the
    # constrained one better in 94 runs
    assert n_inconsistent >= 6
    assert np.mean(err_c) < 0.7 * np.mean(err_u)


def test_nonnegative_friction_and_bad_names():
    rng = np.random.default_rng(5)
    A, b = record(6, rng, 0.0, 0.05)
    v = rng.normal(0, 1, len(b))
    A2 = np.column_stack([A, v])
    b2 = b + 0.0 * v - 0.02 * v  # a slightly negative "friction" in the data
    sol = solve_physical(A2, b2, NAMES + ["Fv"], links=[LINK], nonnegative=["Fv"])
    assert sol.negative_unconstrained == ("Fv",) and not sol.consistent_unconstrained
    assert sol.theta[-1] >= -1e-9 and "Fv" in sol.active
    with pytest.raises(OptionError, match="nonnegative names unknown parameter"):
        solve_physical(A, b, NAMES, links=[LINK], nonnegative=["Fc"])
    with pytest.raises(OptionError, match="link 'arm' names parameter 'M1'"):
        solve_physical(A, b, NAMES, links=[LinkInertia("arm", "M1")])


def test_box_bounds_by_lsq_linear_match_cvxpy():
    """The box-only estimator (scipy lsq_linear) gives cvxpy's answer (solved here)."""
    import cvxpy as cp

    from flexid.identify.regression.estimators import solve

    rng = np.random.default_rng(3)
    n = 500
    A = np.column_stack([rng.normal(0, 1, n), rng.normal(0, 50, n), rng.uniform(-1, 1, n), np.sign(rng.normal(size=n))])
    truth = np.array([2.0, -0.01, 0.5, 0.3])
    b = A @ truth + rng.normal(0, 0.5, n)
    lower, upper = {"b": 0.0, "d": 0.35}, {"c": 0.4}
    sol = solve(A, b, ["a", "b", "c", "d"], method="constrained", lower=lower, upper=upper)
    x = cp.Variable(4)
    cp.Problem(cp.Minimize(cp.sum_squares(A @ x - b)), [x[1] >= 0, x[3] >= 0.35, x[2] <= 0.4]).solve(
        solver=cp.CLARABEL)
    np.testing.assert_allclose(sol.theta, x.value, rtol=1e-6, atol=1e-8)
    assert set(sol.active_bounds) == {"b", "c", "d"}
    assert np.sum((A @ sol.theta - b) ** 2) <= np.sum((A @ x.value - b) ** 2) * (1 + 1e-9)
