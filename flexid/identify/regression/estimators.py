"""Estimators for stacked regressor equations ``A theta = b``.

* ``"ols"``: least squares by (column-scaled) QR, thesis 8.3;
* ``"wls"``: weighted LS with per-equation noise scaling: every row of equation ``e``
  is divided by that equation's residual standard deviation (two-pass feasible GLS:
  OLS, estimate the per-equation variances, solve again);
* ``"tls"``: total least squares on the scaled ``[A b]`` (errors in the columns too);
* ``"constrained"``: least squares with physical bounds (lower/upper per parameter,
  e.g. positive inertias or ``nominal * (1 +- 50 %)``) by ``scipy.optimize.lsq_linear``
  (bounded-variable least squares); semidefinite constraints (physically consistent
  link inertias) are :mod:`.physical` (cvxpy);
* ``"consistent"``: the ``"wls"`` weighting, then least squares with the model's mass
  matrix positive semidefinite on a grid of poses (an LMI per pose, cvxpy:
  :func:`.physical.solve_mass_matrix`) and the bounds of ``"constrained"``; without a
  declared mass matrix only the bounds are left, and that box goes to ``lsq_linear``;
* ``"huber"``: robust Huber loss by iteratively re-weighted LS (scale by the MAD).

Every estimator checks the rank first (:func:`flexid.identify.regression.identifiability.analyse`)
and raises :class:`~flexid.errors.IdentificationError` naming the unidentifiable
parameters and the combination the data does identify, instead of returning garbage.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any, Literal, Mapping, Sequence

import numpy as np
import scipy.linalg

from flexid.errors import FlexidWarning, IdentificationError, OptionError
from flexid.identify._linalg import total_least_squares

__all__ = ["ESTIMATORS", "Solution", "solve", "solve_ols_gram"]

ESTIMATORS = ("ols", "wls", "tls", "constrained", "consistent", "huber")
Method = Literal["ols", "wls", "tls", "constrained", "consistent", "huber"]


@dataclass(frozen=True, eq=False)
class Solution:
    """Estimates of one solve.

    Attributes
    ----------
    theta : ndarray, shape (p,)
    covariance : ndarray, shape (p, p)
        ``s^2 (A^T W A)^-1`` from the (weighted) residual; for TLS and constrained LS
        the OLS formula at the estimate (an approximation, stated in the result).
    residual : ndarray, shape (n,)
        ``b - A theta`` (unweighted).
    row_weights : ndarray, shape (n,)
        Weights the rows had in the final solve (1 for OLS).
    condition_number : float
        Of the column-scaled regressor.
    rank : int
    method : str
    active_bounds : tuple of str
        Parameters at a bound (constrained LS only); for ``"consistent"`` also
        ``"mass_matrix"`` when ``M(q)`` is singular at a grid pose.
    physical : PhysicalSolution or None
        ``"consistent"`` with a mass matrix: the unconstrained (weighted) estimate beside
        the constrained one and the smallest eigenvalue of ``M(q)`` at either.
    theta_unconstrained : ndarray, shape (p,), or None
        ``"consistent"``: the weighted estimate without constraints.
    """

    theta: np.ndarray
    covariance: np.ndarray
    residual: np.ndarray
    row_weights: np.ndarray
    condition_number: float
    rank: int
    method: str
    active_bounds: tuple[str, ...] = ()
    physical: Any = None
    theta_unconstrained: np.ndarray | None = None

    @property
    def stderr(self) -> np.ndarray:
        return np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))


def _scaled(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = np.sqrt(np.einsum("ij,ij->j", A, A)) if A.flags.c_contiguous else np.linalg.norm(A, axis=0)
    s = np.where(s > 0, s, 1.0)
    return A / s, s


_GRAM_ROWS = 200_000


def _ls(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Least squares on column-scaled A: theta, (A^T A)^-1, condition number.

    QR for up to 2e5 rows; above, the scaled normal equations (one BLAS pass, Cholesky)
    with one step of iterative refinement on the residual, which restores QR accuracy
    for the condition numbers the rank check lets through (< 1e8 scaled).
    """
    if A.shape[0] > _GRAM_ROWS:
        G = A.T @ A
        s = np.sqrt(np.clip(np.diag(G), 0, None))
        s = np.where(s > 0, s, 1.0)
        Gs = G / np.outer(s, s)
        c = scipy.linalg.cho_factor(Gs, check_finite=False)
        x = scipy.linalg.cho_solve(c, (A.T @ b) / s, check_finite=False)
        r = b - A @ (x / s)
        x = x + scipy.linalg.cho_solve(c, (A.T @ r) / s, check_finite=False)
        inv = scipy.linalg.cho_solve(c, np.eye(len(s)), check_finite=False) / np.outer(s, s)
        ev = np.linalg.eigvalsh(Gs)
        cond = float(np.sqrt(ev[-1] / ev[0])) if ev[0] > 0 else float("inf")
        return x / s, inv, cond
    As, s = _scaled(A)
    Q, R = scipy.linalg.qr(As, mode="economic", check_finite=False)
    x = scipy.linalg.solve_triangular(R, Q.T @ b, check_finite=False)
    Rinv = scipy.linalg.solve_triangular(R, np.eye(R.shape[0]), check_finite=False)
    sv = scipy.linalg.svdvals(R)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    inv = (Rinv @ Rinv.T) / np.outer(s, s)
    return x / s, inv, cond


def _cov(inv: np.ndarray, r: np.ndarray, n: int, p: int) -> np.ndarray:
    dof = max(n - p, 1)
    return inv * float(r @ r) / dof


def solve(A: np.ndarray, b: np.ndarray, names: Sequence[str], *, method: Method = "ols",
          groups: np.ndarray | None = None, lower: Mapping[str, float] | None = None,
          upper: Mapping[str, float] | None = None, huber_k: float = 1.345, max_iter: int = 50, lmi=None,
          context: str = "regress", report=None) -> Solution:
    """Solve ``A theta = b`` in the least-squares sense with one of :data:`ESTIMATORS`.

    Parameters
    ----------
    A : ndarray, shape (n, p)
        Stacked regressor (rows: samples of every equation and experiment).
    b : ndarray, shape (n,)
        Right-hand side.
    names : sequence of str, length p
        Parameter names (for messages and bounds).
    method : {"ols", "wls", "tls", "constrained", "consistent", "huber"}
    groups : ndarray of int, shape (n,), optional
        Equation index of each row (``"wls"``, ``"consistent"`` scale each group by its
        residual std).
    lower, upper : mapping of str to float, optional
        Bounds for ``"constrained"`` and ``"consistent"`` (parameters not named are free on
        that side).
    huber_k : float
        Huber threshold in robust standard deviations.
    lmi : MassMatrixLMI, optional
        ``"consistent"``: ``M(q) >= 0`` on a grid of poses
        (:func:`flexid.identify.regression.physical.mass_matrix_lmis`); None: bounds only.
    context : str
        Prefix of error messages (the stage name).

    Returns
    -------
    Solution

    Raises
    ------
    IdentificationError
        Rank-deficient regressor (names the parameters and the identifiable
        combination), or no samples.
    """
    from flexid.identify.regression.identifiability import analyse

    if method not in ESTIMATORS:
        raise OptionError(f"{context}: estimator must be one of {', '.join(ESTIMATORS)}, got {method!r}")
    A = np.asarray(A, float)
    b = np.asarray(b, float)
    n, p = A.shape
    names = list(names)
    if n <= p:
        raise IdentificationError(f"{context}: {n} equations for {p} parameters ({', '.join(names)}); "
                                  f"select more experiments or samples")
    rep = report if report is not None else analyse(A, names)
    if rep.rank < p:
        raise IdentificationError(f"{context}: the regressor is rank deficient (rank {rep.rank} of {p}, "
                                  f"condition number {rep.condition_number:.3g}): {rep.message()}")
    theta, inv, cond = _ls(A, b)
    r = b - A @ theta
    w = np.ones(n)
    active: tuple[str, ...] = ()
    phys, theta_u = None, None
    if method == "wls":
        w = _equation_weights(r, groups)
        Aw, bw = A * w[:, None], b * w
        theta, inv, cond = _ls(Aw, bw)
        r = b - A @ theta
        rw = r * w
        cov = _cov(inv, rw, n, p)
    elif method == "tls":
        theta = total_least_squares(np.column_stack([A, b]), scale_columns=True,
                                    context=f"{context}: total least squares").x
        r = b - A @ theta
        cov = _cov(inv, r, n, p)
    elif method == "consistent":
        w = _equation_weights(r, groups)
        Aw, bw = A * w[:, None], b * w
        theta_u, inv, cond = _ls(Aw, bw)
        if lmi is None:  # box only: bounded-variable least squares
            theta, active = _constrained(Aw, bw, names, lower or {}, upper or {}, context)
        else:
            from flexid.identify.regression.physical import solve_mass_matrix

            phys = solve_mass_matrix(Aw, bw, lmi, lower=lower, upper=upper, context=context)
            theta, active = phys.theta, phys.active
        r = b - A @ theta
        cov = _cov(inv, r * w, n, p)
    elif method == "huber":
        for _ in range(max_iter):
            mad = float(np.median(np.abs(r - np.median(r)))) * 1.4826 or 1e-300
            u = np.abs(r) / (huber_k * mad)
            w2 = np.where(u <= 1, 1.0, 1.0 / np.maximum(u, 1e-300))
            w = np.sqrt(w2)
            th_new, inv, cond = _ls(A * w[:, None], b * w)
            done = np.allclose(th_new, theta, rtol=1e-9, atol=0)
            theta = th_new
            r = b - A @ theta
            if done:
                break
        cov = _cov(inv, r * w, n, p)
    elif method == "constrained":
        theta, active = _constrained(A, b, names, lower or {}, upper or {}, context)
        r = b - A @ theta
        cov = _cov(inv, r, n, p)
    else:
        cov = _cov(inv, r, n, p)
    if cond > 1e8:
        warnings.warn(f"{context}: condition number {cond:.3g} of the scaled regressor: estimates are "
                      f"poorly determined", FlexidWarning, stacklevel=2)
    return Solution(theta, cov, r, w, float(cond), rep.rank, method, active, phys, theta_u)


def _equation_weights(r: np.ndarray, groups: np.ndarray | None) -> np.ndarray:
    """Row weights ``1 / std`` of each equation's residual (feasible GLS, ``"wls"``)."""
    if groups is None:
        groups = np.zeros(len(r), int)
    w = np.empty(len(r))
    for g in np.unique(groups):
        m = groups == g
        sd = float(np.sqrt(np.mean(r[m] ** 2))) if m.any() else 1.0
        w[m] = 1.0 / max(sd, 1e-300)
    return w


def _constrained(A: np.ndarray, b: np.ndarray, names: list[str], lower: Mapping[str, float],
                 upper: Mapping[str, float], context: str) -> tuple[np.ndarray, tuple[str, ...]]:
    """Box-bounded least squares: :func:`scipy.optimize.lsq_linear` (bounded-variable LS)
    on the column-scaled, QR-reduced problem. (Constraints beyond a box, the pseudo-inertia
    LMIs, are :mod:`.physical`, cvxpy.)"""
    from scipy.optimize import lsq_linear

    bad = sorted((set(lower) | set(upper)) - set(names))
    if bad:
        raise OptionError(f"{context}: bounds on unknown parameter(s) {bad} (unknowns: {', '.join(names)})")
    As, s = _scaled(A)
    # QR first: minimise ||R z - Q^T b|| (p x p problem, independent of the number of samples)
    Q, R = np.linalg.qr(As)
    c = Q.T @ b
    lo = np.full(len(names), -np.inf)
    hi = np.full(len(names), np.inf)
    for j, nm in enumerate(names):
        if lower.get(nm) is not None:
            lo[j] = lower[nm] * s[j]
        if upper.get(nm) is not None:
            hi[j] = upper[nm] * s[j]
        if lower.get(nm) is not None and upper.get(nm) is not None and lower[nm] > upper[nm]:
            raise OptionError(f"{context}: bounds of '{nm}' are empty (lower {lower[nm]} > upper {upper[nm]})")
    res = lsq_linear(R, c, bounds=(lo, hi), method="bvls", tol=1e-12)
    if not res.success:  # pragma: no cover - BVLS terminates on a full-rank R
        raise IdentificationError(f"{context}: bounded least squares failed ({res.message})")
    zs = np.asarray(res.x, float)
    theta = zs / s
    active = []
    tol = 1e-6 * max(float(np.linalg.norm(zs)), 1e-300)
    for j, nm in enumerate(names):
        for bnd in (lower.get(nm), upper.get(nm)):
            if bnd is not None and abs(zs[j] - bnd * s[j]) <= tol and nm not in active:
                active.append(nm)
    return theta, tuple(active)


def solve_ols_gram(A: np.ndarray, b: np.ndarray, gram: np.ndarray, atb: np.ndarray, names: Sequence[str], *,
                   context: str = "regress", report=None) -> tuple[Solution, np.ndarray]:
    """OLS from a precomputed Gram ``A^T A`` and ``A^T b`` (large data sets: 2 passes over ``A``).

    Scaled normal equations (Cholesky) plus one step of iterative refinement on the
    residual. Returns the solution and the residual ``b - A theta``.
    """
    from flexid.identify.regression.identifiability import analyse

    n, p = A.shape
    names = list(names)
    if n <= p:
        raise IdentificationError(f"{context}: {n} equations for {p} parameters ({', '.join(names)}); "
                                  f"select more experiments or samples")
    rep = report if report is not None else analyse(None, names, gram=gram)
    if rep.rank < p:
        raise IdentificationError(f"{context}: the regressor is rank deficient (rank {rep.rank} of {p}, "
                                  f"condition number {rep.condition_number:.3g}): {rep.message()}")
    s = np.sqrt(np.clip(np.diag(gram), 0, None))
    s = np.where(s > 0, s, 1.0)
    Gs = gram / np.outer(s, s)
    c = scipy.linalg.cho_factor(Gs, check_finite=False)
    x = scipy.linalg.cho_solve(c, atb / s, check_finite=False) / s
    r = b - A @ x
    x = x + scipy.linalg.cho_solve(c, (A.T @ r) / s, check_finite=False) / s
    r = b - A @ x
    inv = scipy.linalg.cho_solve(c, np.eye(p), check_finite=False) / np.outer(s, s)
    cond = rep.condition_number
    if cond > 1e8:
        warnings.warn(f"{context}: condition number {cond:.3g} of the scaled regressor: estimates are "
                      f"poorly determined", FlexidWarning, stacklevel=2)
    return Solution(x, _cov(inv, r, n, p), r, np.ones(n), float(cond), rep.rank, "ols"), r
