"""Stepped-sine frequency response and total-least-squares transfer-function fits.

Thesis 3.3.2 (eq. 3.14-3.17), 6.3.2 (fig. 6.3) and 9.4.2.

Three public functions, one per step:

* :func:`measure_frf` -- the nonparametric FRF ``H(f_i) = Y_i / U_i`` (eq. 3.14) of a
  ``stepped_sine`` experiment (one row of its segments table per frequency) or of
  several ``sine`` experiments, with a noise variance, a 95 % confidence radius, a
  quality (output SNR) and a harmonic distortion ratio per point (method ``"frf"``);
* :func:`fit_frf` -- a transfer function ``H(z^-1)`` or ``H(s)`` fitted to it: the
  homogeneous real TLS system of eq. 3.16 solved by SVD and scaled so the leading
  denominator coefficient is 1, Sanathanan-Koerner iterations, then a weighted
  nonlinear least-squares (maximum-likelihood for Gaussian FRF noise) step with the
  per-point variances; parameter covariance from the Jacobian and delta-method
  standard errors of every pole and zero frequency and damping (method
  ``"stepped_sine"``);
* :func:`compare_model_frf` -- any LTI model against a measured FRF: largest dB and
  degree errors in the band of good points, and whether the model stays inside the
  FRF's confidence band (the fig. 6.3 check, method ``"compare"``).

:func:`fit_stepped_sine` chains the first two (the ``flexid stepped-sine`` command).

Their options are frozen types (:mod:`flexid.identify.options`): :class:`SteppedSineFrfOptions`
(``measure_frf``), :class:`FrfFitOptions` (``fit_frf``) and :class:`SteppedSineOptions`
(both, ``fit_stepped_sine``); the signatures, the batch steps and the CLI's options are
checked against them, and each result's ``settings`` holds every option under its own name.

How a segment is reduced (``measure_frf``)
------------------------------------------
The segment is cut into blocks of ``L = round(m fs/f)`` samples: a whole number ``m``
of periods, at least one, with ``L >= 64`` and at most about 128 blocks per segment
(a long segment gets longer blocks; the per-block statistics need no more), and at
least 8 blocks when the segment allows. In
each block the samples are fitted, by linear least squares, with a constant, a linear
trend (``detrend``), and ``cos``/``sin`` at ``f``, ``2f`` and ``3f``. For a block of an
exact whole number of periods and ``detrend="none"`` this is eq. 3.14's Fourier
coefficient ``a + jb = 2/N sum x_k exp(-j w t_k)`` (convention of
:mod:`flexid.signals.fourier`: ``x = a cos(w t) - b sin(w t)``); when ``fs/f`` is not
an integer the least-squares fit has no leakage from the image frequency, the offset
(e.g. a velocity with a free rigid-body mode) or a drift (an encoder angle), which
a plain Fourier sum over a non-integer number of periods would pick up. Phases are
referred to the segment start, so successive blocks of a steady response give the
same coefficient. All blocks of a signal in a segment are one matrix product
``X (Q, L) @ W^T (L, 8)`` with the least-squares projector (a single pass over the
data). The products run with single-threaded BLAS (its own threads only add
synchronisation at this size). Everything after that pass (settling, statistics, repeats)
works on the block coefficients of all segments at once.

Settling: the first ``settle`` blocks are discarded. By default ``settle`` is the
first block after which the per-block ratio ``Y_q/U_q`` stays within
``3.5 sigma + settle_tol |H|`` of the steady value (``sigma``: per-block spread of the
later half, two passes); the chosen value is reported per point, in periods.

Noise: with ``n`` used blocks, ``U = mean U_q``, ``Y = mean Y_q``, ``H = Y/U`` and the
block residuals ``e_q = Y_q - H U_q``, ``var(H) = sum |e_q|^2 / (n (n - 1) |U|^2)``
(the variance ``E|H - H0|^2`` of the complex value; each of re and im has half of it).
Segments repeated at one frequency are combined by inverse-variance weighting; the
variance is then the larger of the propagated one and the spread between repeats.
The 95 % confidence region of a point is the circle of radius
``sqrt(-ln(0.05) var(H))`` (circular complex Gaussian).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from flexid.data import Experiment
from flexid.data.model import common_sample_rate
from flexid.errors import DataFormatError, IdentificationError, OptionError
from flexid.lti import Mode, StateSpace, TransferFunction, TransferMatrix
from flexid.lti.models import modes_with_stderr, roots_to_modes
from flexid.identify._linalg import blas_single_thread, total_least_squares
from flexid.identify.options import finite_positive, finite_real, option, option_fields, option_settings, takes_options
from flexid.results import FRF_COLUMNS, Diagnostics, Result, Table, diagnostic, provenance
from flexid.signals.frf import FrequencyResponse, ci_radius

__all__ = [
    "SteppedSineFrfOptions",
    "FrfFitOptions",
    "SteppedSineOptions",
    "CompareOptions",
    "FrfResult",
    "SteppedSineResult",
    "SteppedSineFrfDiagnostics",
    "BroadbandFrfDiagnostics",
    "SteppedSineFitDiagnostics",
    "CompareDiagnostics",
    "CompareResult",
    "measure_frf",
    "fit_frf",
    "fit_stepped_sine",
    "compare_model_frf",
]

_MIN_BLOCK = 64
_MAX_BLOCKS = 128
_HARMONICS = (1, 2, 3)

# ====================================================================== options
_DETRENDS = ("linear", "constant", "none")


def _in_unit_interval(v: Any) -> bool:
    return finite_real(v) and 0 < v < 1


def _is_band(v: Any) -> bool:
    if isinstance(v, str):
        return False
    try:
        return len(v) == 2 and float(v[0]) < float(v[1])
    except (TypeError, ValueError, IndexError, KeyError):
        return False


def _is_den_factor(v: Any) -> bool:
    try:
        c = np.asarray(v, float).ravel()
    except (TypeError, ValueError):
        return False
    return c.size >= 2 and bool(np.all(np.isfinite(c))) and c[0] != 0


# The options the stepped-sine and the broadband FRF share: one name, one help, one rule each
# (``detrend`` has a default per method: the stepped sine fits the trend in every block, the
# broadband methods remove it from the record).
_DETREND_HELP = ("linear, constant or none. Stepped sine: offset/drift terms fitted in every block next to the "
                 "sines (default linear); broadband: trend removed from the record, per segment for Welch "
                 "(default constant).")


def detrend_option(default: str) -> Any:
    """The ``detrend`` field of an FRF options type, with that method's default."""
    return option(default, _DETREND_HELP, rule="'linear', 'constant' or 'none'", check=lambda v: v in _DETRENDS)


def level_option() -> Any:
    """The ``level`` field of an FRF options type (confidence level of ``ci95_radius``)."""
    return option(0.95, "Confidence level of the FRF intervals (0-1).", rule="in (0, 1)", check=_in_unit_interval)


def distortion_limit_option() -> Any:
    """The ``distortion_limit`` field of an FRF options type."""
    return option(0.05, "Harmonic-to-fundamental ratio (stepped sine) or distortion-to-output ratio (periodic) "
                        "above which a point is flagged as nonlinear [1].", units="1", rule="> 0",
                  check=finite_positive)


def band_option(help: str) -> Any:
    """A ``band`` field: (f_low, f_high) [Hz]."""
    return option(None, help, units="Hz", rule="(f_low, f_high) with f_low < f_high [Hz]", check=_is_band)


@dataclass(frozen=True)
class SteppedSineFrfOptions:
    """The options of :func:`measure_frf`: its signature and the ``frf`` batch step derive
    from them; ``flexid frf`` and ``flexid stepped-sine`` are checked against them."""

    settle_periods: int | None = option(None, "Periods to discard per segment (stepped sine; default: the "
                                              "segments table's settle_periods, else a convergence check).",
                                        integer=True, minimum=0)
    settle_tol: float = option(1e-4, "Relative deviation from the steady value [1] below which a block counts as "
                                     "settled (default check only).", units="1", rule="in (0, 1)",
                               check=_in_unit_interval)
    detrend: str = detrend_option("linear")
    distortion_limit: float = distortion_limit_option()
    level: float = level_option()


@dataclass(frozen=True)
class FrfFitOptions:
    """The options of :func:`fit_frf`: its signature and the ``frf.fit`` batch step derive
    from them; ``flexid tf-fit`` and ``flexid stepped-sine`` are checked against them."""

    na: int = option(..., "Denominator order.", integer=True, minimum=1)
    nb: int = option(..., "Numerator order.", integer=True, minimum=0)
    domain: str = option("z", "z (discrete) or s (continuous).", rule="'z' or 's'", check=lambda v: v in ("z", "s"))
    dt: float | None = option(None, "Model sample time [s] (default 1/sample_rate).", units="s",
                              rule="a sample time > 0 s", check=finite_positive)
    nk: int = option(0, "Delay [samples] (domain z).", units="samples", integer=True, minimum=0)
    weighting: str = option("variance", "none or variance.", rule="'variance' or 'none'",
                            check=lambda v: v in ("variance", "none"))
    freq_scale: float | None = option(None, "Frequency scale of an s-domain fit [rad/s] (default 2 pi times the "
                                            "highest frequency).", units="rad/s", rule="> 0 rad/s",
                                      check=finite_positive)
    refine: bool = option(True, "Sanathanan-Koerner iterations and the maximum-likelihood step after the TLS "
                                "solution.", negated="Plain TLS (eq. 3.16), no SK/ML refinement.")
    sk_iterations: int = option(20, "Most Sanathanan-Koerner iterations before the ML step.", integer=True,
                                minimum=0)
    band: tuple[float, float] | None = band_option("Fit only in this band [Hz], as LOW,HIGH.")
    exclude_nonlinear: bool = option(False, "Leave out points flagged as dominated by nonlinearity.")
    den_factor: Sequence[float] | None = option(
        None, "Known denominator factor, comma-separated (z: ascending powers of z^-1, e.g. 1,-1 for a rigid-body "
              "pole at z = 1; s: descending powers of s); na is then the order of the rest.",
        rule="a list of numbers: at least 2 finite coefficients with a nonzero leading one (e.g. 1,-1 for a pole "
             "at z = 1)",
        check=_is_den_factor)

    def check_together(self, who: str) -> None:
        """The rules between options (called by :func:`~flexid.identify.options.build_options`)."""
        if self.domain == "s" and self.nk:
            raise OptionError(f"{who}: nk (a delay in samples) only applies to domain 'z', got nk={self.nk}")
        if self.domain == "s" and self.nb > self.na:
            raise OptionError(f"{who}: domain 's' needs nb <= na (a proper model), got na={self.na}, nb={self.nb}")


@dataclass(frozen=True)
class SteppedSineOptions(SteppedSineFrfOptions, FrfFitOptions):
    """The options of :func:`fit_stepped_sine`: those of :func:`fit_frf` and of
    :func:`measure_frf` (``flexid stepped-sine``, batch step ``stepped_sine``)."""


def _part(cls: type, opts: Any) -> Any:
    """The ``cls`` options (a base of ``type(opts)``) of an options object, already checked."""
    return cls(**{f.name: getattr(opts, f.name) for f in option_fields(cls)})



# ====================================================================== result classes
@dataclass(frozen=True, repr=False)
class SteppedSineFrfDiagnostics(Diagnostics):
    """The diagnostics of :func:`measure_frf` (a stepped-sine FRF, method ``"frf"``)."""

    n_points: int = diagnostic("Frequencies measured [count].")
    n_segments: int = diagnostic("Stepped-sine segments (one frequency each) analysed [count].")
    n_nonlinear: int = diagnostic("Frequencies whose harmonic distortion exceeds distortion_limit [count].")
    min_quality_db: float = diagnostic("Least output SNR of a measured frequency [dB].")
    max_settle_periods: float = diagnostic("Most periods skipped as the transient of a segment [periods].")


@dataclass(frozen=True, repr=False)
class BroadbandFrfDiagnostics(Diagnostics):
    """The diagnostics of :func:`~flexid.identify.broadband.measure_broadband_frf` (method
    ``"frf"``): the record, the chosen method's own (Welch segments, periods, distortion
    levels per output) and the FRF's lines."""

    n_samples: int = diagnostic("Samples of the record [count].")
    periods_used: int = diagnostic("Periods averaged (periodic) [count].")
    periods_discarded: int = diagnostic("Periods discarded as the transient (periodic) [count].")
    samples_unused: int = diagnostic("Samples in no whole Welch segment or period [count].")
    n_segments: int = diagnostic("Welch segments averaged [count].")
    resolution_hz: float = diagnostic("Line spacing of the method [Hz].")
    odd_distortion_db: list = diagnostic("Per output, the odd nonlinear distortion relative to the output at "
                                         "the excited lines (periodic) [dB].")
    even_distortion_db: list = diagnostic("Per output, the even nonlinear distortion, likewise (periodic) [dB].")
    noise_level_db: list = diagnostic("Per output, the noise level, likewise (periodic) [dB].")
    n_detection_lines_odd: int = diagnostic("Odd non-excited lines the odd distortion is measured on [count].")
    n_detection_lines_even: int = diagnostic("Even lines the even distortion is measured on [count].")
    n_points: int = diagnostic("Lines of the FRF [count].")
    frf_method: str = diagnostic("The estimator of the FRF kernel.")
    n_nonlinear: int = diagnostic("Lines whose distortion exceeds distortion_limit [count].")
    min_quality_db: float = diagnostic("Least output SNR of a line [dB].")
    median_quality_db: float = diagnostic("Median output SNR of the lines [dB].")


@dataclass(frozen=True, repr=False)
class SteppedSineFitDiagnostics(Diagnostics):
    """The diagnostics of a transfer function fitted to an FRF (:func:`fit_frf`,
    :func:`fit_stepped_sine`, method ``"stepped_sine"``)."""

    tls_condition_number: float = diagnostic("Condition number of the total-least-squares system [1].")
    n_points: int = diagnostic("Frequencies of the FRF [count].")
    n_unknowns: int = diagnostic("Coefficients of the fit, na + nb + 1 [count].")
    sk_iterations: int = diagnostic("Sanathanan-Koerner iterations [count].")
    optimizer: str = diagnostic("Outcome of the last step (the linear solve or the ML refinement).")
    domain: str = diagnostic("'s' (continuous) or 'z' (discrete) model.")
    freq_scale_rad_s: float = diagnostic("Frequency scale of the s-domain basis [rad/s].")


class FrfResult(Result):
    """A measured frequency response (method ``"frf"``).

    Everything lives in the base :class:`~flexid.results.Result` fields, so a saved and
    reloaded plain ``Result`` works with :func:`fit_frf` and
    :func:`compare_model_frf` as well. ``arrays`` holds (``K`` frequencies, ``m``
    outputs, in ``settings["outputs"]`` order):

    ``freq_hz`` (K,) [Hz]; ``frf`` (m, K) complex [output units / input units];
    ``frf_var`` (m, K) variance ``E|dH|^2``; ``ci95_radius`` (m, K); ``quality_db``
    (m, K) output SNR [dB]: fundamental power over the per-sample residual noise power;
    ``coherence`` (m, K) the coherence equivalent of the per-block SNR, in [0, 1];
    ``distortion`` (m, K) ``sqrt(|Y_2|^2 + |Y_3|^2)/|Y_1|``; ``input_distortion`` (K,);
    ``nonlinear`` (m, K) 1 where distortion exceeds the limit; ``u_coef`` (K,) and
    ``y_coef`` (m, K) complex Fourier coefficients; ``settle_periods`` (K,) periods
    discarded (largest over repeats); ``periods_used`` (K,); ``n_segments`` (K,).
    ``diagnostics``: a :class:`SteppedSineFrfDiagnostics` (:func:`measure_frf`) or a
    :class:`BroadbandFrfDiagnostics` (``measure_broadband_frf``), the first whose keys a
    result read back holds.
    """

    diagnostics_type = (SteppedSineFrfDiagnostics, BroadbandFrfDiagnostics)
    options_type = (SteppedSineFrfOptions, "flexid.identify.broadband:BroadbandFrfOptions",
                    "flexid.identify.streaming:SteppedSineFrfStreamOptions",
                    "flexid.identify.streaming:BroadbandFrfStreamOptions")

    @property
    def outputs(self) -> tuple[str, ...]:
        return tuple(self.settings.get("outputs", ()))

    @property
    def freq_hz(self) -> np.ndarray:
        """Excitation frequencies [Hz], shape (K,)."""
        return np.asarray(self.arrays["freq_hz"], float)

    def response(self, output: str | None = None) -> np.ndarray:
        """Complex FRF of one output, shape (K,)."""
        return _frf_data(self, output)["frf"]

    def std(self, output: str | None = None) -> np.ndarray:
        """Standard deviation of the complex FRF value, shape (K,)."""
        return np.sqrt(_frf_data(self, output)["var"])

    def frequency_response(self, output: str | None = None) -> FrequencyResponse:
        """The FRF of one output as the shared :class:`~flexid.signals.frf.FrequencyResponse` value.

        ``dof`` is the array ``dof`` where the producer estimated the variance from few
        degrees of freedom (the broadband methods), else infinite (the stepped-sine
        variance, from many blocks, is taken as known: its 95 % circle is
        ``sqrt(-ln 0.05 var)``). ``snr_db`` is ``quality_db``.
        """
        d = _frf_data(self, output)
        K = d["freq"].size

        def row(name: str) -> np.ndarray | None:
            return np.atleast_2d(np.asarray(self.arrays[name], float))[d["j"]] if name in self.arrays else None

        dof = row("dof")
        tr = self.arrays.get("transient")
        return FrequencyResponse(d["freq"], d["frf"], d["var"], np.full(K, np.inf) if dof is None else dof,
                                 str(self.settings.get("method", "stepped_sine")), coherence=row("coherence"),
                                 snr_db=row("quality_db"), noise_variance=row("noise_var"),
                                 transient=None if tr is None else np.atleast_2d(np.asarray(tr))[d["j"]],
                                 distortion=row("distortion"))

    def to_frd(self, output: str | None = None):
        """The measured FRF of one output as a python-control ``FrequencyResponseData``.

        Frequencies are given to python-control in rad/s (its unit); the input and output
        signal names and the result's name are carried.
        """
        import control

        fr = self.frequency_response(output)
        out = output or (self.outputs[0] if self.outputs else "y")
        return control.frd(np.asarray(fr.response, complex), 2 * np.pi * np.asarray(fr.freq_hz, float),
                           inputs=str(self.settings.get("input", "u")), outputs=str(out), name=self.name)


class SteppedSineResult(FrfResult):
    """A transfer function fitted to a stepped-sine FRF (method ``"stepped_sine"``).

    Besides the FRF arrays of :class:`FrfResult` (for the fitted output only):
    ``model_frf`` (K,) complex, ``residual`` (K,) complex ``H - H_model``,
    ``residual_normalized`` (K,) ``|H - H_model| / std``, ``fit_mask`` (K,) 1 for
    the points used. ``params`` are the free coefficients (``a0 = 1`` not included).
    """

    diagnostics_type = SteppedSineFitDiagnostics
    options_type = (SteppedSineOptions, FrfFitOptions)

    def options(self) -> Any:
        """:class:`SteppedSineOptions` when the FRF fitted was a stepped-sine one (its options
        read from ``settings["frf_settings"]``, the fit's from ``settings``), otherwise
        :class:`FrfFitOptions` (see :meth:`flexid.results.Result.options`)."""
        frf = self.settings.get("frf_settings")
        if not isinstance(frf, Mapping):
            return super().options()
        return Result.options(self.replace(settings={**frf, **self.settings}))


@dataclass(frozen=True, repr=False)
class CompareDiagnostics(Diagnostics):
    """The diagnostics of :func:`compare_model_frf` (method ``"compare"``), over the compared band."""

    inside_confidence_band: bool = diagnostic("Whether the model lies inside the FRF's 95 % confidence "
                                              "circle at every frequency of the band.")
    n_points: int = diagnostic("Frequencies of the band [count].")
    band_hz: list = diagnostic("Lowest and highest frequency of the band [Hz].")
    worst_mag_freq_hz: float = diagnostic("Frequency of the largest magnitude error in the band [Hz].")


@dataclass(frozen=True, eq=False, repr=False)
class CompareResult(Result):
    """A model compared with a measured FRF (method ``"compare"``, :func:`compare_model_frf`):
    ``fit`` the errors, the table ``compare``, ``arrays`` ``freq_hz``, ``frf``, ``model_frf``,
    ``in_band``, ``inside``; diagnostics a :class:`CompareDiagnostics`."""

    diagnostics_type = CompareDiagnostics
    options_type = "flexid.identify.stepped_sine:CompareOptions"


# ====================================================================== helpers
def _as_experiments(x: Any, who: str) -> list[Experiment]:
    if isinstance(x, Experiment):
        return [x]
    if isinstance(x, (list, tuple)) and x and all(isinstance(e, Experiment) for e in x):
        return list(x)
    raise OptionError(f"{who}: expected an Experiment or a non-empty sequence of them, got {type(x).__name__}")


def _segments_of(exp: Experiment, who: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, int | None]:
    """(frequency, start, stop, settle_periods attr) of a stepped_sine or sine experiment."""
    if exp.kind == "stepped_sine":
        seg = exp.segments
        if seg is None or len(seg) == 0:
            raise DataFormatError(f"{who}: experiment '{exp.name}' (kind 'stepped_sine') has no segments table "
                                  f"(frequency, start, stop); one row per excitation frequency is required")
        seg.validate(exp.n_samples, experiment=exp.name)
        return (np.asarray(seg.frequency, float), np.asarray(seg.start, int), np.asarray(seg.stop, int),
                seg.settle_periods)
    if exp.kind == "sine":
        f = exp.attrs.get("frequency")
        try:
            f = float(f)
        except (TypeError, ValueError):
            f = float("nan")
        if not (math.isfinite(f) and f > 0):
            raise DataFormatError(f"{who}: experiment '{exp.name}' (kind 'sine') needs attribute 'frequency' > 0 Hz, "
                                  f"got {exp.attrs.get('frequency')!r}")
        return np.array([f]), np.array([0]), np.array([exp.n_samples]), None
    raise DataFormatError(f"{who}: experiment '{exp.name}' is kind '{exp.kind}'; an FRF needs kind 'stepped_sine' "
                          f"with a segments table, or kind 'sine' experiments with attribute 'frequency'")


def _block_layout(f: float, fs: float, n: int | None = None) -> tuple[int, float]:
    """Block length [samples] and periods per block for frequency f (segment of n samples).

    Blocks hold ``m`` whole periods with ``m P >= 64`` samples (long rows keep the
    matrix product at memory speed) and at most about ``_MAX_BLOCKS`` blocks per segment
    (the per-block statistics need no more, and fewer, longer blocks halve the cost of
    the projection), but ``m`` stays small enough for 8 blocks.
    """
    P = fs / f
    m = max(1, math.ceil(_MIN_BLOCK / P))
    if n is not None:
        m = max(m, math.ceil(n / (_MAX_BLOCKS * P)))
        m = max(1, min(m, int(n // (8 * P))))
    L = max(int(round(m * P)), 2)
    return L, L / P


def _settle_rows(R: np.ndarray, n: np.ndarray, tol: float) -> np.ndarray:
    """First block after which the per-block ratios stay at the steady value, for every row.

    ``R`` (r, Qmax) holds per-block ratios ``Y_q/U_q`` of ``r`` segment/output pairs,
    each valid in its first ``n`` (r,) entries (``n >= 2``).

    Pass 1 finds the last block whose deviation from the steady value (mean of the
    later blocks) exceeds ``3.5 sigma + tol |H|`` (``sigma``: per-block spread over the
    last quarter). A lightly damped transient that has just dropped below the per-block
    noise would still bias the average over the remaining ``n`` blocks by about
    ``3.5 sigma tau / n`` (``tau`` its decay time in blocks), so the decay rate is
    fitted to the deviations above the noise and the settle point is moved on until the
    extrapolated transient is below ``0.2 sigma / sqrt(n)`` (discarding at most three
    quarters of the blocks). Means over windows of 2, 4, 8... blocks are tested too
    (threshold ``3.5 sigma / sqrt(w)``), so that a transient below the per-block noise
    is still seen. Up to three passes, each with the steady value of the blocks kept by
    the previous one. All rows are processed at once (a few array operations per
    window size, whatever the number of segments).
    """
    r, Qm = R.shape
    rows = np.arange(r)
    idx = np.arange(Qm)
    valid = idx[None, :] < n[:, None]
    R = np.where(valid, R, 0.0)
    C = np.zeros((r, Qm + 1), complex)
    np.cumsum(R, axis=1, out=C[:, 1:])  # C[:, k] = sum of the first k blocks

    def mean_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return (C[rows, b] - C[rows, a]) / np.maximum(b - a, 1)

    a_last = np.where(n >= 8, (3 * n) // 4, n // 2)  # the last quarter: least touched by the transient
    m_last = mean_between(a_last, n)
    in_last = (idx[None, :] >= a_last[:, None]) & valid
    sig = np.sqrt(np.sum(np.abs(R - m_last[:, None]) ** 2 * in_last, axis=1) / np.maximum(n - a_last - 1, 1))
    s = np.zeros(r, int)
    ref = mean_between(np.zeros(r, int), n)
    active = np.ones(r, bool)
    wmax = np.maximum(1, n // 4)
    for _ in range(3):
        ref = np.where(active, mean_between(np.maximum(s, n // 2), n), ref)
        thr0 = tol * np.abs(ref) + 1e-300
        s_new = np.zeros(r, int)
        w = 1
        while w <= max(1, Qm // 4):
            K = Qm // w
            ks = np.arange(K)
            dev = np.abs((C[:, (ks + 1) * w] - C[:, ks * w]) / w - ref[:, None])
            over = (dev > (3.5 * sig / math.sqrt(w) + thr0)[:, None]) & (ks[None, :] < (n // w)[:, None])
            over &= (w <= wmax)[:, None]
            s_new = np.maximum(s_new, np.max(np.where(over, ks[None, :] + 1, 0), axis=1) * w)
            w *= 2
        s_new = np.minimum(s_new, n - 2)
        changed = active & (s_new != s)
        s = np.where(active, s_new, s)
        active = changed
        if not active.any():
            break
    # extrapolate a lightly damped transient that has sunk below the noise
    thresh = 3.5 * sig + tol * np.abs(ref) + 1e-300
    dev = np.abs(R - ref[:, None])
    M = (idx[None, :] < s[:, None]) & (dev > thresh[:, None]) & (s >= 3)[:, None]
    N = M.sum(axis=1)
    fit = N >= 3
    if fit.any():
        x = np.where(M, idx[None, :], 0.0)
        yv = np.where(M, np.log(np.where(M, dev, 1.0)), 0.0)
        Sx, Sy, Sxx, Sxy = x.sum(1), yv.sum(1), (x * x).sum(1), (x * yv).sum(1)
        Nf = np.maximum(N, 1).astype(float)
        den = Nf * Sxx - Sx ** 2
        ok = fit & (den > 0)
        slope = np.where(ok, (Nf * Sxy - Sx * Sy) / np.where(ok, den, 1.0), 0.0)
        icpt = (Sy - slope * Sx) / Nf
        ok &= slope < 0
        if ok.any():
            target = 0.2 * sig / np.sqrt(np.maximum(n - s, 1)) + 1e-300
            q_end = (np.log(target) - icpt) / np.where(ok, slope, -1.0)
            cap = np.maximum(s, (3 * n) // 4)
            q_end = np.ceil(np.minimum(np.nan_to_num(q_end, nan=0.0, posinf=1e18, neginf=-1e18), cap))
            s = np.where(ok, np.maximum(s, q_end.astype(int)), s)
    return s


def _cis_rows(n: int, nu: np.ndarray) -> np.ndarray:
    """``exp(2 pi j nu_i r)`` for ``r = 0 .. n-1``, one row per ``nu_i``: (len(nu), n), from short tables."""
    c = 32
    small = np.exp(2j * np.pi * ((np.arange(c)[None, :] * nu[:, None]) % 1.0))
    big = np.exp(2j * np.pi * ((np.arange(-(-n // c))[None, :] * (c * nu)[:, None]) % 1.0))
    return (big[:, :, None] * small[:, None, :]).reshape(nu.size, -1)[:, :n]


def _project_all(jobs: list[tuple], fs: float, detrend: str, m: int, who: str,
                 chunk: int | None = None) -> dict[str, Any]:
    """Per-block complex coefficients of the input and the outputs of every segment (the pass over the data).

    ``jobs``: ``(u, [y...], start, n, f, where)`` per segment: the segment is samples
    ``start .. start + n - 1`` of the sliceable sources ``u`` and ``y`` (arrays, or HDF5
    datasets read by :mod:`flexid.identify.streaming`). ``chunk``: most samples per read
    (whole blocks, at least one); None reads each segment at once. Blocks hold a whole number of
    periods (:func:`_block_layout`); in each block the samples are fitted by least
    squares with ``cos``/``sin`` of the harmonics below 0.98 Nyquist and the trend
    terms: the coefficients are ``X @ W^T`` with the projector ``W^T = B (B^T B)^-1`` of
    the block basis ``B`` (well-conditioned: at least one period per block). The
    transcendental tables of all segments are computed at once; the products (one per
    signal and segment) run with single-threaded BLAS.

    Returns arrays padded to the largest block count ``Qm``: ``Q`` (S,), ``ppb`` (S,)
    periods per block, ``U`` (S, Qm, 3) and ``Y`` (m, S, Qm, 3) coefficients of
    harmonics 1..3 (phase origin = segment start; zero where not measured), ``hv``
    (S, 3) harmonics measured, ``level`` (S,) the input level (offset and harmonics,
    for the zero-amplitude check) and ``gain`` (S,) ``E|e_c|^2`` of the fundamental's
    coefficient per unit white-noise variance.
    """
    S = len(jobs)
    f = np.array([j[4] for j in jobs])
    n = np.array([j[3] for j in jobs])
    Ls, ppb = np.empty(S, int), np.empty(S)
    for i in range(S):
        Ls[i], ppb[i] = _block_layout(float(f[i]), fs, int(n[i]))
    Q = n // Ls
    for i in np.nonzero(Q < 2)[0][:1]:
        raise IdentificationError(f"{who}: {jobs[i][5]}: segment of {n[i]} samples holds {n[i] * f[i] / fs:.3g} "
                                  f"periods; need at least 2 periods after settling")
    H = len(_HARMONICS)
    hv = (np.asarray(_HARMONICS)[None, :] * f[:, None] < 0.98 * fs / 2) | (np.asarray(_HARMONICS)[None, :] == 1)
    lead = {"none": 0, "constant": 1, "linear": 2}[detrend]
    nc = 2 * H + lead
    Qm = int(Q.max())
    cu = np.zeros((S, Qm, nc))
    cy = np.zeros((m, S, Qm, 2 * H))

    # exp(2 pi j nu r) for r = 32 k + c is big_k small_c: two short tables per segment, all
    # computed in one call each (exact to rounding); the bases are built per segment from them
    nu = f / fs
    nbig = -(-Ls // 32)
    ob = np.concatenate([[0], np.cumsum(nbig)])
    kk = np.arange(int(ob[-1])) - np.repeat(ob[:-1], nbig)
    big = np.exp(2j * np.pi * ((kk * (32 * np.repeat(nu, nbig))) % 1.0))
    small = np.exp(2j * np.pi * ((np.arange(32)[None, :] * nu[:, None]) % 1.0))
    ramp = np.arange(int(nbig.max()) * 32, dtype=float)
    diag = np.arange(2 * H)
    miss = np.repeat(~hv, 2, axis=1)  # columns of unmeasured harmonics: zero, keep G invertible
    partial = [not bool(x) for x in hv.all(axis=1)]
    G = np.empty((S, nc, nc))

    def basis(i: int) -> np.ndarray:
        """The block basis (L, columns) of segment i: cos, sin of the harmonics, the trend terms."""
        L, nb = int(Ls[i]), int(nbig[i])
        Bp = np.empty((nb * 32, nc))
        E = Bp[:, :2 * H].view(complex)  # cos, sin interleaved = complex exponentials
        np.multiply.outer(big[ob[i]:ob[i + 1]], small[i], out=E[:, 0].reshape(nb, 32))
        for h in range(1, H):
            np.multiply(E[:, h - 1], E[:, 0], out=E[:, h])
        if partial[i]:  # harmonics above 0.98 Nyquist are not fitted
            E[:, ~hv[i]] = 0.0
        if lead:
            Bp[:, 2 * H] = 1.0
        if lead == 2:
            Bp[:, 2 * H + 1] = (ramp[:nb * 32] - (L - 1) / 2) / L
        return Bp[:L]

    # the bases are kept for the pass below when the signals are in memory; a streamed record
    # rebuilds them per segment, so that memory holds one basis (L <= n/128 + 64 rows), not all
    Bs: list[np.ndarray | None] = []
    for i in range(S):
        B = basis(i)
        np.matmul(B.T, B, out=G[i])
        Bs.append(B if chunk is None else None)
    G[:, diag, diag] += miss
    Gi = np.linalg.inv(G)  # all segments in one call
    gain = Gi[:, 0, 0] + Gi[:, 1, 1]  # W W^T = (B^T B)^-1: E|e_c|^2 per unit white-noise variance

    # The products are small (a few columns against one segment): BLAS' own threads only add
    # synchronisation there (10x slower seen with OpenBLAS on 2 cores), so BLAS runs
    # single-threaded. (Splitting the segments over Python threads gained nothing measurable
    # on 2 cores: the per-segment work between the products holds the GIL.)
    with blas_single_thread():
        for i in range(S):
            L, q = int(Ls[i]), int(Q[i])
            B = Bs[i] if Bs[i] is not None else basis(i)
            WT = B @ Gi[i]  # the projector (L, columns); columns of unmeasured harmonics are zero
            Bs[i] = None
            u, ys, s0 = jobs[i][0], jobs[i][1], int(jobs[i][2])
            WhT = WT[:, :2 * H]
            # one BLAS pass over each signal: X (q, L) @ W^T (L, columns); the outputs skip the trend columns.
            # Read in runs of whole blocks (a block's coefficients do not depend on the others)
            per = q if chunk is None else max(1, chunk // L)
            for q0 in range(0, q, per):
                q1 = min(q, q0 + per)
                a, b = s0 + q0 * L, s0 + q1 * L
                np.matmul(np.asarray(u[a:b], float).reshape(q1 - q0, L), WT, out=cu[i, q0:q1])
                for j in range(m):
                    np.matmul(np.asarray(ys[j][a:b], float).reshape(q1 - q0, L), WhT, out=cy[j, i, q0:q1])
    rot = _cis_rows(Qm, -f * Ls / fs)  # phase of each block start (fundamental)
    R = np.empty((S, Qm, H), complex)
    R[:, :, 0] = rot
    for h in range(1, H):
        R[:, :, h] = R[:, :, h - 1] * rot
    U = (cu[:, :, 0:2 * H:2] - 1j * cu[:, :, 1:2 * H:2]) * R
    Y = (cy[..., 0::2] - 1j * cy[..., 1::2]) * R[None]
    level = np.max(np.abs(cu[:, :, 2 * H]), axis=1) if lead else np.zeros(S)
    level = level + np.max(np.sum(np.abs(U), axis=2), axis=1)
    return {"Q": Q, "ppb": ppb, "U": U, "Y": Y, "hv": hv, "level": level, "gain": gain}


def _distortion_rows(cq: np.ndarray, use: np.ndarray, nu: np.ndarray, hv: np.ndarray) -> np.ndarray:
    """Harmonic ratio ``sqrt(sum_h max(|C_h|^2 - 3 var C_h, 0)) / |C_1|`` per segment, noise floor removed.

    ``cq`` (..., S, Qmax, H) block coefficients, ``use`` (S, Qmax) the blocks used,
    ``nu`` (S,) their number, ``hv`` (S, H) the harmonics measured. NaN where no
    harmonic above the fundamental is measured or the fundamental is zero.
    """
    u = use[..., None]
    c1 = np.sum(cq[..., 0] * use, axis=-1) / nu
    ch = cq[..., 1:]
    mh = np.sum(ch * u, axis=-2) / nu[:, None]
    v = np.sum(np.abs(ch - mh[..., None, :]) ** 2 * u, axis=-2) / (nu * (nu - 1))[:, None]
    p = np.where(hv[:, 1:], np.abs(mh) ** 2 - 3.0 * v, 0.0)  # remove the noise floor (3x its expected power)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.sqrt(np.maximum(np.sum(p, axis=-1), 0.0)) / np.abs(c1)
    return np.where(hv[:, 1:].any(axis=1) & (np.abs(c1) > 0), d, np.nan)


# ====================================================================== measure_frf
@takes_options(SteppedSineFrfOptions)
def measure_frf(experiments: Experiment | Sequence[Experiment], *, input: str, output: str | Sequence[str],
                options: SteppedSineFrfOptions) -> FrfResult:
    """Nonparametric FRF from stepped-sine or sine experiments (thesis eq. 3.14).

    The options are the fields of :class:`SteppedSineFrfOptions` (keyword arguments).

    Parameters
    ----------
    experiments : Experiment or sequence of Experiment
        One ``stepped_sine`` experiment with its segments table, or several ``sine``
        experiments (attribute ``frequency`` [Hz]); all with the same sample rate.
        Segments (or experiments) at the same frequency are repeats and are combined.
    input : str
        Name of the excitation signal ``u``.
    output : str or sequence of str
        Name(s) of the response signal(s) ``y``.
    settle_periods : int, optional
        Periods to discard at the start of every segment. Default: the segments
        table's ``settle_periods`` attribute if set, else a per-segment convergence
        check (module docstring).
    settle_tol : float
        Relative deviation from the steady value [1] below which a block counts as
        settled (default check only).
    detrend : {"linear", "constant", "none"}
        Offset/drift terms fitted in every block next to the sines.
    distortion_limit : float
        Harmonic-to-fundamental ratio [1] above which a point is flagged as dominated
        by nonlinearity (e.g. Coulomb friction).
    level : float
        Confidence level of ``ci95_radius`` (the array keeps its name).

    Returns
    -------
    FrfResult
        Method ``"frf"``; table ``"frf"`` (one output) or ``"frf:<output>"`` with
        columns ``freq_hz, re, im, std, quality, distortion`` (``quality`` is the
        output SNR in dB); table ``"frf_points"`` with the settle periods, periods
        used and repeats per point; arrays described in :class:`FrfResult`;
        ``settings``: ``input``, ``outputs``, every option under its own name (as given:
        the settle periods used are the array ``settle_periods``) and the derived
        ``sample_rate`` [Hz], ``experiments`` and ``units``.

    Raises
    ------
    DataFormatError
        Wrong experiment kind, missing segments table, unknown signal, frequency at or
        above Nyquist, mixed sample rates.
    IdentificationError
        A segment shorter than 2 periods after settling, zero input amplitude.
    OptionError
        Bad option values (one line naming the option, from :class:`SteppedSineFrfOptions`).

    Examples
    --------
    >>> import numpy as np
    >>> from flexid.data import Experiment, Signal
    >>> fs, f = 1000.0, 10.0
    >>> t = np.arange(2000) / fs
    >>> u = np.sin(2 * np.pi * f * t)
    >>> y = 0.5 * np.sin(2 * np.pi * f * t - 0.3)
    >>> e = Experiment("s1", "sine", {"u": Signal("u", u, "N*m"), "y": Signal("y", y, "rad")},
    ...                sample_rate=fs, attrs={"frequency": f})
    >>> r = measure_frf(e, input="u", output="y", settle_periods=0)
    >>> h = r.response()[0]
    >>> bool(abs(abs(h) - 0.5) < 1e-9 and abs(np.angle(h) + 0.3) < 1e-9)
    True
    """
    return _measure_frf(experiments, input=input, output=output, options=options)


def _samples_in_memory(e: Experiment, name: str) -> np.ndarray:
    return np.asarray(e.signal(name).values, float)


def _measure_frf(experiments: Any, *, input: str, output: str | Sequence[str], options: SteppedSineFrfOptions,
                 source: Any = _samples_in_memory, chunk: int | None = None) -> FrfResult:
    """:func:`measure_frf` on samples from ``source(experiment, signal)`` (a sliceable 1-D array or
    dataset), read ``chunk`` samples at a time (None: a segment at once); the one implementation
    of the in-memory and the streamed (:func:`flexid.identify.streaming.measure_frf_stream`) FRF.

    The steps: the inputs (:func:`_frf_inputs`), the segments and the pass over the data
    (:func:`_segment_jobs`, :func:`_project_all`), settling (:func:`_settle_blocks`), the
    per-segment statistics (:func:`_segment_stats`), the repeats combined
    (:func:`_combine_repeats`), the checks that become warnings (:func:`_frf_warnings`)
    and the tables (:func:`_frf_tables`)."""
    who = "measure_frf"
    exps, outs, fs = _frf_inputs(experiments, input, output, who)
    jobs, segs = _segment_jobs(exps, input, outs, options.settle_periods, source, fs, who)
    pj = _project_all(jobs, fs, options.detrend, len(outs), who, chunk)
    settled = _settle_blocks(pj, segs, options.settle_tol)
    st = _segment_stats(pj, segs, settled, fs, who)
    pts = _combine_repeats(st, segs.freq_hz, settled.periods, options.distortion_limit, options.level)
    warn = _frf_warnings(pts, outs, options.distortion_limit, settled.unsettled, st.input_snr, segs.where)
    arrays = {"freq_hz": pts.freq_hz, "frf": pts.frf, "frf_var": pts.var, "ci95_radius": pts.radius,
              "quality_db": pts.quality_db, "coherence": pts.coherence, "distortion": pts.distortion,
              "input_distortion": pts.input_distortion, "nonlinear": pts.nonlinear, "u_coef": pts.u_coef,
              "y_coef": pts.y_coef, "settle_periods": pts.settle_periods, "periods_used": pts.periods_used,
              "n_segments": pts.n_segments}
    units = {"input": exps[0].signal(input).units, "outputs": [exps[0].signal(o).units for o in outs]}
    settings = {"input": input, "outputs": outs, **option_settings(options), "sample_rate": fs,
                "experiments": [e.name for e in exps], "units": units}
    diagnostics = SteppedSineFrfDiagnostics(n_points=pts.freq_hz.size, n_segments=len(jobs),
                                            n_nonlinear=int(pts.nonlinear.sum()),
                                            min_quality_db=float(pts.quality_db.min()),
                                            max_settle_periods=float(pts.settle_periods.max()))
    return FrfResult(method="frf", settings=settings, diagnostics=diagnostics, warnings=tuple(warn),
                     tables=_frf_tables(pts, outs), arrays=arrays, inputs=provenance(exps))


def _frf_inputs(experiments: Any, input: str, output: str | Sequence[str],
                who: str) -> tuple[list[Experiment], list[str], float]:
    """Input checks: the experiments, the output names (a list) and the common sample rate [Hz]."""
    exps = _as_experiments(experiments, who)
    outs = [output] if isinstance(output, str) else list(output)
    if not outs or not all(isinstance(o, str) for o in outs):
        raise OptionError(f"{who}: output must be a signal name or a non-empty list of names, got {output!r}")
    if len(set(outs)) != len(outs):
        raise OptionError(f"{who}: output names must be distinct, got {outs}")
    if not isinstance(input, str):
        raise OptionError(f"{who}: input must be a signal name, got {input!r}")
    if input in outs:
        raise OptionError(f"{who}: input '{input}' is also listed as an output")
    fs = common_sample_rate(exps, who=who, error=DataFormatError)
    kinds = {e.kind for e in exps}
    if len(exps) > 1 and kinds != {"sine"}:
        raise DataFormatError(f"{who}: several experiments must all be kind 'sine' (got kinds {sorted(kinds)}); "
                              f"a stepped_sine experiment is passed alone")
    return exps, outs, fs


@dataclass(frozen=True)
class _Segments:
    """What is known of the ``S`` segments before the pass over the data."""

    freq_hz: np.ndarray          # (S,) excitation frequency [Hz]
    where: list[str]             # (S,) "experiment 'x' segment i (f Hz)", for messages
    settle: list[int | None]     # (S,) periods to discard (option, else the segments table's), None: check


def _segment_jobs(exps: list[Experiment], input: str, outs: list[str], settle_periods: int | None, source: Any,
                  fs: float, who: str) -> tuple[list[tuple], _Segments]:
    """The segments of every experiment: the jobs of :func:`_project_all` and their description."""
    jobs: list[tuple] = []
    info: list[tuple[float, str, int | None]] = []
    for e in exps:
        freq, start, stop, settle_attr = _segments_of(e, who)
        u_all = source(e, input)
        ys = [source(e, o) for o in outs]
        settle_opt = settle_periods if settle_periods is not None else settle_attr
        for i, (f, s0, e0) in enumerate(zip(freq, start, stop)):
            f = float(f)
            where = f"experiment '{e.name}' segment {i} ({f:g} Hz)" if e.kind == "stepped_sine" \
                else f"experiment '{e.name}' ({f:g} Hz)"
            if not (f < fs / 2):
                raise DataFormatError(f"{who}: {where}: excitation frequency {f:g} Hz is at or above the Nyquist "
                                      f"frequency {fs / 2:g} Hz (sample_rate {fs:g} Hz)")
            jobs.append((u_all, ys, int(s0), int(e0) - int(s0), f, where))
            info.append((f, where, settle_opt))
    return jobs, _Segments(np.array([x[0] for x in info]), [x[1] for x in info], [x[2] for x in info])


@dataclass(frozen=True)
class _Settled:
    """Settling per segment: blocks discarded, which segments did not settle, periods discarded."""

    blocks: np.ndarray           # (S,) blocks discarded
    unsettled: np.ndarray        # (S,) bool: the check found no settling within half the segment
    periods: np.ndarray          # (S,) periods discarded


def _settle_blocks(pj: dict[str, Any], segs: _Segments, settle_tol: float) -> _Settled:
    """The blocks to discard per segment: the given periods, or the convergence check (:func:`_settle_rows`)."""
    Qs, ppb, Ub, Yb = pj["Q"], pj["ppb"], pj["U"], pj["Y"]
    S, Qm = Ub.shape[:2]
    m = Yb.shape[0]
    valid = np.arange(Qm)[None, :] < Qs[:, None]
    s = np.zeros(S, int)
    unsettled = np.zeros(S, bool)
    auto = np.array([o is None for o in segs.settle])
    if auto.any():
        U0 = Ub[:, :, 0]
        ok = auto & np.all((U0 != 0) | ~valid, axis=1)
        if ok.any():
            with np.errstate(divide="ignore", invalid="ignore"):
                Rr = np.where(valid[ok][None], Yb[..., 0][:, ok] / np.where(valid[ok], U0[ok], 1.0)[None], 0.0)
            sr = _settle_rows(Rr.reshape(-1, Qm), np.tile(Qs[ok], m), settle_tol).reshape(m, -1).max(axis=0)
            s[ok] = sr
        unsettled = auto & (s > Qs // 2)
        s = np.where(auto, np.minimum(s, Qs - 2), s)
    for i in np.nonzero(~auto)[0]:
        s[i] = int(math.ceil(segs.settle[i] / ppb[i] - 1e-9))
    return _Settled(s, unsettled, s * ppb)


@dataclass(frozen=True)
class _SegmentStats:
    """Per-segment statistics of the blocks used (``m`` outputs, ``S`` segments)."""

    U: np.ndarray                # (S,) input coefficient
    input_snr: np.ndarray        # (S,) input SNR (power ratio)
    input_distortion: np.ndarray  # (S,)
    Y: np.ndarray                # (m, S) output coefficients
    H: np.ndarray                # (m, S) Y / U
    var: np.ndarray              # (m, S) variance of H
    snr: np.ndarray              # (m, S) output SNR (power ratio)
    coherence: np.ndarray        # (m, S)
    distortion: np.ndarray       # (m, S)
    periods_used: np.ndarray     # (S,)


def _segment_stats(pj: dict[str, Any], segs: _Segments, settled: _Settled, fs: float, who: str) -> _SegmentStats:
    """Variance, SNR, coherence and distortion of every segment from its blocks after settling
    (module docstring); a segment left with fewer than 2 periods, or without input, is refused."""
    Qs, ppb, Ub, Yb, hv, ulevel, gain = pj["Q"], pj["ppb"], pj["U"], pj["Y"], pj["hv"], pj["level"], pj["gain"]
    s = settled.blocks
    blk = np.arange(Ub.shape[1])
    valid = blk[None, :] < Qs[:, None]
    nu = Qs - s
    periods_used = nu * ppb
    P = fs / segs.freq_hz
    bad = (nu < 2) | (periods_used < 2 - 1.0 / P)
    use = (blk[None, :] >= s[:, None]) & valid
    nuf = np.maximum(nu, 1).astype(float)
    U = np.sum(Ub[:, :, 0] * use, axis=1) / nuf
    zero = (U == 0) | (np.abs(U) <= 1e-9 * ulevel) | ~np.isfinite(np.abs(U))
    for i in np.nonzero(bad | zero)[0][:1]:
        if bad[i]:
            raise IdentificationError(f"{who}: {segs.where[i]}: {max(periods_used[i], 0):.3g} periods left after "
                                      f"discarding {s[i] * ppb[i]:.3g} settle periods (segment of "
                                      f"{int(round(Qs[i] * ppb[i] * P[i]))} samples = {Qs[i] * ppb[i]:.3g} periods); "
                                      f"need at least 2")
        raise IdentificationError(f"{who}: {segs.where[i]}: input amplitude at the excitation frequency is zero "
                                  f"(|U| = {abs(U[i]):.3g}, input level {ulevel[i]:.3g}); every segment must be excited")
    eu = (Ub[:, :, 0] - U[:, None]) * use
    u_snr = (np.abs(U) ** 2 / 2) / np.maximum(np.sum(np.abs(eu) ** 2, axis=1) / np.maximum(nu - 1, 1) / gain, 1e-300)
    udist_s = _distortion_rows(Ub, use, nuf, hv)
    Ys = np.sum(Yb[..., 0] * use, axis=-1) / nuf                      # (m, S)
    hs = Ys / U
    es = (Yb[..., 0] - hs[..., None] * Ub[None, :, :, 0]) * use
    se2 = np.sum(np.abs(es) ** 2, axis=-1) / (nu - 1)                  # per-block residual power
    var_s = np.maximum(se2 / (nu * np.abs(U) ** 2), 1e-300 * np.abs(hs) ** 2 + 1e-300)
    snr_s = np.maximum((np.abs(Ys) ** 2 / 2) / np.maximum(se2 / gain, 1e-300), 1e-30)
    with np.errstate(divide="ignore", invalid="ignore"):
        coh_s = np.where(np.abs(Ys) + se2 > 0, np.abs(Ys) ** 2 / (np.abs(Ys) ** 2 + se2), 0.0)
    dist_s = _distortion_rows(Yb, use, nuf, hv)
    return _SegmentStats(U, u_snr, udist_s, Ys, hs, var_s, snr_s, coh_s, dist_s, periods_used)


@dataclass(frozen=True)
class _FrfPoints:
    """The FRF at the ``K`` distinct frequencies (repeats combined), ``m`` outputs."""

    freq_hz: np.ndarray          # (K,)
    frf: np.ndarray              # (m, K)
    var: np.ndarray              # (m, K)
    radius: np.ndarray           # (m, K) confidence radius at the level asked
    quality_db: np.ndarray       # (m, K)
    coherence: np.ndarray        # (m, K)
    distortion: np.ndarray       # (m, K)
    nonlinear: np.ndarray        # (m, K) int8
    y_coef: np.ndarray           # (m, K)
    u_coef: np.ndarray           # (K,)
    input_distortion: np.ndarray  # (K,)
    settle_periods: np.ndarray   # (K,) largest over repeats
    periods_used: np.ndarray     # (K,)
    n_segments: np.ndarray       # (K,)


def _combine_repeats(st: _SegmentStats, fr: np.ndarray, settle_periods: np.ndarray, distortion_limit: float,
                     level: float) -> _FrfPoints:
    """Segments at one frequency combined by inverse-variance weighting (variance: the larger of the
    propagated one and the spread between repeats); the nonlinearity flag and the confidence radius."""
    S = fr.size
    order = np.argsort(fr, kind="stable")
    fo = fr[order]
    new = np.ones(S, bool)
    new[1:] = np.abs(np.diff(fo)) > 1e-9 * fo[1:]
    starts = np.nonzero(new)[0]
    cnt = np.diff(np.append(starts, S))

    def gsum(a: np.ndarray) -> np.ndarray:
        return np.add.reduceat(a[..., order], starts, axis=-1)

    hs = st.H
    w = 1.0 / np.maximum(st.var, 1e-300)
    H = gsum(w * hs) / gsum(w)
    V = 1.0 / gsum(w)
    rep = cnt > 1
    if rep.any():
        hmean = gsum(hs) / cnt
        dev2 = np.abs(hs[:, order] - np.repeat(hmean, cnt, axis=-1)) ** 2
        vb = np.add.reduceat(dev2, starts, axis=-1) / np.maximum(cnt * (cnt - 1), 1)
        V = np.where(rep, np.maximum(V, vb), V)
    dist = gsum(st.distortion) / cnt
    return _FrfPoints(freq_hz=fo[starts], frf=H, var=V, radius=ci_radius(V, np.inf, level),  # sqrt(-ln(1-level) V)
                      quality_db=10 * np.log10(gsum(st.snr) / cnt), coherence=gsum(st.coherence) / cnt,
                      distortion=dist, nonlinear=(dist > distortion_limit).astype(np.int8),
                      y_coef=gsum(st.Y) / cnt, u_coef=gsum(st.U) / cnt,
                      input_distortion=gsum(st.input_distortion) / cnt,
                      settle_periods=np.maximum.reduceat(settle_periods[order], starts),
                      periods_used=gsum(st.periods_used), n_segments=cnt.astype(int))


def _frf_warnings(pts: _FrfPoints, outs: list[str], distortion_limit: float, unsettled: np.ndarray,
                  input_snr: np.ndarray, where: list[str]) -> list[str]:
    """The distortion, settling and input-SNR checks, as warnings of the result."""
    warn: list[str] = []
    for j, o in enumerate(outs):
        bad = pts.freq_hz[pts.nonlinear[j] > 0]
        if bad.size:
            warn.append(f"output '{o}': harmonic distortion above {distortion_limit:g} at {bad.size} point(s) "
                        f"({', '.join(f'{b:.4g}' for b in bad[:8])}{' ...' if bad.size > 8 else ''} Hz): "
                        f"nonlinearity (e.g. Coulomb friction) dominates there")
    unsettled_w = [where[i] for i in np.nonzero(unsettled)[0]]
    if unsettled_w:
        warn.append(f"{len(unsettled_w)} segment(s) did not settle within half their length "
                    f"(first: {unsettled_w[0]}); lengthen the segments or give settle_periods")
    lowin = [where[i] for i in np.nonzero(input_snr < 100.0)[0]]
    if lowin:
        warn.append(f"{len(lowin)} segment(s) with input SNR below 20 dB (first: {lowin[0]}); the FRF is biased there")
    return warn


def _frf_tables(pts: _FrfPoints, outs: list[str]) -> dict[str, Table]:
    """Table ``"frf"`` (or ``"frf:<output>"`` per output) and ``"frf_points"``."""
    K = pts.freq_hz.size
    H, V, f = pts.frf, pts.var, pts.freq_hz
    tables = {}
    for j, o in enumerate(outs):
        rows = [(float(f[k]), float(H[j, k].real), float(H[j, k].imag), float(np.sqrt(V[j, k])),
                 float(pts.quality_db[j, k]), float(pts.distortion[j, k])) for k in range(K)]
        tables["frf" if len(outs) == 1 else f"frf:{o}"] = Table(FRF_COLUMNS, rows)
    tables["frf_points"] = Table(("freq_hz", "settle_periods", "periods_used", "n_segments"),
                                 [(float(f[k]), float(pts.settle_periods[k]), float(pts.periods_used[k]),
                                   int(pts.n_segments[k])) for k in range(K)])
    return tables


# ====================================================================== FRF access
def _frf_data(frf: Result, output: str | None = None) -> dict[str, np.ndarray]:
    """freq, frf, var, quality, nonlinear of one output from an FRF-carrying result."""
    who = "frf"
    if not isinstance(frf, Result) or "frf" not in frf.arrays or "freq_hz" not in frf.arrays:
        got = frf.method if isinstance(frf, Result) else type(frf).__name__
        raise DataFormatError(f"{who}: expected a measured FRF (a result of measure_frf, method 'frf'), got {got!r}")
    outs = list(frf.settings.get("outputs", []))
    Hall = np.atleast_2d(np.asarray(frf.arrays["frf"]))
    if output is None:
        if Hall.shape[0] != 1:
            raise OptionError(f"{who}: the FRF has {Hall.shape[0]} outputs ({', '.join(outs)}); name one with output=")
        j = 0
    else:
        if output not in outs:
            raise OptionError(f"{who}: the FRF has no output '{output}' (has: {', '.join(outs) or 'none'})")
        j = outs.index(output)

    def row(name: str, default: float) -> np.ndarray:
        if name not in frf.arrays:
            return np.full(Hall.shape[1], default)
        return np.atleast_2d(np.asarray(frf.arrays[name]))[j]

    return {"freq": np.asarray(frf.arrays["freq_hz"], float).ravel(), "frf": Hall[j].astype(complex),
            "var": row("frf_var", np.nan).astype(float), "radius": row("ci95_radius", np.nan).astype(float),
            "quality": row("quality_db", np.inf).astype(float), "nonlinear": row("nonlinear", 0).astype(bool),
            "distortion": row("distortion", np.nan).astype(float),
            "output": outs[j] if outs else "y", "j": j}


# ====================================================================== fit_frf
def _phi(freq_hz: np.ndarray, domain: str, dt: float | None, scale: float, powers: np.ndarray) -> np.ndarray:
    """Basis (K, len(powers)): exp(-j w k dt) for z, (j w / scale)^k for s."""
    w = 2 * np.pi * freq_hz
    if domain == "z":
        return np.exp(-1j * np.outer(w * dt, powers))
    return (1j * w[:, None] / scale) ** powers[None, :]


@takes_options(FrfFitOptions)
def fit_frf(frf: Result, *, output: str | None = None, options: FrfFitOptions) -> SteppedSineResult:
    """Fit ``H(z^-1)`` or ``H(s)`` to a measured FRF (thesis eq. 3.15-3.17, then refined).

    The options are the fields of :class:`FrfFitOptions` (keyword arguments; ``na`` and
    ``nb`` required). The steps: the points fitted (:func:`_fit_points`), their weights
    (:func:`_fit_weights`), the initial TLS solution (:func:`_initial_tls`), the
    refinement (:func:`_sanathanan_koerner`, :func:`_ml_refine`), the physical
    coefficients and model (:func:`_fitted_model`), the modes (:func:`_fitted_modes`),
    the diagnostics (:func:`_fit_diagnostics`) and the tables and arrays (:func:`_fit_arrays`).

    Parameters
    ----------
    frf : FrfResult or Result
        A measured FRF (:func:`measure_frf`, or a saved one reloaded with
        ``Result.load``).
    na, nb : int
        Denominator and numerator orders. ``z``: ``A = 1 + a1 z^-1 + ... + a_na z^-na``,
        ``B = z^-nk (b0 + b1 z^-1 + ... + b_nb z^-nb)`` (parameters ``b<nk+i>``).
        ``s``: ``A = s^na + a_{na-1} s^{na-1} + ... + a0``,
        ``B = b_nb s^nb + ... + b0`` (parameter ``a<k>``/``b<k>`` multiplies ``s^k``).
    domain : {"z", "s"}
        Discrete (sample time ``dt``) or continuous model.
    dt : float, optional
        Model sample time [s] for ``"z"``; default the FRF's ``1/sample_rate``.
    nk : int
        Pure delay [samples] in front of the numerator (``"z"`` only).
    weighting : {"variance", "none"}
        ``"variance"``: every point weighted by ``1/std`` (TLS, SK and the final
        maximum-likelihood step); ``"none"``: equal weights.
    freq_scale : float, optional
        ``"s"`` only: the fit is done in ``s / freq_scale`` [rad/s] for conditioning;
        default the largest excitation pulsation.
    refine : bool
        False: return the TLS solution of eq. 3.16 (no covariance). True (default):
        Sanathanan-Koerner iterations, then weighted nonlinear least squares on
        ``H_i - B/A`` with the per-point variances and a Jacobian covariance.
    sk_iterations : int
        Largest number of Sanathanan-Koerner iterations.
    output : str, optional
        Which output of a multi-output FRF.
    band : (float, float), optional
        Use only points with ``band[0] <= f <= band[1]`` [Hz].
    exclude_nonlinear : bool
        Drop points flagged as dominated by nonlinearity.
    den_factor : sequence of float, optional
        A known factor ``F`` of the denominator (the thesis' a-priori known
        coefficients, 3.3.1, here for the FRF fit): ``z``: ascending powers of
        ``z^-1`` (``[1, -1]``: a free rigid-body integrator, pole at z = 1); ``s``:
        descending powers of ``s`` (``[1, 0]``: a pole at s = 0). The fit is done on
        ``F H`` (variances ``|F|^2 var``) with ``na`` the order of the unknown part;
        the model's denominator is ``F A``, and the poles of ``F`` are reported
        without standard errors (they are not estimated).

    Returns
    -------
    SteppedSineResult
        Method ``"stepped_sine"``; ``model`` (TransferFunction, leading denominator
        coefficient 1); ``poles``/``zeros`` with delta-method standard errors of
        frequency [Hz] and damping [1]; ``params`` and ``covariance`` of the free
        coefficients; the FRF table and arrays, plus ``model_frf``, ``residual``,
        ``residual_normalized``; ``fit`` (``rms_residual``, ``chi2_per_dof``,
        ``max_rel_error_pct``); ``diagnostics`` (condition number of the TLS system,
        SK iterations, optimiser status); ``settings``: every option under its own
        name (``dt`` the sample time used, ``den_factor`` normalised to a leading 1),
        ``output``, and the derived ``input``, ``outputs``, ``sample_rate`` and
        ``frf_settings`` (the FRF's settings).

    Raises
    ------
    IdentificationError
        Fewer real equations (2 per frequency point) than unknowns, or a degenerate
        solution.
    OptionError
        Bad option values (one line naming the option, from :class:`FrfFitOptions`), or
        options the FRF does not allow (no positive variance for ``weighting``
        "variance", points above the model's Nyquist frequency).
    """
    return _fit_frf(frf, output=output, options=options)


def _fit_frf(frf: Result, *, output: str | None, options: FrfFitOptions) -> SteppedSineResult:
    """:func:`fit_frf` with its options object (also the second half of :func:`fit_stepped_sine`)."""
    who = "fit_frf"
    o = options
    d = _frf_data(frf, output)
    fsr = frf.settings.get("sample_rate")
    dt = _model_dt(o.domain, o.dt, fsr, who)
    Fk = None if o.den_factor is None else np.asarray(o.den_factor, float).ravel()
    Fk = None if Fk is None else Fk / Fk[0]
    pts = _fit_points(d, o, dt, Fk, who)
    wt = _fit_weights(pts.var, o.weighting, who)
    bs = _fit_basis(pts.freq, o, dt, who)
    est = _initial_tls(bs, pts.frf, wt, o.na, who)
    if o.refine:
        est = _ml_refine(bs, pts.frf, wt, _sanathanan_koerner(bs, pts.frf, wt, est, o.na, o.sk_iterations),
                         o.na, o.weighting)
    inname = frf.settings.get("input", "u")
    md = _fitted_model(est, bs, o, dt, Fk, inname, pts.d["output"])
    poles, zeros = _fitted_modes(est, bs, o, dt, Fk)
    Gm = md.tf.freqresp(pts.d["freq"])
    fit, diagnostics, notes = _fit_diagnostics(pts, Gm, est, bs, o, poles)
    outname = pts.d["output"]
    settings = {**option_settings(o, dt=dt, den_factor=None if Fk is None else Fk.tolist()), "output": outname,
                "input": inname, "outputs": [outname], "sample_rate": fsr, "frf_settings": dict(frf.settings)}
    tables, arrays = _fit_arrays(frf, pts, Gm)
    return SteppedSineResult(method="stepped_sine", names=md.names, values=md.values, units=md.units,
                             covariance=md.cov, settings=settings, inputs=provenance(frf), model=md.tf,
                             poles=tuple(poles), zeros=tuple(zeros), fit=fit,
                             diagnostics=SteppedSineFitDiagnostics(**diagnostics),
                             warnings=tuple(list(frf.warnings) + notes), tables=tables, arrays=arrays)


def _model_dt(domain: str, dt: float | None, sample_rate: float | None, who: str) -> float | None:
    """The model's sample time [s]: ``dt``, else the FRF's ``1/sample_rate`` (domain "z"); None for "s"."""
    if domain != "z":
        return None
    if dt is None:
        if not sample_rate:
            raise OptionError(f"{who}: domain 'z' needs dt [s] (the FRF has no sample_rate)")
        dt = 1.0 / float(sample_rate)
    return float(dt)


@dataclass(frozen=True)
class _FitPoints:
    """The FRF of the fitted output (times the known denominator factor) and the points used."""

    d: dict[str, Any]            # :func:`_frf_data` of the output, frf and var multiplied by the known factor
    H0: np.ndarray               # (K0,) the measured FRF, every point
    V0: np.ndarray               # (K0,) its variance
    mask: np.ndarray             # (K0,) bool: the points fitted
    freq: np.ndarray             # (K,) [Hz] of the points fitted
    frf: np.ndarray              # (K,) complex
    var: np.ndarray              # (K,)


def _fit_points(d: dict[str, Any], o: FrfFitOptions, dt: float | None, Fk: np.ndarray | None,
                who: str) -> _FitPoints:
    """The points fitted: finite, in ``band``, not flagged nonlinear if asked, below Nyquist;
    refused when they give no more real equations than unknowns."""
    H0, V0 = d["frf"], d["var"]
    if Fk is not None:  # fit the known factor times the FRF: F H = B / A
        w_ = 2 * np.pi * d["freq"]
        Fv = (np.exp(-1j * np.outer(w_ * dt, np.arange(Fk.size))) @ Fk) if o.domain == "z" \
            else np.polyval(Fk, 1j * w_)
        d = dict(d, frf=H0 * Fv, var=V0 * np.abs(Fv) ** 2)
    mask = np.isfinite(d["frf"])
    if o.band is not None:
        mask &= (d["freq"] >= float(o.band[0])) & (d["freq"] <= float(o.band[1]))
    if o.exclude_nonlinear:
        mask &= ~d["nonlinear"]
    if o.domain == "z" and np.any(d["freq"][mask] >= 0.5 / dt):
        raise OptionError(f"{who}: FRF points at or above the model's Nyquist frequency {0.5 / dt:g} Hz (dt={dt:g} s)")
    K, p = int(mask.sum()), o.na + o.nb + 1
    if 2 * K <= p:
        raise IdentificationError(f"{who}: {K} frequency points give {2 * K} real equations for {p} unknowns "
                                  f"(na + nb + 1 with na={o.na}, nb={o.nb}); need more points than "
                                  f"{p / 2:g} or lower orders")
    return _FitPoints(d, H0, V0, mask, d["freq"][mask], d["frf"][mask], d["var"][mask])


def _fit_weights(var: np.ndarray, weighting: str, who: str) -> np.ndarray:
    """Weights of the points: ``1/std`` (weighting "variance") or 1."""
    if weighting == "variance":
        if not np.all(np.isfinite(var) & (var > 0)):
            raise OptionError(f"{who}: weighting 'variance' needs a positive variance at every point; "
                              f"use weighting='none'")
        return 1.0 / np.sqrt(var)
    return np.ones(var.size)


@dataclass(frozen=True)
class _Basis:
    """The polynomial bases at the fitted points: ``A = PA a``, ``B = PB b``."""

    PA: np.ndarray               # (K, na+1)
    PB: np.ndarray               # (K, nb+1)
    den_pow: np.ndarray          # (na+1,) powers of z^-1 or s'
    num_pow: np.ndarray          # (nb+1,)
    lead: int                    # the denominator coefficient normalised to 1
    free_a: list[int]            # the others
    scale: float                 # s' = s / scale ("s"), 1 for "z"


def _fit_basis(f: np.ndarray, o: FrfFitOptions, dt: float | None, who: str) -> _Basis:
    scale = 1.0
    if o.domain == "s":
        scale = float(o.freq_scale) if o.freq_scale is not None else float(2 * np.pi * f.max())
        if not (math.isfinite(scale) and scale > 0):
            raise OptionError(f"{who}: the FRF's highest frequency gives no frequency scale; give freq_scale > 0 "
                              f"rad/s")
    den_pow = np.arange(o.na + 1)
    num_pow = np.arange(o.nb + 1) + (o.nk if o.domain == "z" else 0)
    lead = 0 if o.domain == "z" else o.na          # normalised denominator coefficient
    return _Basis(_phi(f, o.domain, dt, scale, den_pow), _phi(f, o.domain, dt, scale, num_pow), den_pow, num_pow,
                  lead, [k for k in range(o.na + 1) if k != lead], scale)


@dataclass(frozen=True)
class _Estimate:
    """Coefficients in the fitted (scaled) coordinates, and how they were found."""

    a: np.ndarray                # (na+1,) denominator, a[lead] = 1
    b: np.ndarray                # (nb+1,) numerator
    cond: float                  # condition number of the TLS system
    sk_iterations: int = 0
    status: str = "tls"
    chi2: float | None = None    # chi-square per degree of freedom of the ML step
    cov: np.ndarray | None = None  # covariance of the free coefficients (scaled)
    notes: tuple[str, ...] = ()


def _initial_tls(bs: _Basis, H: np.ndarray, wt: np.ndarray, na: int, who: str) -> _Estimate:
    """Eq. 3.16: the homogeneous real TLS system solved by SVD, leading denominator coefficient 1."""
    M = np.hstack([bs.PA * H[:, None], -bs.PB]) * wt[:, None]
    Mr = np.vstack([M.real, M.imag])
    lead = bs.lead
    others = [k for k in range(Mr.shape[1]) if k != lead]
    # M theta = 0 with theta[lead] = 1: M[:, others] theta[others] ~ -M[:, lead]
    sol = total_least_squares(np.column_stack([Mr[:, others], -Mr[:, lead]]), scale_columns=True,
                              context=f"{who}: TLS (na={na}, nb={bs.PB.shape[1] - 1}; the leading denominator "
                                      f"coefficient comes out zero, try other orders)")
    sv = sol.singular_values
    cond = float(sv[0] / sv[-2]) if sv.size > 1 and sv[-2] > 0 else float("inf")
    theta = np.empty(Mr.shape[1])
    theta[lead] = 1.0
    theta[others] = sol.x
    return _Estimate(theta[:na + 1], theta[na + 1:], cond)


def _sanathanan_koerner(bs: _Basis, H: np.ndarray, wt: np.ndarray, est: _Estimate, na: int,
                        iterations: int) -> _Estimate:
    """Sanathanan-Koerner: linear least squares weighted by ``1/|A_prev|``, until the step is below 1e-10."""
    PA, PB, lead, free_a = bs.PA, bs.PB, bs.lead, bs.free_a
    a, b, done = est.a, est.b, 0
    for it in range(iterations):
        Aprev = PA @ a
        w2 = wt / np.maximum(np.abs(Aprev), 1e-300)
        Mf = np.hstack([PA[:, free_a] * H[:, None], -PB]) * w2[:, None]
        rhs = -(PA[:, lead] * H) * w2
        sol, *_ = np.linalg.lstsq(np.vstack([Mf.real, Mf.imag]), np.concatenate([rhs.real, rhs.imag]), rcond=None)
        a_new = np.empty(na + 1)
        a_new[lead] = 1.0
        a_new[free_a] = sol[:na]
        b_new = sol[na:]
        change = np.linalg.norm(np.concatenate([a_new - a, b_new - b])) / max(np.linalg.norm(np.concatenate([a, b])), 1e-300)
        a, b = a_new, b_new
        done = it + 1
        if change < 1e-10:
            break
    return dataclasses.replace(est, a=a, b=b, sk_iterations=done)


def _ml_refine(bs: _Basis, H: np.ndarray, wt: np.ndarray, est: _Estimate, na: int, weighting: str) -> _Estimate:
    """Weighted nonlinear least squares on ``H_i - B/A`` (maximum likelihood for Gaussian FRF noise),
    with the Jacobian covariance (scaled by the chi-square per degree of freedom, at least 1 when weighted)."""
    from scipy.optimize import least_squares

    PA, PB, lead, free_a = bs.PA, bs.PB, bs.lead, bs.free_a

    def model(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        aa = np.empty(na + 1)
        aa[lead] = 1.0
        aa[free_a] = x[:na]
        A = PA @ aa
        B = PB @ x[na:]
        return A, B, aa

    wr = wt * (math.sqrt(2.0) if weighting == "variance" else 1.0)

    def fun(x: np.ndarray) -> np.ndarray:
        A, B, _ = model(x)
        r = wr * (H - B / A)
        return np.concatenate([r.real, r.imag])

    def jac(x: np.ndarray) -> np.ndarray:
        A, B, _ = model(x)
        dA = (B / A ** 2)[:, None] * PA[:, free_a]      # d(-G)/da = +B phi/A^2
        dB = -(1.0 / A)[:, None] * PB                   # d(-G)/db = -phi/A
        Jc = np.hstack([dA, dB]) * wr[:, None]
        return np.vstack([Jc.real, Jc.imag])

    x0 = np.concatenate([est.a[free_a], est.b])
    sol = least_squares(fun, x0, jac=jac, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000)
    x = sol.x
    J = jac(x)
    r = fun(x)
    dof = 2 * H.size - x.size
    chi2 = float(r @ r) / dof
    U_, S_, Vt_ = np.linalg.svd(J, full_matrices=False)
    Sinv = np.where(S_ > S_[0] * 1e-14, 1.0 / np.maximum(S_, 1e-300), 0.0)
    cov0 = (Vt_.T * Sinv ** 2) @ Vt_
    factor = chi2 if weighting == "none" else max(1.0, chi2)
    notes = ()
    if weighting == "variance" and chi2 > 2.0:
        notes = (f"chi-square per degree of freedom is {chi2:.3g} (> 2): the model does not explain the FRF "
                 f"within its noise (order too low, nonlinearity); the covariance is scaled by it",)
    _, _, aa = model(x)
    return dataclasses.replace(est, a=aa, b=x[na:], status=f"lm: {sol.message}", chi2=chi2, cov=cov0 * factor,
                               notes=est.notes + notes)


@dataclass(frozen=True)
class _Model:
    """The fitted model in physical coefficients."""

    tf: TransferFunction         # with the known denominator factor
    names: tuple[str, ...]       # the free coefficients
    units: tuple[str, ...]
    values: np.ndarray
    cov: np.ndarray | None


def _fitted_model(est: _Estimate, bs: _Basis, o: FrfFitOptions, dt: float | None, Fk: np.ndarray | None,
                  inname: str, outname: str) -> _Model:
    """Back to physical coefficients (an s-domain fit undoes ``s' = s/scale``), the transfer function
    (times the known factor) and the covariance of the free coefficients."""
    na, nb, free_a = o.na, o.nb, bs.free_a
    # scaled s-polynomials: A'(s') with s' = s/scale -> multiply by scale^na to make the s^na coefficient 1
    if o.domain == "s":
        sa = bs.scale ** (na - bs.den_pow).astype(float)
        sb = bs.scale ** (na - bs.num_pow).astype(float)
    else:
        sa = np.ones(na + 1)
        sb = np.ones(nb + 1)
    a_phys = est.a * sa
    b_phys = est.b * sb
    Dsc = np.concatenate([sa[free_a], sb])
    cov = None if est.cov is None else est.cov * np.outer(Dsc, Dsc)
    names = tuple(f"a{k}" for k in free_a) + tuple(f"b{k}" for k in bs.num_pow)
    if o.domain == "z":
        tf = TransferFunction(np.concatenate([np.zeros(o.nk), b_phys]), a_phys, dt, inname, outname)
        units = ("1",) * na + ("1",) * (nb + 1)
    else:
        tf = TransferFunction(b_phys[::-1], a_phys[::-1], None, inname, outname)
        units = tuple(f"s^{k - na}" for k in free_a) + tuple(f"s^{k - na}" for k in bs.num_pow)
    if Fk is not None:  # the known factor joins the model
        den_full = np.convolve(Fk, tf.den) if o.domain == "z" else np.polymul(Fk, tf.den)
        tf = TransferFunction(tf.num, den_full, tf.dt, inname, outname)
    return _Model(tf, names, units, np.concatenate([a_phys[free_a], b_phys]), cov)


def _fitted_modes(est: _Estimate, bs: _Basis, o: FrfFitOptions, dt: float | None,
                  Fk: np.ndarray | None) -> tuple[list[Mode], list[Mode]]:
    """Poles and zeros with delta-method standard errors (in the fitted, scaled coordinates); the
    poles of the known factor join without standard errors (they are not estimated)."""
    poles = _modes(est.a, range(o.na + 1), bs.free_a, 0, est.cov, o.domain, dt, bs.scale)
    zeros = _modes(est.b, list(bs.num_pow), list(range(o.nb + 1)), o.na, est.cov, o.domain, dt, bs.scale)
    if Fk is not None:
        froots = np.roots(Fk)  # z: the roots of z^m F(z^-1), whose coefficients are Fk too
        known = [dataclasses.replace(m_, freq_hz_stderr=0.0, damping_stderr=0.0) for m_ in roots_to_modes(froots, dt)]
        poles = sorted(list(poles) + known, key=lambda m_: m_.freq_hz)
    return poles, zeros


def _fit_diagnostics(pts: _FitPoints, Gm: np.ndarray, est: _Estimate, bs: _Basis, o: FrfFitOptions,
                     poles: Sequence[Mode]) -> tuple[dict[str, Any], dict[str, Any], list[str]]:
    """``fit`` (residuals), ``diagnostics`` and the notes (the ML step's, unstable poles)."""
    resid = pts.H0 - Gm
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.abs(resid[pts.mask]) / np.abs(pts.H0[pts.mask])
    fit = {"rms_residual": float(np.sqrt(np.mean(np.abs(resid[pts.mask]) ** 2))),
           "max_rel_error_pct": float(100 * rel.max())}
    if o.refine:
        fit["chi2_per_dof"] = est.chi2
    diagnostics = {"tls_condition_number": est.cond, "n_points": int(pts.freq.size),
                   "n_unknowns": int(o.na + o.nb + 1), "sk_iterations": int(est.sk_iterations),
                   "optimizer": est.status, "domain": o.domain}
    if o.domain == "s":
        diagnostics["freq_scale_rad_s"] = bs.scale
    notes = list(est.notes)
    unstable = [m_.freq_hz for m_ in poles if m_.damping < 0]
    if unstable:
        notes.append(f"the fitted model has unstable pole(s) at {', '.join(f'{u:.4g}' for u in unstable)} Hz")
    return fit, diagnostics, notes


def _fit_arrays(frf: Result, pts: _FitPoints, Gm: np.ndarray) -> tuple[dict[str, Table], dict[str, np.ndarray]]:
    """The FRF's tables and arrays for the fitted output, with ``model_frf``, ``residual``,
    ``residual_normalized`` and ``fit_mask``."""
    resid = pts.H0 - Gm
    with np.errstate(divide="ignore", invalid="ignore"):
        rn = np.abs(resid) / np.sqrt(pts.V0)
    j, outname = pts.d["j"], pts.d["output"]
    arrays = {}
    for k_, v_ in frf.arrays.items():
        v_ = np.asarray(v_)
        arrays[k_] = v_[j:j + 1] if (v_.ndim == 2) else v_
    arrays.update({"model_frf": Gm, "residual": resid, "residual_normalized": rn,
                   "fit_mask": pts.mask.astype(np.int8)})
    tables = {"frf": frf.tables.get("frf" if "frf" in frf.tables else f"frf:{outname}")} \
        if ("frf" in frf.tables or f"frf:{outname}" in frf.tables) else {}
    if "frf_points" in frf.tables:
        tables["frf_points"] = frf.tables["frf_points"]
    return tables, arrays


def _modes(coef_asc: np.ndarray, powers: Sequence[int], free: Sequence[int], offset: int, cov: np.ndarray | None,
           domain: str, dt: float | None, scale: float) -> list[Mode]:
    """Roots of a fitted polynomial as Modes, with delta-method standard errors
    (:func:`flexid.lti.modes_with_stderr`).

    ``coef_asc[i]`` multiplies ``x^powers[i]`` (x = z^-1 for "z", s' = s/scale for "s");
    parameter ``offset + free.index(i)`` of ``cov`` is ``coef_asc[i]`` for ``i`` in ``free``.
    """
    c = np.asarray(coef_asc, float)
    pw = np.asarray(list(powers))
    # polynomial in z (descending: sum c_i z^(pmax - p_i)) or in s' (degree p_i)
    deg_of = int(pw.max()) - pw if domain == "z" else pw
    deg = int(deg_of.max())
    poly = np.zeros(deg + 1)
    for ci, dg in zip(c, deg_of):
        poly[deg - dg] += ci
    cpoly = None
    if cov is not None:
        J = np.zeros((deg + 1, cov.shape[0]))      # d poly / d parameters
        for i, ci in enumerate(free):
            J[deg - deg_of[ci], offset + i] = 1.0
        cpoly = J @ cov @ J.T
    modes, _ = modes_with_stderr(poly, cpoly, dt=dt if domain == "z" else None, scale=scale)
    return modes


# ====================================================================== convenience
@takes_options(SteppedSineOptions)
def fit_stepped_sine(experiments: Experiment | Sequence[Experiment], *, input: str, output: str,
                     options: SteppedSineOptions) -> SteppedSineResult:
    """:func:`measure_frf` then :func:`fit_frf` (what ``flexid stepped-sine`` runs).

    The options are the fields of :class:`SteppedSineOptions`: those of
    :class:`FrfFitOptions` (``na``, ``nb`` required, ``domain``, ``dt``, ``nk``,
    ``weighting``, ``freq_scale``, ``refine``, ``sk_iterations``, ``band``,
    ``exclude_nonlinear``, ``den_factor``) and of :class:`SteppedSineFrfOptions`
    (``settle_periods``, ``settle_tol``, ``detrend``, ``distortion_limit``, ``level``),
    under their names and with their defaults. An unknown option is refused with the list
    of valid ones.

    Parameters
    ----------
    experiments : Experiment or sequence of Experiment
        As :func:`measure_frf`.
    input, output : str
        The excitation and the response signal.

    Returns
    -------
    SteppedSineResult
        As :func:`fit_frf`; ``settings["frf_settings"]`` the FRF's settings.
    """
    frf = _measure_frf(experiments, input=input, output=[output], options=_part(SteppedSineFrfOptions, options))
    return _fit_frf(frf, output=None, options=_part(FrfFitOptions, options))


# ====================================================================== compare
@dataclass(frozen=True)
class CompareOptions:
    """The options of :func:`compare_model_frf`: its signature and the ``compare`` batch step
    derive from them; ``flexid compare`` is checked against them."""

    min_quality_db: float = option(20.0, "Least output SNR [dB] of compared points.", units="dB",
                                   rule="a finite level [dB]", check=finite_real)
    exclude_nonlinear: bool = option(True, "Leave out points flagged as dominated by nonlinearity.",
                                     rule="True or False", check=lambda v: isinstance(v, (bool, np.bool_)),
                                     negated="Compare also at points flagged as dominated by nonlinearity.")
    band: tuple[float, float] | None = band_option("Compare only in this band [Hz], as LOW,HIGH.")


@takes_options(CompareOptions)
def compare_model_frf(model: TransferFunction | StateSpace | Result, frf: Result, *, output: str | None = None,
                      options: CompareOptions) -> Result:
    """Compare an LTI model with a measured FRF (thesis fig. 6.3).

    The options are the fields of :class:`CompareOptions` (keyword arguments):
    ``min_quality_db`` [dB] (points with output SNR below it are outside the compared
    band), ``exclude_nonlinear`` (leave out points flagged as dominated by nonlinearity)
    and ``band`` (f_low, f_high) [Hz] to compare in.

    Parameters
    ----------
    model : TransferFunction, StateSpace, TransferMatrix or Result
        The model (a result's ``model`` is used, e.g. ``Result.load("arx.h5")``). A
        state-space model or transfer matrix (multivariable ARX) is compared from its input
        matching the FRF's input (or the first) to the output matching the FRF's output
        (or the first).
    frf : Result
        A measured FRF (:func:`measure_frf` or a saved one).
    output : str, optional
        Which output of a multi-output FRF.

    Returns
    -------
    Result
        Method ``"compare"``; ``fit``: ``max_mag_error_db``, ``max_phase_error_deg``,
        ``rms_mag_error_db``, ``fraction_inside_ci95``; ``diagnostics``:
        ``inside_confidence_band`` (every compared point inside its 95 % circle),
        ``n_points``, ``band_hz``; table ``"compare"`` per point (freq_hz,
        measured and model magnitude [dB] and phase [deg], errors, inside); arrays
        ``freq_hz``, ``model_frf``, ``frf``, ``in_band``, ``inside``.
    """
    who = "compare_model_frf"
    min_quality_db, exclude_nonlinear, band = options.min_quality_db, options.exclude_nonlinear, options.band
    inputs: tuple = ()
    if isinstance(model, Result):
        if model.model is None:
            raise DataFormatError(f"{who}: result '{model.name}' (method {model.method}) holds no LTI model")
        inputs = provenance(model)
        model = model.model
    if not isinstance(model, (TransferFunction, StateSpace, TransferMatrix)):
        raise OptionError(f"{who}: model must be a TransferFunction, StateSpace, TransferMatrix or a result with a "
                          f"model, got {type(model).__name__}")
    d = _frf_data(frf, output)
    f = d["freq"]
    fs = frf.settings.get("sample_rate")
    if model.dt is not None and np.any(f >= 0.5 / model.dt):
        raise OptionError(f"{who}: FRF points at or above the model's Nyquist frequency {0.5 / model.dt:g} Hz")
    if isinstance(model, TransferFunction):
        G = model.freqresp(f)
    else:
        inn = frf.settings.get("input")
        i = model.inputs.index(inn) if inn in getattr(model, "inputs", ()) else 0
        o = model.outputs.index(d["output"]) if d["output"] in getattr(model, "outputs", ()) else 0
        G = model.freqresp(f)[o, i]
    H = d["frf"]
    inb = np.isfinite(H) & (d["quality"] >= min_quality_db)
    if exclude_nonlinear:
        inb &= ~d["nonlinear"]
    if band is not None:
        inb &= (f >= float(band[0])) & (f <= float(band[1]))
    if not inb.any():
        raise IdentificationError(f"{who}: no FRF point has quality >= {min_quality_db:g} dB"
                                  f"{' and no nonlinearity flag' if exclude_nonlinear else ''}; "
                                  f"lower min_quality_db")
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = G / H
        emag = 20 * np.log10(np.abs(ratio))
        eph = np.degrees(np.angle(ratio))
    radius = d["radius"]
    inside = np.abs(G - H) <= radius
    warn = []
    if not np.all(np.isfinite(radius[inb])):
        warn.append("the FRF has no confidence radius; 'inside' is False everywhere")
    ib = inb
    fit = {"max_mag_error_db": float(np.max(np.abs(emag[ib]))), "max_phase_error_deg": float(np.max(np.abs(eph[ib]))),
           "rms_mag_error_db": float(np.sqrt(np.mean(emag[ib] ** 2))),
           "fraction_inside_ci95": float(np.mean(inside[ib]))}
    worst = int(np.argmax(np.where(ib, np.abs(emag), -np.inf)))
    diagnostics = CompareDiagnostics(inside_confidence_band=bool(np.all(inside[ib])), n_points=int(ib.sum()),
                                     band_hz=[float(f[ib].min()), float(f[ib].max())],
                                     worst_mag_freq_hz=float(f[worst]))
    rows = [(float(f[k]), float(20 * np.log10(abs(H[k]))), float(20 * np.log10(abs(G[k]))),
             float(np.degrees(np.angle(H[k]))), float(np.degrees(np.angle(G[k]))), float(emag[k]), float(eph[k]),
             bool(inside[k]), bool(ib[k])) for k in range(f.size)]
    table = Table(("freq_hz", "frf_mag_db", "model_mag_db", "frf_phase_deg", "model_phase_deg", "mag_error_db",
                   "phase_error_deg", "inside_ci95", "in_band"), rows)
    settings = {"output": d["output"], **option_settings(options, band=list(band) if band is not None else None),
                "model": model.to_dict(), "sample_rate": fs}
    return CompareResult(method="compare", settings=settings, inputs=tuple(dict.fromkeys(inputs + provenance(frf))), model=model,
                  fit=fit, diagnostics=diagnostics, warnings=tuple(warn), tables={"compare": table},
                  arrays={"freq_hz": f, "model_frf": G, "frf": H, "in_band": ib.astype(np.int8),
                          "inside": inside.astype(np.int8)})
