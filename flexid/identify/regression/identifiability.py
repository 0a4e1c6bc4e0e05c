"""Which parameters a data set identifies: rank-revealing QR and SVD of the regressor.

:func:`analyse` returns an :class:`IdentifiabilityReport`: the numerical rank, the
base parameters (a maximal set of independent columns, found by QR with column
pivoting on the column-scaled regressor), every dependent parameter, and for each base
parameter the combination the data actually identifies (``Im1 + 0.5 A2``): with
``A_s P = Q [R11 R12]``, the dependent columns are ``A_D = A_B beta``,
``beta = R11^-1 R12``, so ``A theta = A_B (theta_B + beta theta_D)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import scipy.linalg

__all__ = ["IdentifiabilityReport", "analyse"]


@dataclass(frozen=True)
class IdentifiabilityReport:
    """Outcome of :func:`analyse`.

    Attributes
    ----------
    names : tuple of str
        Parameters in column order.
    rank : int
        Numerical rank of the column-scaled regressor.
    singular_values : tuple of float
        Of the column-scaled regressor, descending.
    condition_number : float
    base : tuple of str
        Independent parameters (a basis of the column space).
    unidentifiable : tuple of str
        Parameters that enter a dependency (not separately identifiable).
    combinations : tuple of str
        The identifiable combinations ``"Im1 + 0.5*A2"`` (one per base parameter that
        absorbs dependent ones).
    null_space : tuple of tuple of float
        Null-space vectors (unscaled parameter space), one per missing rank.
    """

    names: tuple[str, ...]
    rank: int
    singular_values: tuple[float, ...]
    condition_number: float
    base: tuple[str, ...]
    unidentifiable: tuple[str, ...]
    combinations: tuple[str, ...]
    null_space: tuple[tuple[float, ...], ...]

    @property
    def identifiable(self) -> bool:
        return self.rank == len(self.names)

    def message(self) -> str:
        if self.identifiable:
            return f"all {len(self.names)} parameters are identifiable (condition number {self.condition_number:.3g})"
        zero = [n for n in self.unidentifiable if n not in self.base and not any(n in c for c in self.combinations)]
        parts = [f"parameter(s) {', '.join(self.unidentifiable)} are not identifiable separately"]
        if self.combinations:
            parts.append("the data identifies only " + "; ".join(self.combinations))
        if zero:
            parts.append(f"no information at all on {', '.join(zero)} (zero column: is the signal excited?)")
        parts.append("fix some of them (known / fixed), neglect them, or add experiments that excite them")
        return "; ".join(parts)

    def to_dict(self) -> dict:
        return {"rank": self.rank, "n_params": len(self.names), "condition_number": self.condition_number,
                "base": list(self.base), "unidentifiable": list(self.unidentifiable),
                "combinations": list(self.combinations), "singular_values": list(self.singular_values)}


def _fmt(c: float) -> str:
    return f"{c:.4g}"


def analyse(A: np.ndarray | None, names: Sequence[str], *, rtol: float = 1e-7,
            gram: np.ndarray | None = None) -> IdentifiabilityReport:
    """Rank, base parameters and identifiable combinations of a regressor.

    Parameters
    ----------
    A : ndarray, shape (n, p)
    names : sequence of str, length p
    rtol : float
        Relative singular-value threshold of the column-scaled regressor.
    gram : ndarray, shape (p, p), optional
        ``A^T A`` when already computed (``A`` may then be None).

    Examples
    --------
    >>> t = np.arange(10.0)
    >>> rep = analyse(np.column_stack([t, np.ones(10), 2 * t]), ["I", "C", "J"])
    >>> rep.rank, rep.unidentifiable, rep.combinations
    (2, ('I', 'J'), ('I + 2*J',))
    """
    names = tuple(names)
    if gram is None:
        A = np.asarray(A, float)
        G0 = A.T @ A
    else:
        G0 = np.asarray(gram, float)
    p = G0.shape[0]
    s = np.sqrt(np.clip(np.diag(G0), 0, None))
    zero_cols = [j for j in range(p) if not s[j] > 0]
    s = np.where(s > 0, s, 1.0)
    # the Gram is p x p: cheap for millions of rows (one BLAS pass)
    G = G0 / np.outer(s, s)
    ev = np.sqrt(np.clip(np.linalg.eigvalsh(G)[::-1], 0, None))
    sv = ev
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    rank = int(np.sum(sv > rtol * sv[0])) if sv[0] > 0 else 0
    if rank == p:
        return IdentifiabilityReport(names, rank, tuple(map(float, sv)), cond, names, (), (), ())
    # pivoted QR of the Cholesky-like factor of G (same R as QR of As up to signs)
    lam, V = np.linalg.eigh(G)
    L = (V * np.sqrt(np.clip(lam, 0, None))) @ V.T
    _, R, piv = scipy.linalg.qr(L, pivoting=True, mode="economic")
    basis = [int(j) for j in piv[:rank]]
    dep = [int(j) for j in piv[rank:]]
    R11 = R[:rank, :rank]
    R12 = R[:rank, rank:]
    beta = scipy.linalg.solve_triangular(R11, R12) if rank else np.zeros((0, len(dep)))
    # unscale: A[:, d] = sum_b A[:, b] * beta[b, d] * s_d / s_b
    beta_u = beta * s[dep][None, :] / s[basis][:, None] if rank else beta
    combos = []
    involved: set[int] = set(dep)
    for i, bj in enumerate(basis):
        terms = [(names[dep[k]], beta_u[i, k]) for k in range(len(dep)) if abs(beta[i, k]) > 1e-6]
        if terms:
            involved.add(bj)
            txt = names[bj] + "".join(f" {'+' if c >= 0 else '-'} {_fmt(abs(c))}*{n}" for n, c in terms)
            combos.append(txt)
    involved |= set(zero_cols)
    unident = tuple(names[j] for j in range(p) if j in involved)
    # null space in unscaled coordinates: theta_B = -beta theta_D
    ns = []
    for k, d in enumerate(dep):
        v = np.zeros(p)
        v[d] = 1.0
        for i, bj in enumerate(basis):
            v[bj] = -beta_u[i, k]
        ns.append(tuple(float(x) for x in v / np.linalg.norm(v)))
    return IdentifiabilityReport(names, rank, tuple(map(float, sv)), cond, tuple(names[j] for j in basis),
                                 unident, tuple(combos), tuple(ns))
