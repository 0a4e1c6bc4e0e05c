"""Time-domain least-squares ARX identification (thesis sec. 3.3.1, eq. 3.8-3.13; sec. 6.3.2).

The model (eq. 3.11-3.13, with an input delay ``nk``)::

    y(k) + a1 y(k-1) + ... + a_na y(k-na) = b0 u(k-nk) + ... + b_nb u(k-nk-nb) + e(k)

is fitted to one experiment or several stacked (no regressor row crosses an experiment
boundary), optionally after a Butterworth prefilter applied identically to input and
output (:mod:`flexid.signals.filters`), with a-priori known coefficients moved to the
left-hand side (e.g. the double-integrator denominator ``1 -2 1`` of thesis eq. 6.3).

Solvers
-------
``"qr"`` (default)
    Linear least squares to QR accuracy. For long records the normal matrix is built from
    lagged dot products (no N x p matrix is formed) and the solution is refined with
    residuals computed directly from the data until the correction is at round-off level
    (iterative refinement, accurate to cond(Phi) * eps); badly conditioned problems fall
    back to a blocked Householder QR (:func:`flexid.identify._linalg.tsqr_r`).
``"tls"``
    Total least squares of ``[Phi | y]`` (SVD of the blocked R factor).
``"iv"``
    Simplified refined instrumental variables (SRIV, Young): instruments from the
    noise-free simulated model output, data and instruments prefiltered with ``1/A``,
    iterated to convergence. Consistent under (white or coloured) output noise, where plain
    least squares is biased.
"""

from __future__ import annotations

import math
import numbers
import warnings
from dataclasses import dataclass, replace
from typing import Any, ClassVar, Iterable, Mapping, Sequence

import numpy as np
from scipy import signal as ss

from flexid.data.model import Experiment, Recording, common_sample_rate, resolve_experiments, same_rate
from flexid.errors import FlexidWarning, IdentificationError, NotFoundError, OptionError, check_int
from flexid.identify._linalg import lstsq_from_r, solve_scaled_spd, total_least_squares, tsqr_r
from flexid.lti import Mode, StateSpace, TransferFunction, TransferMatrix, modes_with_stderr
from flexid.results import (ABSENT, FRF_COLUMNS, Diagnostics, NoDiagnostics, ResidualDiagnostics, Result, Summary, Table,
                            _html_table, _mode_line, _text_table, diagnostic, provenance)
from flexid.identify.options import finite_positive, finite_real, option, option_settings, takes_options
from flexid.signals.filters import Prefilter, butterworth
from flexid.signals.frf import welch_spectra_from
from flexid.signals.metrics import equation_error, fit_percent_from_sums, model_fit, residual_tests
from flexid.signals.preprocess import DETREND_KINDS
from flexid.signals.preprocess import detrend as detrend_signal

__all__ = ["ArxResult", "ArxDiagnostics", "ArxGains", "ArxBaseOptions", "ArxOptions", "ArxOrderOptions",
           "build_arx_regressor", "fit_arx", "select_arx_order", "series_submodels", "detect_saturation"]

SOLVERS = ("qr", "tls", "iv")
_CHUNK = 65536
_EPS = np.finfo(float).eps


# ----------------------------------------------------------------------------- result
@dataclass(frozen=True, repr=False)
class _ArxSolverDiagnostics(Diagnostics):
    """The solver's part of :class:`ArxDiagnostics` (first, in the order the fit stores them)."""

    n_inputs: int = diagnostic("Inputs of a multivariable fit [count].")
    n_outputs: int = diagnostic("Outputs of a multivariable fit [count].")
    condition_number: float = diagnostic("Condition number of the column-scaled regressor (the largest over "
                                         "outputs) [1].")
    rank: int = diagnostic("Numerical rank of the regressor [1].")
    n_parameters_free: int = diagnostic("Estimated (not fixed) coefficients [count].")
    rank_deficient_outputs: list = diagnostic("Outputs whose regressor rank is below its unknowns (multivariable).")
    n_rows: int = diagnostic("Regressor rows, the equations of the fit [count].")
    rss: float = diagnostic("Residual sum of squares of the solver [output units^2].")
    solver_path: str = diagnostic("How the estimate was computed (the solver and any fall-back).")
    iv_iterations: int = diagnostic("SRIV iterations [count].")
    iv_converged: bool = diagnostic("SRIV converged.")
    iv_fallback: bool = diagnostic("SRIV failed: the estimate is the plain least-squares one.")
    stable: bool = diagnostic("Every pole inside the unit circle (of every output).")


@dataclass(frozen=True, repr=False)
class ArxDiagnostics(ResidualDiagnostics, _ArxSolverDiagnostics):
    """The diagnostics of an ARX fit (``fit_arx``, ``fit_arx_streaming``, ``series_submodels``),
    stored under these keys: the solver's, the residual tests
    (:class:`~flexid.results.ResidualDiagnostics`), the robust residual scales and the Welch
    check. A multivariable fit keeps the counts, the largest condition number, the outputs
    whose regressor is rank deficient and the verdicts over all outputs (each output's own
    diagnostics are its stage's)."""

    residual_input_xcorr_p_per_input: dict = diagnostic("{input: p-value of its independence test} (several "
                                                        "inputs) [1].")
    residual_kind: str = diagnostic("The residual the tests use: equation error or SRIV output error.")
    residual_scale_ls: float = diagnostic("RMS of the residuals [output units].")
    residual_scale_robust: float = diagnostic("1.4826 * MAD of the residuals [output units].")
    residual_outliers: int = diagnostic("Residuals beyond OUTLIER_SIGMAS robust scales [count].")
    welch_max_dev_db: float | None = diagnostic("Largest |model / Welch FRF| deviation on the checked lines [dB] "
                                                "(None: no line checked).")
    welch_max_dev_freq_hz: float = diagnostic("Line of the largest deviation [Hz].")
    welch_max_dev_input: str = diagnostic("Input of the largest deviation (several inputs).")
    welch_band_hz: list | None = diagnostic("[lowest, highest] checked line [Hz] (None: none).")
    welch_lines_used: int = diagnostic("Welch lines checked: input excited and coherence >= welch_coherence_min "
                                       "[count].")
    welch_excited_db: float = diagnostic("A line is excited when its input power is within this of the peak [dB].")
    welch_coherence_min: float = diagnostic("Least (multiple) coherence of a checked Welch line [1] (a coherence, "
                                            "not the SNR in dB of the FRF table).")
    welch_nperseg: int = diagnostic("Welch segment length [samples].")


@dataclass(frozen=True)
class ArxGains:
    """The DC gain and the acceleration feedforward gain N_a (thesis eq. 3.24-3.26) of a
    single-input model, with their delta-method standard errors; None where not defined
    (a DC gain at an integrator, N_a without a double root at z = 1)."""

    dc_gain: float | None
    dc_gain_stderr: float | None
    n_a: float | None
    n_a_stderr: float | None

    @classmethod
    def of(cls, gains: Mapping[str, tuple[float | None, float | None]]) -> "ArxGains":
        """From ``{"dc_gain": (value, stderr), "N_a": (value, stderr)}`` (:func:`_gains`)."""
        (dc, dcs), (na, nas) = gains["dc_gain"], gains["N_a"]
        return cls(dc, dcs, na, nas)

    @classmethod
    def from_table(cls, t: Table | None) -> "ArxGains | None":
        """From the ``gains`` table of a result read back (rows ``dc_gain`` and ``N_a``; a
        multi-input table labels them per input and has none)."""
        rows = {r[0]: r for r in (t.rows if t is not None else ())}
        if "dc_gain" not in rows and "N_a" not in rows:
            return None

        def cell(key: str, j: int) -> float | None:
            v = rows.get(key, (None,) * 3)[j]
            return None if v is None else float(v)

        return cls(cell("dc_gain", 1), cell("dc_gain", 2), cell("N_a", 1), cell("N_a", 2))


@dataclass(frozen=True, eq=False, repr=False)
class ArxResult(Result):
    """Result of :func:`fit_arx` / :func:`series_submodels` (method ``"arx"``).

    All content lives in the :class:`flexid.results.Result` fields; this class adds
    accessors. ``model`` is the discrete :class:`~flexid.lti.TransferFunction`
    (ascending powers of ``z^-1``, ``dt`` in s). ``diagnostics`` is an
    :class:`ArxDiagnostics`; ``gains`` the single-input model's :class:`ArxGains` (None
    with several inputs, whose gains are the labelled rows of ``tables["gains"]``).
    """

    gains: ArxGains | None = None

    diagnostics_type = ArxDiagnostics
    options_type = ("flexid.identify.arx:ArxOptions", "flexid.identify.streaming:ArxStreamOptions")

    @classmethod
    def _from_stored(cls, fields: dict[str, Any]) -> "ArxResult":
        return cls(**fields, gains=ArxGains.from_table(fields["tables"].get("gains")))

    @property
    def tf(self) -> TransferFunction:
        """The identified discrete transfer function."""
        if isinstance(self.model, TransferMatrix):
            raise OptionError(f"result '{self.name}': a multivariable model ({self.model.shape[0]} outputs x "
                              f"{self.model.shape[1]} inputs); use model.transfer_function(input, output)")
        if not isinstance(self.model, TransferFunction):
            raise OptionError(f"result '{self.name}': holds no transfer function")
        return self.model

    def summary(self) -> Summary:
        """As :meth:`Result.summary`; a multivariable fit lists its modes with the output they
        belong to and one line per output (fits, residual tests) instead of the stages' parameters."""
        if not (isinstance(self.model, TransferMatrix) and self.stages):
            return super().summary()
        base = Result.summary(self.replace(stages=(), poles=(), zeros=()))
        extra = ["poles (of each output's A):"]
        for st in self.stages:
            extra += [f"  [{st.name}] " + _mode_line(mo, "pole").lstrip() for mo in st.poles]
        for st in self.stages:
            d, f = st.diagnostics, st.fit
            parts = [f"one-step fit {f['nrmse_one_step_pct']:.2f} %" if "nrmse_one_step_pct" in f else "",
                     f"simulation fit {f['nrmse_simulation_pct']:.2f} %" if "nrmse_simulation_pct" in f else "",
                     f"whiteness p = {d.residual_whiteness_p:.3g}" if d.residual_whiteness_p is not ABSENT else "",
                     f"input independence p = {d.residual_input_xcorr_p:.3g}"
                     if d.residual_input_xcorr_p is not ABSENT else "",
                     f"Welch deviation {d.welch_max_dev_db:.2f} dB" if d.welch_max_dev_db not in (None, ABSENT)
                     else ""]
            extra.append(f"output {st.name}: " + ", ".join(x for x in parts if x))
        lines = base.text.split("\n")
        at = next((k for k, ln in enumerate(lines) if ln.startswith(("fit:", "diagnostics:", "notes:"))), len(lines))
        text = "\n".join(lines[:at] + extra + lines[at:])
        t = self.tables["modes"]
        html = base.html + "\n" + _html_table(t.columns, t.rows)
        return Summary(text, html, base.columns, base.rows)

    def ss(self) -> StateSpace:
        """The model in controller canonical form (thesis eq. 3.8)."""
        return self.tf.to_state_space()

    @property
    def dcgain(self) -> float | None:
        """Gain at zero frequency [output units / input units] (None for an integrator, or with
        several inputs)."""
        return None if self.gains is None else self.gains.dc_gain

    @property
    def n_a(self) -> float | None:
        """Acceleration feedforward gain N_a (thesis eq. 3.24-3.26) [input units * s^2 / output units].

        None unless the denominator holds a double root at z = 1 (a double integrator).
        """
        return None if self.gains is None else self.gains.n_a


# ----------------------------------------------------------------------------- checks


def _per_input(v: int | Sequence[int]) -> tuple[int, ...]:
    """An order or delay shared by every input (an int) or one per input, as a tuple."""
    return (v,) if isinstance(v, numbers.Integral) else tuple(v)


def _per_input_opt(v: Any, name: str, inputs: Sequence[str], *, who: str = "fit_arx") -> tuple[int, ...]:
    """``nb``/``nk`` checked: one integer >= 0 for every input, or a sequence of one per input (messages
    begin ``who: ``)."""
    m = len(inputs)
    if isinstance(v, str) or not isinstance(v, (numbers.Integral, Sequence, np.ndarray)) or isinstance(v, bool):
        raise OptionError(f"{who}: {name} must be an integer >= 0 or one per input, got {v!r}")
    if isinstance(v, numbers.Integral):
        return (check_int(who, name, v),) * m
    vals = tuple(v)
    if len(vals) != m:
        raise OptionError(f"{who}: {name} must be one integer or one per input ({m}: {', '.join(inputs)}), "
                          f"got {len(vals)}: {list(vals)!r}")
    return tuple(check_int(who, name, x) for x in vals)


def _first_row(na: int, nb: int | Sequence[int], nk: int | Sequence[int]) -> int:
    return max([na] + [k + b for b, k in zip(_per_input(nb), _per_input(nk))])


def build_arx_regressor(y: np.ndarray, u: np.ndarray, *, na: int, nb: int | Sequence[int],
                        nk: int | Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """The ARX regressor matrix and target of eq. 3.13 for one record (one or several inputs).

    Parameters
    ----------
    y : array_like, shape (N,)
        Output samples [output units].
    u : array_like, shape (N,) or (N, m)
        Input samples [input units], one column per input.
    na : int
        Denominator order (>= 0).
    nb, nk : int or sequence of int (one per input)
        Numerator order (>= 0; ``nb + 1`` coefficients ``b0..b_nb``) and input delay in
        samples (>= 0); an int is shared by every input.

    Returns
    -------
    phi : ndarray, shape (N - k0, na + sum_i (nb_i + 1))
        Rows ``psi(k)^T = [-y(k-1) ... -y(k-na), u1(k-nk1) ... u1(k-nk1-nb1), u2(k-nk2) ...]``
        for ``k = k0 .. N-1`` with ``k0 = max(na, max_i(nk_i + nb_i))`` (no row reaches
        before the start).
    target : ndarray, shape (N - k0,)
        ``y(k)`` for the same rows.

    Examples
    --------
    >>> phi, t = build_arx_regressor(np.arange(5.0), np.ones(5), na=1, nb=0, nk=1)
    >>> phi.tolist(), t.tolist()
    ([[-0.0, 1.0], [-1.0, 1.0], [-2.0, 1.0], [-3.0, 1.0]], [1.0, 2.0, 3.0, 4.0])
    """
    na = check_int("build_arx_regressor", "na", na)
    y = np.asarray(y, dtype=float).ravel()
    u = np.asarray(u, dtype=float)
    if u.ndim == 2:
        U = u.T
        if U.shape[1] != y.size:
            raise OptionError(f"build_arx_regressor: u must have shape (N, m) with N = {y.size} samples of y, "
                              f"got {u.shape}")
    else:
        U = u.ravel()[None]
        if U.shape[1] != y.size:
            raise OptionError(f"build_arx_regressor: y and u must have equal lengths, got {y.size} and {u.size}")
    names = tuple(f"u{i + 1}" for i in range(U.shape[0]))
    nbs = _per_input_opt(nb, "nb", names, who="build_arx_regressor")
    nks = _per_input_opt(nk, "nk", names, who="build_arx_regressor")
    n = y.size
    k0 = _first_row(na, nbs, nks)
    if n <= k0:
        raise IdentificationError(f"build_arx_regressor: {n} samples are too few for na={na}, nb={nb}, nk={nk} "
                                  f"(the first row needs {k0} past samples)")
    cols = [-y[k0 - i: n - i] for i in range(1, na + 1)] + [
        U[i][k0 - k - j: n - k - j] for i, (b, k) in enumerate(zip(nbs, nks)) for j in range(b + 1)]
    phi = np.column_stack(cols) if cols else np.zeros((n - k0, 0))
    return phi, y[k0:].copy()


# ----------------------------------------------------------------------------- internals
@dataclass(frozen=True)
class _Seg:
    """One experiment ready for fitting: (prefiltered) u, y and the first row used. ``u``
    is 1-D for one input, shape (m, N) for several (then ``sig(i)`` is input ``i``)."""

    name: str
    u: np.ndarray
    y: np.ndarray
    k0: int
    u_raw: np.ndarray
    y_raw: np.ndarray

    @property
    def rows(self) -> int:
        return self.y.size - self.k0

    @property
    def us(self) -> tuple[np.ndarray, ...]:
        """The inputs, one array each."""
        return (self.u,) if self.u.ndim == 1 else tuple(self.u)

    @property
    def u_raws(self) -> tuple[np.ndarray, ...]:
        return (self.u_raw,) if self.u_raw.ndim == 1 else tuple(self.u_raw)

    def sig(self, w: str | int) -> np.ndarray:
        """The output (``"y"``) or input number ``w``."""
        if w == "y":
            return self.y
        return self.u if self.u.ndim == 1 else self.u[w]


class _Spec:
    """Column bookkeeping: parameter order a1..a_na, then b0..b_nb of each input in turn;
    free/fixed split. ``nb``/``nk`` are ints (one input) or one per input. Parameter names
    are ``a1``, ``b0`` for one input and one output; ``a1[y]``, ``b0[u1->y]`` when
    ``labelled`` (multivariable fits: unique across outputs)."""

    def __init__(self, na: int, nb: int | Sequence[int], nk: int | Sequence[int], fixed_den: np.ndarray | None,
                 fixed_num: np.ndarray | None, *, inputs: Sequence[str] = ("u",), output: str = "y",
                 labelled: bool = False):
        self.nbs, self.nks = _per_input(nb), _per_input(nk)
        self.m = len(self.nbs)
        self.na = na
        self.nb, self.nk = (nb, nk) if self.m == 1 and isinstance(nb, numbers.Integral) else (self.nbs, self.nks)
        self.p = na + sum(b + 1 for b in self.nbs)
        # column c: (signal 'y' | input number, lag, sign)
        self.cols = [("y", i, -1.0) for i in range(1, na + 1)] + [
            (i, k + j, 1.0) for i, (b, k) in enumerate(zip(self.nbs, self.nks)) for j in range(b + 1)]
        starts = np.cumsum([na] + [b + 1 for b in self.nbs])
        self.bslices = [slice(int(starts[i]), int(starts[i + 1])) for i in range(self.m)]
        theta = np.full(self.p, np.nan)
        if fixed_den is not None:
            theta[:na] = fixed_den[1:]
        if fixed_num is not None:
            theta[na:] = fixed_num
        self.fixed_mask = np.isfinite(theta)
        self.fixed_values = np.where(self.fixed_mask, theta, 0.0)
        self.free = np.flatnonzero(~self.fixed_mask)
        self.fixed = np.flatnonzero(self.fixed_mask)
        if labelled:
            self.names = tuple(f"a{i}[{output}]" for i in range(1, na + 1)) + tuple(
                f"b{j}[{u}->{output}]" for u, b in zip(inputs, self.nbs) for j in range(b + 1))
        else:
            self.names = tuple(f"a{i}" for i in range(1, na + 1)) + tuple(f"b{j}" for j in range(self.nbs[0] + 1))

    def full(self, theta_free: np.ndarray) -> np.ndarray:
        th = self.fixed_values.copy()
        th[self.free] = theta_free
        return th

    def polys(self, theta: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
        """(nums, den) in ascending powers of z^-1: one numerator per input (with nk leading zeros)."""
        den = np.concatenate([[1.0], theta[: self.na]])
        nums = [np.concatenate([np.zeros(k), theta[sl]]) for k, sl in zip(self.nks, self.bslices)]
        return nums, den

    def signals(self) -> list[str | int]:
        """Signal keys of the columns: ``"y"`` and the input numbers."""
        return ["y"] + list(range(self.m))


def _lag_products(seg: _Seg, x1: str, lags1: Sequence[int], x2: str, l2: int) -> np.ndarray:
    """``sum_{k=k0}^{N-1} s1(k - l1) s2(k - l2)`` for every l1 in ``lags1``."""
    s1 = seg.sig(x1)
    s2 = seg.sig(x2)
    n = s1.size
    v = s2[seg.k0 - l2: n - l2]
    return np.array([float(np.dot(s1[seg.k0 - l1: n - l1], v)) for l1 in lags1])


def _gram(segs: Sequence[_Seg], spec: _Spec) -> np.ndarray:
    """Normal matrix of [Phi | y] (p+1 square) from lagged dot products of views (no N x p matrix).

    The entries are lagged products ``sum_{k=k0}^{N-1} s1(k - l1) s2(k - l2)``. Entries with
    the same signals and the same lag difference ``d = l1 - l2`` share one full-length dot
    (Toeplitz structure); each entry then only needs two short end corrections of at most
    ``max lag`` samples. That is ``na + nb + 1`` (cross) + ``na + 1`` + ``nb + 1`` long dots
    instead of ``(p + 1)^2``.
    """
    cols = list(spec.cols) + [("y", 0, 1.0)]
    q = len(cols)
    g = np.zeros((q, q))
    sign = np.array([c[2] for c in cols])
    for seg in segs:
        n = seg.y.size
        k0 = seg.k0
        base: dict[tuple[str, str, int], float] = {}
        for i in range(q):
            w1, l1, _ = cols[i]
            for j in range(i, q):
                w2, l2, _ = cols[j]
                a1, a2, m1, m2 = (w1, w2, l1, l2)
                s1 = seg.sig(a1)
                s2 = seg.sig(a2)
                d = m1 - m2
                dd = max(0, -d)
                key = (a1, a2, d)
                if key not in base:
                    # W(lo, hi) = sum_{m=lo}^{hi} s1(m - d) s2(m), base window m in [k0, N-1-dd]
                    base[key] = float(np.dot(s1[k0 - d: n - dd - d], s2[k0: n - dd]))
                # the entry's window is m in [k0 - l2, N-1-l2] (m = k - l2); l2 >= dd always
                v = base[key]
                if m2 > 0:
                    v += float(np.dot(s1[k0 - m2 - d: k0 - d], s2[k0 - m2: k0]))
                if m2 - dd > 0:
                    v -= float(np.dot(s1[n - m2 - d: n - dd - d], s2[n - m2: n - dd]))
                g[i, j] += v
                if j != i:
                    g[j, i] += v
    return g * np.outer(sign, sign)


def _gram_direct(segs: Sequence[_Seg], spec: _Spec) -> np.ndarray:
    """Reference for :func:`_gram`: every entry by its own dot product (tests only)."""
    cols = list(spec.cols) + [("y", 0, 1.0)]
    q = len(cols)
    g = np.zeros((q, q))
    sign = np.array([c[2] for c in cols])
    for seg in segs:
        for which in spec.signals():
            idx = [i for i, c in enumerate(cols) if c[0] == which]
            if not idx:
                continue
            lags = [cols[i][1] for i in idx]
            for j, (w2, l2, _) in enumerate(cols):
                g[idx, j] += _lag_products(seg, which, lags, w2, l2)
    return g * np.outer(sign, sign)


def _equation_error(seg: _Seg, spec: _Spec, theta: np.ndarray) -> np.ndarray:
    """A(q) y - sum_i B_i(q) u_i over the rows k0..N-1, computed from the data directly."""
    nums, den = spec.polys(theta)
    us = seg.us
    r = equation_error(nums[0], den, us[0], seg.y, seg.k0)
    n = seg.y.size
    for num, u in zip(nums[1:], us[1:]):
        if np.any(num):
            r -= np.convolve(u, num)[seg.k0:n]
    return r


def _phi_t(seg: _Seg, spec: _Spec, r: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Phi[:, idx]^T r by dot products of views."""
    out = np.empty(idx.size)
    n = seg.y.size
    for which in spec.signals():
        sel = [m for m, c in enumerate(idx) if spec.cols[c][0] == which]
        if not sel:
            continue
        lags = [spec.cols[idx[m]][1] for m in sel]
        s1 = seg.sig(which)
        for m, l1 in zip(sel, lags):
            out[m] = spec.cols[idx[m]][2] * float(np.dot(s1[seg.k0 - l1: n - l1], r))
    return out


def _blocks(segs: Sequence[_Seg], spec: _Spec, cols_idx: np.ndarray, *, chunk: int = _CHUNK,
            target: bool = True) -> Iterable[np.ndarray]:
    """Row blocks of [Phi_free | y - Phi_fixed theta_fixed] (never the whole matrix)."""
    for seg in segs:
        n = seg.y.size
        for s in range(seg.k0, n, chunk):
            e = min(n, s + chunk)
            blk = np.empty((e - s, cols_idx.size + (1 if target else 0)))
            for m, c in enumerate(cols_idx):
                w, lag, sign = spec.cols[c]
                x = seg.sig(w)
                blk[:, m] = sign * x[s - lag: e - lag]
            if target:
                t = seg.y[s:e].copy()
                for c in spec.fixed:
                    w, lag, sign = spec.cols[c]
                    x = seg.sig(w)
                    t -= spec.fixed_values[c] * sign * x[s - lag: e - lag]
                blk[:, -1] = t
            yield blk


@dataclass(frozen=True)
class _Solve:
    theta_free: np.ndarray
    cov_free: np.ndarray
    rss: float
    rank: int
    cond: float
    path: str
    iterations: int = 0
    converged: bool = True
    residuals: tuple[np.ndarray, ...] = ()


def _rank(sv_scaled: np.ndarray) -> int:
    """The one rank decision of every solver: the number of singular values of the
    column-equilibrated regressor (each column scaled to unit norm) above ``p * eps`` times
    the largest (numpy's ``matrix_rank`` rule). Column scaling makes the decision blind to
    units (an input in mV and an output in rad); before, LS, TLS and SRIV used three rules
    (none, unscaled R, and the singular values of the product Z^T Phi, whose spread is the
    square of the regressor's: rank 11 of 17 on the Silverbox where LS reported 17)."""
    sv = np.asarray(sv_scaled, float)
    if sv.size == 0 or not sv[0] > 0:
        return 0
    return int(np.sum(sv > sv[0] * sv.size * _EPS))


def _scaled_r(r11: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Column norms ``d`` of the regressor (those of its R factor) and ``R / d``."""
    d = np.linalg.norm(r11, axis=0)
    d = np.where(d > 0, d, 1.0)
    return d, r11 / d


def _solve_ls(segs: Sequence[_Seg], spec: _Spec, n_rows: int) -> _Solve:
    f = spec.free
    pf = f.size
    dof = max(n_rows - pf, 1)
    g = _gram(segs, spec)
    gff = g[np.ix_(f, f)]
    h0 = g[f, -1] - g[np.ix_(f, spec.fixed)] @ spec.fixed_values[spec.fixed]
    x, kappa = solve_scaled_spd(gff, h0)
    if np.isfinite(kappa) and kappa * _EPS < 1e-4 and np.all(np.isfinite(x)):
        contraction = min(1.0, kappa * _EPS * 10 * pf)
        rss = None
        for it in range(8):
            rs = [_equation_error(s, spec, spec.full(x)) for s in segs]
            h = sum(_phi_t(s, spec, r, f) for s, r in zip(segs, rs))
            d, _ = solve_scaled_spd(gff, h)
            x = x + d
            rss = float(sum(r @ r for r in rs)) - float(d @ h)
            # stop when the error left after this step (||d|| * contraction) is below 1e-13 of x,
            # five orders below the 1e-8 agreement with a QR solution that the issue asks for
            if np.linalg.norm(d) * contraction <= 1e-13 * max(np.linalg.norm(x), 1e-300):
                break
        w = np.linalg.eigvalsh(gff)
        cond = float(math.sqrt(w[-1] / w[0])) if w[0] > 0 else float("inf")
        ds = np.sqrt(np.diag(gff))
        gs = gff / np.outer(ds, ds)
        ginv = np.linalg.inv(gs) / np.outer(ds, ds)
        rss = max(float(rss), 0.0)
        # singular values of the equilibrated regressor (accurate far below the 1e-6 this
        # path needs, since it runs only when the equilibrated condition number is small)
        sv = np.sqrt(np.clip(np.linalg.eigvalsh(gs)[::-1], 0.0, None))
        return _Solve(x, rss / dof * ginv, rss, _rank(sv), cond, "normal equations + iterative refinement", it + 1)
    # badly conditioned: blocked Householder QR, solved on equilibrated columns (one rank rule)
    r = tsqr_r(_blocks(segs, spec, f))
    d, _ = _scaled_r(r[:pf, :pf])
    rs = r.copy()
    rs[:, :pf] /= d
    sol = lstsq_from_r(rs)
    s = np.linalg.svd(r[:pf, :pf], compute_uv=False)
    cond = float(s[0] / s[-1]) if s.size and s[-1] > 0 else float("inf")
    return _Solve(sol.x / d, sol.rss / dof * sol.cov_unscaled / np.outer(d, d), sol.rss, _rank(sol.singular_values),
                  cond, "blocked QR (TSQR)")


def _solve_tls(segs: Sequence[_Seg], spec: _Spec, n_rows: int) -> _Solve:
    f = spec.free
    r = tsqr_r(_blocks(segs, spec, f))
    sol = total_least_squares(r, context="fit_arx: solver 'tls'")
    s_a = np.linalg.svd(r[: f.size, : f.size], compute_uv=False)
    cond = float(s_a[0] / s_a[-1]) if s_a[-1] > 0 else float("inf")
    rank = _rank(np.linalg.svd(_scaled_r(r[: f.size, : f.size])[1], compute_uv=False))
    sigma2 = sol.singular_values[-1] ** 2 / max(n_rows - f.size, 1)
    rss = float(sum(float(e @ e) for e in (_equation_error(sg, spec, spec.full(sol.x)) for sg in segs)))
    return _Solve(sol.x, sigma2 * sol.cov_unscaled, rss, rank, cond, "total least squares (SVD)")


def _stable_den(den: np.ndarray) -> np.ndarray:
    """Denominator usable as a filter 1/A: roots reflected into the unit circle, |z| <= 0.9995."""
    if den.size <= 1:
        return den
    roots = np.roots(den)
    mag = np.abs(roots)
    if np.all(mag < 0.9995):
        return den
    roots = np.where(mag > 1, 1 / np.conj(roots), roots)
    mag = np.abs(roots)
    roots = np.where(mag > 0.9995, roots * (0.9995 / np.maximum(mag, 1e-300)), roots)
    return np.real(np.poly(roots))


def _iv_pass(segs: Sequence[_Seg], spec: _Spec, x: np.ndarray):
    """One SRIV pass at the model ``x``: the auxiliary model B/A with A's unstable roots
    reflected into the unit circle (:func:`_stable_den`) gives the noise-free instruments
    ``xhat = B/A* u``; data and instruments are prefiltered by ``1/A*``. Returns the
    instrument products ``Z^T Z``, ``Z^T Phi``, ``Z^T t``, the
    column sums of squares of Phi, the per-segment (Phi, t) and the auxiliary simulations
    (the model the convergence test compares)."""
    f = spec.free
    pf = f.size
    nums, den = spec.polys(spec.full(x))
    fden = _stable_den(den)
    zz = np.zeros((pf, pf))
    zp = np.zeros((pf, pf))
    zt = np.zeros(pf)
    pp = np.zeros(pf)
    parts, sims = [], []
    for seg in segs:
        us = seg.us
        xhat = ss.lfilter(nums[0], fden, us[0])
        for num, u in zip(nums[1:], us[1:]):
            xhat = xhat + ss.lfilter(num, fden, u)
        yf = ss.lfilter([1.0], fden, seg.y)
        uf = ss.lfilter([1.0], fden, seg.u) if spec.m == 1 else np.column_stack([ss.lfilter([1.0], fden, u) for u in us])
        xf = ss.lfilter([1.0], fden, xhat)
        phi, t = build_arx_regressor(yf, uf, na=spec.na, nb=spec.nb, nk=spec.nk)
        zeta, _ = build_arx_regressor(xf, uf, na=spec.na, nb=spec.nb, nk=spec.nk)
        skip = seg.k0 - _first_row(spec.na, spec.nb, spec.nk)
        phi, t, zeta = phi[skip:], t[skip:], zeta[skip:]
        t = t - phi[:, spec.fixed] @ spec.fixed_values[spec.fixed]
        phi, zeta = phi[:, f], zeta[:, f]
        zz += zeta.T @ zeta
        zp += zeta.T @ phi
        zt += zeta.T @ t
        pp += np.einsum("ij,ij->j", phi, phi)
        parts.append((phi, t))
        sims.append(xhat[seg.k0:])
    return zz, zp, zt, pp, parts, sims


def _output_error(segs: Sequence[_Seg], spec: _Spec, x: np.ndarray) -> float:
    """``sum ||y - B/A u||^2`` over the fitted rows (the criterion SRIV approximates);
    ``inf`` for a model with a pole outside the unit circle."""
    nums, den = spec.polys(spec.full(x))
    if den.size > 1 and np.any(np.abs(np.roots(den)) > 1.0):
        return float("inf")
    tot = 0.0
    for seg in segs:
        sim = ss.lfilter(nums[0], den, seg.us[0])
        for num, u in zip(nums[1:], seg.us[1:]):
            sim = sim + ss.lfilter(num, den, u)
        d = seg.y[seg.k0:] - sim[seg.k0:]
        tot += float(d @ d)
    return tot if np.isfinite(tot) else float("inf")


#: SRIV stops when its best output error fell by less than IV_STALL_TOL (relative) over this many iterations
IV_STALL_ITERATIONS = 5
IV_STALL_TOL = 1e-7


def _solve_iv(segs: Sequence[_Seg], spec: _Spec, n_rows: int, *, max_iter: int, tol: float) -> _Solve:
    """SRIV (Young), iterated until the auxiliary model's simulated output changes by less
    than ``tol`` (relative, 2-norm over all segments) from one iteration to the next: a test
    on the model, not on coefficients that a near pole-zero cancellation leaves free to wander
    (the Silverbox at orders 3-8 never met a coefficient test in 50 iterations). Without
    convergence the iterate with the smallest output error is kept; the iteration also stops
    (and counts as converged, with the reason in the path) when that output error has
    stopped falling (:data:`IV_STALL_TOL` over :data:`IV_STALL_ITERATIONS`): the model then
    moves along a flat direction of the criterion. A step that makes the model unstable is
    shortened (halved up to six times). When no iterate improves on the LS start (or the
    instrument matrix is singular first), the result is the LS estimate, flagged as a
    fall-back."""
    f = spec.free
    pf = f.size
    ls = _solve_ls(segs, spec, n_rows)
    y_free = [c for c in f if spec.cols[c][0] == "y"]
    if not y_free:  # denominator known: the regressors hold no output noise, LS is the IV estimate
        return replace(ls, path="least squares (denominator fixed: regressors are noise free)")
    x = ls.theta_free
    best_loss, best_x, best_it = _output_error(segs, spec, x), x, 0
    converged = stalled = False
    it = 0
    prev = None
    reason = ""
    history = [best_loss]
    for it in range(1, max_iter + 1):
        zz, zp, zt, pp, parts, sims = _iv_pass(segs, spec, x)
        if prev is not None:
            num_ = math.sqrt(sum(float((a - b) @ (a - b)) for a, b in zip(sims, prev)))
            den_ = math.sqrt(sum(float(a @ a) for a in sims))
            if num_ <= tol * max(den_, 1e-300):
                converged = True
                it -= 1     # this pass only confirmed the previous iterate
                break
        prev = sims
        # Z^T Phi with the columns of Z and of Phi scaled to unit norm
        dz = np.sqrt(np.diag(zz))
        dp = np.sqrt(pp)
        dz, dp = np.where(dz > 0, dz, 1.0), np.where(dp > 0, dp, 1.0)
        zps = zp / np.outer(dz, dp)
        svz = np.linalg.svd(zps, compute_uv=False) if np.all(np.isfinite(zps)) else np.zeros(pf)
        if _rank(svz) < pf:
            reason = f"the instrument matrix Z^T Phi is singular at iteration {it}"
            break
        x_new = np.linalg.solve(zps, zt / dz) / dp
        loss = _output_error(segs, spec, x_new)
        lam = 1.0
        while not np.isfinite(loss) and lam > 1.0 / 64:
            # an unstable step (over-parameterised models: a spurious pole leaves the circle):
            # shorten it until the model is stable
            lam /= 2
            loss = _output_error(segs, spec, x + lam * (x_new - x))
        x = x + lam * (x_new - x)
        if loss < best_loss:
            best_loss, best_x, best_it = loss, x, it
        history.append(best_loss)
        if len(history) > IV_STALL_ITERATIONS and \
                history[-1 - IV_STALL_ITERATIONS] - best_loss <= IV_STALL_TOL * best_loss:
            stalled = True
            break
    if not converged:
        x = best_x
        if stalled:
            reason = (f"stopped at iteration {it}: the output error fell by less than {IV_STALL_TOL:g} (relative) "
                      f"over {IV_STALL_ITERATIONS} iterations while the model still moved; a flat direction, "
                      f"usually an order higher than the data support")
        elif not reason:
            reason = f"no convergence in {max_iter} iterations"
    fallback = not converged and best_it == 0
    converged = converged or (stalled and best_it > 0)
    if fallback:
        return replace(ls, path=f"least squares (SRIV fall-back: {reason}; no iterate improved the output error)",
                       iterations=it, converged=False)
    zz, zp, zt, _, parts, _ = _iv_pass(segs, spec, x)
    res = tuple(t - phi @ x for phi, t in parts)
    rss = float(sum(r @ r for r in res))
    sigma2 = rss / max(n_rows - pf, 1)
    zpi = np.linalg.pinv(zp)
    cov = sigma2 * zpi @ zz @ zpi.T
    path = "SRIV (simplified refined IV)" if converged and not stalled else \
        f"SRIV (simplified refined IV; {reason}: the iterate of least output error, number {best_it}, is kept)"
    # one rank decision: the regressor's, as LS reports it
    return _Solve(x, cov, rss, ls.rank, ls.cond, path, it, converged, res)


# ----------------------------------------------------------------------------- uncertainty
def _modes_with_stderr(poly_desc: np.ndarray, idx: np.ndarray, cov: np.ndarray,
                       dt: float) -> tuple[list[Mode], list[tuple[complex, float]]]:
    """Modes of a polynomial whose coefficients ``poly_desc[k]`` (descending in z) are the
    parameters ``idx[k]`` (-1 for a constant), by :func:`flexid.lti.modes_with_stderr`."""
    sub = np.where(idx >= 0, idx, 0)
    cpoly = cov[np.ix_(sub, sub)] * np.outer(idx >= 0, idx >= 0)
    return modes_with_stderr(poly_desc, cpoly, dt=dt)


def _gains(num: np.ndarray, den: np.ndarray, num_idx: np.ndarray, den_idx: np.ndarray, cov: np.ndarray,
           dt: float) -> dict[str, tuple[float | None, float | None]]:
    """DC gain and N_a (eq. 3.26) with delta-method standard errors."""
    p = cov.shape[0]

    def var(grad: np.ndarray) -> float:
        return float(grad @ cov @ grad)

    out: dict[str, tuple[float | None, float | None]] = {}
    bsum = float(num.sum())
    asum = float(den.sum())
    scale = max(np.abs(den).sum(), 1e-300)
    gb = np.zeros(p)
    for k, i in enumerate(num_idx):
        if i >= 0:
            gb[i] += 1.0
    if abs(asum) > 1e-10 * scale:
        dc = bsum / asum
        g = gb / asum
        for k, i in enumerate(den_idx):
            if i >= 0:
                g[i] -= dc / asum
        out["dc_gain"] = (dc, math.sqrt(max(var(g), 0.0)))
    else:
        out["dc_gain"] = (None, None)
    # N_a: deflate A by (1 - z^-1)^2 when it has a double root at z = 1
    q, rem = np.polydiv(den[::-1], np.array([1.0, -2.0, 1.0])[::-1])
    if den.size >= 3 and np.all(np.abs(rem) <= 1e-8 * scale):
        # den(z^-1) = (1 - z^-1)^2 * a'(z^-1); q holds a' in descending powers of z^-1
        a1 = float(np.sum(q))
        if abs(bsum) > 0 and abs(a1) > 0:
            inv_na = bsum / a1 / dt**2  # acceleration per input unit
            na_val = 1.0 / inv_na
            g = -na_val / bsum * gb
            # dependence on free denominator coefficients through a'(1) = A''-deflated sum:
            # A(1 - eps) expansions are second order; with a double root the free a's are
            # constrained, so the usual case (fixed 1 -2 1) has zero denominator variance.
            out["N_a"] = (na_val, math.sqrt(max(var(g), 0.0)))
        else:
            out["N_a"] = (None, None)
    else:
        out["N_a"] = (None, None)
    return out


# ----------------------------------------------------------------------------- diagnostics


def detect_saturation(x: np.ndarray, *, min_run: int = 3, ratio: float = 3.0) -> str | None:
    """Describe a flat top (clipping / saturation) at an extreme of ``x``, or None.

    A signal is flagged when it sits on its maximum (or minimum) for runs of at least
    ``min_run`` samples and the extreme value holds ``ratio`` times more samples than the
    neighbouring levels do on average (a smooth, merely quantised peak does not: the
    arcsine distribution of a sine gives about 1.4).

    Parameters
    ----------
    x : array_like, shape (N,)

    Returns
    -------
    str or None
        E.g. ``"flat top at +200 (12 samples, longest run 5)"``.
    """
    x = np.asarray(x, dtype=float).ravel()
    rng_ = float(np.ptp(x)) if x.size else 0.0
    if rng_ == 0 or x.size < 10:
        return None
    tol = 1e-9 * rng_
    diffs = np.diff(np.unique(x))
    q = float(diffs[diffs > tol].min()) if np.any(diffs > tol) else rng_
    found = []
    for ext, sgn in ((float(x.max()), 1.0), (float(x.min()), -1.0)):
        at = np.abs(x - ext) <= tol
        n_ext = int(at.sum())
        if n_ext < min_run:
            continue
        padded = np.concatenate([[0], at.astype(np.int8), [0]])
        edges = np.flatnonzero(np.diff(padded))
        runs = edges[1::2] - edges[::2]
        longest = int(runs.max())
        if longest < min_run:
            continue
        w = max(0.02 * rng_, 2 * q)
        band = (sgn * (ext - x) > tol) & (sgn * (ext - x) <= w + tol)
        levels = max(w / q, 1.0) if q < rng_ else 1.0
        per_level = band.sum() / levels
        if n_ext > ratio * max(per_level, 1.0):
            found.append(f"flat top at {ext:+g} ({n_ext} samples, longest run {longest})")
    return "; ".join(found) if found else None


# ----------------------------------------------------------------------------- public fit
def _as_experiments(experiments: Any, recording: Recording | None, what: str) -> list[Experiment]:
    return resolve_experiments(experiments, recording, who=f"fit_arx: {what}")


def _signal(exp: Experiment, name: str, role: str) -> tuple[np.ndarray, str]:
    try:
        s = exp.signal(name)
    except NotFoundError as e:
        raise NotFoundError(f"fit_arx: {role}: {e}") from None
    v = s.values
    if v.ndim != 1:
        raise OptionError(f"fit_arx: experiment '{exp.name}' signal '{name}' must be 1-D, got shape {v.shape}")
    bad = ~np.isfinite(v)
    if bad.any():
        i = int(np.argmax(bad))
        raise IdentificationError(f"fit_arx: experiment '{exp.name}' signal '{name}' holds non-finite values "
                                  f"({int(bad.sum())} samples, first {v[i]} at sample {i}); "
                                  f"clean or cut the record before fitting")
    return v, s.units


#: a signal whose |mean| exceeds this many standard deviations sits at an operating point
OPERATING_POINT_RATIO = 1.0


def _operating_point(exp: str, sigs: Mapping[str, tuple[np.ndarray, str]]) -> list[str]:
    """Warnings for signals whose mean dominates their variation (a record at an operating
    point fitted without ``detrend``: an ARX model has no offset term)."""
    out = []
    for nm, (v, units) in sigs.items():
        m, sd = float(np.mean(v)), float(np.std(v))
        if abs(m) > OPERATING_POINT_RATIO * sd:
            out.append(f"operating point: experiment '{exp}' signal '{nm}' has mean {m:.4g} {units}, "
                       f"{abs(m) / sd if sd > 0 else float('inf'):.3g} times its standard deviation {sd:.3g} {units}; "
                       f"the model has no offset term and explains the offset with its dynamics: "
                       f"use detrend='constant' (--detrend constant) or 'linear'")
    return out


# ----------------------------------------------------------------------------- options
def _prefilter_ok(v: Any) -> bool:
    """A Prefilter, or (order, cutoff_hz) with an integer order >= 1 and a finite cutoff > 0 Hz."""
    if isinstance(v, Prefilter):
        return True
    if isinstance(v, (str, bytes)) or not isinstance(v, (Sequence, np.ndarray)) or len(v) != 2:
        return False
    order, cutoff = v
    return isinstance(order, numbers.Integral) and not isinstance(order, bool) and order >= 1 \
        and finite_positive(cutoff)


def _coefficients_ok(v: Any) -> bool:
    """A sequence of numbers, none infinite (NaN marks a free coefficient)."""
    if isinstance(v, (str, bytes)):
        return False
    try:
        a = np.asarray(v, dtype=float).ravel()
    except (TypeError, ValueError):
        return False
    return not np.any(np.isinf(a))


def _prefilter_option() -> Any:
    return option(None, "Butterworth low-pass ORDER:CUTOFF_HZ, e.g. 2:10 (library: a Prefilter or "
                        "(order, cutoff_hz)), applied to input and output alike.",
                  rule="None, a Prefilter or (order >= 1, cutoff_hz > 0)", check=_prefilter_ok)


def _solver_option(default: str) -> Any:
    return option(default, "qr | tls | iv (use iv under output noise; default qr, with --orders iv).",
                  rule="one of qr, tls, iv", check=lambda v: v in SOLVERS)


def _detrend_option() -> Any:
    return option("none", "none | constant | linear: removed from input and output of every experiment before "
                          "the fit (use constant on a record taken at an operating point).",
                  rule="one of " + ", ".join(DETREND_KINDS), check=lambda v: v in DETREND_KINDS)


def _prefilter_setting(v: Prefilter | tuple[int, float] | None) -> dict[str, Any] | None:
    if v is None:
        return None
    if isinstance(v, Prefilter):
        return {"order": v.order, "cutoff_hz": v.cutoff_hz}
    return {"order": int(v[0]), "cutoff_hz": float(v[1])}


def _prefilter_from_setting(v: Any) -> Any:
    """The stored prefilter (``{"order", "cutoff_hz"}``) as the option takes it, ``(order, cutoff_hz)``."""
    return (v["order"], v["cutoff_hz"]) if isinstance(v, Mapping) and set(v) == {"order", "cutoff_hz"} else v


def _coefficients_setting(v: Sequence[float] | None) -> list[float | None] | None:
    if v is None:
        return None
    return [None if np.isnan(x) else float(x) for x in np.asarray(v, dtype=float).ravel()]


def _coefficients_from_setting(v: Any) -> Any:
    """Stored coefficients (None = estimate) as the option takes them: a tuple with NaN."""
    return tuple(math.nan if x is None else x for x in v) if isinstance(v, (list, tuple)) else v


@dataclass(frozen=True)
class ArxBaseOptions:
    """The options every ARX least-squares fit takes, in memory (:class:`ArxOptions`) or
    streamed from a file (:class:`flexid.identify.streaming.ArxStreamOptions`): same names,
    defaults and rules."""

    solver: str = _solver_option("qr")
    detrend: str = _detrend_option()


@dataclass(frozen=True)
class ArxOptions(ArxBaseOptions):
    """The options of :func:`fit_arx`: its signature and the ``arx`` batch step derive from
    them, ``flexid arx`` is checked against them (tests/meta/test_option_surface.py). The
    orders ``na``, ``nb``, ``nk`` and the signals are the function's own parameters (their
    checks depend on the number of inputs). ``solver`` and ``detrend`` come first, from
    :class:`ArxBaseOptions` (the streamed fit's too)."""

    prefilter: Prefilter | tuple[int, float] | None = _prefilter_option()
    fixed_den: Sequence[float] | None = option(
        None, "Known denominator 1,a1,...,a_na (nan = estimate), e.g. 1,-2,1.",
        rule="finite numbers (NaN = estimate)", check=_coefficients_ok)
    fixed_num: Sequence[float] | None = option(
        None, "Known numerator b0,...,b_nb (nan = estimate).", rule="finite numbers (NaN = estimate)",
        check=_coefficients_ok)
    diagnostics: bool = option(True, "Residual tests, fits, Welch check and warnings.", rule="True or False",
                               check=lambda v: isinstance(v, (bool, np.bool_)),
                               negated="Skip the residual tests, fits, Welch check and warnings.")
    iv_max_iter: int = option(50, "SRIV iteration limit.", integer=True, minimum=1)
    iv_tol: float = option(1e-7, "SRIV convergence tolerance: relative change of the model's simulated output "
                                 "between iterations [1].", units="1", rule="a finite tolerance > 0",
                           check=finite_positive)
    max_lag: int = option(25, "Lags of the residual correlation tests [samples].", units="samples", integer=True,
                          minimum=1)
    coherence_min: float = option(0.9, "Coherence above which the Welch FRF counts as reliable for the model "
                                       "check [1].", units="1", rule="in [0, 1]",
                                  check=lambda v: finite_real(v) and 0 <= v <= 1)

    #: the stored form read back (Result.options): prefilter (order, cutoff_hz), None coefficients NaN
    STORED: ClassVar[dict[str, Any]] = {"prefilter": _prefilter_from_setting,
                                        "fixed_den": _coefficients_from_setting, "fixed_num": _coefficients_from_setting}

    def settings(self) -> dict[str, Any]:
        """Every option under its own name, as a result's settings hold it (JSON values)."""
        return option_settings(self, prefilter=_prefilter_setting(self.prefilter),
                               fixed_den=_coefficients_setting(self.fixed_den),
                               fixed_num=_coefficients_setting(self.fixed_num))


def _orders_ok(v: Any) -> bool:
    """``orders`` parses (:func:`_int_range`, whose one-line error says which rule it breaks)."""
    _int_range(v, "orders", 1)
    return True


@dataclass(frozen=True)
class ArxOrderOptions:
    """The options of :func:`select_arx_order` (the ``arx.orders`` batch step, ``flexid arx
    --orders``): ``solver``, ``detrend`` and ``prefilter`` as in :class:`ArxOptions` (the
    solver's default is ``"iv"``, see the function), and the grid of orders."""

    orders: int | Sequence[int] | str = option(
        "1:8", "Order selection: fit na = n, nb = n - 1 for n in LO:HI (e.g. 1:8) and every --nk, print loss, AIC, "
               "BIC, FPE (and the validation fit with --validate-on) and a recommended order.",
        rule="an integer >= 1, a list of them or a range LO:HI", check=_orders_ok)
    solver: str = _solver_option("iv")
    detrend: str = _detrend_option()
    prefilter: Prefilter | tuple[int, float] | None = _prefilter_option()

    #: the stored form read back (Result.options): prefilter (order, cutoff_hz)
    STORED: ClassVar[dict[str, Any]] = {"prefilter": _prefilter_from_setting}

    def settings(self) -> dict[str, Any]:
        """Every option under its own name (JSON values); ``orders`` as the list of orders tried."""
        return option_settings(self, orders=_int_range(self.orders, "orders", 1),
                               prefilter=_prefilter_setting(self.prefilter))


def _coeffs(v: Any, n: int, name: str, *, monic: bool) -> np.ndarray | None:
    """``fixed_den``/``fixed_num`` (finite numbers or NaN: ArxOptions) against the orders."""
    if v is None:
        return None
    a = np.asarray(v, dtype=float).ravel()
    if a.size != n:
        raise OptionError(f"fit_arx: {name} must hold {n} coefficients (NaN = estimate), got {a.size}: {a.tolist()}")
    if monic and a[0] != 1.0:
        raise OptionError(f"fit_arx: {name} must start with 1 (monic denominator), got {a[0]!r}")
    return a


def _resolve_prefilter(prefilter: Prefilter | tuple[int, float] | None, fs: float, *,
                       who: str = "fit_arx") -> Prefilter | None:
    """The prefilter (checked by ArxOptions) at the data's sample rate (messages begin ``who: ``)."""
    if prefilter is None:
        return None
    if isinstance(prefilter, Prefilter):
        if not same_rate(prefilter.fs, fs):
            raise OptionError(f"{who}: prefilter designed for fs={prefilter.fs:g} Hz, data sampled at {fs:g} Hz")
        return prefilter
    order, cutoff = prefilter
    return butterworth(order, cutoff, fs)


def _signal_names(v: Any, key: str) -> list[str]:
    """``input``/``output``: one signal name or a non-empty sequence of distinct names."""
    if isinstance(v, str):
        return [v]
    if isinstance(v, (Sequence, np.ndarray)) and len(v) and all(isinstance(x, str) for x in v):
        names = list(v)
        dup = sorted({x for x in names if names.count(x) > 1})
        if dup:
            raise OptionError(f"fit_arx: {key} names must be distinct, got {', '.join(repr(d) for d in dup)} "
                              f"more than once in {names!r}")
        return names
    raise OptionError(f"fit_arx: {key} must be a signal name (str) or a non-empty list of names, got {v!r}")


@takes_options(ArxOptions)
def fit_arx(experiments: Experiment | Sequence[Experiment | str] | Recording, *, input: str | Sequence[str],
            output: str | Sequence[str], na: int, nb: int | Sequence[int], nk: int | Sequence[int] = 1,
            validate_on: Experiment | Sequence[Experiment | str] | None = None,
            recording: Recording | None = None, name: str = "arx", options: ArxOptions) -> ArxResult:
    """Fit an ARX model by least squares, total least squares or SRIV (thesis eq. 3.11-3.13).

    One input and one output give the SISO model of the module docstring. Several inputs
    give one numerator ``B_i`` per input (MISO, ``A(q) y = sum_i B_i(q) u_i(k - nk_i) + e``);
    several outputs give one such MISO fit per output, each with its own denominator
    ``A_o``, all with the same solver, prefilter, detrending and diagnostics
    (docs/methods.md, "Multivariable ARX").

    Parameters
    ----------
    experiments : Experiment, sequence of Experiment or names, or Recording
        Estimation data. Several experiments are stacked: each contributes rows
        ``k = k0 .. N-1`` of its own, so no regressor row crosses a boundary. Names need
        ``recording``; a Recording must hold exactly one experiment.
    input, output : str or sequence of str
        Signal names of ``u`` and ``y`` (one name, or a list of distinct names for a
        multivariable model); all experiments must hold them and share one sample
        rate [Hz].
    na : int
        Denominator order (>= 0), the same for every output.
    nb, nk : int or sequence of int
        Numerator order (>= 0; coefficients ``b0..b_nb``) and input delay [samples]
        (>= 0): one integer shared by every input, or one per input (in the order of
        ``input``).
    prefilter : Prefilter or (order, cutoff_hz) or None
        Butterworth low-pass applied causally and identically to ``u`` and ``y`` of every
        experiment (thesis: 2nd order, cutoff a little above the highest mode). Rows in
        the filter's start transient are dropped.
    fixed_den : sequence of float, shape (na + 1,), optional
        Known denominator ``[1, a1, ..., a_na]``; NaN entries are estimated. Known terms
        move to the left-hand side (thesis 6.3.2: ``[1, -2, 1]`` for a double integrator).
        With several outputs it applies to each.
    fixed_num : sequence of float, shape (sum_i (nb_i + 1),), optional
        Known numerator ``[b0, ..., b_nb]`` (several inputs: the inputs' coefficients one
        after the other); NaN entries are estimated. With several outputs it applies to each.
    solver : {"qr", "tls", "iv"}
        See the module docstring. ``"iv"`` is the one to use under output noise.
    validate_on : Experiment, sequence of Experiment or names, optional
        Validation data (same signals): one-step and simulation NRMSE are reported as
        ``validation_*`` fit entries.
    recording : Recording, optional
        Resolves experiment names and gives provenance (file, SHA-256).
    diagnostics : bool
        False skips the residual tests, fits, Welch check and warnings (timing runs).
    iv_max_iter, iv_tol : int, float
        SRIV iteration limit, and the convergence tolerance on the model: the relative
        change (2-norm) of the auxiliary model's simulated output between two iterations.
        Without convergence the iterate of least output error is kept, and when no
        iterate improves on the LS start the LS estimate is returned (both with a warning).
    max_lag : int
        Lags of the residual correlation tests.
    coherence_min : float
        Coherence above which the Welch FRF counts as reliable for the model check
        (several inputs: the multiple coherence of the output).
    detrend : {"none", "constant", "linear"}
        Removed from ``u`` and ``y`` of every experiment (estimation and validation, each
        its own) before the prefilter, by :func:`flexid.signals.preprocess.detrend`: the
        mean or the least-squares line. Use ``"constant"`` on a record taken at an
        operating point (a motor already turning, a bias torque): the ARX model has no
        offset term and otherwise explains the operating point with its dynamics. The
        default ``"none"`` leaves the data as measured: on data already in deviation
        variables detrending is not lossless (a noise-free record is no longer fitted
        exactly, and an integrating model loses the drift that the input's mean
        causes). When the record looks like an operating point (a signal's mean larger
        than its standard deviation) and ``detrend="none"``, a warning says so. What was
        removed is in ``settings["trends"]`` (per experiment and signal, offset at the
        first sample and slope per sample, in the signal's unit) and in the summary.
    name : str
        Result name.

    Returns
    -------
    ArxResult
        SISO: ``params`` a1..a_na, b0..b_nb (fixed ones with stderr 0), ``covariance``,
        ``model`` (discrete TransferFunction), ``poles``/``zeros`` in Hz and damping with
        delta-method stderr, ``tables["gains"]`` (DC gain, N_a), ``fit`` (NRMSE [%],
        one-step and simulation, estimation and validation), ``diagnostics`` (condition
        number, rank, residual tests, Welch deviation), ``warnings``; ``settings`` the
        signals, ``na``/``nb``/``nk``, every :class:`ArxOptions` field under its own name
        (:meth:`ArxOptions.settings`), the experiments' names and the values computed from
        the data, named in ``settings["derived"]`` (``fixed``, ``sample_rate_hz``, ``trends``).
        Several inputs or outputs: ``params`` named ``a1[y]``, ``b0[u1->y]``; ``model`` a
        :class:`~flexid.lti.TransferMatrix` (outputs x inputs); the covariance
        block-diagonal over the outputs; ``poles`` those of every output's ``A`` with
        ``tables["modes"]`` naming the output; ``tables["zeros"]`` per input and output.
        With one output the diagnostics are those of the SISO fit, the residual-input
        test made against every input (``residual_input_xcorr_p_per_input``) and the
        Welch check per input (multi-input H1 estimate); with several outputs each
        output's MISO fit is a stage (``stages``, named after the output) with all of
        these, and ``fit`` holds ``<key>[<output>]``.

    Raises
    ------
    NotFoundError
        Unknown experiment or signal (the message lists what exists).
    OptionError
        An option that breaks its :class:`ArxOptions` rule (checked once, before any data
        is read) or an unknown keyword (the valid ones listed); bad orders, coefficient
        counts, a prefilter cutoff above Nyquist or mixed sample rates; ``input`` or ``output`` neither a name nor a list of distinct
        names, a signal both input and output, ``nb``/``nk`` lists of the wrong length.
    IdentificationError
        Too few samples, non-finite values, constant or not persistently exciting input.

    Examples
    --------
    >>> from flexid.data import Experiment, Signal
    >>> rng = np.random.default_rng(0)
    >>> u = rng.standard_normal(500)
    >>> y = ss.lfilter([0, 0.5], [1, -0.9], u)
    >>> e = Experiment("e", "random", [Signal("u", u, "N*m"), Signal("y", y, "rad")], 100.0)
    >>> r = fit_arx(e, input="u", output="y", na=1, nb=0, nk=1)
    >>> np.round(r.values, 6).tolist()
    [-0.9, 0.5]
    """
    ins = _signal_names(input, "input")
    outs = _signal_names(output, "output")
    both = [x for x in ins if x in outs]
    if both:
        raise OptionError(f"fit_arx: signal {both[0]!r} is both an input and an output")
    multi = len(ins) > 1 or len(outs) > 1
    common = dict(na=na, nb=nb, nk=nk, options=options, validate_on=validate_on, recording=recording)
    if len(outs) == 1:
        res = _fit_one(experiments, ins, outs[0], labelled=multi, name=name, **common)
    else:
        res = _combine_outputs([_fit_one(experiments, ins, y, labelled=True, name=y, **common) for y in outs],
                               ins, outs, name)
    for w in res.warnings:
        warnings.warn(f"arx: {w}", FlexidWarning, stacklevel=3)   # the caller of the takes_options wrapper
    return res


def _combine_outputs(parts: Sequence[ArxResult], ins: Sequence[str], outs: Sequence[str], name: str) -> ArxResult:
    """One result of the per-output MISO fits: parameters and modes labelled with the output,
    covariance block-diagonal (one least-squares problem per output), each fit a stage."""
    names = tuple(n for r in parts for n in r.names)
    values = np.concatenate([r.values for r in parts])
    units = tuple(u for r in parts for u in r.units)
    p = values.size
    cov = np.zeros((p, p))
    o = 0
    for r in parts:
        k = r.values.size
        cov[o:o + k, o:o + k] = r.covariance
        o += k
    rows = []
    for r in parts:
        m = r.model
        rows.append((m,) if isinstance(m, TransferFunction) else m.tfs[0])
    model = TransferMatrix(tuple(rows))
    poles = tuple(m for r in parts for m in r.poles)
    zeros = tuple(m for r in parts for m in r.zeros)
    mcols = ("output", "freq_hz", "freq_hz_stderr", "damping", "damping_stderr", "root_re", "root_im")
    tables = {"modes": Table(mcols, [(y, m.freq_hz, m.freq_hz_stderr, m.damping, m.damping_stderr, m.root.real,
                                      m.root.imag) for y, r in zip(outs, parts) for m in r.poles]),
              "zeros": Table(("input", "output") + mcols[1:],
                             [row for r in parts for row in r.tables["zeros"].rows]),
              "gains": Table(parts[0].tables["gains"].columns, [row for r in parts for row in r.tables["gains"].rows])}
    if all("fit" in r.tables for r in parts):
        tables["fit"] = Table(("output",) + tuple(parts[0].tables["fit"].columns),
                              [(y,) + tuple(row) for y, r in zip(outs, parts) for row in r.tables["fit"].rows])
    fit = {f"{k}[{y}]": v for y, r in zip(outs, parts) for k, v in r.fit.items()}
    d0 = [r.diagnostics for r in parts]
    verdicts = {key: bool(all(getattr(d, key) for d in d0)) for key in ("stable", "residuals_white",
                                                                         "residuals_independent")
                if all(getattr(d, key) is not ABSENT for d in d0)}
    diag = ArxDiagnostics(n_inputs=len(ins), n_outputs=len(outs),
                          n_parameters_free=int(sum(d.n_parameters_free for d in d0)),
                          condition_number=float(max(d.condition_number for d in d0)),
                          rank_deficient_outputs=[y for y, d in zip(outs, d0) if d.rank < d.n_parameters_free],
                          **verdicts)
    settings = dict(parts[0].settings)
    settings["output"] = list(outs)
    settings["trends"] = {e: {k: v for r in parts for k, v in r.settings["trends"].get(e, {}).items()}
                          for e in parts[0].settings["trends"]}
    warn = tuple(f"output '{y}': {w}" for y, r in zip(outs, parts) for w in r.warnings)
    return ArxResult(method="arx", names=names, values=values, units=units, covariance=cov,
                     stderr=np.sqrt(np.clip(np.diag(cov), 0, None)), settings=settings, inputs=parts[0].inputs,
                     model=model, poles=poles, zeros=zeros, fit=fit, diagnostics=diag, warnings=warn,
                     tables=tables, stages=tuple(parts), name=name)


@dataclass(frozen=True)
class _Orders:
    """``na`` and the per-input ``nb``/``nk`` of one fit, checked against the inputs."""

    na: int
    nbs: tuple[int, ...]
    nks: tuple[int, ...]

    @classmethod
    def of(cls, na: Any, nb: Any, nk: Any, inputs: Sequence[str]) -> "_Orders":
        return cls(check_int("fit_arx", "na", na), _per_input_opt(nb, "nb", inputs), _per_input_opt(nk, "nk", inputs))

    @property
    def nb(self) -> int | list[int]:
        """As messages and settings show it: an int for one input, a list for several."""
        return self.nbs[0] if len(self.nbs) == 1 else list(self.nbs)

    @property
    def nk(self) -> int | list[int]:
        return self.nks[0] if len(self.nks) == 1 else list(self.nks)

    def spec(self, fden: np.ndarray | None, fnum: np.ndarray | None, inputs: Sequence[str], output: str,
             labelled: bool) -> _Spec:
        one = len(self.nbs) == 1
        return _Spec(self.na, self.nbs[0] if one else self.nbs, self.nks[0] if one else self.nks, fden, fnum,
                     inputs=inputs, output=output, labelled=labelled)


@dataclass(frozen=True)
class _Data:
    """One output's estimation problem, ready to solve: the prepared segments, the column
    bookkeeping, and what the preparation found (trends removed, operating points)."""

    inputs: tuple[str, ...]
    output: str
    orders: _Orders
    spec: _Spec
    exps: tuple[Experiment, ...]
    vals: tuple[Experiment, ...]
    segs: tuple[_Seg, ...]
    vsegs: tuple[_Seg, ...]
    fs: float
    fden: np.ndarray | None
    fnum: np.ndarray | None
    trends: Mapping[str, Mapping[str, Any]]
    op_points: tuple[str, ...]
    units_us: tuple[str, ...]
    units_y: str
    n_rows: int


def _prepare_segment(e: Experiment, role: str, inputs: Sequence[str], output: str, *, detrend: str,
                     pf: Prefilter | None, k0: int, edge: int, spec: _Spec, orders: _Orders,
                     blind_output: bool) -> tuple[_Seg, dict[str, Any] | None, list[str]]:
    """One experiment detrended, checked and prefiltered: the segment, the trends removed
    (None without detrending) and the operating-point warnings (estimation data only)."""
    pre = "" if role == "experiment" else f"{role} "
    ulist, uunits = [], []
    for nm in inputs:
        u, uu = _signal(e, nm, f"{pre}input")
        ulist.append(u)
        uunits.append(uu)
    y, yu = _signal(e, output, f"{pre}output")
    op: list[str] = []
    if role == "experiment" and detrend == "none":
        # a known denominator (an integrator, thesis 6.3.2) is blind to an output offset
        sigs = {nm: (u, uu) for nm, u, uu in zip(inputs, ulist, uunits)}
        op = _operating_point(e.name, sigs if blind_output else {**sigs, output: (y, yu)})
    tr: dict[str, Any] = {}
    for i, nm in enumerate(inputs):
        ulist[i], tu = detrend_signal(ulist[i], detrend, who=f"fit_arx: experiment '{e.name}' input '{nm}'")
        tr[nm] = {**tu.to_dict(), "units": uunits[i]}
    y, ty = detrend_signal(y, detrend, who=f"fit_arx: experiment '{e.name}' output '{output}'")
    trend = {**tr, output: {**ty.to_dict(), "units": yu}} if detrend != "none" else None
    kk = k0 + min(edge, e.n_samples // 4)
    if e.n_samples - kk < spec.free.size + 1:
        raise IdentificationError(f"fit_arx: experiment '{e.name}' has {e.n_samples} samples, too few for "
                                  f"na={orders.na}, nb={orders.nb}, nk={orders.nk}"
                                  + (f" and the prefilter transient ({edge} samples)" if edge else "")
                                  + f": need more than {kk + spec.free.size} samples")
    for nm, u, uu in zip(inputs, ulist, uunits):
        if np.ptp(u) == 0:
            raise IdentificationError(f"fit_arx: input '{nm}' of experiment '{e.name}' is constant ({u[0]:g} {uu}): "
                                      f"it excites nothing; use a random or swept excitation")
    m_in = len(inputs)
    u = ulist[0] if m_in == 1 else np.vstack(ulist)
    uf = (pf.apply(u) if m_in == 1 else np.vstack([pf.apply(x) for x in ulist])) if pf is not None else u
    yf = pf.apply(y) if pf is not None else y
    return _Seg(e.name, uf, yf, kk, u, y), trend, op


def _prepare(experiments: Any, inputs: Sequence[str], output: str, orders: _Orders, options: ArxOptions,
             validate_on: Any, recording: Recording | None, labelled: bool) -> _Data:
    """Resolve, check, detrend and prefilter the data of one output's fit."""
    na, nbs, nks = orders.na, orders.nbs, orders.nks
    exps = _as_experiments(experiments, recording, "experiments")
    if not exps:
        raise OptionError("fit_arx: no estimation experiment given")
    longest = max(exps, key=lambda e: e.n_samples)
    need = na + sum(nbs) + max(nks) + len(inputs)
    if need >= longest.n_samples:  # before anything of size na or nb is allocated
        raise OptionError(f"fit_arx: na={na}, nb={orders.nb}, nk={orders.nk} need more than {need} samples; the longest "
                          f"experiment '{longest.name}' has {longest.n_samples}; lower the orders")
    vals = _as_experiments(validate_on, recording, "validate_on")
    fs = common_sample_rate(exps + vals, who="fit_arx")
    fden = _coeffs(options.fixed_den, na + 1, "fixed_den", monic=True)
    fnum = _coeffs(options.fixed_num, sum(b + 1 for b in nbs), "fixed_num", monic=False)
    spec = orders.spec(fden, fnum, inputs, output, labelled)
    if spec.free.size == 0:
        raise OptionError("fit_arx: every coefficient is fixed; nothing to estimate")
    pf = _resolve_prefilter(options.prefilter, fs)
    k0 = _first_row(na, nbs, nks)
    edge = min(pf.edge_samples(tol=1e-6), 10**9) if pf is not None else 0
    kw = dict(detrend=options.detrend, pf=pf, k0=k0, edge=edge, spec=spec, orders=orders,
              blind_output=fden is not None)
    est = [_prepare_segment(e, "experiment", inputs, output, **kw) for e in exps]
    val = [_prepare_segment(e, "validate_on", inputs, output, **kw) for e in vals]
    segs = tuple(s for s, _, _ in est)
    n_rows = sum(s.rows for s in segs)
    if n_rows <= spec.free.size:
        raise IdentificationError(f"fit_arx: {n_rows} regressor rows for {spec.free.size} unknowns; need more data")
    return _Data(tuple(inputs), output, orders, spec, tuple(exps), tuple(vals), segs, tuple(s for s, _, _ in val),
                 fs, fden, fnum, {e.name: t for e, (_, t, _) in zip(exps + vals, est + val) if t is not None},
                 tuple(w for _, _, op in est for w in op), tuple(exps[0].signal(nm).units for nm in inputs),
                 exps[0].signal(output).units, n_rows)


def _check_excitation(d: _Data) -> None:
    """Refuse inputs that are not persistently exciting (exact linear dependence of the u lags)."""
    spec = d.spec
    ucols = [c for c in spec.free if spec.cols[c][0] != "y"]
    if len(ucols) <= 1:
        return
    gu = np.zeros((len(ucols), len(ucols)))
    for sg in d.segs:
        for j, c2 in enumerate(ucols):
            w2, l2, _ = spec.cols[c2]
            for w1 in sorted({spec.cols[c][0] for c in ucols}):
                rows_ = [i for i, c in enumerate(ucols) if spec.cols[c][0] == w1]
                gu[rows_, j] += _lag_products(sg, w1, [spec.cols[ucols[i]][1] for i in rows_], w2, l2)
    dd = np.sqrt(np.diag(gu))
    w = np.linalg.eigvalsh(gu / np.outer(dd, dd))
    if w[0] <= 1e-11 * w[-1]:
        order = int(np.sum(w > 1e-11 * w[-1]))
        m_in = len(d.inputs)
        what = f"input '{d.inputs[0]}' is" if m_in == 1 else f"inputs {', '.join(repr(x) for x in d.inputs)} are"
        raise IdentificationError(f"fit_arx: {what} not persistently exciting of order {len(ucols)} "
                                  f"(the {len(ucols)} numerator regressors span only {order} dimensions); "
                                  f"lower nb or use a richer excitation (random, swept sine)"
                                  + ("" if m_in == 1 else "; inputs that move together cannot be told apart"))


def _solve(d: _Data, options: ArxOptions) -> _Solve:
    if options.solver == "qr":
        return _solve_ls(d.segs, d.spec, d.n_rows)
    if options.solver == "tls":
        return _solve_tls(d.segs, d.spec, d.n_rows)
    return _solve_iv(d.segs, d.spec, d.n_rows, max_iter=options.iv_max_iter, tol=options.iv_tol)


@dataclass(frozen=True)
class _Model:
    """The estimate of one output's fit and what follows from it: parameters with their
    covariance, the model, its poles and zeros (with the roots' standard errors for the
    cancellation check), the gains table, the parameters' units and the single-input gains."""

    theta: np.ndarray
    cov: np.ndarray
    nums: tuple[np.ndarray, ...]
    den: np.ndarray
    model: TransferFunction | TransferMatrix
    poles: tuple[Mode, ...]
    proots: tuple[tuple[complex, float], ...]
    zeros: tuple[Mode, ...]
    zroots: tuple[tuple[tuple[complex, float], ...], ...]
    zero_rows: tuple[tuple[Any, ...], ...]
    gains: Table
    units: tuple[str, ...]
    gain_values: ArxGains | None


def _model(d: _Data, sol: _Solve, labelled: bool) -> _Model:
    spec, na, output = d.spec, d.orders.na, d.output
    dt = 1.0 / d.fs
    theta = spec.full(sol.theta_free)
    p = spec.p
    cov = np.zeros((p, p))
    cov[np.ix_(spec.free, spec.free)] = sol.cov_free
    if labelled:
        # the IV covariance Z+ (Z^T Z) Z+^T is symmetric only to round-off (2e-7 relative on the two-link
        # record), which check_result refuses on export; the SISO result is left bit for bit as it was
        cov = (cov + cov.T) / 2
    nums, den = spec.polys(theta)
    tfs = tuple(TransferFunction(num, den, dt, nm, output) for num, nm in zip(nums, d.inputs))
    model: TransferFunction | TransferMatrix = tfs[0] if len(d.inputs) == 1 else TransferMatrix((tfs,))
    # poles / zeros with stderr; parameter index maps for the polynomials (descending z)
    den_idx = np.array([-1] + list(range(na)))
    poles, proots = _modes_with_stderr(den, den_idx, cov, dt)
    zeros_all: list[Mode] = []
    zroots_all: list[tuple] = []
    zrows = []
    grows = []
    units: tuple[str, ...] = tuple("1" for _ in range(na))
    units_y = d.units_y
    yu_ = f"({units_y})" if any(c in units_y for c in "*/ ^") else units_y
    for i, (num, nm, units_u) in enumerate(zip(nums, d.inputs, d.units_us)):
        num_idx = np.array([-1] * d.orders.nks[i] + list(range(spec.bslices[i].start, spec.bslices[i].stop)))
        zeros, zroots = _modes_with_stderr(np.trim_zeros(num, "f") if np.any(num) else num,
                                           num_idx[np.flatnonzero(num)[0]:] if np.any(num) else num_idx, cov, dt)
        zeros_all += zeros
        zroots_all.append(tuple(zroots))
        zrows += [(nm, output, z.freq_hz, z.freq_hz_stderr, z.damping, z.damping_stderr, z.root.real, z.root.imag)
                  for z in zeros]
        gains = _gains(num, den, num_idx, den_idx, cov, dt)
        uu_ = f"({units_u})" if any(c in units_u for c in "*/ ^") else units_u
        bu = units_y if units_u == "1" else (f"{units_y}/{uu_}" if units_y != "1" else f"1/{uu_}")
        units += tuple(bu for _ in range(d.orders.nbs[i] + 1))
        na_units = f"{units_u}*s^2/{yu_}" if units_y != "1" else f"{units_u}*s^2"
        lab = f"[{nm}->{output}]" if labelled else ""
        grows += [(f"dc_gain{lab}", gains["dc_gain"][0], gains["dc_gain"][1], bu),
                  (f"N_a{lab}", gains["N_a"][0], gains["N_a"][1], na_units)]
    return _Model(theta, cov, tuple(nums), den, model, tuple(poles), tuple(proots), tuple(zeros_all),
                  tuple(zroots_all), tuple(zrows), Table(("quantity", "value", "stderr", "units"), tuple(grows)),
                  units, None if labelled else ArxGains.of(gains))


def _solver_report(d: _Data, sol: _Solve, solver: str) -> tuple[dict[str, Any], list[str]]:
    """The solver's diagnostics and warnings (SRIV outcome, rank), with the operating-point warnings."""
    free = d.spec.free.size
    diag: dict[str, Any] = {"condition_number": sol.cond, "rank": sol.rank, "n_parameters_free": int(free),
                            "n_rows": int(d.n_rows), "rss": float(sol.rss), "solver_path": sol.path}
    warn: list[str] = []
    if solver == "iv":
        diag["iv_iterations"] = sol.iterations
        diag["iv_converged"] = sol.converged
        diag["iv_fallback"] = sol.path.startswith("least squares (SRIV fall-back")
        if diag["iv_fallback"]:
            warn.append(f"SRIV failed ({sol.path[len('least squares (SRIV fall-back: '):-1]}); the result is the "
                        f"plain least-squares estimate")
        elif "stopped at iteration" in sol.path:
            warn.append(f"SRIV {sol.path[sol.path.index('stopped at'):-1]}; lower na and nb")
        elif not sol.converged:
            warn.append(f"SRIV did not converge ({sol.path[len('SRIV (simplified refined IV; '):-1]}); "
                        f"the estimate may be poor")
    warn += d.op_points
    if sol.rank < free:
        warn.append(f"order too high: the regressor has rank {sol.rank} for {free} unknowns "
                    f"(na={d.orders.na}, nb={d.orders.nb}); the estimate is not unique, lower the orders")
    return diag, warn


#: settings of an ARX fit that are computed from the data, not given (named in settings["derived"])
DERIVED_SETTINGS = ("fixed", "sample_rate_hz", "trends")


def _fit_one(experiments: Any, inputs: Sequence[str], output: str, *, na: Any, nb: Any, nk: Any,
             options: ArxOptions, validate_on: Any, recording: Recording | None, name: str,
             labelled: bool) -> ArxResult:
    """The fit of one output on one or several inputs (SISO or MISO); its warnings are the result's."""
    orders = _Orders.of(na, nb, nk, inputs)
    d = _prepare(experiments, inputs, output, orders, options, validate_on, recording, labelled)
    _check_excitation(d)
    sol = _solve(d, options)
    mdl = _model(d, sol, labelled)
    diag, warn = _solver_report(d, sol, options.solver)
    spec = d.spec
    settings: dict[str, Any] = {"input": inputs[0] if len(inputs) == 1 else list(inputs), "output": output,
                                "na": orders.na, "nb": orders.nb, "nk": orders.nk, **options.settings(),
                                "experiments": [e.name for e in d.exps], "validate_on": [e.name for e in d.vals],
                                "fixed": [spec.names[i] for i in spec.fixed], "sample_rate_hz": d.fs,
                                "trends": {k: dict(v) for k, v in d.trends.items()},
                                "derived": list(DERIVED_SETTINGS)}
    tables: dict[str, Table] = {"gains": mdl.gains}
    if len(inputs) > 1 or labelled:
        tables["zeros"] = Table(("input", "output", "freq_hz", "freq_hz_stderr", "damping", "damping_stderr",
                                 "root_re", "root_im"), mdl.zero_rows)
    fit: dict[str, float] = {}
    arrays: dict[str, np.ndarray] = {}
    if options.diagnostics:
        chk = _diagnose(d, sol, mdl, options)
        fit, arrays = chk.fit, chk.arrays
        diag = {**diag, **chk.diagnostics}
        tables = {**tables, **chk.tables}
        warn += chk.warnings
    return ArxResult(method="arx", names=spec.names, values=mdl.theta, units=mdl.units, covariance=mdl.cov,
                     stderr=np.sqrt(np.clip(np.diag(mdl.cov), 0, None)), settings=settings,
                     inputs=provenance(list(d.exps + d.vals), recording), model=mdl.model, poles=mdl.poles,
                     zeros=mdl.zeros, fit=fit, diagnostics=diag, warnings=tuple(warn), tables=tables, arrays=arrays,
                     name=name, gains=mdl.gain_values)


#: the Welch model check uses the lines whose input power is within this many dB of its peak
WELCH_EXCITED_DB = 20.0
#: SRIV is advised only for an input excited (in the WELCH_EXCITED_DB sense) on this share of the band
IV_BROADBAND_FRACTION = 0.1
#: a model whose one-step and simulation fits both stay below this [%] explains nothing
EXPLAINS_NOTHING_PCT = 5.0
#: gross outliers: LS residual scale above this many times the robust one (1.4826*MAD)
OUTLIER_SCALE_RATIO = 3.0
#: a residual beyond this many robust scales counts as an outlier
OUTLIER_SIGMAS = 5.0


@dataclass(frozen=True)
class _Checks:
    """What the diagnostics of one output's fit add to its result."""

    fit: dict[str, float]
    diagnostics: dict[str, Any]
    warnings: tuple[str, ...]
    arrays: dict[str, np.ndarray]
    tables: dict[str, Table]


@dataclass(frozen=True)
class _Fits:
    """The one-step and simulation fits: the result's fit entries and table, the residuals
    and inputs the whiteness and independence tests use, and the estimation data's sums
    ``(n, sum y, sum y^2, ||e1||^2, ||y - y_sim||^2)``."""

    fit: dict[str, float]
    table: Table
    residuals: tuple[np.ndarray, ...]
    inputs: tuple[tuple[np.ndarray, ...], ...]
    sums: np.ndarray


def _segment_fits(mdl: _Model, segs: Sequence[_Seg], label: str) -> tuple[list[tuple], np.ndarray, list[np.ndarray]]:
    """Per-segment fit rows, the pooled sums and the one-step residuals, from sums (no copies
    of the record: on 1e7 samples the concatenated arrays were most of the peak memory)."""
    acc = np.zeros(5)  # n, sum y, sum y^2, ||e1||^2, ||y - y_sim||^2
    rows, res = [], []
    for s in segs:
        # the convention validate_model uses
        mf = model_fit(mdl.nums[0], mdl.den, s.u, s.y, k0=s.k0) if len(mdl.nums) == 1 else \
            model_fit(list(mdl.nums), mdl.den, s.u.T, s.y, k0=s.k0)
        rows.append((s.name, label, mf.one_step_pct, mf.simulation_pct))
        acc += mf.sums
        res.append(mf.one_step_residual)
    return rows, acc, res


def _pooled(acc: np.ndarray) -> tuple[float, float]:
    """One-step and simulation fit [%] of the pooled sums."""
    return fit_percent_from_sums(*acc[[0, 1, 2, 3]]), fit_percent_from_sums(*acc[[0, 1, 2, 4]])


def _fits(d: _Data, sol: _Solve, mdl: _Model, solver: str) -> _Fits:
    rows, acc, res = _segment_fits(mdl, d.segs, "estimation")
    fit: dict[str, float] = {}
    fit["nrmse_one_step_pct"], fit["nrmse_simulation_pct"] = _pooled(acc)
    m_in = len(d.inputs)
    if solver == "iv" and sol.residuals:
        res = list(sol.residuals)
        us = tuple(tuple(s.us[i][s.k0:][-r.size:] for s, r in zip(d.segs, res)) for i in range(m_in))
    else:
        us = tuple(tuple(s.us[i][s.k0:] for s in d.segs) for i in range(m_in))
    n_e = sum(r.size for r in res)
    fit["rms_residual"] = float(np.sqrt(sum(float(r @ r) for r in res) / max(n_e, 1)))
    if d.vsegs:
        vrows, vacc, _ = _segment_fits(mdl, d.vsegs, "validation")
        rows += vrows
        fit["validation_nrmse_one_step_pct"], fit["validation_nrmse_simulation_pct"] = _pooled(vacc)
    table = Table(("experiment", "data", "nrmse_one_step_pct", "nrmse_simulation_pct"), rows)
    return _Fits(fit, table, tuple(res), us, acc)


def _residual_tests(fits: _Fits, inputs: Sequence[str], max_lag: int,
                    solver: str) -> tuple[list, dict[str, Any], dict[str, np.ndarray]]:
    """Whiteness and independence tests (:func:`flexid.signals.metrics.residual_tests`: one
    test, one level, 99 %), the independence test against every input."""
    m = int(min(max_lag, max(1, min(r.size for r in fits.residuals) // 4)))
    xss = [residual_tests(list(fits.residuals), list(ul), m) for ul in fits.inputs]
    xs = xss[0]
    diag: dict[str, Any] = dict(xs.diagnostics())
    if len(inputs) > 1:
        diag["residual_input_xcorr_p"] = min(x.input_xcorr_p for x in xss)
        diag["residual_input_xcorr_max"] = max(float(np.max(np.abs(x.input_xcorr))) for x in xss)
        diag["residual_input_xcorr_outside"] = sum(x.input_xcorr_outside for x in xss)
        diag["residuals_independent"] = all(x.independent for x in xss)
        diag["residual_input_xcorr_p_per_input"] = {nm: x.input_xcorr_p for nm, x in zip(inputs, xss)}
    diag["residual_kind"] = "output error (SRIV)" if solver == "iv" else "equation error (one-step prediction)"
    arrays = {"residual_autocorr": np.concatenate([[1.0], xs.autocorr]),
              "residual_input_xcorr": xs.input_xcorr if len(inputs) == 1 else np.vstack([x.input_xcorr for x in xss])}
    return xss, diag, arrays


def _robust_checks(e: np.ndarray, fit: Mapping[str, float], *, exact: bool,
                   output: str) -> tuple[dict[str, Any], list[str]]:
    """Warn when the model explains nothing, and when gross outliers inflate the residuals.

    The robust residual scale is 1.4826 * MAD (the standard deviation for Gaussian
    residuals); the LS one the residuals' RMS. Outliers of many standard deviations
    inflate the second and leave the first."""
    ls = float(np.sqrt(np.mean(e**2)))
    med = float(np.median(e))
    robust = 1.4826 * float(np.median(np.abs(e - med)))
    n_out = int(np.sum(np.abs(e - med) > OUTLIER_SIGMAS * robust)) if robust > 0 else 0
    diag = {"residual_scale_ls": ls, "residual_scale_robust": robust, "residual_outliers": n_out}
    warn = []
    one, sim = fit.get("nrmse_one_step_pct"), fit.get("nrmse_simulation_pct")
    if not exact and one is not None and sim is not None and math.isfinite(one) and math.isfinite(sim) \
            and max(one, sim) < EXPLAINS_NOTHING_PCT:
        warn.append(f"the model explains nothing of output '{output}': one-step fit {one:.2f} %, simulation fit "
                    f"{sim:.2f} % (below {EXPLAINS_NOTHING_PCT:g} %); the output may be unrelated to the input")
    if not exact and robust > 0 and ls > OUTLIER_SCALE_RATIO * robust and n_out:
        warn.append(f"gross outliers: {n_out} residuals ({100.0 * n_out / e.size:.2g} %) lie beyond "
                    f"{OUTLIER_SIGMAS:g} robust scales; LS residual scale {ls:.4g} is {ls / robust:.3g} times the "
                    f"robust scale 1.4826*MAD = {robust:.4g}; remove or clip the outliers before fitting")
    return diag, warn


def _noise_warnings(d: _Data, xss: Sequence[Any], solver: str, *, exact: bool, stable: bool, share: Sequence[float],
                    at_operating_point: bool) -> list[str]:
    """Coloured residuals under plain least squares (with the advice that fits), residuals
    correlated with an input, an unstable model."""
    spec, inputs = d.spec, d.inputs
    xs = xss[0]
    independent = all(x.independent for x in xss)
    warn = []
    if solver in ("qr", "tls") and not exact and not xs.white and spec.free.size and \
            any(spec.cols[c][0] == "y" for c in spec.free):
        # at an operating point the offset, not the noise, is what biases the fit, and SRIV on the
        # raw data is worse still (HSM150: time constant 2.8 times too slow with qr, 3.8 with iv)
        # and when the residuals also correlate with the input the structure is wrong (orders, delay,
        # a nonlinearity), which no solver mends: SRIV is advised only for coloured noise alone
        advice = ("remove the operating point first (detrend='constant'), not the solver" if at_operating_point
                  else "the residuals also correlate with the input, so the model structure is what is wrong "
                       "(na, nb, nk, a nonlinearity); another solver will not mend it" if not independent
                  else "try --solver iv" if max(share) >= IV_BROADBAND_FRACTION
                  else f"the input is excited on only {100 * max(share):.2g} % of the band (a "
                       f"step or a narrow-band signal), where SRIV is not reliably better (HSM150 step: time "
                       f"constant 0.81 s with iv against 0.52 s with qr and an independent check): compare the "
                       f"solvers on validation data (--validate-on)")
        warn.append(f"output noise with plain least squares: the residuals are not white (Ljung-Box p = "
                    f"{xs.ljung_box_p:.2g}), so the estimates are likely biased; {advice}")
    if not exact and not independent:
        which = "" if len(inputs) == 1 else \
            " '" + "', '".join(nm for nm, x in zip(inputs, xss) if not x.independent) + "'"
        warn.append(f"residuals correlate with the input{which} (p = {min(x.input_xcorr_p for x in xss):.2g}): "
                    f"unmodelled dynamics; check na, nb and nk")
    if not stable:
        warn.append("the identified model is unstable (a pole outside the unit circle); simulation fits diverge")
    return warn


def _excited(w: _Welch) -> tuple[np.ndarray, list[float]]:
    """Lines where each input's power is within WELCH_EXCITED_DB of its peak, and each input's excited share."""
    puu = w.puu
    pk = np.max(puu[:, 1:], axis=1) if puu.shape[1] > 1 else np.zeros(puu.shape[0])
    excited = puu >= pk[:, None] * 10 ** (-WELCH_EXCITED_DB / 10)
    share = [float(np.mean(ex[1:])) if puu.shape[1] > 1 else 0.0 for ex in excited]
    return excited, share


def _welch_check(mdl: _Model, w: _Welch, excited: np.ndarray, inputs: Sequence[str], output: str, fs: float,
                 coherence_min: float) -> tuple[dict[str, Any], dict[str, Table], dict[str, np.ndarray]]:
    """The nonparametric check: the model's FRF against the Welch FRF where the input is
    excited and the coherence is good; the FRF tables (``quality`` the output SNR [dB],
    FRF_COLUMNS) and arrays."""
    m_in = len(inputs)
    f, h, coh = w.freq_hz, w.h, w.coherence
    with np.errstate(divide="ignore", invalid="ignore"):
        hm = np.array([TransferFunction(num, mdl.den, 1.0 / fs).freqresp(f) for num in mdl.nums])
    # the check is made only where the input is excited (power within WELCH_EXCITED_DB of its
    # peak) and the coherence is good: above the excited band the Welch FRF is noise over noise
    # even where the coherence happens to be high (Silverbox: 22-25 dB "deviations" near Nyquist)
    good = (coh >= coherence_min)[None] & excited & (f > 0)[None] & np.isfinite(h) & (np.abs(h) > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        dev = 20 * np.log10(np.abs(hm) / np.abs(h))
    diag: dict[str, Any] = {}
    if np.any(good):
        i_, k = np.unravel_index(int(np.nanargmax(np.where(good, np.abs(dev), -np.inf))), dev.shape)
        diag["welch_max_dev_db"] = float(np.abs(dev[i_, k]))
        diag["welch_max_dev_freq_hz"] = float(f[k])
        if m_in > 1:
            diag["welch_max_dev_input"] = inputs[i_]
        anyg = np.any(good, axis=0)
        diag["welch_band_hz"] = [float(f[anyg].min()), float(f[anyg].max())]
    else:
        diag["welch_max_dev_db"] = None
        diag["welch_band_hz"] = None
    diag["welch_lines_used"] = int(np.sum(good))
    diag["welch_excited_db"] = WELCH_EXCITED_DB
    diag["welch_coherence_min"] = coherence_min
    diag["welch_nperseg"] = int(2 * (f.size - 1))
    with np.errstate(divide="ignore", invalid="ignore"):
        # the table's quality is the output SNR in dB, as in every FRF table (stepped sine,
        # broadband): gamma^2 / (1 - gamma^2) is the ratio of the output power explained by
        # the input(s) (multiple coherence with several) to the rest. The coherence itself is
        # the array welch_coherence.
        snr_db = 10 * np.log10(coh / (1 - coh))
    tables = {}
    for i, nm in enumerate(inputs):
        key = "frf" if m_in == 1 else f"frf[{nm}->{output}]"
        tables[key] = Table(FRF_COLUMNS,
                            [(float(fi), float(hi.real), float(hi.imag), float(si), float(qi), None)
                             for fi, hi, si, qi in zip(f, np.nan_to_num(h[i]), np.nan_to_num(w.hstd[i], nan=np.inf),
                                                       snr_db)])
    hm_ = np.nan_to_num(hm, nan=0.0, posinf=0.0, neginf=0.0)
    arrays = {"welch_freq_hz": f, "welch_frf": np.nan_to_num(h[0] if m_in == 1 else h), "welch_coherence": coh,
              "model_frf": hm_[0] if m_in == 1 else hm_}
    return diag, tables, arrays


def _poorly_excited(poles: Sequence[Mode], w: _Welch, fs: float) -> list[str]:
    """Resonances where the (best-excited) input carries little power."""
    puu, f = w.puu, w.freq_hz
    m_in = puu.shape[0]
    pmax = np.max(puu[:, 1:], axis=1) if puu.shape[1] > 1 else np.zeros(m_in)
    warn = []
    for mo in poles:
        if mo.damping < 1 and 0 < mo.freq_hz < 0.95 * fs / 2 and np.all(pmax > 0):
            rel = max(float(np.interp(mo.freq_hz, f, puu[i])) / pmax[i] for i in range(m_in))
            if rel < 1e-4:
                who = "input" if m_in == 1 else "best-excited input"
                warn.append(f"poorly excited band: the {who} power at the {mo.freq_hz:.3g} Hz pole is "
                            f"{10 * math.log10(max(rel, 1e-300)):.0f} dB below its peak; the mode is weakly determined")
    return warn


def _clipping(exps: Sequence[Experiment], signals: Sequence[str]) -> list[str]:
    """Clipped or saturated signals (:func:`detect_saturation`)."""
    warn = []
    for e in exps:
        for sig in signals:
            msg = detect_saturation(e.signal(sig).values)
            if msg:
                warn.append(f"clipped or saturated signal: experiment '{e.name}' signal '{sig}' has a {msg}; "
                            f"the data are not linear there (cut the clipped parts or lower the excitation)")
    return warn


def _cancels(pr: complex, ps: float, zroots: Sequence[tuple[complex, float]]) -> float | None:
    """Distance of the pole root ``pr`` (stderr ``ps``) to a zero root it cancels with, or None."""
    for zr, zs in zroots:
        if abs(pr) < 1e-6 or abs(zr) < 1e-6:
            continue
        d = abs(pr - zr)
        tol = max(1e-8 * max(abs(pr), 1.0), 2.0 * ((ps if np.isfinite(ps) else 0.0) + (zs if np.isfinite(zs) else 0.0)))
        if d <= tol and d < 0.02:
            return d
    return None


def _cancellation(mdl: _Model, fs: float) -> list[str]:
    """A near pole-zero cancellation (several inputs: the pole cancels in every input's
    numerator, a common factor of A and all B_i that the data cannot see)."""
    for pr, ps in mdl.proots:
        ds_ = [_cancels(pr, ps, zr) for zr in mdl.zroots]
        if all(d is not None for d in ds_):
            fr = abs(np.log(pr)) * fs / (2 * np.pi)
            return [f"order too high: a pole and a zero near {fr:.3g} Hz cancel within their uncertainty "
                    f"(|p - z| = {max(ds_):.2g}); lower na and nb"]
    return []


def _diagnose(d: _Data, sol: _Solve, mdl: _Model, options: ArxOptions) -> _Checks:
    """Fits, residual tests, the Welch check and the warnings of one output's fit."""
    stable = bool(np.all(np.abs(mdl.model.poles()) <= 1.0 + 1e-6)) if mdl.den.size > 1 else True
    fits = _fits(d, sol, mdl, options.solver)
    xss, diag, arrays = _residual_tests(fits, d.inputs, options.max_lag, options.solver)
    y_rms = math.sqrt(fits.sums[2] / fits.sums[0]) if fits.sums[0] > 0 else 0.0
    exact = fits.fit["rms_residual"] <= 1e-9 * max(y_rms, 1e-300)
    res = fits.residuals
    rdiag, warn = _robust_checks(res[0] if len(res) == 1 else np.concatenate(res), fits.fit, exact=exact,
                                 output=d.output)
    # the Welch spectra (also the nonparametric check); the inputs' excited share of the band
    w = _welch(d.segs, d.fs)
    excited, share = _excited(w)
    warn += _noise_warnings(d, xss, options.solver, exact=exact, stable=stable, share=share,
                            at_operating_point=bool(d.op_points))
    wdiag, tables, warrays = _welch_check(mdl, w, excited, d.inputs, d.output, d.fs, options.coherence_min)
    warn += _poorly_excited(mdl.poles, w, d.fs)
    warn += _clipping(d.exps, list(d.inputs) + [d.output])
    warn += _cancellation(mdl, d.fs)
    if sol.cond > 1e10:
        warn.append(f"the regressor is badly conditioned (condition number {sol.cond:.2g}); estimates are fragile")
    return _Checks(fits.fit, {"stable": stable, **diag, **rdiag, **wdiag}, tuple(warn), {**arrays, **warrays},
                   {"fit": fits.table, **tables})


@dataclass(frozen=True)
class _Welch:
    """The Welch H1 estimate of the output on the input(s): lines [Hz] (DC included),
    ``h`` and its standard deviation ``hstd`` (one row per input), the (multiple) coherence,
    each input's one-sided power density ``puu`` and the number of averages."""

    freq_hz: np.ndarray
    h: np.ndarray
    coherence: np.ndarray
    puu: np.ndarray
    n_avg: int
    hstd: np.ndarray


def _welch(segs: Sequence[_Seg], fs: float) -> _Welch:
    """Welch H1 of the raw (unfiltered, not detrended) data on the kernel
    :func:`flexid.signals.frf.welch_spectra_from`: Hann, half overlap, segments of the
    largest power of two within 32..4096 not above an eighth of the shortest record, each
    segment's mean removed, the experiments' one-sided densities weighted by their lengths.
    One input: ``H = S_uy / S_uu``, coherence ``|S_uy|^2 / (S_uu S_yy)``, standard deviation
    ``|H| sqrt((1 - g2) / (2 n_avg g2))``. Several: ``H = S_uu^-1 S_uy`` (one row per input),
    the multiple coherence ``S_yu S_uu^-1 S_uy / S_yy`` and the standard deviation of each
    entry ``sqrt((1 - coh) S_yy [S_uu^-1]_ii / (2 n_avg))`` (Bendat and Piersol, multiple inputs)."""
    nmin = min(s.y_raw.size for s in segs)
    nper = int(min(4096, max(32, 2 ** int(math.floor(math.log2(max(nmin / 8, 32)))))))
    nper = min(nper, nmin)
    m = len(segs[0].u_raws)
    P: Any = 0.0
    n_avg = 0
    f = np.zeros(0)
    for s in segs:
        chans = s.u_raws + (s.y_raw,)
        # reads of at most 128 segments, as before the kernel was shared (memory independent of the record)
        sp = welch_spectra_from(lambda a, b, c=chans: np.stack([x[a:b] for x in c]), s.y_raw.size, fs,
                                segment_length=nper, overlap=(nper // 2) / nper,
                                chunk_samples=127 * (nper - nper // 2) + nper, who="fit_arx: Welch check")
        f = sp.freq_hz
        P = P + s.y_raw.size * sp.density()
        n_avg += max(1, (s.y_raw.size - nper) // (nper // 2) + 1)
    puu = np.real(np.array([P[:, i, i] for i in range(m)]))
    pyy = np.real(P[:, m, m])
    puy = P[:, :m, m]
    if m == 1:
        with np.errstate(divide="ignore", invalid="ignore"):
            h = puy[:, 0] / puu[0]
            coh = np.nan_to_num(np.abs(puy[:, 0]) ** 2 / (puu[0] * pyy))
            hstd = np.abs(h) * np.sqrt((1 - coh) / (2 * max(n_avg, 1) * coh))
        return _Welch(f, h[None], coh, puu, n_avg, hstd[None])
    F = f.size
    h = np.full((m, F), np.nan + 0j)
    coh = np.zeros(F)
    hstd = np.full((m, F), np.inf)
    for k in range(F):
        try:
            Pinv = np.linalg.inv(P[k, :m, :m])
        except np.linalg.LinAlgError:
            continue
        if not np.all(np.isfinite(Pinv)):
            continue
        h[:, k] = Pinv @ puy[k]
        if pyy[k] > 0:
            coh[k] = float(np.clip(np.real(np.conj(puy[k]) @ h[:, k]) / pyy[k], 0.0, 1.0))
            hstd[:, k] = np.sqrt(np.maximum((1 - coh[k]) * pyy[k] * np.real(np.diag(Pinv)), 0.0) / (2 * max(n_avg, 1)))
    return _Welch(f, h, coh, puu, n_avg, hstd)


# ----------------------------------------------------------------------------- order selection
def _int_range(v: Any, name: str, lo: int) -> list[int]:
    """``3``, ``[1, 2, 4]`` or ``"1:8"`` (inclusive) -> a sorted list of distinct integers >= lo."""
    if isinstance(v, str):
        parts = v.replace(" ", "").split(":")
        try:
            if len(parts) == 1:
                vals = [int(parts[0])]
            elif len(parts) == 2:
                vals = list(range(int(parts[0]), int(parts[1]) + 1))
            else:
                raise ValueError
        except ValueError:
            raise OptionError(f"select_arx_order: {name} must be an integer or a range LO:HI, got {v!r}") from None
    elif isinstance(v, numbers.Integral) and not isinstance(v, bool):
        vals = [int(v)]
    else:
        try:
            vals = [check_int("select_arx_order", name, x, lo) for x in v]
        except TypeError:
            raise OptionError(f"select_arx_order: {name} must be an integer, a list or LO:HI, got {v!r}") from None
    if not vals or min(vals) < lo:
        raise OptionError(f"select_arx_order: {name} must hold integers >= {lo}, got {v!r}")
    return sorted(set(vals))


@dataclass(frozen=True, eq=False, repr=False)
class ArxOrderResult(Result):
    """Result of :func:`select_arx_order` (method ``"arx.orders"``): the grid table and the
    recommendation; its summary prints both. No diagnostics (:class:`~flexid.results.NoDiagnostics`)."""

    diagnostics_type = NoDiagnostics

    options_type = ArxOrderOptions

    @property
    def recommended(self) -> dict[str, int]:
        """``{"na", "nb", "nk"}`` of the recommended model."""
        return dict(self.settings["recommended"])

    def summary(self) -> Summary:
        """The grid as a table (loss, AIC, BIC, FPE, validation fit) and the recommendation with its reason."""
        t = self.tables["orders"]
        text = "\n".join([f"flexid {self.method} result '{self.name}' ({self.settings.get('order_convention')})",
                          _text_table(t.columns, t.rows), f"recommended: {self.settings['reason']}"])
        html = f"<h3>{self.method}</h3><pre>{text}</pre>"
        return Summary(text, html, t.columns, tuple(t.rows))


#: the recommendation with validation data: least BIC among the models whose validation
#: simulation fit is within this many percentage points of the best one
ORDER_FIT_MARGIN_PCT = 1.0


@takes_options(ArxOrderOptions)
def select_arx_order(experiments: Experiment | Sequence[Experiment | str] | Recording, *, input: str, output: str,
                     nk: Any = 1, validate_on: Experiment | Sequence[Experiment | str] | None = None,
                     recording: Recording | None = None, name: str = "arx_orders",
                     options: ArxOrderOptions) -> ArxOrderResult:
    """Fit ARX models over a grid of orders and delays and recommend one (MATLAB ``arxstruc``/``selstruc``).

    Order ``n`` is the model ``na = n``, ``nb = n - 1`` (``n`` numerator coefficients
    ``b0 .. b_{n-1}`` after the delay ``nk``: the structure of an ``n``-th order system
    sampled with a zero-order hold). For each grid point, with ``N`` regressor rows, ``p =
    2n`` parameters and the loss ``V = RSS / N`` (the solver's residual sum of squares):

    * ``AIC = N ln V + 2 p``, ``BIC = N ln V + p ln N``,
      ``FPE = V (1 + p/N) / (1 - p/N)`` (Akaike; Ljung, *System Identification*, 2nd ed., sec. 16.4);
    * with ``validate_on``, the validation one-step and simulation fits [%].

    The recommendation is the grid point of least BIC (consistent in the order when the
    model set holds the system); with validation data, the one of least BIC among those
    whose validation simulation fit is within :data:`ORDER_FIT_MARGIN_PCT` points of the
    best one (a model that does not validate is never recommended). The reason is stated in ``settings["reason"]`` and in the notes.

    The default solver is ``"iv"``: under output noise the equation error of plain least
    squares is the noise filtered by ``A`` (coloured), which every extra order reduces,
    so the criteria keep choosing the largest order (a 4th-order system at 40 dB SNR: BIC
    picked order 6 of 1-6 in 20 of 20 runs with ``"qr"``, the true order and delay in 20
    of 20 with ``"iv"``, whose residuals are the white output error).

    Parameters
    ----------
    experiments, input, output, detrend, prefilter, validate_on, recording
        As :func:`fit_arx`; ``output`` one signal. Several inputs (MISO) share the grid
        point's ``nb = n - 1`` and ``nk`` (``p = n + len(input) n`` parameters).
    solver : {"iv", "qr", "tls"}
        As :func:`fit_arx`; default ``"iv"`` (above).
    orders : int, sequence of int, or str "LO:HI"
        Model orders ``n >= 1`` to try (inclusive range).
    nk : int, sequence of int, or str "LO:HI"
        Input delays [samples] to try.
    name : str
        Result name.

    Returns
    -------
    ArxOrderResult
        ``method = "arx.orders"``; ``tables["orders"]`` with columns ``n``, ``na``, ``nb``,
        ``nk``, ``n_params``, ``loss``, ``aic``, ``bic``, ``fpe``, ``validation_fit_pct``
        (NaN without ``validate_on``); ``settings["recommended"]`` ``{"na", "nb", "nk"}`` and
        ``settings["reason"]``; ``arrays["bic"]`` etc. per grid row.

    Raises
    ------
    OptionError
        Bad ``orders`` or ``nk`` (not integers, empty range, order < 1, delay < 0) and
        everything :func:`fit_arx` refuses.
    """
    if not isinstance(output, str):
        raise OptionError(f"select_arx_order: output must be one signal name (str), got {output!r}; the order "
                          f"selection is for one output (several inputs share the orders and delay of each grid "
                          f"point); select each output's orders on its own")
    ns = _int_range(options.orders, "orders", 1)
    nks = _int_range(nk, "nk", 0)
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlexidWarning)
        for n in ns:
            for k in nks:
                r = fit_arx(experiments, input=input, output=output, na=n, nb=n - 1, nk=k, solver=options.solver,
                            detrend=options.detrend, prefilter=options.prefilter, validate_on=validate_on,
                            recording=recording,
                            diagnostics=validate_on is not None)
                nr = int(r.diagnostics.n_rows)
                p = int(r.diagnostics.n_parameters_free)
                v = max(float(r.diagnostics.rss) / nr, 1e-300)
                fpe = v * (1 + p / nr) / (1 - p / nr) if p < nr else float("inf")
                vf = float(r.fit.get("validation_nrmse_simulation_pct", float("nan")))
                rows.append((n, n, n - 1, k, p, v, nr * math.log(v) + 2 * p, nr * math.log(v) + p * math.log(nr),
                             fpe, vf))
    cols = ("n", "na", "nb", "nk", "n_params", "loss", "aic", "bic", "fpe", "validation_fit_pct")
    arr = np.array([r[4:] for r in rows], dtype=float)
    ibic = int(np.argmin(arr[:, 3]))
    pick = {c: int(np.argmin(arr[:, j])) for c, j in (("aic", 2), ("bic", 3), ("fpe", 4))}

    def lab(i: int) -> str:
        return f"na={rows[i][1]}, nb={rows[i][2]}, nk={rows[i][3]}"

    if validate_on is not None and np.any(np.isfinite(arr[:, 5])):
        best = float(np.nanmax(arr[:, 5]))
        near = [j for j in range(len(rows)) if np.isfinite(arr[j, 5]) and arr[j, 5] >= best - ORDER_FIT_MARGIN_PCT]
        i = min(near, key=lambda j: arr[j, 3])
        reason = (f"{lab(i)}: least BIC ({arr[i, 3]:.6g}) among the {len(near)} models whose validation simulation "
                  f"fit is within {ORDER_FIT_MARGIN_PCT:g} points of the best ({best:.2f} %; this one "
                  f"{arr[i, 5]:.2f} %); BIC alone picks {lab(pick['bic'])}, AIC {lab(pick['aic'])}, "
                  f"FPE {lab(pick['fpe'])}")
    else:
        i = ibic
        reason = (f"{lab(i)}: least BIC ({arr[i, 3]:.6g}); AIC picks {lab(pick['aic'])}, FPE {lab(pick['fpe'])}"
                  + ("" if pick["aic"] == i else "; AIC and FPE penalise extra parameters less and tend to overfit"))
    settings = {"input": input, "output": output, **options.settings(), "nk": nks,
                "order_convention": "na = n, nb = n - 1",
                "recommended": {"na": rows[i][1], "nb": rows[i][2], "nk": rows[i][3]}, "reason": reason,
                "criteria_picks": {c: {"na": rows[j][1], "nb": rows[j][2], "nk": rows[j][3]} for c, j in pick.items()}}
    inputs = provenance(_as_experiments(experiments, recording, "experiments"), recording)
    return ArxOrderResult(method="arx.orders", settings=settings, tables={"orders": Table(cols, rows)},
                          arrays={c: arr[:, j] for j, c in enumerate(cols[4:])}, inputs=inputs, name=name)


# ----------------------------------------------------------------------------- series models
def series_submodels(h1: ArxResult | TransferFunction, h2: ArxResult | TransferFunction, *,
                     prefilter: Prefilter | tuple[int, float] | None = None, name: str = "arx_series") -> ArxResult:
    """Combine two identified submodels in series, H3 = H2 * H1 (thesis 6.3.2, eq. 6.3-6.5).

    Each pole and zero is estimated once: H1 (input -> strain) carries the resonance,
    H2 (strain -> motor angle, denominator known) the anti-resonance. The two estimates
    are treated as independent (block-diagonal covariance).

    Parameters
    ----------
    h1 : ArxResult or TransferFunction
        First block (its input is the input of H3).
    h2 : ArxResult or TransferFunction
        Second block (its output is the output of H3); same ``dt``.
    prefilter : Prefilter or (order, cutoff_hz), optional
        The identification/measurement filter whose transfer function (eq. 6.5) is
        appended: the model becomes ``Hf * H2 * H1`` (input -> filtered output).

    Returns
    -------
    ArxResult
        ``method = "arx.series"``; params ``H1.*`` and ``H2.*``; ``model`` the series
        transfer function; poles and zeros of the blocks with their stderr (the prefilter's
        with stderr 0); ``tables["gains"]`` with the DC gain and N_a of H3 (eq. 3.26);
        ``stages`` the two block results.
    """
    blocks = []
    for lab, h in (("H1", h1), ("H2", h2)):
        if isinstance(h, ArxResult) or (isinstance(h, Result) and isinstance(h.model, TransferFunction)):
            tf = h.model
            cov = h.covariance if h.covariance is not None else np.zeros((h.values.size, h.values.size))
            na = len(tf.den) - 1
            nkk = int(np.argmax(tf.num != 0)) if np.any(tf.num) else 0
            blocks.append((lab, tf, h, cov, na, nkk))
        elif isinstance(h, TransferFunction):
            blocks.append((lab, h, None, None, len(h.den) - 1, 0))
        else:
            raise OptionError(f"series_submodels: {lab} must be an ArxResult or a TransferFunction, got {type(h).__name__}")
    (_, t1, r1, c1, na1, nk1), (_, t2, r2, c2, na2, nk2) = blocks
    if t1.dt is None or t2.dt is None or abs(t1.dt - t2.dt) > 1e-12 * t1.dt:
        raise OptionError(f"series_submodels: H1 and H2 must be discrete with one dt, got {t1.dt} and {t2.dt}")
    dt = t1.dt
    h3 = t2.series(t1)
    names: list[str] = []
    values: list[float] = []
    units: list[str] = []
    covs = []
    offs = []
    for lab, tf, r, c, _, _ in blocks:
        offs.append(len(names))
        if r is not None:
            names += [f"{lab}.{n}" for n in r.names]
            values += list(r.values)
            units += list(r.units)
            covs.append(c)
    cov = np.zeros((len(names), len(names)))
    o = 0
    for c in covs:
        cov[o:o + c.shape[0], o:o + c.shape[0]] = c
        o += c.shape[0]
    poles: list[Mode] = []
    zeros: list[Mode] = []
    for (lab, tf, r, c, na, nkk), off in zip(blocks, offs):
        if r is not None and r.poles:
            poles += list(r.poles)
            zeros += list(r.zeros)
        else:
            poles += tf.pole_modes()
            zeros += tf.zero_modes()
    model = h3
    pf = None
    if prefilter is not None:
        pf = _resolve_prefilter(prefilter, 1.0 / dt, who="series_submodels")
        ftf = pf.transfer_function(input=h3.output, output=h3.output)
        model = ftf.series(h3)
        poles += [replace(m, freq_hz_stderr=0.0, damping_stderr=0.0) for m in ftf.pole_modes()]
        zeros += [replace(m, freq_hz_stderr=0.0, damping_stderr=0.0) for m in ftf.zero_modes()]
    poles.sort(key=lambda m: m.freq_hz)
    zeros.sort(key=lambda m: m.freq_hz)
    # gains of H3 (without the filter, whose DC gain is 1) by the delta method via finite steps
    gains = _series_gains(blocks, offs, cov, dt, len(names))
    gtable = Table(("quantity", "value", "stderr", "units"),
                   (("dc_gain", gains["dc_gain"][0], gains["dc_gain"][1], ""),
                    ("N_a", gains["N_a"][0], gains["N_a"][1], "")))
    stages = tuple(r.replace(name=lab) for lab, _, r, _, _, _ in blocks if r is not None)
    settings = {"h1": {"num": t1.num.tolist(), "den": t1.den.tolist()},
                "h2": {"num": t2.num.tolist(), "den": t2.den.tolist()},
                "prefilter": None if pf is None else {"order": pf.order, "cutoff_hz": pf.cutoff_hz},
                "includes_prefilter": pf is not None, "dt": dt}
    return ArxResult(method="arx.series", names=tuple(names), values=np.array(values), units=tuple(units),
                     covariance=cov if names else None, settings=settings, model=model, poles=tuple(poles),
                     zeros=tuple(zeros), tables={"gains": gtable}, stages=stages, name=name, gains=ArxGains.of(gains),
                     inputs=tuple(i for _, _, r, _, _, _ in blocks if r is not None for i in r.inputs))


def _series_gains(blocks, offs, cov, dt, p) -> dict[str, tuple[float | None, float | None]]:
    def compute(vec: np.ndarray | None) -> tuple[float | None, float | None]:
        tfs = []
        for (lab, tf, r, _, na, nkk), off in zip(blocks, offs):
            if r is None or vec is None:
                tfs.append(tf)
                continue
            th = vec[off:off + r.values.size]
            den = np.concatenate([[1.0], th[:na]])
            num = np.concatenate([np.zeros(nkk), th[na:]])
            tfs.append(TransferFunction(num, den, dt))
        h3 = tfs[1].series(tfs[0])
        g = _gains(h3.num, h3.den, np.full(h3.num.size, -1), np.full(h3.den.size, -1), np.zeros((0, 0)), dt)
        return g["dc_gain"][0], g["N_a"][0]

    base = np.array([v for (lab, tf, r, _, _, _) in blocks if r is not None for v in r.values]) if p else None
    v0 = compute(base)
    out: dict[str, tuple[float | None, float | None]] = {}
    for k, key in enumerate(("dc_gain", "N_a")):
        if v0[k] is None or base is None:
            out[key] = (v0[k], None)
            continue
        grad = np.zeros(p)
        for i in range(p):
            h = 1e-7 * max(abs(base[i]), 1e-12)
            b2 = base.copy()
            b2[i] += h
            vi = compute(b2)[k]
            grad[i] = (vi - v0[k]) / h if vi is not None else np.nan
        var = float(grad @ cov @ grad) if np.all(np.isfinite(grad)) else np.nan
        out[key] = (v0[k], math.sqrt(var) if var >= 0 else None)
    return out
