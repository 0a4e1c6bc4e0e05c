"""Small dense linear-algebra helpers shared by the identification pipelines.

* :func:`tsqr_r` -- the R factor of a tall matrix given as row blocks (blocked "TSQR":
  QR of each block stacked under the previous R), so an N x p regressor never has to
  exist in one piece;
* :func:`lstsq_from_r` -- least squares, rank and covariance from the R factor of
  ``[A | b]``;
* :func:`total_least_squares` -- total least squares by SVD, from ``[A | b]`` or its R
  factor, optionally column-scaled (ARX, the regression stages and the stepped-sine fit);
* :func:`solve_scaled_spd` -- a symmetric positive (semi)definite solve after diagonal
  equilibration, with the scaled condition number.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np
import scipy.linalg as sla

from flexid.errors import IdentificationError

__all__ = ["blas_single_thread", "tsqr_r", "LstsqSolution", "lstsq_from_r", "TlsSolution", "total_least_squares",
           "solve_scaled_spd"]


def tsqr_r(blocks: Iterable[np.ndarray]) -> np.ndarray:
    """R factor of the row-stacked blocks, shape (q, q) with q the number of columns.

    Parameters
    ----------
    blocks : iterable of ndarray, each shape (m_i, q)
        Row blocks of the tall matrix; any m_i >= 0.

    Returns
    -------
    ndarray, shape (q, q)
        Upper triangular ``R`` with ``R.T @ R == M.T @ M`` for the stacked matrix ``M``
        (Householder accuracy; rows beyond ``min(m, q)`` are zero).
    """
    r: np.ndarray | None = None
    q = None
    for blk in blocks:
        blk = np.asarray(blk, dtype=float)
        q = blk.shape[1]
        stacked = blk if r is None else np.vstack([r, blk])
        if stacked.shape[0] == 0:
            continue
        rr = sla.qr(stacked, mode="r", overwrite_a=True, check_finite=False)[0]
        r = rr[: min(rr.shape[0], q)]
    if r is None or q is None:
        raise IdentificationError("tsqr_r: no rows given")
    out = np.zeros((q, q))
    out[: r.shape[0]] = r
    return out


@dataclass(frozen=True)
class LstsqSolution:
    """Least-squares solution from an R factor.

    Attributes
    ----------
    x : ndarray, shape (p,)
        Minimum-norm solution.
    rss : float
        Residual sum of squares.
    rank : int
        Numerical rank of ``A``.
    singular_values : ndarray, shape (p,)
        Singular values of ``A`` (descending).
    cov_unscaled : ndarray, shape (p, p)
        ``pinv(A.T A)``; multiply by the noise variance for the covariance.
    """

    x: np.ndarray
    rss: float
    rank: int
    singular_values: np.ndarray
    cov_unscaled: np.ndarray


def lstsq_from_r(r_aug: np.ndarray, *, rcond: float | None = None) -> LstsqSolution:
    """Solve ``min |A x - b|`` given the R factor of ``[A | b]``, shape (p+1, p+1)."""
    p = r_aug.shape[1] - 1
    r11 = r_aug[:p, :p]
    r12 = r_aug[:p, p]
    u, s, vt = np.linalg.svd(r11)
    tol = (rcond if rcond is not None else max(r11.shape) * np.finfo(float).eps) * (s[0] if s.size else 0.0)
    rank = int(np.sum(s > tol))
    sinv = np.zeros_like(s)
    sinv[:rank] = 1.0 / s[:rank]
    x = vt.T @ (sinv * (u.T @ r12))
    res_extra = r12 - r11 @ x
    rss = float(r_aug[p, p] ** 2 + res_extra @ res_extra)
    cov = (vt.T * sinv**2) @ vt
    return LstsqSolution(x, rss, rank, s, cov)


@dataclass(frozen=True)
class TlsSolution:
    """Total-least-squares solution of ``A x ~ b``.

    Attributes
    ----------
    x : ndarray, shape (p,)
    singular_values : ndarray, shape (p+1,)
        Of ``[A | b]`` (column-scaled when the solve scaled it), descending; the last one
        measures the misfit.
    cov_unscaled : ndarray, shape (p, p), or None
        ``(1 + |x|^2) (A.T A - s_min^2 I)^-1``; times ``s_min^2 / (m - p)`` this is the
        first-order (errors-in-variables) covariance of ``x``. None for a column-scaled
        solve (the formula holds for the unscaled problem).
    """

    x: np.ndarray
    singular_values: np.ndarray
    cov_unscaled: np.ndarray | None


def total_least_squares(ab: np.ndarray, *, scale_columns: bool = False,
                        context: str = "total least squares") -> TlsSolution:
    """Total least squares of ``A x ~ b`` from ``[A | b]`` or its R factor, by SVD.

    The one TLS of flexid: ARX (``solver="tls"``, on the TSQR R factor), the regression
    stages (``estimator="tls"``) and the stepped-sine fit (eq. 3.16, the homogeneous
    problem with the normalised coefficient's column as ``b``) all call it.

    Parameters
    ----------
    ab : ndarray, shape (m, p+1)
        ``[A | b]``, or its R factor (same right singular vectors), shape (p+1, p+1).
    scale_columns : bool
        Divide every column (``b`` too) by its norm before the SVD and undo it on the
        solution. TLS is not scale invariant: scaling gives each column the same weight
        in the errors-in-variables misfit, the usual choice when the columns have
        different units.
    context : str
        Start of the error message (the pipeline and option).

    Returns
    -------
    TlsSolution

    Raises
    ------
    IdentificationError
        When the smallest singular vector has no ``b`` component (no TLS solution).
    """
    ab = np.asarray(ab, dtype=float)
    p = ab.shape[1] - 1
    cn = np.ones(p + 1)
    if scale_columns:
        cn = np.linalg.norm(ab, axis=0)
        cn[cn == 0] = 1.0
    _, s, vt = np.linalg.svd(ab / cn, full_matrices=False)
    v = vt[-1]
    if abs(v[p]) < 1e-12:
        raise IdentificationError(f"{context}: the smallest singular vector has no right-hand-side component "
                                  f"(the problem has no TLS solution; use least squares or other orders)")
    v = v / cn
    x = -v[:p] / v[p]
    cov = None
    if not scale_columns:
        # A^T A from the leading block (for an R factor, R11^T R11 = A^T A)
        a = ab[:, :p]
        m = a.T @ a - s[-1] ** 2 * np.eye(p)
        try:
            cov = (1.0 + x @ x) * np.linalg.inv(m)
        except np.linalg.LinAlgError:
            cov = np.full((p, p), np.nan)
    return TlsSolution(x, s, cov)


def solve_scaled_spd(g: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, float]:
    """Solve ``G x = h`` for symmetric positive definite ``G`` after equilibration.

    Returns ``(x, kappa)`` with ``kappa`` the condition number of the equilibrated
    ``G`` (``inf`` when it is singular). ``h`` may be shape (p,) or (p, k).
    """
    d = np.sqrt(np.diag(g))
    if np.any(d == 0) or not np.all(np.isfinite(d)):
        return np.full(np.shape(h), np.nan), float("inf")
    gs = g / np.outer(d, d)
    w = np.linalg.eigvalsh(gs)
    kappa = float(w[-1] / w[0]) if w[0] > 0 else float("inf")
    try:
        c = sla.cho_factor(gs, check_finite=False)
    except np.linalg.LinAlgError:
        return np.full(np.shape(h), np.nan), float("inf")
    hs = h / (d if np.ndim(h) == 1 else d[:, None])
    x = sla.cho_solve(c, hs, check_finite=False)
    return (x / d if np.ndim(h) == 1 else x / d[:, None]), kappa


_CONTROLLER: list = []


def blas_single_thread():
    """Context manager limiting BLAS to one thread (the threadpoolctl controller is built once):
    for loops of small products, where BLAS threads only add synchronisation."""
    if not _CONTROLLER:
        from threadpoolctl import ThreadpoolController

        _CONTROLLER.append(ThreadpoolController())
    return _CONTROLLER[0].limit(limits=1, user_api="blas")
