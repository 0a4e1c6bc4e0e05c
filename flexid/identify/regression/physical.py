"""Physically consistent rigid-body parameters: linear matrix inequalities (cvxpy).

Wensing, Kim, Slotine, "Linear matrix inequalities for physically consistent inertial
parameter identification: a statistical perspective on the mass distribution", IEEE RA-L
3(1), 2018: the ten inertial parameters of a rigid body, mass ``m``, first moments
``h = m c`` and the inertia tensor ``I`` about the link frame's origin, belong to a real
body (a non-negative mass density) exactly when the 4x4 pseudo-inertia matrix

    J = [[Sigma, h], [h^T, m]],   Sigma = tr(I)/2 * eye(3) - I   (the second moments)

is positive semidefinite (their eq. 9 and Theorem 1). The constraint is linear in the
parameters, so least squares under ``J >= 0`` for every link is a semidefinite program;
what scipy's bounded least squares cannot express (``lsq_linear`` does the box-only case,
:mod:`.estimators`).

* :class:`LinkInertia` - which parameters of a model are one link's inertial parameters
  (missing ones are zero: a planar model has no products of inertia).
* :func:`pseudo_inertia` and :func:`consistency` - ``J`` and its smallest eigenvalue.
* :func:`solve_physical` - least squares with ``J_l >= 0`` for every declared link and
  non-negativity of the named parameters (friction, stiffness); reports whether the
  unconstrained estimate was consistent and gives it beside the constrained one.
* :func:`mass_matrix_lmis` and :func:`solve_mass_matrix` - for *base* parameters (which
  are not one link's ten): the mass matrix ``M(q) = M0(q) + sum_j theta_j B_j(q)``, linear
  in the parameters (:meth:`flexid.regressors.RegressorModel.mass_matrix_basis`), positive
  semidefinite at every pose of a grid (one LMI per pose), plus box bounds (friction,
  stiffness ``>= 0``). The ``"consistent"`` stage estimator.

Both build one semidefinite program, :func:`_sdp` (one place for the solver, its scaling
and the fallback).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from flexid.errors import IdentificationError, OptionError

__all__ = ["LinkInertia", "PhysicalSolution", "pseudo_inertia", "consistency", "solve_physical",
           "MassMatrixLMI", "mass_matrix_lmis", "solve_mass_matrix"]

_FIELDS = ("mass", "mx", "my", "mz", "ixx", "ixy", "ixz", "iyy", "iyz", "izz")


@dataclass(frozen=True)
class LinkInertia:
    """Names of one link's inertial parameters in a model (None: zero, not identified).

    Attributes
    ----------
    name : str
        Link name (for messages).
    mass : str
        Mass [kg].
    mx, my, mz : str or None
        First moments ``m c`` [kg m] in the link frame.
    ixx, ixy, ixz, iyy, iyz, izz : str or None
        Inertia tensor about the link frame's origin [kg m^2] (``ixy`` is the tensor
        element, ``-integral(x y dm)``).
    """

    name: str
    mass: str
    mx: str | None = None
    my: str | None = None
    mz: str | None = None
    ixx: str | None = None
    ixy: str | None = None
    ixz: str | None = None
    iyy: str | None = None
    iyz: str | None = None
    izz: str | None = None

    def names(self) -> dict[str, str]:
        return {f: getattr(self, f) for f in _FIELDS if getattr(self, f) is not None}


def _basis(link: LinkInertia, names: Sequence[str], context: str) -> list[tuple[int, np.ndarray]]:
    """(parameter index, 4x4 matrix E) with ``J = sum theta_j E_j``."""
    idx = {n: j for j, n in enumerate(names)}
    out = []
    for f, nm in link.names().items():
        if nm not in idx:
            raise OptionError(f"{context}: link '{link.name}' names parameter '{nm}' ({f}), which is not an "
                              f"unknown (unknowns: {', '.join(names)})")
        E = np.zeros((4, 4))
        if f == "mass":
            E[3, 3] = 1.0
        elif f in ("mx", "my", "mz"):
            k = "xyz".index(f[1])
            E[k, 3] = E[3, k] = 1.0
        elif f in ("ixx", "iyy", "izz"):  # Sigma = tr(I)/2 eye - I: diagonal parts
            k = "xyz".index(f[1])
            E[:3, :3] = 0.5 * np.eye(3)
            E[k, k] -= 1.0
        else:  # products: Sigma_ij = -I_ij
            a, b = "xyz".index(f[1]), "xyz".index(f[2])
            E[a, b] = E[b, a] = -1.0
        out.append((idx[nm], E))
    return out


def pseudo_inertia(theta: np.ndarray, names: Sequence[str], link: LinkInertia, *,
                   context: str = "physical") -> np.ndarray:
    """The 4x4 pseudo-inertia matrix ``J`` of ``link`` at the parameter vector ``theta`` (p,)."""
    J = np.zeros((4, 4))
    for j, E in _basis(link, names, context):
        J += float(theta[j]) * E
    return J


def consistency(theta: np.ndarray, names: Sequence[str], links: Sequence[LinkInertia], *,
                context: str = "physical") -> dict[str, float]:
    """Smallest eigenvalue of each link's ``J`` [kg m^2 scale]; >= 0: physically consistent."""
    return {lk.name: float(np.linalg.eigvalsh(pseudo_inertia(theta, names, lk, context=context))[0])
            for lk in links}


@dataclass(frozen=True, eq=False)
class PhysicalSolution:
    """Least squares with the LMI constraints, beside the unconstrained estimate.

    Attributes
    ----------
    theta : ndarray, shape (p,)
        Constrained estimate.
    theta_unconstrained : ndarray, shape (p,)
        Ordinary least squares.
    min_eig, min_eig_unconstrained : dict of str to float
        Smallest eigenvalue of each link's pseudo-inertia at either estimate.
    consistent_unconstrained : bool
        Every link's ``J`` positive semidefinite (and the non-negative parameters
        non-negative) at the OLS estimate; when True the two estimates coincide.
    negative_unconstrained : tuple of str
        Non-negative parameters the OLS estimate has below zero.
    active : tuple of str
        Constraints active at the constrained estimate (link names, parameter names).
    cost, cost_unconstrained : float
        ``||A theta - b||^2`` at either estimate.
    solver : str
    """

    theta: np.ndarray
    theta_unconstrained: np.ndarray
    min_eig: dict
    min_eig_unconstrained: dict
    consistent_unconstrained: bool
    negative_unconstrained: tuple[str, ...]
    active: tuple[str, ...]
    cost: float
    cost_unconstrained: float
    solver: str


def solve_physical(A: np.ndarray, b: np.ndarray, names: Sequence[str], *, links: Sequence[LinkInertia],
                   nonnegative: Sequence[str] = (), context: str = "physical") -> PhysicalSolution:
    """Least squares ``min ||A theta - b||`` with every link's pseudo-inertia ``J >= 0``.

    Parameters
    ----------
    A : ndarray, shape (n, p)
        Regressor.
    b : ndarray, shape (n,)
        Right-hand side (torques, forces).
    names : sequence of str, length p
        Parameter names.
    links : sequence of LinkInertia
        The links whose inertial parameters are among ``names`` (Wensing et al. 2018).
    nonnegative : sequence of str
        Parameters constrained ``>= 0`` (viscous and Coulomb friction, stiffness).
    context : str
        Prefix of error messages.

    Returns
    -------
    PhysicalSolution

    Raises
    ------
    OptionError
        A link or ``nonnegative`` names a parameter that is not in ``names``.
    IdentificationError
        Fewer equations than parameters, or the solver fails.
    """
    A = np.asarray(A, float)
    b = np.asarray(b, float)
    names = list(names)
    bad = sorted(set(nonnegative) - set(names))
    if bad:
        raise OptionError(f"{context}: nonnegative names unknown parameter(s) {bad} (unknowns: {', '.join(names)})")
    lmis = [(lk.name, np.zeros((4, 4)), _basis(lk, names, context)) for lk in links]
    theta, theta_ols, solver = _sdp(A, b, names, lmis, {nm: 0.0 for nm in nonnegative}, {}, context)
    eig_u = consistency(theta_ols, names, links, context=context)
    eig_c = consistency(theta, names, links, context=context)
    neg = tuple(nm for nm in nonnegative if theta_ols[names.index(nm)] < 0)
    ok = all(v >= 0 for v in eig_u.values()) and not neg
    scale = max(max((abs(v) for v in eig_u.values()), default=1.0), 1e-300)
    active = [lk.name for lk in links if eig_c[lk.name] <= 1e-6 * scale]
    active += [nm for nm in nonnegative if theta[names.index(nm)] <= 1e-9 * max(abs(theta_ols[names.index(nm)]),
                                                                                  1e-300)]
    cost = float(np.sum((A @ theta - b) ** 2))
    cost_u = float(np.sum((A @ theta_ols - b) ** 2))
    return PhysicalSolution(theta, theta_ols, eig_c, eig_u, ok, neg, tuple(active), cost, cost_u, solver)


def _sdp(A: np.ndarray, b: np.ndarray, names: list[str], lmis: Sequence[tuple[str, np.ndarray, list]],
         lower: Mapping[str, float], upper: Mapping[str, float], context: str
         ) -> tuple[np.ndarray, np.ndarray, str]:
    """``min ||A theta - b||^2`` s.t. ``M0_l + sum_j theta_j E_lj >= 0`` for every ``(label, M0_l,
    [(j, E_lj)])`` of ``lmis`` and ``lower <= theta <= upper``; returns (theta, OLS theta, solver).

    Column-scaled and QR-reduced (a p x p problem, independent of the number of rows);
    Clarabel, SCS as fallback."""
    import cvxpy as cp

    n, p = A.shape
    if n <= p:
        raise IdentificationError(f"{context}: {n} equations for {p} parameters; select more samples")
    s = np.linalg.norm(A, axis=0)
    s = np.where(s > 0, s, 1.0)
    Q, R = np.linalg.qr(A / s)
    c = Q.T @ b
    theta_ols = np.linalg.lstsq(A / s, b, rcond=None)[0] / s
    z = cp.Variable(p)
    cons = []
    for _, M0, basis in lmis:
        if not basis:
            continue
        M = M0 + sum(cp.multiply(z[j] / s[j], E) for j, E in basis)
        cons.append((M + M.T) / 2 >> 0)
    for nm, v in lower.items():
        if v is not None and np.isfinite(v):
            cons.append(z[names.index(nm)] >= v * s[names.index(nm)])
    for nm, v in upper.items():
        if v is not None and np.isfinite(v):
            cons.append(z[names.index(nm)] <= v * s[names.index(nm)])
    prob = cp.Problem(cp.Minimize(cp.sum_squares(R @ z - c)), cons)
    solver = "CLARABEL"
    try:
        prob.solve(solver=cp.CLARABEL)
    except (cp.error.SolverError, ValueError):  # pragma: no cover - fallback solver
        solver = "SCS"
        prob.solve(solver=cp.SCS, eps=1e-9)
    if z.value is None or prob.status not in ("optimal", "optimal_inaccurate"):
        raise IdentificationError(f"{context}: the semidefinite least squares failed (status {prob.status})")
    return np.asarray(z.value, float) / s, theta_ols, solver


@dataclass(frozen=True, eq=False)
class MassMatrixLMI:
    """``M(q_k) = offset[k] + sum_j theta_j basis[k, j]`` at the grid poses ``q_k``.

    Attributes
    ----------
    poses : list of dict
        The grid (signal -> angle [rad]); poses with the same matrices are kept once.
    offset : ndarray, shape (K, k, k)
        Contribution of the parameters that are not unknowns (known, fixed values).
    basis : ndarray, shape (K, p, k, k)
        Matrices multiplying each unknown.
    names : tuple of str
        The unknowns, length p.
    """

    poses: list
    offset: np.ndarray
    basis: np.ndarray
    names: tuple[str, ...]

    def min_eig(self, theta: np.ndarray) -> tuple[float, dict]:
        """Smallest eigenvalue of ``M(q)`` over the grid [kg m^2 scale] and the pose where it is."""
        M = self.offset + np.einsum("j,kjab->kab", np.asarray(theta, float), self.basis)
        ev = np.linalg.eigvalsh(M)[:, 0]
        k = int(np.argmin(ev))
        return float(ev[k]), dict(self.poses[k])


def mass_matrix_lmis(model, names: Sequence[str], values: Mapping[str, float] | None = None, *,
                     constants: Mapping[str, float] | None = None, grid: int = 9) -> MassMatrixLMI | None:
    """The LMIs ``M(q) >= 0`` of a model's declared mass matrix on a grid of poses.

    Parameters
    ----------
    model : flexid.regressors.RegressorModel
        With ``mass_matrix`` declared (else None is returned).
    names : sequence of str, length p
        The unknowns.
    values : mapping of str to float, optional
        Values of the other parameters (known from earlier stages, fixed); parameters in
        neither (neglected) are 0.
    constants : mapping of str to float, optional
        Overrides of the model constants.
    grid : int
        Points per pose signal over ``[-pi, pi]`` rad (odd: 0 and pi are on it).

    Returns
    -------
    MassMatrixLMI or None
        None when the model declares no mass matrix or no unknown enters it.
    """
    mm = getattr(model, "mass_matrix", None)
    if mm is None:
        return None
    names = list(names)
    vals = dict(values or {})
    other = [n for n in vals if n not in names]
    axes = np.linspace(-np.pi, np.pi, int(grid))
    mesh = np.meshgrid(*([axes] * len(mm.pose)), indexing="ij")
    poses, off, bas, seen = [], [], [], []
    for pt in zip(*(g.ravel() for g in mesh)):
        pose = dict(zip(mm.pose, (float(x) for x in pt)))
        B = model.mass_matrix_basis(pose, names + other, constants=constants)
        O = np.einsum("j,jab->ab", np.array([vals[n] for n in other], float), B[len(names):]) if other \
            else np.zeros(B.shape[1:])
        key = np.concatenate([O.ravel(), B[:len(names)].ravel()])
        if any(np.allclose(key, k2, rtol=1e-12, atol=1e-12) for k2 in seen):
            continue
        seen.append(key)
        poses.append(pose)
        off.append(O)
        bas.append(B[:len(names)])
    basis = np.array(bas)
    if not np.any(basis):
        return None
    return MassMatrixLMI(poses, np.array(off), basis, tuple(names))


def solve_mass_matrix(A: np.ndarray, b: np.ndarray, lmi: MassMatrixLMI, *, lower: Mapping[str, float] | None = None,
                      upper: Mapping[str, float] | None = None, context: str = "physical") -> PhysicalSolution:
    """Least squares ``min ||A theta - b||`` with ``M(q) >= 0`` at every grid pose and box bounds.

    Parameters
    ----------
    A : ndarray, shape (n, p)
        Regressor (rows already weighted).
    b : ndarray, shape (n,)
    lmi : MassMatrixLMI
        From :func:`mass_matrix_lmis` (its ``names`` are the columns of ``A``).
    lower, upper : mapping of str to float, optional
        Bounds (friction and stiffness ``>= 0``: the model parameters' ``lower``).
    context : str
        Prefix of error messages.

    Returns
    -------
    PhysicalSolution
        ``min_eig`` / ``min_eig_unconstrained``: ``{"mass_matrix": smallest eigenvalue of
        M(q) over the grid}``; ``active`` lists ``"mass_matrix"`` when it is 0 at the
        estimate and the parameters at a bound.

    Raises
    ------
    OptionError
        A bound names a parameter that is not an unknown, or an empty bound.
    IdentificationError
        Fewer equations than parameters, or the solver fails.
    """
    A = np.asarray(A, float)
    b = np.asarray(b, float)
    names = list(lmi.names)
    lower, upper = dict(lower or {}), dict(upper or {})
    bad = sorted((set(lower) | set(upper)) - set(names))
    if bad:
        raise OptionError(f"{context}: bounds on unknown parameter(s) {bad} (unknowns: {', '.join(names)})")
    for nm in set(lower) & set(upper):
        if lower[nm] is not None and upper[nm] is not None and lower[nm] > upper[nm]:
            raise OptionError(f"{context}: bounds of '{nm}' are empty (lower {lower[nm]} > upper {upper[nm]})")
    lmis = [(f"pose {k}", lmi.offset[k], [(j, lmi.basis[k, j]) for j in range(len(names)) if np.any(lmi.basis[k, j])])
            for k in range(len(lmi.poses))]
    theta, theta_ols, solver = _sdp(A, b, names, lmis, lower, upper, context)
    e_u, _ = lmi.min_eig(theta_ols)
    e_c, _ = lmi.min_eig(theta)
    scale = float(np.max(np.abs(np.linalg.eigvalsh(lmi.offset + np.einsum("j,kjab->kab", theta_ols, lmi.basis)))))
    neg = tuple(nm for nm in names if (lower.get(nm) is not None and theta_ols[names.index(nm)] < lower[nm])
                or (upper.get(nm) is not None and theta_ols[names.index(nm)] > upper[nm]))
    active = ["mass_matrix"] if e_c <= 1e-6 * max(scale, 1e-300) else []
    for nm in names:
        j = names.index(nm)
        for bnd in (lower.get(nm), upper.get(nm)):
            if bnd is not None and abs(theta[j] - bnd) <= 1e-7 * max(abs(theta_ols[j]), abs(bnd), 1e-300) \
                    and nm not in active:
                active.append(nm)
    cost = float(np.sum((A @ theta - b) ** 2))
    cost_u = float(np.sum((A @ theta_ols - b) ** 2))
    return PhysicalSolution(theta, theta_ols, {"mass_matrix": e_c}, {"mass_matrix": e_u}, e_u >= 0 and not neg, neg,
                            tuple(active), cost, cost_u, solver)
