"""Subspace state-space identification, prediction-error refinement and modal parameters.

The model is the innovation form (Van Overschee & De Moor 1996, eq. 1.5-1.6)::

    x(k+1) = A x(k) + B u(k) + K e(k)
    y(k)   = C x(k) + D u(k) + e(k),        E[e e^T] = Lambda

with ``m`` inputs, ``p`` outputs and ``n`` states, fitted to one experiment or several
stacked (no Hankel column and no predictor run crosses an experiment boundary).

Subspace step (:func:`fit_subspace`)
------------------------------------
Per-channel means are removed and channels scaled to unit RMS. With the horizon ``i``
(past = future = ``i`` block rows), the block Hankel matrices ``U_p, U_f, Y_p, Y_f``
(VODM eq. 2.1-2.3) are stacked as ``H = [U_f; W_p; Y_f]`` with ``W_p = [U_p; Y_p]`` and
reduced by one LQ decomposition ``H = L Q^T`` (the Cholesky factor of ``H H^T``, whose
blocks are lagged products of the data, :func:`_hankel_gram`; so no ``2i(m+p) x N`` matrix
is held). With the blocks ``L_ij`` of ``L`` the three methods are one
weighted SVD ``W1 O W2 = U S V^T`` (the unifying theorem, VODM Theorem 12):

* ``"n4sid"`` (VODM 1996, sec. 2.3.1): ``W1 = I``, ``W2 = I``: the oblique projection
  ``O_i = Y_f /_{U_f} W_p = L32 L22^+ [L21 L22] Q^T``;
* ``"moesp"`` (Verhaegen 1994, PO-MOESP): ``W1 = I``, ``W2 = Pi_{U_f}^perp``: ``L32``;
* ``"cva"`` (Larimore 1990): ``W1 = (Y_f Pi^perp Y_f^T)^(-1/2)``, ``W2 = Pi^perp``:
  ``W1 L32``; its singular values are the canonical correlations of past and future.

The extended observability matrix is ``Gamma_i = W1^-1 U_1 S_1^(1/2)``; ``C`` is its first
block row and ``A = Gamma_up^+ Gamma_down`` (shift invariance, VODM eq. 2.41). ``B``, ``D``
and one initial state per experiment follow by linear least squares on the output-error
equation ``y(k) = C A^k x0 + sum C A^(k-1-l) B u(l) + D u(k)`` (consistent in open loop;
MATLAB's ``n4sid`` does the same). ``K`` and ``Lambda`` follow by Durbin's two-stage method:
a long vector AR model of the output-error residual ``v`` gives innovations ``e^``, and
``v(k) - e^(k) = sum C A^(k-1-l) K e^(l)`` is linear in ``K``; ``Lambda`` is the covariance
of the final predictor's residuals.

Order rule (stated once, :func:`order_by_gap`): without ``order`` the model order is the
``n >= 2`` in the candidate range with the largest gap ``log(s_n / s_(n+1))`` of the
singular values (``n = 1`` holds no resonance, and a dominant first singular value, as of
a low-frequency mode, would otherwise always win).

Refinement (:func:`refine_pem`)
-------------------------------
The model is brought to the real modal (block-diagonal) form: one block ``[[a, b], [-b, a]]``
per complex pole pair ``a +- jb`` (z-plane), one ``[lambda]`` per real pole, each mode's
state scaled so that its mode shape is 1 at a reference output (that entry of ``C`` is
fixed, which removes the similarity freedom and keeps the Jacobian full rank). The free
parameters (poles, ``B``, the remaining ``C``, ``D`` if ``feedthrough``, ``K`` under the
innovation criterion, one ``x0`` per experiment) minimise the sum of squared residuals,
each output weighted by the inverse of its residual RMS, with
:func:`scipy.optimize.least_squares`:

* ``"output_error"``: ``y - y_sim`` (the model simulated from ``x0``; ``K`` is kept);
* ``"innovation"``: the one-step predictor residual ``y - y^(k|k-1)`` of the innovation form.

The parameter covariance is the robust (sandwich) covariance ``H^-1 M H^-1`` with
``H = J^T J`` (``J`` the Jacobian of the weighted residuals at the optimum) and
``M = sum_k sum_l j(k)^T R(l - k) j(l)``, ``R`` the residual autocovariance over ``|tau| <= L``
lags with a flat-top lag window (:func:`_robust_cov`; Ljung 1999, sec. 9.2, for the
asymptotic covariance of a prediction-error estimate under a wrong noise model). With white
residuals it equals the classical ``s^2 (J^T J)^-1`` (Ljung eq. 9.18-9.19); when the
residuals are coloured (the output-error criterion with a coloured disturbance, e.g. noise
on measured torques passing through the plant) the classical one is too small. ``L`` is 8
time constants of the slowest mode, within ``[10, N/4]``. The natural frequency, damping and
mode shapes have delta-method standard errors from it.

Modal parameters
----------------
For a pole ``lambda`` and eigenvector ``v``: ``s = log(lambda)/dt``, natural frequency
``|s| / 2 pi`` [Hz], damping ``-Re s / |s|``, mode shape ``C v`` normalised to 1 at the
reference output. The modal assurance criterion is
``MAC = |phi_a^H phi_b|^2 / ((phi_a^H phi_a)(phi_b^H phi_b))`` (Allemang 2003).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import sys
import warnings
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from scipy import linalg as sla
from scipy import optimize
from scipy.signal import lfilter

from flexid.data.model import Experiment, Recording, common_sample_rate, resolve_experiments, same_rate
from flexid.errors import FlexidWarning, IdentificationError, NotFoundError, OptionError, check_int
from flexid.identify.options import option, takes_options
from flexid.lti import Mode, StateSpace, TransferFunction
from flexid.lti.models import wn_zeta_gradients
from flexid.results import ABSENT, Diagnostics, ResidualDiagnostics, Result, Table, diagnostic, provenance
from flexid.signals.metrics import fit_percent, residual_tests

__all__ = ["SubspaceResult", "SubspaceDiagnostics", "SubspaceOptions", "RefinePemOptions", "Prediction", "fit_subspace", "refine_pem", "mac",
           "predict_kstep", "simulate_predict", "order_by_gap", "WEIGHTINGS", "CRITERIA"]

WEIGHTINGS = ("n4sid", "moesp", "cva")
CRITERIA = ("output_error", "innovation")
#: stabilisation criteria between consecutive orders (the usual ones of operational modal analysis)
STAB_FREQ_REL = 0.01
STAB_DAMPING_REL = 0.05
STAB_MAC_MIN = 0.98
#: a record needs at least this many Hankel columns per Hankel row
MIN_COLS_PER_ROW = 5
_CHUNK = 16384


def _order_list(v: Any) -> bool:
    """True for a non-empty sequence of integers >= 1 (not bools)."""
    if isinstance(v, (str, bytes)):
        return False
    try:
        vs = list(v)
    except TypeError:
        return False
    return bool(vs) and all(isinstance(o, numbers.Integral) and not isinstance(o, bool) and o >= 1 for o in vs)


def _is_bool(v: Any) -> bool:
    return isinstance(v, (bool, np.bool_))


@dataclass(frozen=True)
class SubspaceOptions:
    """The options of :func:`fit_subspace`: its signature and the ``ss`` batch step derive
    from them, ``flexid ss`` is checked against them (tests/meta/test_option_surface.py).
    ``result.settings`` holds them as used (``order``, ``orders`` and ``horizon`` resolved)."""

    order: int | None = option(None, "Model order [states] (default: singular-value gap).", units="states",
                               integer=True, minimum=1)
    orders: Sequence[int] | None = option(None, "Orders of the stabilisation diagram, LO:HI or a comma list.",
                                          units="states", rule="a non-empty list of integers >= 1",
                                          check=_order_list)
    horizon: int | None = option(None, "Past/future block rows [samples].", units="samples", integer=True,
                                 minimum=1)
    weighting: str = option("n4sid", "n4sid | moesp | cva.", choices=WEIGHTINGS)
    feedthrough: bool = option(False, "Estimate the direct term D.", rule="True or False", check=_is_bool)
    refine: bool = option(False, "Prediction-error refinement (gives modal standard errors).", rule="True or False",
                          check=_is_bool)
    criterion: str = option("output_error", "output_error | innovation (refinement).", choices=CRITERIA)
    predict: int = option(1, "Horizon of the k-step prediction fit [samples].", units="samples", integer=True,
                          minimum=1)
    max_lag: int = option(25, "Lags of the residual tests [samples].", units="samples", integer=True, minimum=1)


@dataclass(frozen=True)
class RefinePemOptions:
    """The options of :func:`refine_pem`: its signature derives from them and each value is
    checked once, when they are built (the refinement's share of :class:`SubspaceOptions`,
    same names, defaults and rules, plus ``max_nfev``)."""

    criterion: str = option("output_error", "output_error | innovation (refinement).", choices=CRITERIA)
    feedthrough: bool = option(False, "Estimate the direct term D.", rule="True or False", check=_is_bool)
    predict: int = option(1, "Horizon of the k-step prediction fit [samples].", units="samples", integer=True,
                          minimum=1)
    max_lag: int = option(25, "Lags of the residual tests [samples].", units="samples", integer=True, minimum=1)
    max_nfev: int | None = option(None, "Residual evaluations allowed to least_squares (default: "
                                        "20 (n_parameters + 1)).", integer=True, minimum=1)


# ----------------------------------------------------------------------------- result
@dataclass(frozen=True, repr=False)
class SubspaceDiagnostics(Diagnostics):
    """The diagnostics of :func:`fit_subspace` (``"ss"``) and :func:`refine_pem` (``"pem"``),
    stored under these keys: the subspace step's, the refinement's, each output's residual
    tests (``key[output]``) and the stability of the model."""

    hankel_columns: int = diagnostic("Columns of the block Hankel matrices, over all records [count].")
    lq_path: str = diagnostic("How the LQ factor of the Hankel data was computed.")
    pem_cost_start: float = diagnostic("Refinement cost (sum of squared weighted residuals) at the start [1].")
    pem_cost: float = diagnostic("Refinement cost at the estimate [1].")
    pem_nfev: int = diagnostic("Residual evaluations of least_squares [count].")
    pem_status: int = diagnostic("least_squares status code.")
    pem_residual_variance: float = diagnostic("Residual variance per degree of freedom [1].")
    pem_weights: list = diagnostic("Weight of each output in the cost [1/output units].")
    jacobian_rank: int = diagnostic("Rank of the refinement Jacobian [1].")
    covariance_lags: int = diagnostic("Lags of the residual autocovariance in the robust covariance [samples].")
    stderr_ratio_robust_to_white: list = diagnostic("Per pole parameter, the robust standard error over the "
                                                    "white-noise one [1].")
    n_parameters: int = diagnostic("Parameters refined [count].")
    per_output: dict = diagnostic("{output: residual tests of its one-step predictor}, stored as key[output].",
                                  per_output=ResidualDiagnostics)
    stable: bool = diagnostic("Every eigenvalue of A inside the unit circle.")


@dataclass(frozen=True, eq=False, repr=False)
class SubspaceResult(Result):
    """Result of :func:`fit_subspace` (method ``"ss"``) or :func:`refine_pem` (``"pem"``).

    ``model`` is the deterministic part ``(A, B, C, D)`` in real modal form (a discrete
    :class:`~flexid.lti.StateSpace` with state, input and output names); ``arrays["K"]``
    (n, p) and ``arrays["noise_covariance"]`` (p, p) complete the innovation form.
    ``poles`` hold the modes with delta-method standard errors (after refinement),
    ``tables["modes"]``, ``tables["mode_shapes"]``, ``tables["singular_values"]`` and
    ``tables["stabilisation"]`` the modal results; ``diagnostics`` a :class:`SubspaceDiagnostics`.
    """

    diagnostics_type = SubspaceDiagnostics
    options_type = {"ss": SubspaceOptions, "pem": RefinePemOptions}

    @property
    def ss(self) -> StateSpace:
        """The identified discrete state-space model (deterministic part)."""
        if not isinstance(self.model, StateSpace):
            raise OptionError(f"result '{self.name}': holds no state-space model")
        return self.model

    @property
    def K(self) -> np.ndarray:
        """Kalman (innovation) gain, shape (n, p)."""
        return np.asarray(self.arrays["K"], float)

    @property
    def noise_covariance(self) -> np.ndarray:
        """Innovation covariance ``Lambda``, shape (p, p) [output units^2]."""
        return np.asarray(self.arrays["noise_covariance"], float)

    def mode_shapes(self) -> np.ndarray:
        """Mode shapes at the outputs, shape (p, n_modes) complex, 1 at each mode's reference output."""
        t = self.tables["mode_shapes"]
        n_modes = max(int(r[0]) for r in t.rows) if t.rows else 0
        p = len(self.ss.outputs)
        out = np.zeros((p, n_modes), complex)
        for r in t.rows:
            out[self.ss.outputs.index(r[1]), int(r[0]) - 1] = complex(r[2], r[3])
        return out


# ----------------------------------------------------------------------------- helpers
def _names(v: Any, what: str) -> tuple[str, ...]:
    if isinstance(v, str):
        v = [v]
    try:
        names = tuple(v)
    except TypeError:
        raise OptionError(f"fit_subspace: {what} must be a signal name or a list of them, got {v!r}") from None
    if not names or not all(isinstance(s, str) for s in names):
        raise OptionError(f"fit_subspace: {what} must be one or more signal names, got {v!r}")
    if len(set(names)) != len(names):
        raise OptionError(f"fit_subspace: {what} names a signal twice: {list(names)}")
    return names


def _experiments(experiments: Any, recording: Recording | None, who: str) -> list[Experiment]:
    out = resolve_experiments(experiments, recording, who=who, whole_recording=True)
    if not out:
        raise OptionError(f"{who}: no estimation experiment given")
    return out


@dataclass(frozen=True)
class _Rec:
    name: str
    u: np.ndarray  # (N, m), mean removed
    y: np.ndarray  # (N, p), mean removed


@dataclass(frozen=True)
class _Data:
    """The data of a fit: one record per experiment (per-signal means over all of them removed)."""

    exps: tuple[Experiment, ...]
    recs: tuple[_Rec, ...]
    fs: float                 # the common sample rate [Hz]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    u_mean: np.ndarray        # (m,) removed input offsets
    y_mean: np.ndarray        # (p,) removed output offsets
    recording: Recording | None = None

    @property
    def n_short(self) -> int:
        """Samples of the shortest record."""
        return min(r.u.shape[0] for r in self.recs)

    def settings(self) -> dict[str, Any]:
        """What a result records of its data."""
        return {"experiments": [e.name for e in self.exps], "sample_rate_hz": self.fs,
                "input_offsets": self.u_mean.tolist(), "output_offsets": self.y_mean.tolist()}


def _data(exps: Sequence[Experiment], inputs: tuple[str, ...], outputs: tuple[str, ...],
          recording: Recording | None = None, *, who: str) -> _Data:
    """The records of ``exps`` for these signals, checked (present, 1-D, finite, inputs not constant;
    messages begin ``who: ``)."""
    fs = common_sample_rate(exps, who=who)
    recs = []
    for e in exps:
        cols = []
        for role, names in (("input", inputs), ("output", outputs)):
            for nm in names:
                if nm not in e.signals:
                    raise NotFoundError(f"{who}: experiment '{e.name}' has no {role} signal '{nm}' "
                                        f"(has: {', '.join(e.signals)})")
                v = np.asarray(e.signals[nm].values, float)
                if v.ndim != 1:
                    raise OptionError(f"{who}: experiment '{e.name}' signal '{nm}' must be 1-D, got shape {v.shape}")
                if not np.all(np.isfinite(v)):
                    raise IdentificationError(f"{who}: experiment '{e.name}' signal '{nm}' holds non-finite values; "
                                              f"clean or cut the record before fitting")
                cols.append(v)
        X = np.column_stack(cols)
        recs.append(_Rec(e.name, X[:, :len(inputs)], X[:, len(inputs):]))
    u_mean = np.array([np.mean(np.concatenate([r.u[:, j] for r in recs])) for j in range(len(inputs))])
    y_mean = np.array([np.mean(np.concatenate([r.y[:, j] for r in recs])) for j in range(len(outputs))])
    for j, nm in enumerate(inputs):
        if max(np.ptp(r.u[:, j]) for r in recs) == 0:
            raise IdentificationError(f"{who}: input '{nm}' is constant in every experiment: it excites nothing")
    recs = [_Rec(r.name, r.u - u_mean, r.y - y_mean) for r in recs]
    return _Data(tuple(exps), tuple(recs), fs, tuple(inputs), tuple(outputs), u_mean, y_mean, recording)


# ----------------------------------------------------------------------------- LQ of the Hankel matrix
def _hankel_blocks(recs: Sequence[_Rec], i: int, su: np.ndarray, sy: np.ndarray):
    """Chunks of ``H^T`` (rows are Hankel columns), block rows ordered ``[U_f; U_p; Y_p; Y_f]``."""
    for r in recs:
        u, y = r.u / su, r.y / sy
        j = u.shape[0] - 2 * i + 1
        for c0 in range(0, j, _CHUNK):
            c1 = min(j, c0 + _CHUNK)
            yield np.hstack([u[i + l + c0: i + l + c1] for l in range(i)] + [u[l + c0: l + c1] for l in range(i)]
                            + [y[l + c0: l + c1] for l in range(i)] + [y[i + l + c0: i + l + c1] for l in range(i)])


def _lag_products(x: np.ndarray, w: int) -> np.ndarray:
    """``S[(d, a), (e, b)] = sum_{c < j} x(c + d, a) x(c + e, b)`` for ``d, e < w``, ``j = N - w + 1``.

    The Gram matrix of the ``w``-sample windows of ``x`` (N, q), shape (w q, w q), from
    ``S_tau(0)`` (one product per lag) and ``S_tau(d + 1) = S_tau(d) - x(d) x(d + tau)^T +
    x(d + j) x(d + j + tau)^T`` (see :func:`_hankel_gram`).
    """
    q = x.shape[1]
    j = x.shape[0] - w + 1
    S = np.zeros((w, w, q, q))
    xt = np.ascontiguousarray(x.T)
    for tau in range(w):
        St = xt[:, :j] @ xt[:, tau:tau + j].T
        S[0, tau] = St
        for d in range(1, w - tau):
            St = St - np.outer(x[d - 1], x[d - 1 + tau]) + np.outer(x[d - 1 + j], x[d - 1 + j + tau])
            S[d, d + tau] = St
    for d in range(w):
        for e in range(d):
            S[d, e] = S[e, d].T
    return S.transpose(0, 2, 1, 3).reshape(w * q, w * q)


def _hankel_gram(recs: Sequence[_Rec], i: int, su: np.ndarray, sy: np.ndarray) -> np.ndarray:
    """``H H^T`` from the lagged products of the data, block rows ordered as :func:`_hankel_blocks`.

    With ``x = [u / su, y / sy]`` and ``j`` Hankel columns, every block of ``H H^T`` is a
    ``S_tau(d) = sum_{c<j} x(c + d) x(c + d + tau)^T`` (``d`` the block row's start,
    ``tau`` the lag between two block rows). ``S_tau(0)`` is one product over the record,
    ``S_tau(d + 1) = S_tau(d) - x(d) x(d + tau)^T + x(d + j) x(d + j + tau)^T`` (the window
    slides by one sample): ``O(N (m + p)^2 i)`` work instead of ``O(N (m + p)^2 i^2)`` for
    the product of the Hankel matrix with itself, the same sums up to round-off.
    """
    m, p = su.size, sy.size
    q, w = m + p, 2 * i
    full = sum(_lag_products(np.hstack([r.u / su, r.y / sy]), w) for r in recs)
    idx = np.concatenate([[(i + l) * q + a for l in range(i) for a in range(m)],
                          [l * q + a for l in range(i) for a in range(m)],
                          [l * q + m + b for l in range(i) for b in range(p)],
                          [(i + l) * q + m + b for l in range(i) for b in range(p)]])
    return full[np.ix_(idx, idx)]


def _hankel_r(recs: Sequence[_Rec], i: int, su: np.ndarray, sy: np.ndarray) -> tuple[np.ndarray, str]:
    """Upper-triangular ``R`` with ``H H^T = R^T R`` (so ``L = R^T`` of the LQ ``H = L Q^T``).

    The Gram matrix ``H H^T`` is accumulated chunk by chunk and Cholesky-factored (BLAS-3,
    no ``2i(m+p) x N`` matrix is held); when it is numerically singular (noise-free data)
    the factor comes from a chunked Householder QR of ``H^T`` instead.
    """
    G = _hankel_gram(recs, i, su, sy)
    try:
        Rc = np.linalg.cholesky(G).T
        d = np.abs(np.diag(Rc))
        if d.min() > 1e-7 * d.max():
            return Rc, "cholesky"
    except np.linalg.LinAlgError:
        pass
    R = None
    for Ht in _hankel_blocks(recs, i, su, sy):
        R = np.linalg.qr(Ht if R is None else np.vstack([R, Ht]), mode="r")
    return R, "qr"


@dataclass(frozen=True)
class _Svd:
    U: np.ndarray        # (i p, i p) left singular vectors
    s: np.ndarray        # singular values
    W1inv: np.ndarray    # (i p, i p)


def _weighted_svd(R: np.ndarray, i: int, m: int, p: int, weighting: str) -> _Svd:
    L = R.T
    q = L.shape[0]
    if q < 2 * i * (m + p):
        L = np.vstack([L, np.zeros((2 * i * (m + p) - q, L.shape[1]))])
    r1, r2 = i * m, i * (m + p)
    L21, L22 = L[r1:r1 + r2, :r1], L[r1:r1 + r2, r1:r1 + r2]
    L32, L33 = L[r1 + r2:, r1:r1 + r2], L[r1 + r2:, r1 + r2:]
    ip = i * p
    W1inv = np.eye(ip)
    if weighting == "moesp":
        M = L32
    elif weighting == "n4sid":
        M = L32 @ np.linalg.pinv(L22) @ np.hstack([L21, L22])
    else:  # cva
        Syy = L32 @ L32.T + L33 @ L33.T
        w, V = np.linalg.eigh(Syy)
        w = np.clip(w, w.max() * 1e-14, None)
        W1 = (V / np.sqrt(w)) @ V.T
        W1inv = (V * np.sqrt(w)) @ V.T
        M = W1 @ L32
    U, s, _ = np.linalg.svd(M, full_matrices=False)
    return _Svd(U, s, W1inv)


def _ac_from_svd(sv: _Svd, n: int, p: int, sy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    G = sv.W1inv @ (sv.U[:, :n] * np.sqrt(sv.s[:n]))
    A = _lstsq(G[:-p], G[p:])
    C = G[:p] * sy[:, None]
    return A, C


def order_by_gap(s: np.ndarray, orders: Sequence[int]) -> int:
    """The order ``n`` in ``orders`` with the largest gap ``log(s_n / s_(n+1))`` of the singular values.

    Parameters
    ----------
    s : ndarray, shape (q,)
        Singular values in decreasing order.
    orders : sequence of int
        Candidate orders (each ``1 <= n < q``); ``n = 1`` only when it is the sole candidate.

    Examples
    --------
    >>> order_by_gap(np.array([100.0, 10.0, 8.0, 7.0, 0.1, 0.09]), range(1, 6))
    4
    """
    ls = np.log(np.maximum(s, s[0] * 1e-300))
    cand = [n for n in orders if 1 <= n < s.size]
    if not cand:
        raise OptionError(f"order_by_gap: no candidate order in {list(orders)} below {s.size}")
    if len(cand) > 1 and cand[0] == 1:
        cand = cand[1:]  # n = 1 holds no resonance; a dominant first singular value is not an order
    return max(cand, key=lambda n: ls[n - 1] - ls[n])


# ----------------------------------------------------------------------------- simulation in modal coordinates
#: the normal-equation path of :func:`_lstsq` is taken up to this condition number of the column-scaled matrix
_GRAM_COND_MAX = 1e6


def _lstsq(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Least squares ``min |a x - b|``, tall ``a`` fast, any ``a`` by complete orthogonal factorisation.

    A tall, well-conditioned problem (``rows > 4 cols``; the column-scaled ``a`` has condition
    number ``<= 1e6``, from the eigenvalues of its Gram matrix) is solved by the normal
    equations with one step of iterative refinement on the original residual (the corrected
    semi-normal equations, Bjorck 1996, sec. 2.5: QR accuracy at these condition numbers;
    one BLAS-3 pass over ``a``). Otherwise LAPACK gelsy (QR with column pivoting, rank
    revealing); a tall problem is then first reduced by a blocked Householder QR of
    ``[a, b]`` so that gelsy runs on the small triangular system only.
    """
    q = a.shape[1]
    if a.shape[0] > 4 * q and q > 0:
        b2 = b.reshape(b.shape[0], -1)
        x = _normal_solve(a.T @ a, a.T @ b2, lambda x: a.T @ (b2 - a @ x))
        if x is not None:
            return x.reshape((q,) + b.shape[1:])
        R = np.linalg.qr(np.hstack([a, b2]), mode="r")
        x = sla.lstsq(R[:q, :q], R[:q, q:], lapack_driver="gelsy", check_finite=False)[0]
        return x.reshape((q,) + b.shape[1:])
    return sla.lstsq(a, b, lapack_driver="gelsy", check_finite=False)[0]


def _normal_solve(G: np.ndarray, atb: np.ndarray, correction) -> np.ndarray | None:
    """The normal-equation path of :func:`_lstsq` from the Gram matrix ``G = a^T a`` and ``a^T b``.

    ``correction(x)`` returns ``a^T (b - a x)`` (the refinement step). ``None`` when the
    column-scaled ``G`` is singular or its condition number exceeds ``_GRAM_COND_MAX ** 2``.
    """
    d = np.sqrt(np.diag(G))
    if not d.min() > 0:
        return None
    Gs = G / np.outer(d, d)
    w = np.linalg.eigvalsh(Gs)
    if not (w[0] > 0 and math.sqrt(w[-1] / w[0]) <= _GRAM_COND_MAX):
        return None
    cf = sla.cho_factor(Gs, check_finite=False)
    x = sla.cho_solve(cf, atb / d[:, None], check_finite=False) / d[:, None]
    x += sla.cho_solve(cf, correction(x) / d[:, None], check_finite=False) / d[:, None]
    return x


def _ar_innovations(v: np.ndarray, L: int) -> np.ndarray:
    """Residual ``e(k) = v(k) - sum_l a_l v(k - 1 - l)`` (zero for ``k < L``) of the least-squares
    vector AR(L) model of ``v`` (N, p): the lagged regressor ``[v(k-1) .. v(k-L)]`` enters only
    through its lagged products (:func:`_lag_products`) and lagged sums, never as an (N, L p) matrix."""
    N, p = v.shape
    lag = [v[L - l - 1: N - l - 1] for l in range(L)]

    def apply(x):  # Phi @ x
        out = lag[0] @ x[:p]
        for l in range(1, L):
            out += lag[l] @ x[l * p:(l + 1) * p]
        return out

    S = _lag_products(v, L + 1)
    idx = np.array([(L - 1 - l) * p + c for l in range(L) for c in range(p)])
    G, atb = S[np.ix_(idx, idx)], S[idx, L * p:(L + 1) * p]
    def correction(x):  # Phi^T (v - Phi x)
        r = v[L:] - apply(x)
        return np.vstack([lg.T @ r for lg in lag])

    coef = _normal_solve(G, atb, correction)
    if coef is None:
        Phi = np.hstack(lag)
        coef = _lstsq(Phi, v[L:])
    e = np.zeros_like(v)
    e[L:] = v[L:] - apply(coef)
    return e


def _eig(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) > 1e8:
        return None
    return lam, V, np.linalg.inv(V)


def _state_filter(lam: np.ndarray, drive: np.ndarray, z0: np.ndarray | None = None) -> np.ndarray:
    """``z_l(k) = lam_l^k z0_l + sum_{t<k} lam_l^(k-1-t) drive_l(t)``, shape (N, n) complex.

    One first-order recursive filter per pole (``scipy.signal.lfilter``, the initial
    state as its ``zi``); the second of a conjugate pair is the conjugate of the first
    when the drive is real, so only one of each pair is filtered.
    """
    out = np.empty(drive.shape, complex)
    done = np.zeros(lam.size, bool)
    for l, lm in enumerate(lam):
        if done[l]:
            continue
        zi = [0.0 if z0 is None else z0[l]]
        out[:, l] = lfilter([0.0, 1.0], [1.0, -lm], drive[:, l], zi=zi)[0]
        done[l] = True
        if lm.imag != 0:
            j = int(np.argmin(np.abs(lam - np.conj(lm)) + done * 1e300))
            if not done[j] and lam[j] == np.conj(lm):
                out[:, j] = np.conj(out[:, l])
                done[j] = True
    return out


def _powers(lam: np.ndarray, N: int) -> np.ndarray:
    """``P[k, l] = lam_l^k``, shape (N, n) complex (overflow clipped at 1e150).

    With every ``|lam| <= 1``, ``lam^(a b0 + b) = exp(a b0 log lam) exp(b log lam)`` with
    ``b0 = ceil(sqrt(N))``: ``2 sqrt(N)`` complex exponentials and one product per entry
    instead of ``N`` exponentials (the same powers to a few ulp).
    """
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        lg = np.log(lam.astype(complex))
        if N > 64 and lam.size and np.all(np.abs(lam) <= 1.0):
            b0 = math.isqrt(N - 1) + 1
            hi = np.exp(np.arange(-(-N // b0))[:, None, None] * b0 * lg)
            lo = np.exp(np.arange(b0)[None, :, None] * lg)
            P = (hi * lo).reshape(-1, lam.size)[:N]
        else:
            P = np.exp(np.arange(N)[:, None] * lg[None, :])
    P[0] = 1.0
    return np.nan_to_num(P, nan=0.0, posinf=1e150, neginf=-1e150)


def _states(A: np.ndarray, B: np.ndarray, u: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """States of ``x(k+1) = A x + B u`` from ``x(0) = x0``, shape (N, n) (modal filters, or a
    plain recursion for a defective ``A``)."""
    N = u.shape[0]
    ev = _eig(A)
    if ev is None:
        x = np.empty((N, A.shape[0]))
        xk = np.array(x0, float)
        Bu = u @ B.T
        for k in range(N):
            x[k] = xk
            xk = A @ xk + Bu[k]
        return x
    lam, V, Vi = ev
    with np.errstate(over="ignore", invalid="ignore"):
        z = _state_filter(lam, u @ (Vi @ B).T, Vi @ np.asarray(x0, complex))
        return np.real(z @ V.T)


def _simulate(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, u: np.ndarray,
              x0: np.ndarray) -> np.ndarray:
    """Output of ``x(k+1) = A x + B u, y = C x + D u`` from ``x(0) = x0``, shape (N, p)."""
    with np.errstate(over="ignore", invalid="ignore"):
        y = _states(A, B, u, x0) @ C.T + u @ D.T
    return y if np.isfinite(y).all() else np.nan_to_num(y, nan=1e150, posinf=1e150, neginf=-1e150)


def _kstep(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, X: np.ndarray, u: np.ndarray,
           steps: int) -> np.ndarray:
    """``y^(t|t-k)`` from the one-step predictor states ``X[t] = x^(t|t-1)``, shape (N, p)."""
    for _ in range(steps - 1):  # x^(t|t-j-1) = A x^(t-1|t-j-1) + B u(t-1)
        Xn = np.empty_like(X)
        Xn[0] = X[0]
        Xn[1:] = X[:-1] @ A.T + u[:-1] @ B.T
        X = Xn
    return X @ C.T + u @ D.T


def _regressors(A: np.ndarray, C: np.ndarray, u: np.ndarray, out: np.ndarray | None = None,
                wy: np.ndarray | None = None) -> np.ndarray:
    """``Phi[k, o, j, :] = d y_o(k) / d B[:, j]``: the response of output o to unit input columns, (N, p, m, n).

    ``out``: an (N, p, m, n) array (a view into a larger regression matrix) to fill;
    ``wy``: per-output weights (p,) applied to the rows.
    """
    N, m = u.shape
    n, p = A.shape[0], C.shape[0]
    ev = _eig(A)
    if out is None:
        out = np.empty((N, p, m, n))
    if ev is None:
        for j in range(m):
            Z = np.zeros((N, n, n))
            zk = np.zeros((n, n))
            for k in range(N):
                Z[k] = zk
                zk = A @ zk + np.eye(n) * u[k, j]
            out[:, :, j, :] = np.einsum("on,knl->kol", C, Z)
        if wy is not None:
            out *= wy[None, :, None, None]
        return out
    lam, V, Vi = ev
    CV = C @ V
    T = _real_map(lam, CV, Vi)
    if T is None:
        for j in range(m):
            W = _state_filter(lam, np.repeat(u[:, [j]], n, axis=1).astype(complex))
            out[:, :, j, :] = _modal_map(W, CV, Vi)
        if wy is not None:
            out *= wy[None, :, None, None]
        return out
    reps, Tm = T
    if wy is not None:
        Tm = (Tm.reshape(-1, p, n) * wy[None, :, None]).reshape(Tm.shape)
    Wri = np.empty((N, 2 * reps.size))
    for j in range(m):
        uj = u[:, j].astype(complex)
        for c, l in enumerate(reps):
            w = lfilter([0.0, 1.0], [1.0, -lam[l]], uj, zi=[0.0])[0]
            Wri[:, c], Wri[:, reps.size + c] = w.real, w.imag
        out[:, :, j, :] = (Wri @ Tm).reshape(N, p, n)
    return out


def _x0_regressor(A: np.ndarray, C: np.ndarray, N: int) -> np.ndarray:
    """``d y(k) / d x0``, shape (N, p, n)."""
    ev = _eig(A)
    if ev is None:
        out = np.empty((N, C.shape[0], A.shape[0]))
        M = C.copy()
        for k in range(N):
            out[k] = M
            M = M @ A
        return out
    lam, V, Vi = ev
    T = _real_map(lam, C @ V, Vi)
    if T is None:
        return _modal_map(_powers(lam, N), C @ V, Vi)
    P = _powers(lam[T[0]], N)
    return (np.hstack([P.real, P.imag]) @ T[1]).reshape(N, C.shape[0], A.shape[0])


def _real_map(lam: np.ndarray, CV: np.ndarray, Vi: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`_modal_map` as one real product: ``(reps, T)`` with ``_modal_map(W, CV, Vi)`` equal to
    ``[Re W[:, reps], Im W[:, reps]] @ T`` reshaped to (N, p, n) whenever the columns of ``W``
    of a conjugate pole pair are conjugate (a real drive); ``reps`` holds one pole of each pair
    (its term counted twice) and each real pole. ``None`` when a complex pole has no exact
    conjugate partner (the caller then keeps the complex map)."""
    reps, fac = [], []
    done = np.zeros(lam.size, bool)
    for l, lm in enumerate(lam):
        if done[l]:
            continue
        done[l] = True
        reps.append(l)
        fac.append(1.0)
        if lm.imag != 0:
            j = int(np.argmin(np.abs(lam - np.conj(lm)) + done * 1e300))
            if done[j] or lam[j] != np.conj(lm):
                return None
            done[j] = True
            fac[-1] = 2.0
    r = np.array(reps)
    F = (np.array(fac)[:, None, None] * CV.T[r][:, :, None] * Vi[r][:, None, :]).reshape(r.size, -1)
    return r, np.vstack([F.real, -F.imag])


def _modal_basis(lam: np.ndarray, reps: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``[Re w, Im w]`` per column of ``x`` (N, m), ``w_l = x_j / (q - lam_l)`` for ``l`` in ``reps``:
    shape (N, m 2 len(reps)), column ``j 2R + c`` (the rows of :func:`_real_map`'s ``T``)."""
    R = reps.size
    Z = np.empty((x.shape[0], x.shape[1] * 2 * R))
    for j in range(x.shape[1]):
        xj = x[:, j].astype(complex)
        for c, l in enumerate(reps):
            w = lfilter([0.0, 1.0], [1.0, -lam[l]], xj, zi=[0.0])[0]
            Z[:, j * 2 * R + c], Z[:, j * 2 * R + R + c] = w.real, w.imag
    return Z


def _structured_lstsq(parts: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> np.ndarray | None:
    """:func:`_lstsq` of the stacked rows ``M_r[k, o, :] = sum_c Z_r[k, c] F_r[c, o, :]`` against ``b_r[k, o]``.

    ``parts`` holds ``(Z_r (N_r, z_r), F_r (z_r, p, q), b_r (N_r, p))``. The normal equations
    ``G = sum_r sum_o F_ro^T (Z_r^T Z_r) F_ro`` and the refinement step need only the small
    ``Z^T Z`` and products with ``Z``: the (sum N_r p, q) matrix is never formed. ``None``
    when the problem is not tall or the normal-equation path of :func:`_lstsq` refuses it
    (the caller then builds the matrix).
    """
    q = parts[0][1].shape[2]
    if sum(b.size for _, _, b in parts) <= 4 * q:
        return None
    G = sum(np.einsum("cox,cd,doy->xy", F, Z.T @ Z, F, optimize=True) for Z, F, _ in parts)
    atb = sum(np.einsum("cox,co->x", F, Z.T @ b) for Z, F, b in parts)

    def correction(x):
        out = np.zeros(q)
        for Z, F, b in parts:
            res = b - Z @ np.einsum("cox,x->co", F, x[:, 0])
            out += np.einsum("cox,co->x", F, Z.T @ res)
        return out[:, None]

    x = _normal_solve(G, atb[:, None], correction)
    return None if x is None else x[:, 0]


def _modal_map(W: np.ndarray, CV: np.ndarray, Vi: np.ndarray) -> np.ndarray:
    """``Re sum_l W[k, l] CV[o, l] Vi[l, i]``, shape (N, p, n): modal responses back to physical states."""
    out = np.empty((W.shape[0], CV.shape[0], Vi.shape[1]))
    for o in range(CV.shape[0]):
        out[:, o, :] = np.real((W * CV[o][None, :]) @ Vi)
    return out


def _bd_unpack(theta: np.ndarray, n: int, m: int, p: int, feedthrough: bool, n_rec: int
               ) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """``B`` (n, m), ``D`` (p, m) and one ``x0`` (n,) per record from the parameter vector of :func:`_fit_bd`."""
    nb, nd = n * m, (p * m if feedthrough else 0)
    B = theta[:nb].reshape(m, n).T
    D = theta[nb:nb + nd].reshape(p, m) if feedthrough else np.zeros((p, m))
    x0 = [theta[nb + nd + ir * n: nb + nd + (ir + 1) * n] for ir in range(n_rec)]
    return B, D, x0


def _fit_bd(A: np.ndarray, C: np.ndarray, recs: Sequence[_Rec], feedthrough: bool, wy: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """B, D, one x0 per record and the output-error residuals (N, p) per record, by linear
    least squares on the output-error equation: the structured normal equations when ``A``
    is diagonalisable with conjugate pairs and the problem well conditioned, else the
    explicit regression matrix."""
    ev = _eig(A)
    T = None if ev is None else _real_map(ev[0], C @ ev[1], ev[2])
    if T is not None:
        out = _fit_bd_structured(ev[0], T, A.shape[0], recs, feedthrough, wy)
        if out is not None:
            return out
    return _fit_bd_dense(A, C, recs, feedthrough, wy)


def _fit_bd_structured(lam: np.ndarray, T: tuple[np.ndarray, np.ndarray], n: int, recs: Sequence[_Rec],
                       feedthrough: bool, wy: np.ndarray):
    """:func:`_fit_bd` from the modal responses of the inputs and powers of the poles
    (:func:`_structured_lstsq`); ``None`` when its normal equations refuse the problem."""
    p = wy.size
    m = recs[0].u.shape[1]
    nb, nd = n * m, (p * m if feedthrough else 0)
    cols = nb + nd + n * len(recs)
    reps, Tm = T
    R2 = 2 * reps.size
    Tw = Tm.reshape(R2, p, n) * wy[None, :, None]
    parts = []
    for ir, r in enumerate(recs):
        P = _powers(lam[reps], r.u.shape[0])
        Z = np.hstack([_modal_basis(lam, reps, r.u)] + ([r.u] if feedthrough else []) + [P.real, P.imag])
        F = np.zeros((Z.shape[1], p, cols))
        for j in range(m):
            F[j * R2:(j + 1) * R2, :, j * n:(j + 1) * n] = Tw
            if feedthrough:
                for o in range(p):
                    F[m * R2 + j, o, nb + o * m + j] = wy[o]
        F[Z.shape[1] - R2:, :, nb + nd + ir * n:nb + nd + (ir + 1) * n] = Tw
        parts.append((Z, F, r.y * wy[None, :]))
    theta = _structured_lstsq(parts)
    if theta is None:
        return None
    B, D, x0 = _bd_unpack(theta, n, m, p, feedthrough, len(recs))
    res = [(b - Z @ np.einsum("cox,x->co", F, theta)) / wy[None, :] for Z, F, b in parts]
    return B, D, x0, res


def _fit_bd_dense(A: np.ndarray, C: np.ndarray, recs: Sequence[_Rec], feedthrough: bool, wy: np.ndarray):
    """:func:`_fit_bd` on the explicit weighted regression matrix (filled in place) by :func:`_lstsq`."""
    n, p = A.shape[0], C.shape[0]
    m = recs[0].u.shape[1]
    nb, nd = n * m, (p * m if feedthrough else 0)
    cols = nb + nd + n * len(recs)
    sizes = [r.u.shape[0] for r in recs]
    M = np.zeros((sum(sizes) * p, cols))
    rhs = np.empty(sum(sizes) * p)
    k0 = 0
    for ir, (r, N) in enumerate(zip(recs, sizes)):
        Mr = M[k0:k0 + N * p].reshape(N, p, cols)
        _regressors(A, C, r.u, out=np.reshape(Mr[:, :, :nb], (N, p, m, n), copy=False), wy=wy)
        if feedthrough:
            for o in range(p):
                Mr[:, o, nb + o * m:nb + (o + 1) * m] = r.u * wy[o]
        Mr[:, :, nb + nd + ir * n:nb + nd + (ir + 1) * n] = _x0_regressor(A, C, N) * wy[None, :, None]
        rhs[k0:k0 + N * p] = (r.y * wy[None, :]).reshape(N * p)
        k0 += N * p
    theta = _lstsq(M, rhs)
    B, D, x0 = _bd_unpack(theta, n, m, p, feedthrough, len(recs))
    res = (rhs - M @ theta).reshape(-1, p) / wy[None, :]
    bounds = np.cumsum([0] + sizes)
    return B, D, x0, [res[a:b] for a, b in zip(bounds[:-1], bounds[1:])]


def _predictor_states(A, B, C, D, K, u: np.ndarray, y: np.ndarray, x0) -> np.ndarray:
    """One-step predictor states ``x^(t|t-1)`` of the innovation form, shape (N, n)."""
    return _states(A - K @ C, np.hstack([B - K @ D, K]), np.hstack([u, y]), x0)


def _predict_residuals(A, B, C, D, K, r: _Rec, x0, X: np.ndarray | None = None) -> np.ndarray:
    """One-step predictor residual ``y - y^(k|k-1)`` of the innovation form, shape (N, p).

    ``X``: the predictor states of :func:`_predictor_states` when already computed.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        if X is None:
            X = _predictor_states(A, B, C, D, K, r.u, r.y, x0)
        e = r.y - X @ C.T - r.u @ D.T
    return e if np.isfinite(e).all() else np.nan_to_num(e, nan=1e150, posinf=1e150, neginf=-1e150)


def _fit_k(A, B, C, D, recs, x0s, ar_order: int, wy: np.ndarray,
           residuals: Sequence[np.ndarray] | None = None) -> tuple[np.ndarray, list[str]]:
    """K by Durbin's two-stage method (see the module docstring).

    ``residuals``: the output-error residuals ``y - y_sim`` per record when already known
    (from :func:`_fit_bd`); otherwise (or where not finite) the model is simulated.
    """
    notes: list[str] = []
    n, p = A.shape[0], C.shape[0]
    rows, rhs = [], []
    for ir, (r, x0) in enumerate(zip(recs, x0s)):
        v = None if residuals is None else residuals[ir]
        if v is None or not np.isfinite(v).all():
            v = r.y - _simulate(A, B, C, D, r.u, x0)
        if np.sqrt(np.mean(v ** 2)) <= 1e-6 * np.sqrt(np.mean(r.y ** 2)):
            continue  # noise-free record (residual 120 dB below the output): nothing to model
        L = ar_order
        N = v.shape[0]
        if N <= 4 * L * p:
            continue
        e = _ar_innovations(v, L)
        rows.append((e, L))
        rhs.append(((v - e)[L:] * wy[None, :]))
    if not rows:
        if any(r.y.shape[0] <= 4 * ar_order * p for r in recs):
            notes.append("records too short for the noise model: K = 0")
        return np.zeros((n, p)), notes
    ev = _eig(A)
    T = None if ev is None else _real_map(ev[0], C @ ev[1], ev[2])
    theta = None
    if T is not None:  # structured regressors (see _fit_bd)
        reps, Tm = T
        R2 = 2 * reps.size
        Tw = Tm.reshape(R2, p, n) * wy[None, :, None]
        F = np.zeros((p * R2, p, n * p))
        for j in range(p):
            F[j * R2:(j + 1) * R2, :, j * n:(j + 1) * n] = Tw
        theta = _structured_lstsq([(_modal_basis(ev[0], reps, e)[L:], F, b) for (e, L), b in zip(rows, rhs)])
    if theta is None:
        Rg = [_regressors(A, C, e, wy=wy)[L:].reshape(-1, n * p) for e, L in rows]
        theta = _lstsq(np.vstack(Rg), np.concatenate([b.reshape(-1) for b in rhs]))
    K = theta.reshape(p, n).T
    rho = np.max(np.abs(np.linalg.eigvals(A - K @ C))) if n else 0.0
    if rho >= 1.0:
        notes.append(f"the estimated predictor A - K C was unstable (spectral radius {rho:.4g}); K set to 0")
        K = np.zeros((n, p))
    return K, notes


# ----------------------------------------------------------------------------- modal form
@dataclass(frozen=True)
class _Modal:
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    K: np.ndarray
    x0: tuple[np.ndarray, ...]
    blocks: tuple[tuple[int, int], ...]   # (first state, size 1 or 2)
    refs: tuple[int, ...]                 # reference output per block


def _to_modal(A, B, C, D, K, x0s, dt: float) -> _Modal:
    """Real modal form, modes sorted by natural frequency, each shape 1 at its largest output."""
    lam, V = np.linalg.eig(A)
    s = np.log(lam.astype(complex)) / dt
    order = np.argsort(np.abs(s))
    cols, blocks, refs = [], [], []
    used = np.zeros(lam.size, bool)
    for k in order:
        if used[k]:
            continue
        used[k] = True
        v = V[:, k]
        if abs(lam[k].imag) > 1e-9 * max(1.0, abs(lam[k])):
            free = np.flatnonzero(~used)
            if free.size:  # the conjugate partner
                used[free[np.argmin(np.abs(lam[free] - np.conj(lam[k])))]] = True
            if lam[k].imag < 0:
                v = np.conj(v)
            phi = C @ v
            ref = int(np.argmax(np.abs(phi)))
            v = v / phi[ref]
            blocks.append((len(cols), 2))
            cols += [v.real, v.imag]
        else:
            v = v.real
            phi = C @ v
            ref = int(np.argmax(np.abs(phi)))
            v = v / phi[ref]
            blocks.append((len(cols), 1))
            cols.append(v)
        refs.append(ref)
    T = np.column_stack(cols) if cols else np.zeros((0, 0))
    Ti = np.linalg.inv(T)
    Am = Ti @ A @ T
    for (i0, sz) in blocks:  # clean round-off outside the blocks
        blk = Am[i0:i0 + sz, i0:i0 + sz].copy()
        Am[i0:i0 + sz, :] = 0.0
        Am[i0:i0 + sz, i0:i0 + sz] = blk
    return _Modal(Am, Ti @ B, C @ T, D.copy(), Ti @ K, tuple(Ti @ x for x in x0s), tuple(blocks), tuple(refs))


@dataclass
class _Layout:
    """Free parameters of the modal form: names, packing and unpacking."""

    md: _Modal
    feedthrough: bool
    with_k: bool
    n_rec: int

    def __post_init__(self):
        n, m = self.md.B.shape
        p = self.md.C.shape[0]
        self.n, self.m, self.p = n, m, p
        cfree = np.ones((p, n), bool)
        for (i0, sz), ref in zip(self.md.blocks, self.md.refs):
            cfree[ref, i0:i0 + sz] = False
        self.cfree = cfree

    def pack(self, md: _Modal) -> np.ndarray:
        poles = []
        for i0, sz in md.blocks:
            poles += [md.A[i0, i0], md.A[i0, i0 + 1]] if sz == 2 else [md.A[i0, i0]]
        parts = [np.array(poles), md.B.ravel(), md.C[self.cfree]]
        if self.feedthrough:
            parts.append(md.D.ravel())
        if self.with_k:
            parts.append(md.K.ravel())
        parts += list(md.x0)
        return np.concatenate(parts)

    def unpack(self, th: np.ndarray):
        n, m, p = self.n, self.m, self.p
        A = np.zeros((n, n))
        k = 0
        for i0, sz in self.md.blocks:
            if sz == 2:
                a, b = th[k], th[k + 1]
                A[i0:i0 + 2, i0:i0 + 2] = [[a, b], [-b, a]]
                k += 2
            else:
                A[i0, i0] = th[k]
                k += 1
        B = th[k:k + n * m].reshape(n, m)
        k += n * m
        C = self.md.C.copy()
        nc = int(self.cfree.sum())
        C[self.cfree] = th[k:k + nc]
        k += nc
        D = self.md.D
        if self.feedthrough:
            D = th[k:k + p * m].reshape(p, m)
            k += p * m
        K = self.md.K
        if self.with_k:
            K = th[k:k + n * p].reshape(n, p)
            k += n * p
        x0 = [th[k + r * n: k + (r + 1) * n] for r in range(self.n_rec)]
        return A, B, C, D, K, x0

    def names(self, states, inputs, outputs, recs) -> tuple[list[str], list[str]]:
        names, units = [], []
        for b, (i0, sz) in enumerate(self.md.blocks):
            names += [f"pole{b + 1}.re", f"pole{b + 1}.im"] if sz == 2 else [f"pole{b + 1}"]
        units += ["1"] * len(names)
        names += [f"B[{s},{u}]" for s in states for u in inputs]
        names += [f"C[{o},{s}]" for io, o in enumerate(outputs) for js, s in enumerate(states) if self.cfree[io, js]]
        if self.feedthrough:
            names += [f"D[{o},{u}]" for o in outputs for u in inputs]
        if self.with_k:
            names += [f"K[{s},{o}]" for s in states for o in outputs]
        names += [f"x0[{r.name}][{s}]" for r in recs for s in states]
        units += ["1"] * (len(names) - len(units))
        return names, units


def _state_names(md: _Modal) -> tuple[str, ...]:
    out = []
    for b, (i0, sz) in enumerate(md.blocks):
        out += [f"mode{b + 1}.re", f"mode{b + 1}.im"] if sz == 2 else [f"real{b + 1}"]
    return tuple(out)


# ----------------------------------------------------------------------------- modal parameters
def _modes(md: _Modal, dt: float, cov: np.ndarray | None, outputs: Sequence[str]
           ) -> tuple[list[Mode], Table, Table]:
    modes, mrows, srows = [], [], []
    k = 0
    for b, ((i0, sz), ref) in enumerate(zip(md.blocks, md.refs)):
        if sz == 2:
            lam = complex(md.A[i0, i0], md.A[i0, i0 + 1])
            idx = [k, k + 1]
            dlam = np.array([1.0, 1j])
            phi = md.C[:, i0] + 1j * md.C[:, i0 + 1]
            k += 2
        else:
            lam = complex(md.A[i0, i0], 0.0)
            idx = [k]
            dlam = np.array([1.0 + 0j])
            phi = md.C[:, i0].astype(complex)
            k += 1
        s = np.log(lam) / dt
        wn = abs(s)
        zeta = -s.real / wn if wn > 0 else 1.0
        fse = zse = None
        if cov is not None and wn > 0:
            gw, gz = wn_zeta_gradients(s, dlam / (lam * dt))
            Ci = cov[np.ix_(idx, idx)]
            fse = math.sqrt(max(float(gw @ Ci @ gw), 0.0)) / (2 * np.pi)
            zse = math.sqrt(max(float(gz @ Ci @ gz), 0.0))
        modes.append(Mode(freq_hz=wn / (2 * np.pi), damping=float(zeta), root=lam, freq_hz_stderr=fse,
                          damping_stderr=zse))
        mrows.append((b + 1, wn / (2 * np.pi), fse, float(zeta), zse, outputs[ref]))
        for o, name in enumerate(outputs):
            srows.append((b + 1, name, float(phi[o].real), float(phi[o].imag), float(abs(phi[o])),
                          float(np.degrees(np.angle(phi[o])))))
    mt = Table(("mode", "freq_hz", "freq_hz_stderr", "damping", "damping_stderr", "reference_output"), mrows)
    st = Table(("mode", "output", "re", "im", "magnitude", "phase_deg"), srows)
    return modes, mt, st


def _shape_stderr(table: Table, layout: _Layout, cov: np.ndarray, outputs, states) -> Table:
    """Add the standard errors of the mode shapes' real and imaginary parts (they are C entries)."""
    md = layout.md
    npole = sum(sz for _, sz in md.blocks)
    base = npole + layout.n * layout.m
    cidx = -np.ones((layout.p, layout.n), int)
    cidx[layout.cfree] = base + np.arange(int(layout.cfree.sum()))
    se = np.sqrt(np.clip(np.diag(cov), 0, None))
    rows = []
    for r in table.rows:
        b = int(r[0]) - 1
        o = list(outputs).index(r[1])
        i0, sz = md.blocks[b]
        re_se = float(se[cidx[o, i0]]) if cidx[o, i0] >= 0 else 0.0
        im_se = float(se[cidx[o, i0 + 1]]) if sz == 2 and cidx[o, i0 + 1] >= 0 else 0.0
        rows.append(tuple(r) + (re_se, im_se))
    return Table(table.columns + ("re_stderr", "im_stderr"), rows)


def mac(phi_a: np.ndarray, phi_b: np.ndarray) -> np.ndarray:
    """Modal assurance criterion between two sets of mode shapes (Allemang 2003).

    Parameters
    ----------
    phi_a : array_like, shape (p,) or (p, na)
        Mode shapes (complex allowed) at the same ``p`` outputs.
    phi_b : array_like, shape (p,) or (p, nb)

    Returns
    -------
    ndarray, shape (na, nb), or float for two vectors
        ``|phi_a^H phi_b|^2 / ((phi_a^H phi_a)(phi_b^H phi_b))`` in [0, 1].

    Examples
    --------
    >>> float(mac(np.array([1.0, 2.0]), np.array([-2.0, -4.0])))
    1.0
    """
    a = np.asarray(phi_a, complex)
    b = np.asarray(phi_b, complex)
    if a.shape[0] != b.shape[0]:
        raise OptionError(f"mac: mode shapes at {a.shape[0]} and {b.shape[0]} outputs; they must share the outputs")
    vec = a.ndim == 1 and b.ndim == 1
    a2, b2 = a.reshape(a.shape[0], -1), b.reshape(b.shape[0], -1)
    num = np.abs(a2.conj().T @ b2) ** 2
    den = np.outer(np.sum(np.abs(a2) ** 2, 0), np.sum(np.abs(b2) ** 2, 0))
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(den > 0, num / den, 0.0)
    return float(out[0, 0]) if vec else out


def _stabilisation(sv: _Svd, orders: Sequence[int], p: int, sy: np.ndarray, dt: float) -> Table:
    rows = []
    prev: list[tuple[float, float, np.ndarray]] = []
    nyq = 0.5 / dt
    for n in orders:
        A, C = _ac_from_svd(sv, n, p, sy)
        lam, V = np.linalg.eig(A)
        cur = []
        for l in np.flatnonzero(lam.imag > 0):
            s = np.log(lam[l]) / dt
            f, z = abs(s) / (2 * np.pi), -s.real / abs(s)
            if not (0 < f < nyq):
                continue
            cur.append((f, z, C @ V[:, l]))
        for f, z, phi in sorted(cur, key=lambda t: t[0]):
            sf = sd = sm = False
            if prev:
                j = int(np.argmin([abs(f - g[0]) for g in prev]))
                g = prev[j]
                sf = abs(f - g[0]) <= STAB_FREQ_REL * f
                sd = abs(z - g[1]) <= STAB_DAMPING_REL * abs(z) if z != 0 else g[1] == 0
                sm = mac(phi, g[2]) >= STAB_MAC_MIN
            rows.append((int(n), float(f), float(z), bool(sf), bool(sd), bool(sm), bool(sf and sd and sm)))
        prev = cur
    return Table(("order", "freq_hz", "damping", "stable_freq", "stable_damping", "stable_shape", "stable"), rows)


# ----------------------------------------------------------------------------- prediction
def predict_kstep(model: StateSpace, K: np.ndarray, noise_covariance: np.ndarray, u: np.ndarray, y: np.ndarray,
                  steps: int = 1, *, x0: np.ndarray | None = None) -> np.ndarray:
    """k-step-ahead output prediction through the model's Kalman filter (filterpy ``KalmanFilter``).

    The innovation form is written with uncorrelated noises (``e = y - C x - D u`` substituted):
    ``x(k+1) = (A - K C) x + (B - K D) u + K y`` (no process noise), ``y = C x + D u + e``,
    ``cov(e) = Lambda``, so filterpy's filter (``F = A - K C``, ``Q = 0``, ``R = Lambda``, the
    control input ``[u; y]``) converges to the steady-state predictor. ``y^(t+k|t)`` then
    propagates the filtered state ``k - 1`` further steps with ``A``, ``B`` and the known input.

    Parameters
    ----------
    model : StateSpace
        Discrete model (A, B, C, D), shapes (n, n), (n, m), (p, n), (p, m).
    K : ndarray, shape (n, p)
        Innovation gain.
    noise_covariance : ndarray, shape (p, p)
        Innovation covariance [output units^2].
    u : ndarray, shape (N, m)
        Inputs, offsets removed as for the fit [input units].
    y : ndarray, shape (N, p)
        Outputs, offsets removed [output units].
    steps : int
        Prediction horizon ``k >= 1`` [samples].
    x0 : ndarray, shape (n,), optional
        Initial state estimate (default 0, with a large initial covariance).

    Returns
    -------
    ndarray, shape (N, p)
        ``y^(t|t-k)``; the first ``k`` samples hold the prediction from ``x0``.

    Raises
    ------
    OptionError
        ``steps`` not an integer >= 1 (``"predict_kstep: steps must be ..."``).
    """
    from filterpy.kalman import KalmanFilter

    steps = check_int("predict_kstep", "steps", steps, 1)
    A, B, C, D = model.A, model.B, model.C, model.D
    n, m = B.shape
    p = C.shape[0]
    N = u.shape[0]
    kf = KalmanFilter(dim_x=n, dim_z=p, dim_u=m + p)
    kf.F = A - K @ C
    kf.B = np.hstack([B - K @ D, K])
    kf.H = C
    kf.Q = np.zeros((n, n))
    kf.R = np.asarray(noise_covariance, float) + 1e-12 * np.eye(p) * max(np.trace(noise_covariance), 1e-300)
    kf.x = np.zeros((n, 1)) if x0 is None else np.asarray(x0, float).reshape(n, 1)
    kf.P = np.eye(n) * 1e-9  # the predictor is a deterministic recursion given y; x0 is taken as known
    xpred = np.empty((N, n))  # x^(t|t-1)
    for t in range(N):
        xpred[t] = kf.x[:, 0]
        kf.update((y[t] - D @ u[t])[:, None])
        kf.predict(u=np.concatenate([u[t], y[t]])[:, None])
        # filterpy's update moves x by its own gain, ~0 as P -> 0; the recursion F, B above
        # carries the innovation, so the state after predict is x^(t+1|t)
    return _kstep(A, B, C, D, xpred, u, steps)


@dataclass(frozen=True)
class Prediction:
    """Simulation and k-step prediction of a state-space model on one record (:func:`simulate_predict`).

    Attributes
    ----------
    y, y_sim, y_pred : ndarray, shape (N, p)
        Measured output, simulation from the fitted initial state, and the k-step-ahead
        prediction through the Kalman filter [output units, offsets included].
    x0 : ndarray, shape (n,)
        Initial state fitted to the record by least squares.
    steps : int
        The prediction horizon k [samples].
    """

    y: np.ndarray
    y_sim: np.ndarray
    y_pred: np.ndarray
    x0: np.ndarray
    steps: int


def simulate_predict(result: Result, experiment: Experiment, *, predict: int = 1) -> Prediction:
    """Simulate a state-space result on a record and predict k steps ahead (filterpy Kalman filter).

    Parameters
    ----------
    result : Result
        Holds a discrete :class:`~flexid.lti.StateSpace` ``model`` (its input and output names
        select the signals) and, for the predictor, ``arrays["K"]`` and
        ``arrays["noise_covariance"]`` (a result of :func:`fit_subspace`; without them K = 0).
    experiment : Experiment
        The record; per-signal means are removed and added back (as for the fit).
    predict : int
        Horizon k >= 1 [samples].

    Returns
    -------
    Prediction

    Raises
    ------
    OptionError
        A result without a discrete state-space model, a record at another sample rate, or
        ``predict`` not an integer >= 1 (each message begins ``"simulate_predict: "``).
    """
    predict = check_int("simulate_predict", "predict", predict, 1)
    m = result.model
    if not isinstance(m, StateSpace) or m.dt is None:
        raise OptionError(f"simulate_predict: result '{result.name}' holds no discrete state-space model")
    data = _data([experiment], tuple(m.inputs), tuple(m.outputs), who="simulate_predict")
    if not same_rate(data.fs, 1.0 / m.dt):
        raise OptionError(f"simulate_predict: experiment '{experiment.name}' is sampled at {data.fs:g} Hz, the model at "
                          f"{1 / m.dt:g} Hz")
    r = data.recs[0]
    n, p = m.A.shape[0], m.C.shape[0]
    K = np.asarray(result.arrays["K"], float) if "K" in result.arrays else np.zeros((n, p))
    Lam = np.asarray(result.arrays["noise_covariance"], float) if "noise_covariance" in result.arrays else np.eye(p)
    x0 = _fit_x0s(m.A, m.B, m.C, m.D, [r])[0]
    y_sim = _simulate(m.A, m.B, m.C, m.D, r.u, x0)
    y_pred = predict_kstep(m, K, Lam, r.u, r.y, predict, x0=x0)
    return Prediction(r.y + data.y_mean, y_sim + data.y_mean, y_pred + data.y_mean, x0, int(predict))


def _fit_x0s(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, recs: Sequence[_Rec]) -> list[np.ndarray]:
    """One initial state (n,) per record by linear least squares on the output error, the model
    kept; the outputs weighted by their inverse RMS over all records."""
    n = A.shape[0]
    wy = 1.0 / np.maximum(np.sqrt(np.mean(np.vstack([r.y for r in recs]) ** 2, axis=0)), 1e-300)
    x0s = []
    for r in recs:
        res = r.y - _simulate(A, B, C, D, r.u, np.zeros(n))
        X0 = _x0_regressor(A, C, r.u.shape[0]) * wy[None, :, None]
        x0s.append(_lstsq(X0.reshape(-1, n), (res * wy).ravel()))
    return x0s


# ----------------------------------------------------------------------------- the fit
def _fits(md: _Modal, recs, outputs, steps: int, ysims: Sequence[np.ndarray] | None = None
          ) -> tuple[dict, Table, list]:
    """Simulation and k-step fits per record and output, and the one-step predictor residuals.

    ``ysims``: the simulated outputs per record when already known (the fitted values of the
    B, D, x0 regression are the model's simulation); otherwise (or where not finite) simulated.
    """
    fit: dict[str, float] = {}
    rows = []
    sim_res, pred_res = [], []
    for ir, (r, x0) in enumerate(zip(recs, md.x0)):
        ysim = None if ysims is None else ysims[ir]
        if ysim is None or not np.isfinite(ysim).all():
            ysim = _simulate(md.A, md.B, md.C, md.D, r.u, x0)
        X = _predictor_states(md.A, md.B, md.C, md.D, md.K, r.u, r.y, x0)
        ypred = _kstep(md.A, md.B, md.C, md.D, X, r.u, steps)
        e1 = _predict_residuals(md.A, md.B, md.C, md.D, md.K, r, x0, X)
        sim_res.append(r.y - ysim)
        pred_res.append(e1)
        for o, name in enumerate(outputs):
            rows.append((r.name, name, fit_percent(r.y[:, o], ysim[:, o]), fit_percent(r.y[:, o], ypred[:, o])))
    for o, name in enumerate(outputs):
        ys = np.concatenate([r.y[:, o] for r in recs])
        fit[f"nrmse_simulation_pct[{name}]"] = fit_percent(ys, ys - np.concatenate([e[:, o] for e in sim_res]))
        yp = [row[3] for row in rows if row[1] == name]
        fit[f"nrmse_predict{steps}_pct[{name}]"] = float(np.mean(yp))
    return fit, Table(("experiment", "output", "nrmse_simulation_pct", f"nrmse_predict{steps}_pct"), rows), pred_res


def _lambda(pred_res: Sequence[np.ndarray]) -> np.ndarray:
    """``Lambda``: the covariance of the one-step predictor residuals of all records."""
    E = np.vstack(pred_res)
    return E.T @ E / E.shape[0]


@dataclass
class _Partial:
    """What a fit hands to :func:`_assemble` besides the model: the settings, diagnostics,
    tables, arrays and warnings so far (of the subspace step, or kept from an initial model)."""

    settings: dict[str, Any]
    diagnostics: dict[str, Any] = dataclasses.field(default_factory=dict)
    tables: dict[str, Table] = dataclasses.field(default_factory=dict)
    arrays: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    warnings: list[str] = dataclasses.field(default_factory=list)


def _residual_diagnostics(pred_res: Sequence[np.ndarray], data: _Data, max_lag: int) -> dict[str, ResidualDiagnostics]:
    """Whiteness and input-independence tests of the one-step predictor residuals, per output
    (``min(max_lag, N_shortest / 4)`` lags)."""
    lags = max(1, min(max_lag, min(e.shape[0] for e in pred_res) // 4))
    return {nm: ResidualDiagnostics(**residual_tests([e[:, o] for e in pred_res], [r.u[:, 0] for r in data.recs],
                                                     lags).diagnostics())
            for o, nm in enumerate(data.outputs)}


def _caller_stacklevel() -> int:
    """The ``stacklevel`` that makes a warning issued by the function calling this one point at
    the first frame outside ``flexid.identify`` (the user's call of :func:`fit_subspace` or
    :func:`refine_pem`, through the options wrapper and the refinement)."""
    f, level = sys._getframe(2), 2
    while f is not None and f.f_globals.get("__name__", "").startswith("flexid.identify"):
        f, level = f.f_back, level + 1
    return level


def _assemble(md: _Modal, data: _Data, layout: _Layout, values: np.ndarray, cov: np.ndarray | None,
              part: _Partial, *, method: str, predict: int, max_lag: int, name: str,
              ysims: Sequence[np.ndarray] | None = None) -> SubspaceResult:
    """The result of a model in modal form ``md`` on ``data``: parameters ``values`` named by
    ``layout`` (with covariance ``cov`` after refinement), modes and mode shapes, fits, ``Lambda``,
    residual tests and stability, added to ``part``; its warnings are issued."""
    dt = 1.0 / data.fs
    states = _state_names(md)
    names, units = layout.names(states, data.inputs, data.outputs, data.recs)
    modes, mt, st = _modes(md, dt, cov, data.outputs)
    if cov is not None:
        st = _shape_stderr(st, layout, cov, data.outputs, states)
    fit, ftab, pred_res = _fits(md, data.recs, data.outputs, predict, ysims)
    tables = dict(part.tables, modes=mt, mode_shapes=st, fit=ftab)
    diag = SubspaceDiagnostics(**part.diagnostics, per_output=_residual_diagnostics(pred_res, data, max_lag),
                               stable=bool(np.all(np.abs(np.linalg.eigvals(md.A)) < 1.0)))
    warn = list(part.warnings)
    if not diag.stable:
        warn.append("the identified model is unstable (a pole outside the unit circle)")
    arrays = dict(part.arrays, K=md.K, noise_covariance=_lambda(pred_res))
    model = StateSpace(md.A, md.B, md.C, md.D, dt, states, data.inputs, data.outputs)
    level = _caller_stacklevel()
    for w in warn:
        warnings.warn(f"{method}: {w}", FlexidWarning, stacklevel=level)
    return SubspaceResult(method=method, names=tuple(names), values=values, units=tuple(units), covariance=cov,
                          settings=part.settings, inputs=provenance(list(data.exps), data.recording), model=model,
                          poles=tuple(modes), fit=fit, diagnostics=diag, warnings=tuple(warn), tables=tables,
                          arrays=arrays, name=name)


def _signal_roles(input: Any, output: Any) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The input and output names (one name or a list each), no signal in both."""
    inputs, outputs = _names(input, "input"), _names(output, "output")
    if set(inputs) & set(outputs):
        raise OptionError(f"fit_subspace: {sorted(set(inputs) & set(outputs))} named as both input and output")
    return inputs, outputs


def _largest_order(order: int | None, orders: Sequence[int] | None) -> int:
    """The largest order asked for (``order`` and ``orders``), 10 when neither is given."""
    n_hi = order if order is not None else (max(orders) if orders else 10)
    if orders and order is not None:
        n_hi = max(n_hi, max(orders))
    return n_hi


def _horizon(horizon: int | None, n_hi: int, data: _Data) -> int:
    """The horizon ``i`` (block rows): given, checked against the order ``n_hi`` and the shortest
    record, or by the default rule of :func:`fit_subspace`."""
    m, p, n_short = len(data.inputs), len(data.outputs), data.n_short
    if horizon is None:
        i = max(10, math.ceil(2 * n_hi / p) + 1)
        while i > 1 and n_short - 2 * i + 1 < MIN_COLS_PER_ROW * 2 * i * (m + p):
            i -= 1
        if i * p <= n_hi:
            raise IdentificationError(f"fit_subspace: the shortest experiment has {n_short} samples: too few for order "
                                      f"{n_hi} with {m} inputs and {p} outputs; give longer records or a lower order")
        return i
    i = int(horizon)
    if i * p <= n_hi:
        raise OptionError(f"fit_subspace: horizon {i} with {p} outputs allows orders below {i * p}, got order {n_hi}; "
                          f"raise the horizon to at least {n_hi // p + 1}")
    if n_short - 2 * i + 1 < MIN_COLS_PER_ROW * 2 * i * (m + p):
        raise IdentificationError(f"fit_subspace: experiment with {n_short} samples is too short for horizon {i}: need "
                                  f"{MIN_COLS_PER_ROW * 2 * i * (m + p) + 2 * i - 1} samples; lower the horizon")
    return i


def _diagram_orders(orders: list[int] | None, i: int, p: int) -> list[int]:
    """The orders of the stabilisation diagram: given (each below ``i p``) or ``1 .. min(i p - 1, 20)``."""
    if orders is None:
        orders = list(range(1, min(i * p - 1, 20) + 1))
    if max(orders) >= i * p:
        raise OptionError(f"fit_subspace: orders up to {max(orders)} need horizon > {max(orders) // p}, horizon is {i}")
    return orders


def _channel_scales(data: _Data) -> tuple[np.ndarray, np.ndarray]:
    """Input and output RMS over all records (the channel scaling of the subspace step)."""
    su = np.sqrt(np.mean(np.vstack([r.u for r in data.recs]) ** 2, axis=0))
    sy = np.sqrt(np.mean(np.vstack([r.y for r in data.recs]) ** 2, axis=0))
    for j, nm in enumerate(data.outputs):
        if sy[j] == 0:
            raise IdentificationError(f"fit_subspace: output '{nm}' is constant in every experiment")
    return su, sy


@takes_options(SubspaceOptions)
def fit_subspace(experiments: Experiment | Sequence[Experiment | str] | Recording, *, input: str | Sequence[str],
                 output: str | Sequence[str], recording: Recording | None = None, name: str = "ss",
                 options: SubspaceOptions) -> SubspaceResult:
    """Subspace identification of a MIMO innovation-form state-space model (N4SID, MOESP, CVA).

    Parameters
    ----------
    experiments : Experiment, sequence of Experiment or names, or Recording
        Estimation data; several are stacked (Hankel columns and initial states per record).
    input, output : str or sequence of str
        Signal name(s) of ``u`` (m >= 1) and ``y`` (p >= 1), as in :func:`~flexid.identify.fit_arx`;
        every experiment holds them all and all share one sample rate [Hz].
    recording : Recording, optional
        Resolves experiment names; provenance.
    name : str
        Result name.
    order : int, optional
        Model order ``n`` [states]. Default: the largest singular-value gap within ``orders``.
    orders : sequence of int, optional
        Orders of the stabilisation diagram (and candidates for the order rule). Default
        ``1 .. min(horizon * p - 1, 20)``.
    horizon : int, optional
        Past and future block rows ``i`` [samples]. Default ``max(10, ceil(2 n_max / p) + 1)``
        with ``n_max`` the largest requested order (``order`` or ``max(orders)``, else 10),
        lowered when the shortest record has fewer than ``5 * 2 i (m + p)`` Hankel columns.
    weighting : {"n4sid", "moesp", "cva"}
        The SVD weighting (module docstring).
    feedthrough : bool
        Estimate ``D`` (default ``D = 0``: sampled physical systems have none).
    refine : bool
        Follow with :func:`refine_pem` (needed for parameter and modal standard errors).
    criterion : {"output_error", "innovation"}
        Criterion of the refinement.
    predict : int
        Horizon ``k`` [samples] of the k-step-ahead prediction fit reported beside the simulation fit.
    max_lag : int
        Lags of the residual whiteness tests [samples].

    The options after ``name`` are the fields of :class:`SubspaceOptions` (checked there).

    Returns
    -------
    SubspaceResult
        ``model`` (modal-form StateSpace with names), ``arrays["K"]``, ``arrays["noise_covariance"]``,
        ``arrays["singular_values"]``, ``poles`` and ``tables`` ``modes``, ``mode_shapes``,
        ``singular_values``, ``stabilisation``, ``fit``; ``fit`` per output
        ``nrmse_simulation_pct[y]`` and ``nrmse_predict{k}_pct[y]`` [%]; ``settings`` the
        input and output names, the options as used (order, orders and horizon resolved),
        ``order_rule``, the experiments, sample rate and removed offsets.

    Raises
    ------
    NotFoundError
        An experiment or signal that does not exist.
    OptionError
        Unknown keyword (the old ``inputs`` / ``outputs`` included: the message names
        ``input`` / ``output``), bad order, orders, horizon, weighting, criterion or sample rates.
    IdentificationError
        Too few samples for the horizon, constant inputs, non-finite samples.

    Examples
    --------
    >>> from flexid.data import Experiment
    >>> rng = np.random.default_rng(0)
    >>> u = rng.standard_normal(2000)
    >>> y = lfilter([0, 0.5], [1, -0.9], u)
    >>> e = Experiment.from_arrays({"u": u, "y": y}, units={"u": "V", "y": "rad"}, sample_rate=100.0)
    >>> r = fit_subspace(e, input="u", output="y", order=1)
    >>> round(float(r.ss.A[0, 0]), 6)
    0.9
    """
    inputs, outputs = _signal_roles(input, output)
    order = options.order
    orders = None if options.orders is None else sorted({int(o) for o in options.orders})
    data = _data(_experiments(experiments, recording, "fit_subspace"), inputs, outputs, recording, who="fit_subspace")
    m, p = len(inputs), len(outputs)
    i = _horizon(options.horizon, _largest_order(order, orders), data)
    orders = _diagram_orders(orders, i, p)
    su, sy = _channel_scales(data)
    R, lq_path = _hankel_r(data.recs, i, su, sy)
    sv = _weighted_svd(R, i, m, p, options.weighting)
    n = order if order is not None else order_by_gap(sv.s, orders)
    A, C = _ac_from_svd(sv, n, p, sy)
    wy = 1.0 / sy
    B, D, x0s, v_oe = _fit_bd(A, C, data.recs, options.feedthrough, wy)
    K, notes = _fit_k(A, B, C, D, data.recs, x0s, max(2 * i, 10), wy, v_oe)
    dt = 1.0 / data.fs
    used = dataclasses.replace(options, order=int(n), orders=[int(o) for o in orders], horizon=int(i))
    part = _Partial(
        settings={"input": list(inputs), "output": list(outputs), **dataclasses.asdict(used),
                  "order_rule": "given" if order is not None else "largest singular-value gap", **data.settings()},
        diagnostics={"hankel_columns": int(sum(r.u.shape[0] - 2 * i + 1 for r in data.recs)), "lq_path": lq_path},
        tables={"singular_values": Table(("n", "singular_value"), [(k + 1, float(v)) for k, v in enumerate(sv.s)]),
                "stabilisation": _stabilisation(sv, orders, p, sy, dt)},
        arrays={"singular_values": sv.s}, warnings=notes)
    if options.refine:
        return _refine(StateSpace(A, B, C, D, dt, (), inputs, outputs), K, data, x0s, part,
                       criterion=options.criterion, feedthrough=options.feedthrough, predict=options.predict,
                       max_lag=options.max_lag, max_nfev=None, name=name, method="ss")
    md = _to_modal(A, B, C, D, K, x0s, dt)
    layout = _Layout(md, options.feedthrough, True, len(data.recs))
    return _assemble(md, data, layout, layout.pack(md), None, part, method="ss", predict=options.predict,
                     max_lag=options.max_lag, name=name, ysims=[r.y - v for r, v in zip(data.recs, v_oe)])


def _model_parts(result: Result | StateSpace | TransferFunction):
    m = result.model if isinstance(result, Result) else result
    if isinstance(m, TransferFunction):
        if m.dt is None:
            raise OptionError("refine_pem: the model is continuous; refine a discrete model")
        m = StateSpace.controller_canonical(m)
    if not isinstance(m, StateSpace) or m.dt is None:
        raise OptionError("refine_pem: needs a discrete LTI model (ARX, IV or subspace result, TransferFunction, StateSpace)")
    K = np.asarray(result.arrays["K"], float) if isinstance(result, Result) and "K" in result.arrays \
        else np.zeros((m.A.shape[0], m.C.shape[0]))
    return m, K


@takes_options(RefinePemOptions)
def refine_pem(model: Result | StateSpace | TransferFunction, experiments: Experiment | Sequence[Experiment | str]
               | Recording, *, recording: Recording | None = None, name: str = "pem",
               options: RefinePemOptions) -> SubspaceResult:
    """Prediction-error refinement of a discrete LTI model in real modal form.

    The options are the fields of :class:`RefinePemOptions` (keyword arguments).

    Parameters
    ----------
    model : Result, StateSpace or TransferFunction
        Initial model: an ARX / IV result (SISO transfer function), a subspace result
        (its ``K`` is the start of the innovation criterion) or a model object. Its input
        and output names select the signals.
    experiments : Experiment, sequence of Experiment or names, or Recording
        Estimation data (stacked, one initial state each).
    criterion : {"output_error", "innovation"}
        Simulation error, or one-step predictor error of the innovation form (estimates K).
    feedthrough : bool
        Estimate ``D``.
    predict : int
        Horizon [samples] of the reported k-step prediction fit.
    max_lag : int
        Lags of the residual tests [samples].
    max_nfev : int, optional
        Residual evaluations allowed to ``least_squares`` (Jacobian columns included; default
        ``20 (n_parameters + 1)``, about 20 iterations).
    recording : Recording, optional
        Where experiment names are looked up.
    name : str
        Name of the result.

    Returns
    -------
    SubspaceResult
        As :func:`fit_subspace`, with ``covariance`` (robust sandwich covariance, module
        docstring) of the modal-form parameters and modal standard errors (delta method);
        ``diagnostics`` ``pem_cost_start``, ``pem_cost``, ``pem_nfev``, ``pem_status``,
        ``covariance_lags`` and ``stderr_ratio_robust_to_white`` (per pole parameter).

    Raises
    ------
    OptionError
        Unknown keyword, an option that breaks its rule (checked when :class:`RefinePemOptions`
        is built: ``refine_pem: predict must be an integer >= 1, got 0``), a model that is not
        discrete LTI.
    NotFoundError
        A model input or output missing from an experiment.
    """
    o = options
    criterion, feedthrough, predict, max_lag, max_nfev = o.criterion, o.feedthrough, o.predict, o.max_lag, o.max_nfev
    ssm, K0 = _model_parts(model)
    data = _data(_experiments(experiments, recording, "refine_pem"), tuple(ssm.inputs), tuple(ssm.outputs), recording,
                 who="refine_pem")
    if not same_rate(data.fs, 1.0 / ssm.dt):
        raise OptionError(f"refine_pem: the model is sampled at {1 / ssm.dt:g} Hz, experiment '{data.exps[0].name}' "
                          f"at {data.fs:g} Hz")
    part = _kept_from(model, ssm)
    part.settings.update(data.settings())
    return _refine(ssm, K0, data, None, part, criterion=criterion, feedthrough=feedthrough or bool(np.any(ssm.D)),
                   predict=predict, max_lag=max_lag, max_nfev=max_nfev, name=name, method="pem")


def _kept_from(model: Result | StateSpace | TransferFunction, ssm: StateSpace) -> _Partial:
    """What :func:`refine_pem` keeps of its initial model: a subspace result's settings, singular
    values, stabilisation diagram and Hankel diagnostics; else the signal names, order and model."""
    if isinstance(model, SubspaceResult):
        return _Partial(settings=dict(model.settings),
                        diagnostics={k: getattr(model.diagnostics, k) for k in ("hankel_columns", "lq_path")
                                     if getattr(model.diagnostics, k) is not ABSENT},
                        tables={k: v for k, v in model.tables.items() if k in ("singular_values", "stabilisation")},
                        arrays={k: v for k, v in model.arrays.items() if k == "singular_values"})
    return _Partial(settings={"input": list(ssm.inputs), "output": list(ssm.outputs), "order": int(ssm.A.shape[0]),
                              "initial_model": model.name if isinstance(model, Result) else type(model).__name__})


#: the residual autocovariance enters the robust covariance up to this many slowest-mode time constants
COV_LAG_TIME_CONSTANTS = 8.0


def _cov_lags(A: np.ndarray, n_short: int) -> int:
    """Lag window ``L`` [samples] of :func:`_robust_cov`: ``8 T`` with ``T = -1 / ln|lambda|`` the
    slowest mode's time constant [samples], at least 10 and at most a quarter of the shortest record."""
    rho = np.max(np.abs(np.linalg.eigvals(A))) if A.size else 0.0
    T = -1.0 / math.log(rho) if 0.0 < rho < 1.0 else (math.inf if rho >= 1.0 else 1.0)
    lo, hi = 10, max(10, n_short // 4)
    return int(min(hi, max(lo, math.ceil(COV_LAG_TIME_CONSTANTS * T)))) if math.isfinite(T) else hi


def _robust_cov(J: np.ndarray, r: np.ndarray, sizes: Sequence[int], p: int, lags: int,
                Hinv: np.ndarray) -> np.ndarray:
    """Sandwich covariance ``H^-1 M H^-1`` of a least-squares estimate with serially correlated residuals.

    ``H = J^T J``; ``M = sum_k sum_l j(k)^T R(l - k) j(l)`` with ``j(k)`` the ``p`` Jacobian rows
    of sample ``k`` and ``R(tau) = E[r(k) r(k + tau)^T]`` (p x p) the residual autocovariance,
    estimated from the residuals of all records for ``|tau| <= lags`` and tapered by a flat-top
    (trapezoid) lag window: 1 up to ``lags / 2``, falling linearly to 0 at ``lags`` (a
    heteroscedasticity-and-autocorrelation-consistent estimate, Newey & West 1987; the
    trapezoid: Politis & Romano 1995). ``M`` is evaluated exactly in the frequency domain,
    ``M = (1 / Nf) sum_w J(w)^H Phi(w) J(w)`` on an FFT grid of ``Nf >= N + lags`` points (no
    circular wrap), each ``Phi(w)`` clipped to positive semi-definite so that ``M`` is.
    """
    offs = np.cumsum([0] + [n * p for n in sizes])
    E = [r[offs[i]:offs[i + 1]].reshape(-1, p) for i in range(len(sizes))]
    nf = [int(2 ** math.ceil(math.log2(n + lags + 1))) for n in sizes]
    Rt = np.zeros((lags + 1, p, p))  # Rt[tau] = sum_k e(k) e(k + tau)^T / N_total
    for e, f in zip(E, nf):
        F = np.fft.rfft(e, n=f, axis=0)
        Rt += np.fft.irfft(np.conj(F)[:, :, None] * F[:, None, :], n=f, axis=0)[:lags + 1]
    Rt *= r.size / ((r.size // p) * max(r.size - J.shape[1], 1))  # per sample, degrees of freedom corrected
    tau = np.arange(lags + 1)
    w = np.clip(2.0 * (1.0 - tau / lags), 0.0, 1.0) if lags > 0 else np.ones(1)
    M = np.zeros((J.shape[1], J.shape[1]))
    for i, (n, f) in enumerate(zip(sizes, nf)):
        # Phi(w) = sum_tau R(tau)^T e^{-i w tau} (R(-tau) = R(tau)^T), so that the grid average gives R(l - k)
        seq = np.zeros((f, p, p))
        seq[:lags + 1] = w[:, None, None] * np.transpose(Rt, (0, 2, 1))
        seq[f - lags:] = (w[1:, None, None] * Rt[1:])[::-1]
        Phi = np.fft.rfft(seq, axis=0)
        Phi = 0.5 * (Phi + np.conj(np.transpose(Phi, (0, 2, 1))))
        ev, V = np.linalg.eigh(Phi)
        Phi = (V * np.clip(ev, 0.0, None)[:, None, :]) @ np.conj(np.transpose(V, (0, 2, 1)))
        Jf = np.fft.rfft(J[offs[i]:offs[i + 1]].reshape(n, p, -1), n=f, axis=0)  # (f/2+1, p, q)
        wt = np.full(Jf.shape[0], 2.0)
        wt[0] = 1.0
        if f % 2 == 0:
            wt[-1] = 1.0
        X = (Phi @ Jf) * wt[:, None, None]
        q = Jf.shape[2]
        M += np.real(np.conj(Jf).reshape(-1, q).T @ X.reshape(-1, q)) / f
    return Hinv @ M @ Hinv


def _se_ratio(cov: np.ndarray, cov_white: np.ndarray, layout: "_Layout") -> list[float]:
    """Per pole parameter, the robust standard error over the white-noise one ``s (J^T J)^-1/2``."""
    npole = sum(sz for _, sz in layout.md.blocks)
    d, w = np.diag(cov)[:npole], np.diag(cov_white)[:npole]
    return [float(math.sqrt(a / b)) if b > 0 else float("nan") for a, b in zip(d, w)]


def _refine(ssm: StateSpace, K0: np.ndarray, data: _Data, x0s: Sequence[np.ndarray] | None, part: _Partial, *,
            criterion: str, feedthrough: bool, predict: int, max_lag: int, max_nfev: int | None, name: str,
            method: str) -> SubspaceResult:
    """The least-squares refinement shared by :func:`refine_pem` and ``fit_subspace(refine=True)``:
    the model ``ssm`` (with ``K0``, and initial states ``x0s`` or fitted here) in real modal form,
    minimised, its robust covariance, then :func:`_assemble`."""
    A, B, C, D = ssm.A, ssm.B, ssm.C, ssm.D
    with_k = criterion == "innovation"
    if x0s is None:  # initial states for these records by least squares, the model kept
        x0s = _fit_x0s(A, B, C, D, data.recs)
    md = _to_modal(A, B, C, D, K0, x0s, 1.0 / data.fs)
    layout = _Layout(md, feedthrough, with_k, len(data.recs))
    best = _minimise(_pem_residuals(layout, data.recs, with_k), layout.pack(md), len(data.outputs), max_nfev)
    sol = best.sol
    th, r_ = sol.x, sol.fun
    A1, B1, C1, D1, K1, x01 = layout.unpack(th)
    cv = _covariance(sol.jac, r_, A1, data)
    md1 = _Modal(A1, B1, C1, D1, K1, tuple(x01), md.blocks, md.refs)
    warn = list(part.warnings)
    if cv.rank < th.size:
        warn.append(f"the refinement Jacobian has rank {cv.rank} for {th.size} parameters; "
                    f"the covariance is a pseudo-inverse (order too high?)")
    if not sol.success:
        warn.append(f"least_squares stopped without converging: {sol.message}")
    settings = dict(part.settings, refine=True, criterion=criterion, feedthrough=bool(feedthrough),
                    predict=int(predict), max_lag=int(max_lag), **({"max_nfev": max_nfev} if method == "pem" else {}),
                    modal_stderr=f"delta method from the robust (sandwich) covariance of the least-squares estimate: "
                                 f"Jacobian and residual autocovariance up to {cv.lags} lags")
    diag = dict(part.diagnostics, pem_cost_start=best.cost_start, pem_cost=float(r_ @ r_), pem_nfev=int(sol.nfev),
                pem_status=int(sol.status), pem_residual_variance=cv.s2, pem_weights=best.weights.tolist(),
                jacobian_rank=cv.rank, covariance_lags=int(cv.lags),
                stderr_ratio_robust_to_white=_se_ratio(cv.cov, cv.white, layout), n_parameters=int(th.size))
    return _assemble(md1, data, layout, th, cv.cov, _Partial(settings, diag, part.tables, part.arrays, warn),
                     method=method, predict=predict, max_lag=max_lag, name=name)


def _pem_residuals(layout: _Layout, recs: Sequence[_Rec], with_k: bool):
    """``residuals(theta, wy)``: the weighted residuals of all records, stacked (simulation error,
    or one-step predictor error when ``with_k``), for the parameters ``theta`` of ``layout``."""
    def residuals(th: np.ndarray, wy: np.ndarray) -> np.ndarray:
        A_, B_, C_, D_, K_, x0_ = layout.unpack(th)
        out = []
        for r, x0 in zip(recs, x0_):
            if with_k:
                e = _predict_residuals(A_, B_, C_, D_, K_, r, x0)
            else:
                e = r.y - _simulate(A_, B_, C_, D_, r.u, x0)
            out.append((e * wy[None, :]).ravel())
        return np.concatenate(out)

    return residuals


@dataclass(frozen=True)
class _Minimum:
    sol: Any                 # scipy.optimize.OptimizeResult of the last least_squares run
    weights: np.ndarray      # (p,) the output weights it used
    cost_start: float        # weighted cost at the start


def _minimise(residuals, th0: np.ndarray, p: int, max_nfev: int | None) -> _Minimum:
    """Levenberg-Marquardt from ``th0``, each output weighted by the inverse of its residual RMS,
    re-weighted once with the refined residuals (``20 (n_parameters + 1)`` evaluations by default)."""
    res0 = residuals(th0, np.ones(p)).reshape(-1, p)
    wy = 1.0 / np.maximum(np.sqrt(np.mean(res0 ** 2, axis=0)), 1e-300)
    cost0 = float(np.sum(residuals(th0, wy) ** 2))
    sol = None
    for _ in range(2):  # re-weight once with the refined residual RMS
        sol = optimize.least_squares(residuals, th0 if sol is None else sol.x, args=(wy,), x_scale="jac",
                                     method="lm", max_nfev=max_nfev or 20 * (th0.size + 1))
        e = residuals(sol.x, np.ones(p)).reshape(-1, p)
        wy_new = 1.0 / np.maximum(np.sqrt(np.mean(e ** 2, axis=0)), 1e-300)
        if np.allclose(wy_new, wy, rtol=0.05):
            break
        wy = wy_new
    return _Minimum(sol, wy, cost0)


@dataclass(frozen=True)
class _Covariance:
    cov: np.ndarray      # robust (sandwich) covariance, :func:`_robust_cov`
    white: np.ndarray    # the white-noise one s^2 (J^T J)^-1
    s2: float            # residual variance per degree of freedom
    rank: int            # of the Jacobian
    lags: int            # residual autocovariance lags in the sandwich


def _covariance(J: np.ndarray, r: np.ndarray, A: np.ndarray, data: _Data) -> _Covariance:
    """The covariances of the refined parameters from the Jacobian ``J`` and residuals ``r`` at the
    optimum (``A`` the refined one, for the lag window); a rank-deficient ``J`` by pseudo-inverse."""
    s2 = float(r @ r) / max(r.size - J.shape[1], 1)
    _, sj, Vt = np.linalg.svd(np.linalg.qr(J, mode="r"), full_matrices=False)  # SVD of R: J's singular values
    keep = sj > sj[0] * 1e-10
    Hinv = (Vt[keep].T / sj[keep] ** 2) @ Vt[keep]
    sizes = [rr.u.shape[0] for rr in data.recs]
    lags = _cov_lags(A, min(sizes))
    cov = _robust_cov(J, r, sizes, len(data.outputs), lags, Hinv)
    return _Covariance(cov, Hinv * s2, s2, int(keep.sum()), lags)
