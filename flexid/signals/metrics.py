"""How well a model's simulation matches a record: one convention for every caller.

``fit_arx`` (estimation and ``validate_on`` records), ``validate_model`` and the report's
time-domain plot all compute the simulation fit here, so the same model on the same
record gives the same figure everywhere.

The simulation runs the model's difference equation on the recorded input with its
**initial state estimated** by least squares from the record (as MATLAB's ``compare``
with ``InitialCondition = 'estimate'``): a record that does not start at rest (or at
zero output) is not charged for the transient the unknown initial state causes. The
free response of a model with ``n = max(len(num), len(den)) - 1`` states is a linear
combination of ``n`` basis responses (``scipy.signal.lfilter`` from each unit initial
state); their weights are fitted to ``y - B/A u`` by normal equations summed over blocks
of the record (memory independent of its length), until a stable model's free response
has decayed below 1e-15 of its peak (a model with poles on or outside the unit circle
uses the whole record). Before this module the three callers
used a zero state, the first sample as an offset, and the mean of the first 50
samples, which on a record that does not start at zero gave 62 % where the model's
fit is 81 %.

The fit is the normalised root-mean-square error fit of MATLAB's ``compare``:
``100 (1 - ||y - y_sim|| / ||y - mean(y)||)`` [%]; 100 is perfect, 0 is no better than
the mean, negative is worse.

The residual tests (:func:`residual_tests`) are those of MATLAB's ``resid``, at one
level for every caller (``residual_test_level``, default 99 %, MATLAB's): the sample autocorrelation of the
(demeaned) residuals at lags 1..M with the Ljung-Box portmanteau statistic (whiteness),
and their cross-correlation with the (demeaned) input at lags -M..M with the sum of
squares of the lags >= 0 (independence); each correlation has the band
``z_((1+level)/2) / sqrt(N)``. Records made of several segments are pooled: products
are summed within segments only, never across a joint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from scipy.signal import lfilter

from flexid.errors import OptionError, refuse_unknown_options

__all__ = ["fit_percent", "fit_percent_from_sums", "simulate_response", "equation_error", "ModelFit", "model_fit",
           "ResidualTests", "residual_tests"]


def fit_percent(y: np.ndarray, y_model: np.ndarray) -> float:
    """NRMSE fit ``100 (1 - ||y - y_model|| / ||y - mean y||)`` [%]; NaN for a constant ``y``.

    Parameters
    ----------
    y, y_model : ndarray, shape (N,)
        Measured and modelled output, in the same units.
    """
    y = np.asarray(y, float)
    d = np.linalg.norm(y - np.mean(y))   # the two-pass form: no cancellation on a large mean
    if not d > 0:
        return float("nan")
    return float(100.0 * (1.0 - np.linalg.norm(y - np.asarray(y_model, float)) / d))


def fit_percent_from_sums(n: float, sum_y: float, sum_y2: float, sum_e2: float) -> float:
    """:func:`fit_percent` from sums over one or several records pooled: the sample count,
    ``sum y``, ``sum y^2`` and ``sum (y - y_model)^2`` (no copy of the records; used by
    ``fit_arx`` on long and multi-segment records)."""
    d2 = sum_y2 - sum_y * sum_y / n if n > 0 else 0.0
    if not d2 > 0:
        return float("nan")
    return float(100.0 * (1.0 - math.sqrt(max(sum_e2, 0.0)) / math.sqrt(d2)))


def simulate_response(num: np.ndarray, den: np.ndarray, u: np.ndarray, y: np.ndarray | None = None, *,
                      initial: str = "estimate") -> np.ndarray:
    """Simulated output of ``num/den`` (ascending powers of ``z^-1``) driven by ``u``.

    Parameters
    ----------
    num, den : ndarray
        Numerator and denominator coefficients in ascending powers of ``z^-1``
        (``den[0] != 0``).
    u : ndarray, shape (N,)
        Input samples.
    y : ndarray, shape (N,), optional
        Measured output; needed for ``initial="estimate"``.
    initial : {"estimate", "zero"}
        ``"estimate"``: the initial state that best fits ``y`` (least squares over the
        whole record; module docstring). ``"zero"``: the model starts at rest.

    Returns
    -------
    ndarray, shape (N,)
        Simulated output.
    """
    if initial not in ("estimate", "zero"):
        raise ValueError(f"simulate_response: initial must be 'estimate' or 'zero', got {initial!r}")
    num = np.atleast_1d(np.asarray(num, float))
    den = np.atleast_1d(np.asarray(den, float))
    u = np.asarray(u, float)
    n = max(num.size, den.size) - 1
    if initial == "zero" or y is None or n == 0 or u.size <= n:
        return lfilter(num, den, u)
    # the output is linear in the initial state z: y_sim(z) = lfilter(num, den, u, zi=z), whose
    # free part is sum_j z_j g_j (g_j: the response from the unit state e_j). The normal
    # equations of min ||y - y_sim(z)|| are summed block by block, so no N x n basis is held.
    y = np.asarray(y, float)
    ys = lfilter(num, den, u)
    G = np.zeros((n, n))
    h = np.zeros(n)
    states = np.eye(n)
    block = 1 << 14
    zero = np.zeros(min(block, u.size))
    peak = 0.0
    for k0 in range(0, u.size, block):
        m = min(block, u.size - k0)
        cols = np.empty((m, n))
        for j in range(n):
            cols[:, j], states[j] = lfilter(num, den, zero[:m], zi=states[j])
        if not np.all(np.isfinite(cols)):  # an unstable model's free response overflows: start at rest
            return ys
        G += cols.T @ cols
        h += cols.T @ (y[k0:k0 + m] - ys[k0:k0 + m])
        peak = max(peak, float(np.max(np.abs(cols))))
        if float(np.max(np.abs(states))) <= 1e-15 * peak:  # a stable model's free response has died out
            break
    end = k0 + m
    z = np.linalg.lstsq(G, h, rcond=1e-13)[0]
    # add the fitted free response to the forced one over the samples where it lives (the
    # forced response is not filtered a second time)
    for k0 in range(0, end, block):
        m = min(block, end - k0)
        free, z = lfilter(num, den, zero[:m], zi=z)
        ys[k0:k0 + m] += free
    return ys


def equation_error(num: np.ndarray, den: np.ndarray, u: np.ndarray, y: np.ndarray, k0: int) -> np.ndarray:
    """One-step-ahead prediction error ``A(q) y(k) - B(q) u(k)`` for ``k = k0 .. N-1``.

    Parameters
    ----------
    num, den : ndarray
        Numerator and denominator in ascending powers of ``z^-1`` (``den[0] = 1``).
    u, y : ndarray, shape (N,)
        Input and output samples.
    k0 : int
        First sample with all lags inside the record (``max(len(num), len(den)) - 1`` or more).

    Returns
    -------
    ndarray, shape (N - k0,)
        Residual in the output's unit.
    """
    n = y.size
    r = np.convolve(y, den)[k0:n]
    if np.any(num):
        r -= np.convolve(u, num)[k0:n]
    return r


@dataclass(frozen=True)
class ModelFit:
    """One-step and simulation fit of a model on one record (:func:`model_fit`).

    Attributes
    ----------
    sums : ndarray, shape (5,)
        ``[n, sum y, sum y^2, ||e_1||^2, ||y - y_sim||^2]`` over samples ``k0 .. N-1``
        (pool records by adding them; :func:`fit_percent_from_sums`).
    one_step_residual : ndarray, shape (N - k0,)
        ``A(q) y - B(q) u`` [output unit].
    y_sim : ndarray, shape (N,) or None
        Simulated output (initial state estimated), when asked for.
    k0 : int
        First sample scored.
    """

    sums: np.ndarray
    one_step_residual: np.ndarray
    y_sim: np.ndarray | None
    k0: int

    @property
    def one_step_pct(self) -> float:
        """One-step-ahead NRMSE fit [%]."""
        return fit_percent_from_sums(*self.sums[[0, 1, 2, 3]])

    @property
    def simulation_pct(self) -> float:
        """Simulation NRMSE fit [%] (initial state estimated from the record)."""
        return fit_percent_from_sums(*self.sums[[0, 1, 2, 4]])


def model_fit(num: np.ndarray, den: np.ndarray, u: np.ndarray, y: np.ndarray, *, k0: int | None = None,
              keep_simulation: bool = False) -> ModelFit:
    """The one-step and simulation fit of ``num/den`` on a record, scored on one window.

    Both fits are scored over samples ``k0 .. N-1``, the rows an ARX fit uses, so
    ``fit_arx(..., validate_on=E)`` and ``validate_model(model, E)`` give the same
    figures; the simulation runs over the whole record with its initial state estimated
    (:func:`simulate_response`).

    Parameters
    ----------
    num, den : ndarray
        Ascending powers of ``z^-1``. Several inputs (a MISO model ``A y = sum_i B_i u_i``,
        ``u`` of shape (N, m)): ``num`` is a sequence of ``m`` numerators.
    u : ndarray, shape (N,) or (N, m)
        Input(s).
    y : ndarray, shape (N,)
        Output.
    k0 : int, optional
        First scored sample; default ``max(len(num), len(den)) - 1``.
    keep_simulation : bool
        Return the simulated output in ``y_sim``.

    Returns
    -------
    ModelFit
        For several inputs the one-step residual is ``A y - sum_i B_i u_i`` and the
        simulation the sum of the forced responses plus the free response of ``1/A``
        whose initial state fits ``y`` best (as :func:`simulate_response` for one input).
    """
    if np.ndim(u) == 2:
        return _model_fit_miso(num, den, u, y, k0=k0, keep_simulation=keep_simulation)
    num = np.atleast_1d(np.asarray(num, float))
    den = np.atleast_1d(np.asarray(den, float))
    u = np.asarray(u, float)
    y = np.asarray(y, float)
    k0 = max(num.size, den.size) - 1 if k0 is None else int(k0)
    e1 = equation_error(num, den, u, y, k0)
    ys = simulate_response(num, den, u, y)
    yt = y[k0:]
    d = yt - ys[k0:]
    sums = np.array([yt.size, yt.sum(), yt @ yt, e1 @ e1, d @ d])
    return ModelFit(sums, e1, ys if keep_simulation else None, k0)


def _model_fit_miso(nums: Sequence[np.ndarray], den: np.ndarray, u: np.ndarray, y: np.ndarray, *,
                    k0: int | None, keep_simulation: bool) -> ModelFit:
    """:func:`model_fit` for a MISO model: ``u`` of shape (N, m), one numerator per column."""
    u = np.asarray(u, float)
    y = np.asarray(y, float)
    den = np.atleast_1d(np.asarray(den, float))
    nums = [np.atleast_1d(np.asarray(b, float)) for b in nums]
    if len(nums) != u.shape[1]:
        raise ValueError(f"model_fit: {len(nums)} numerators for {u.shape[1]} input columns")
    L = max(b.size for b in nums)
    k0 = max(L, den.size) - 1 if k0 is None else int(k0)
    n = y.size
    e1 = np.convolve(y, den)[k0:n]
    forced = np.zeros(n)
    for i, b in enumerate(nums):
        if np.any(b):
            e1 -= np.convolve(u[:, i], b)[k0:n]
            forced += lfilter(b, den, u[:, i])
    # the free response of 1/A (it does not depend on the numerators) fitted to what the inputs leave
    ys = forced + simulate_response(np.zeros(L), den, np.zeros(n), y - forced)
    yt = y[k0:]
    d = yt - ys[k0:]
    sums = np.array([yt.size, yt.sum(), yt @ yt, e1 @ e1, d @ d])
    return ModelFit(sums, e1, ys if keep_simulation else None, k0)


@dataclass(frozen=True)
class ResidualTests:
    """Whiteness and independence of residuals (:func:`residual_tests`).

    Attributes
    ----------
    autocorr : ndarray, shape (M,)
        Residual autocorrelation at lags 1..M [1].
    input_xcorr : ndarray, shape (2M+1,)
        Residual-input cross-correlation at lags -M..M, ``sum e(k) u(k - tau)`` [1].
    bound : float
        Band of each correlation at ``level`` [1] (diagnostic ``residual_corr_bound``).
    level : float
        Confidence level of the band and of the two tests (the ``residual_test_level`` of
        :func:`residual_tests` and of the diagnostics).
    ljung_box_q, ljung_box_p : float
        Portmanteau statistic of the autocorrelation and its p-value (chi^2, M dof).
    input_xcorr_p : float
        p-value of ``N sum_{tau>=0} r_eu(tau)^2`` (chi^2, M+1 dof).
    n : int
        Residual samples.
    """

    autocorr: np.ndarray
    input_xcorr: np.ndarray
    bound: float
    level: float
    ljung_box_q: float
    ljung_box_p: float
    input_xcorr_p: float
    n: int

    @property
    def max_lag(self) -> int:
        return int(self.autocorr.size)

    @property
    def autocorr_outside(self) -> int:
        """Lags whose autocorrelation leaves the band."""
        return int(np.sum(np.abs(self.autocorr) > self.bound))

    @property
    def input_xcorr_outside(self) -> int:
        """Lags whose cross-correlation leaves the band."""
        return int(np.sum(np.abs(self.input_xcorr) > self.bound))

    @property
    def white(self) -> bool:
        """The Ljung-Box test does not reject whiteness at ``level``."""
        return bool(self.ljung_box_p >= 1.0 - self.level)

    @property
    def independent(self) -> bool:
        """The cross-correlation test does not reject independence from the input at ``level``."""
        return bool(self.input_xcorr_p >= 1.0 - self.level)

    def diagnostics(self) -> dict[str, float | int | bool]:
        """The diagnostics every pipeline reports under these names (``fit_arx``, ``validate_model``)."""
        return {"residual_whiteness_p": self.ljung_box_p, "residual_ljung_box_q": self.ljung_box_q,
                "residual_corr_bound": self.bound, "residual_test_level": self.level,
                "residual_autocorr_max": float(np.max(np.abs(self.autocorr))) if self.autocorr.size else 0.0,
                "residual_autocorr_outside": self.autocorr_outside,
                "residual_input_xcorr_max": float(np.max(np.abs(self.input_xcorr))),
                "residual_input_xcorr_outside": self.input_xcorr_outside,
                "residual_input_xcorr_p": self.input_xcorr_p, "residual_max_lag": self.max_lag,
                "residuals_white": self.white, "residuals_independent": self.independent}


def residual_tests(residuals: Sequence[np.ndarray], inputs: Sequence[np.ndarray], max_lag: int, *,
                   residual_test_level: float = 0.99, **unknown: Any) -> ResidualTests:
    """Whiteness and input independence of residuals, pooled over segments.

    Parameters
    ----------
    residuals, inputs : sequence of ndarray
        One residual and one input array per segment, equal lengths within a segment.
    max_lag : int
        Largest lag M [samples], >= 1.
    residual_test_level : float
        Confidence level in (0, 1); default 0.99 (MATLAB ``resid``). The diagnostic of the
        same name; ``level`` (the confidence level of intervals elsewhere) is refused.

    Returns
    -------
    ResidualTests

    Raises
    ------
    OptionError
        An unknown keyword (``level``: named with its new name), a level outside (0, 1) or
        ``max_lag < 1``.
    """
    from scipy import stats

    refuse_unknown_options("residual_tests", unknown, ["residual_test_level"])
    level = residual_test_level
    if not 0.0 < level < 1.0:
        raise OptionError(f"residual_tests: residual_test_level must be in (0, 1), got {level}")
    if int(max_lag) < 1:
        raise OptionError(f"residual_tests: max_lag must be >= 1, got {max_lag}")
    M = int(max_lag)
    res = [np.asarray(r, float) for r in residuals]
    inp = [np.asarray(v, float) for v in inputs]
    n = sum(r.size for r in res)
    rbar = sum(float(r.sum()) for r in res) / max(n, 1)
    ubar = sum(float(v.sum()) for v in inp) / max(sum(v.size for v in inp), 1)
    res = [r - rbar for r in res]
    inp = [v - ubar for v in inp]
    r0 = sum(float(r @ r) for r in res)
    u0 = sum(float(v @ v) for v in inp)
    ac = np.zeros(M + 1)
    xc = np.zeros(2 * M + 1)
    for r, v in zip(res, inp):
        m = r.size
        for t in range(min(M + 1, m)):
            ac[t] += float(r[t:] @ r[: m - t])
        for j, t in enumerate(range(-M, M + 1)):
            if abs(t) < m:
                xc[j] += float(r[t:] @ v[: m - t]) if t >= 0 else float(r[: m + t] @ v[-t:])
    rho = ac[1:] / r0 if r0 > 0 else np.zeros(M)
    rxu = xc / math.sqrt(r0 * u0) if r0 > 0 and u0 > 0 else np.zeros_like(xc)
    lags = np.arange(1, M + 1)
    q = n * (n + 2) * float(np.sum(rho**2 / np.maximum(n - lags, 1)))
    pos = rxu[M:]
    return ResidualTests(autocorr=rho, input_xcorr=rxu, bound=float(stats.norm.ppf(0.5 + level / 2) / math.sqrt(max(n, 1))),
                         level=float(level), ljung_box_q=q, ljung_box_p=float(stats.chi2.sf(q, M)),
                         input_xcorr_p=float(stats.chi2.sf(n * float(np.sum(pos**2)), pos.size)), n=n)
