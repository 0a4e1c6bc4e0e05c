"""Nonparametric FRF of broadband experiments: Welch H1/H2, the local polynomial method, periodic averaging.

:func:`measure_broadband_frf` applies the kernels of :mod:`flexid.signals.frf` to one
experiment and returns the same :class:`~flexid.identify.stepped_sine.FrfResult`
(method ``"frf"``) as the stepped-sine :func:`~flexid.identify.stepped_sine.measure_frf`:
the arrays ``freq_hz``, ``frf``, ``frf_var``, ``ci95_radius``, ``quality_db`` (output SNR
[dB]), ``coherence``, ``distortion``, ``nonlinear`` that :func:`fit_frf`,
:func:`compare_model_frf` and the report read, plus ``dof`` (degrees of freedom of
``frf_var``) and, per method, ``noise_var`` and ``transient`` (LPM) or the even/odd
distortion levels (periodic). :func:`frf_method_for` is the rule that picks the method
from the experiment when none is given (``flexid frf`` without ``--method``).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from flexid.data import Experiment
from flexid.errors import DataFormatError, FlexidWarning, OptionError
from flexid.identify.options import option, option_settings, takes_options
from flexid.identify.stepped_sine import (BroadbandFrfDiagnostics, FrfResult, band_option, detrend_option,
                                         distortion_limit_option, level_option)
from flexid.results import FRF_COLUMNS, Table, provenance
from flexid.signals.frf import ESTIMATORS, WINDOWS, FrequencyResponse, ci_radius, lpm_frf, periodic_frf, welch_frf, \
    welch_frf_from
from flexid.signals.preprocess import detrend as remove_trend

__all__ = ["BROADBAND_METHODS", "BroadbandFrfOptions", "frf_method_for", "measure_broadband_frf"]

#: methods of :func:`measure_broadband_frf`
BROADBAND_METHODS = ("welch", "lpm", "periodic")

#: share of the samples left out above which a warning is raised
_WARN_UNUSED = 0.05

#: the options that apply to one method only (None = not given)
_ONLY = {"segment_length": "welch", "window": "welch", "overlap": "welch", "estimator": "welch",
         "degree": "lpm", "half_width": "lpm", "period_samples": "periodic", "discard_periods": "periodic"}


def frf_method_for(experiment: Experiment) -> str:
    """The FRF method for an experiment when none is given.

    Parameters
    ----------
    experiment : Experiment

    Returns
    -------
    str
        ``"stepped_sine"`` for kinds ``stepped_sine`` and ``sine`` (the
        :func:`~flexid.identify.stepped_sine.measure_frf` path); ``"periodic"`` when
        the experiment has the attribute ``period_samples`` (a multisine of several
        periods); ``"lpm"`` otherwise (noise, sweeps, any transient record).
    """
    if experiment.kind in ("stepped_sine", "sine"):
        return "stepped_sine"
    if experiment.attrs.get("period_samples") is not None:
        return "periodic"
    return "lpm"


@dataclass(frozen=True)
class BroadbandFrfOptions:
    """The options of :func:`measure_broadband_frf`: its signature and the ``broadband_frf``
    batch step derive from them; ``flexid frf`` is checked against them. ``detrend``,
    ``level``, ``distortion_limit`` are the stepped-sine FRF's options
    (:class:`~flexid.identify.stepped_sine.SteppedSineFrfOptions`), ``band`` the fit's
    (:class:`~flexid.identify.stepped_sine.FrfFitOptions`); the others apply to one
    method each (None: that method's default)."""

    method: str | None = option(None, "welch, lpm or periodic (default: periodic when the experiment has the "
                                      "attribute period_samples, else lpm).",
                                rule="one of welch, lpm, periodic", check=lambda v: v in BROADBAND_METHODS)
    detrend: str = detrend_option("constant")
    level: float = level_option()
    distortion_limit: float = distortion_limit_option()
    band: tuple[float, float] | None = band_option("Broadband: keep lines in this band [Hz], as LOW,HIGH.")
    segment_length: int | None = option(None, "Welch: samples per segment (default: power of two <= N/8).")
    window: str | None = option(None, "Welch: hann (default), hamming, blackman, boxcar, flattop, bartlett.",
                                rule=f"one of {', '.join(WINDOWS)}", check=lambda v: v in WINDOWS)
    overlap: float | None = option(None, "Welch: segment overlap fraction (default 0.5).")
    estimator: str | None = option(None, "Welch: H1 (default) or H2.", rule=f"one of {', '.join(ESTIMATORS)}",
                                   check=lambda v: v in ESTIMATORS)
    degree: int | None = option(None, "LPM: local polynomial degree R (default 2).")
    half_width: int | None = option(None, "LPM: local window of 2n+1 lines, n (default R+2).")
    period_samples: int | None = option(None, "Periodic: samples per period (default: the experiment attribute "
                                              "period_samples).")
    discard_periods: int | None = option(None, "Periodic: leading periods left out (default: the experiment "
                                               "attribute settle_periods, else 0).")


@takes_options(BroadbandFrfOptions)
def measure_broadband_frf(experiments: Experiment | Sequence[Experiment], *, input: str,
                          output: str | Sequence[str], options: BroadbandFrfOptions) -> FrfResult:
    """Nonparametric FRF of one broadband experiment (noise, sweep or multisine).

    The options are the fields of :class:`BroadbandFrfOptions` (keyword arguments).

    Parameters
    ----------
    experiments : Experiment or a one-element sequence of Experiment
        The record (any kind but ``stepped_sine``/``sine``, which
        :func:`~flexid.identify.stepped_sine.measure_frf` handles).
    input : str
        Excitation signal ``u``.
    output : str or sequence of str
        Response signal(s) ``y``; each gets its own SISO FRF from ``u``.
    method : {"welch", "lpm", "periodic"}, optional
        Default :func:`frf_method_for` (``"periodic"`` with an experiment attribute
        ``period_samples``, else ``"lpm"``).
    detrend : {"constant", "linear", "none"}
        Trend removed from each signal before the transform (LPM, periodic: the whole
        record, removed values in ``settings["trends"]``; Welch: every segment).
        Default ``"constant"``: a straight line removed from a periodic record puts a
        ramp's spectrum (falling as ``1/k``) on the low lines, and the LPM's transient
        term already absorbs a slow drift.
    level : float
        Confidence level of ``ci95_radius`` (the array keeps its name).
    distortion_limit : float
        Distortion to output amplitude ratio [1] above which a line is flagged
        ``nonlinear`` (periodic only; the other methods cannot see it).
    band : (float, float), optional
        Keep only lines with ``band[0] <= f <= band[1]`` [Hz].
    segment_length : int, optional
        Welch: samples per segment (default the largest power of two <= N/8).
    window : str, optional
        Welch: one of ``hann`` (default), ``hamming``, ``blackman``, ``boxcar``,
        ``flattop``, ``bartlett``.
    overlap : float, optional
        Welch: fraction of a segment overlapping the next (default 0.5).
    estimator : {"H1", "H2"}, optional
        Welch: H1 (default, noise on the output) or H2 (noise on the input).
    degree : int, optional
        LPM: degree ``R`` of the local polynomials (default 2).
    half_width : int, optional
        LPM: ``n``, the local window holds ``2n + 1`` DFT lines (default ``R + 2``).
    period_samples : int, optional
        Periodic: samples per period (default the experiment attribute
        ``period_samples``). The excited lines are the experiment attribute
        ``excited_lines`` when present (a closed loop puts the feedback's response
        to noise and distortion on the other lines of the recorded input), else
        detected in the input.
    discard_periods : int, optional
        Periodic: leading periods left out as transient (default the experiment
        attribute ``settle_periods``, else 0; reported, and a warning when more than
        5 % of the samples are left out).

    Returns
    -------
    FrfResult
        Method ``"frf"``, ``settings["method"]`` the method used. Arrays (``m``
        outputs, ``K`` lines): ``freq_hz`` (K,), ``frf``, ``frf_var``, ``ci95_radius``,
        ``quality_db`` (output SNR [dB]), ``coherence``, ``distortion``, ``nonlinear``,
        ``dof`` (m, K); LPM also ``noise_var`` (output noise variance per DFT line) and
        ``transient`` (m, K). Table ``"frf"`` (or ``"frf:<output>"``) with the columns of
        the stepped-sine FRF. ``diagnostics``: ``resolution_hz`` (line spacing of the
        method: ``fs/segment_length``, ``fs/N``, ``fs/period_samples``), ``n_points``,
        ``min_quality_db``, ``median_quality_db``, samples not used. Periodic:
        ``diagnostics["odd_distortion_db"]``,
        ``["even_distortion_db"]``, ``["noise_level_db"]`` per output (relative to the
        output at the excited lines) and ``["periods_used"]``. ``settings``: ``input``,
        ``outputs``, every option under its own name (``method`` and the chosen method's
        options as applied, their None defaults resolved; the other methods' None), and
        the derived ``sample_rate`` [Hz], ``experiments``, ``units``, ``trends`` (LPM,
        periodic), ``excited_lines`` (periodic: where the lines came from),
        ``chunk_samples`` (streamed).

    Raises
    ------
    OptionError
        An unknown option, an option of another method, bad values (one line naming the
        option, from :class:`BroadbandFrfOptions`), several experiments.
    DataFormatError
        A stepped-sine/sine experiment, no sample rate, a periodic method without
        ``period_samples``.

    Examples
    --------
    >>> from flexid.data import Experiment, Signal
    >>> rng = np.random.default_rng(0)
    >>> u = rng.standard_normal(4096)
    >>> y = 0.5 * u + 0.25 * np.concatenate([[0.0], u[:-1]])
    >>> e = Experiment("noise", "random", {"u": Signal("u", u, "N*m"), "y": Signal("y", y, "rad")},
    ...                sample_rate=100.0)
    >>> r = measure_broadband_frf(e, input="u", output="y", method="lpm")
    >>> H = 0.5 + 0.25 * np.exp(-2j * np.pi * r.freq_hz / 100.0)
    >>> bool(np.max(np.abs(r.response() - H)) < 1e-3)
    True
    """
    return _measure_broadband_frf(experiments, input=input, output=output, options=options)


def _measure_broadband_frf(experiments: Any, *, input: str, output: str | Sequence[str],
                           options: BroadbandFrfOptions, source: Any = None, chunk: int | None = None) -> FrfResult:
    """:func:`measure_broadband_frf`; with ``source(experiment, signal)`` (sliceable HDF5 datasets,
    :func:`flexid.identify.streaming.measure_broadband_frf_stream`) the Welch spectra are
    accumulated over reads of at most ``chunk`` samples (the other methods need the whole record)."""
    who = "measure_broadband_frf"
    exp, outs = _broadband_inputs(experiments, input, output, who)
    method = options.method if options.method is not None else frf_method_for(exp)
    wrong = [k for k, m in _ONLY.items() if getattr(options, k) is not None and m != method]
    if wrong:
        raise OptionError(f"{who}: option(s) {', '.join(wrong)} do not apply to method '{method}' "
                          f"({'; '.join(f'{k} is for {_ONLY[k]}' for k in wrong)})")
    fs = exp.sample_rate
    if not fs:
        raise DataFormatError(f"{who}: experiment '{exp.name}' has no sample_rate")
    if source is not None and method != "welch":
        raise OptionError(f"{who}: method '{method}' needs the whole record in memory; a record read in chunks "
                          f"takes method 'welch' (experiment '{exp.name}')")
    N = int(exp.signal(input).values.shape[0])
    for o in outs:
        exp.signal(o)
    if method == "welch":
        run = _welch(exp, input, outs, options, N, source, chunk, who)
    else:
        u, ys, trends = _detrended(exp, input, outs, options.detrend, who)
        run = (_lpm if method == "lpm" else _periodic)(exp, u, ys, outs, options, who)
        run = dataclasses.replace(run, settings={"trends": {exp.name: trends}, **run.settings})
    settings = {"input": input, "outputs": outs, **option_settings(options, method=method, **run.used),
                "sample_rate": float(fs), "experiments": [exp.name], **run.settings}
    frfs = run.frfs
    if options.band is not None:
        lo_b, hi_b = float(options.band[0]), float(options.band[1])
        keep = (frfs[0].freq_hz >= lo_b) & (frfs[0].freq_hz <= hi_b)
        if not keep.any():
            raise OptionError(f"{who}: no line of the FRF in band {options.band!r} Hz (lines "
                              f"{frfs[0].freq_hz[0]:g} .. {frfs[0].freq_hz[-1]:g} Hz)")
        frfs = [_subset(r, keep) for r in frfs]
    for msg in run.notes:
        warnings.warn(f"{who}: experiment '{exp.name}': {msg}", FlexidWarning, stacklevel=4)
    return _to_result(frfs, outs, exp, input, settings, {"n_samples": N, **run.diagnostics}, list(run.notes),
                      options.level, options.distortion_limit)


def _broadband_inputs(experiments: Any, input: str, output: str | Sequence[str],
                      who: str) -> tuple[Experiment, list[str]]:
    """Input checks: the one experiment (not a stepped sine) and the output names (a list)."""
    if isinstance(experiments, Experiment):
        exps = [experiments]
    elif isinstance(experiments, (list, tuple)) and all(isinstance(e, Experiment) for e in experiments):
        exps = list(experiments)
    else:
        raise OptionError(f"{who}: expected an Experiment, got {type(experiments).__name__}")
    if len(exps) != 1:
        raise OptionError(f"{who}: takes one experiment, got {len(exps)} "
                          f"({', '.join(e.name for e in exps) or 'none'}); run it per experiment")
    exp = exps[0]
    outs = [output] if isinstance(output, str) else list(output)
    if not outs or not all(isinstance(o, str) for o in outs) or len(set(outs)) != len(outs):
        raise OptionError(f"{who}: output must be a signal name or a list of distinct names, got {output!r}")
    if not isinstance(input, str) or input in outs:
        raise OptionError(f"{who}: input must be a signal name not among the outputs, got {input!r}")
    if exp.kind in ("stepped_sine", "sine"):
        raise DataFormatError(f"{who}: experiment '{exp.name}' is kind '{exp.kind}'; its FRF is measure_frf's "
                              f"(flexid frf without --method)")
    return exp, outs


@dataclass(frozen=True)
class _MethodRun:
    """One method's FRFs (one per output) and what it reports."""

    frfs: list[FrequencyResponse]
    used: dict[str, Any]         # the method's options as applied (None defaults resolved)
    settings: dict[str, Any]     # derived settings (trends, excited lines, chunk size)
    diagnostics: dict[str, Any]
    notes: tuple[str, ...] = ()


def _welch(exp: Experiment, input: str, outs: list[str], o: BroadbandFrfOptions, N: int, source: Any,
           chunk: int | None, who: str) -> _MethodRun:
    """Welch H1/H2 (:func:`flexid.signals.frf.welch_frf`), from memory or from reads of whole segments."""
    fs = exp.sample_rate
    opts = {"segment_length": o.segment_length, "window": o.window or "hann",
            "overlap": 0.5 if o.overlap is None else o.overlap, "estimator": o.estimator or "H1"}
    extra: dict[str, Any] = {}
    if source is None:
        u_raw = np.asarray(exp.signal(input).values, float)
        frfs = [welch_frf(u_raw, np.asarray(exp.signal(y).values, float), fs, detrend=o.detrend, **opts)
                for y in outs]
    else:  # the same kernel on reads of whole segments (the spectra are sums over segments)
        su = source(exp, input)
        frfs = [welch_frf_from(lambda a, b, sy=source(exp, y): np.stack([su[a:b], sy[a:b]]), N, fs,
                               detrend=o.detrend, chunk_samples=chunk, who=who, **opts) for y in outs]
        extra["chunk_samples"] = chunk
    nper = o.segment_length or int(round(fs / (frfs[0].freq_hz[1] - frfs[0].freq_hz[0])))
    step = nper - min(int(round(opts["overlap"] * nper)), nper - 1)
    unused = (N - nper) % step
    notes = ()
    if unused > _WARN_UNUSED * N:
        notes = (f"welch: the last {unused} samples ({100 * unused / N:.1f} %) fill no whole segment and "
                 f"are not used",)
    return _MethodRun(frfs, {**opts, "segment_length": int(nper)}, extra,
                      {"samples_unused": int(unused), "n_segments": int((N - nper) // step + 1),
                       "resolution_hz": fs / nper}, notes)


def _detrended(exp: Experiment, input: str, outs: list[str], detrend: str,
               who: str) -> tuple[np.ndarray, list[np.ndarray], dict[str, Any]]:
    """The input and outputs with the trend removed from the whole record, and the trends removed
    (``{signal: trend}``, the shape fit_arx and validate_model write per experiment)."""
    u, tr = remove_trend(np.asarray(exp.signal(input).values, float), detrend, who=who)
    trends = {input: {**tr.to_dict(), "units": exp.signal(input).units}}
    ys = []
    for o in outs:
        yd, tr = remove_trend(np.asarray(exp.signal(o).values, float), detrend, who=who)
        trends[o] = {**tr.to_dict(), "units": exp.signal(o).units}
        ys.append(yd)
    return u, ys, trends


def _lpm(exp: Experiment, u: np.ndarray, ys: list[np.ndarray], outs: list[str], o: BroadbandFrfOptions,
         who: str) -> _MethodRun:
    """The local polynomial method (:func:`flexid.signals.frf.lpm_frf`)."""
    fs = exp.sample_rate
    R = 2 if o.degree is None else o.degree
    frfs = [lpm_frf(u, y, fs, degree=R, half_width=o.half_width) for y in ys]
    return _MethodRun(frfs, {"degree": R, "half_width": R + 2 if o.half_width is None else o.half_width}, {},
                      {"resolution_hz": fs / u.size})


def _periodic(exp: Experiment, u: np.ndarray, ys: list[np.ndarray], outs: list[str], o: BroadbandFrfOptions,
              who: str) -> _MethodRun:
    """Periodic averaging (:func:`flexid.signals.frf.periodic_frf`), with the even/odd distortion levels."""
    fs, N = exp.sample_rate, u.size
    Np = o.period_samples if o.period_samples is not None else exp.attrs.get("period_samples")
    if Np is None:
        raise DataFormatError(f"{who}: method 'periodic' needs period_samples (option, or the attribute "
                              f"'period_samples' of experiment '{exp.name}')")
    try:
        Np = int(Np)
    except (TypeError, ValueError):
        raise DataFormatError(f"{who}: experiment '{exp.name}': period_samples must be an integer number "
                              f"of samples, got {Np!r}") from None
    d = o.discard_periods
    if d is None:
        d = exp.attrs.get("settle_periods", 0)
        if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or d < 0:
            raise DataFormatError(f"{who}: experiment '{exp.name}': attribute settle_periods must be an "
                                  f"integer >= 0 (periods to discard), got {d!r}")
        d = int(d)
    lines = exp.attrs.get("excited_lines")   # the generator's lines, when it recorded them
    if lines is not None:
        lines = np.asarray(lines)
        if lines.dtype.kind not in "iu":
            raise DataFormatError(f"{who}: experiment '{exp.name}': attribute excited_lines must be DFT "
                                  f"line numbers (integers), got {exp.attrs.get('excited_lines')!r}")
    pairs = [periodic_frf(u, y, fs, period_samples=Np, discard_periods=d, excited_lines=lines) for y in ys]
    P_all = N // Np
    unused = N - P_all * Np
    diag = dict(periods_used=int(P_all - d), periods_discarded=int(d), samples_unused=int(unused),
                resolution_hz=fs / Np,
                odd_distortion_db=[p[1].odd_level_db for p in pairs],
                even_distortion_db=[p[1].even_level_db for p in pairs],
                noise_level_db=[p[1].noise_level_db for p in pairs],
                n_detection_lines_odd=int(pairs[0][1].odd_lines.size),
                n_detection_lines_even=int(pairs[0][1].even_lines.size))
    notes = []
    dropped = d * Np + unused
    if dropped > _WARN_UNUSED * N:
        notes.append(f"periodic: {dropped} samples ({100 * dropped / N:.1f} %) not used ({d} discarded "
                     f"period(s), {unused} samples after the last whole period)")
    for name, p in zip(outs, pairs):
        an = p[1]
        if math.isfinite(an.odd_level_db) and an.odd_level_db > 20 * math.log10(o.distortion_limit):
            notes.append(f"output '{name}': odd nonlinear distortion at {an.odd_level_db:.1f} dB of the output "
                         f"(even {an.even_level_db:.1f} dB, noise {an.noise_level_db:.1f} dB): the FRF is a "
                         f"best linear approximation")
    return _MethodRun([p[0] for p in pairs], {"period_samples": Np, "discard_periods": d},
                      {"excited_lines": "experiment attribute" if lines is not None else "detected in the input"},
                      diag, tuple(notes))


def _subset(r: FrequencyResponse, keep: np.ndarray) -> FrequencyResponse:
    def s(v: np.ndarray | None) -> np.ndarray | None:
        return None if v is None else v[keep]

    return FrequencyResponse(r.freq_hz[keep], r.response[keep], r.variance[keep], r.dof[keep], r.method,
                             s(r.coherence), s(r.snr_db), s(r.noise_variance), s(r.transient), s(r.distortion))


def _to_result(frfs: list[FrequencyResponse], outs: list[str], exp: Experiment, input: str,
               settings: dict[str, Any], diag: dict[str, Any], notes: list[str], level: float,
               distortion_limit: float) -> FrfResult:
    """FrfResult arrays and tables (the contract :func:`fit_frf` and the report read) from the kernels' FRFs."""
    f = frfs[0].freq_hz
    K = f.size

    def stack(name: str, fill: float) -> np.ndarray:
        rows = [getattr(r, name) for r in frfs]
        return np.vstack([np.full(K, fill) if v is None else v for v in rows])

    H = np.vstack([r.response for r in frfs])
    V = np.vstack([r.variance for r in frfs])
    dof = np.vstack([r.dof for r in frfs])
    q = stack("snr_db", np.nan)
    dist = stack("distortion", np.nan)
    arrays: dict[str, np.ndarray] = {
        "freq_hz": f, "frf": H, "frf_var": V, "ci95_radius": ci_radius(V, dof, level), "quality_db": q,
        "coherence": stack("coherence", np.nan), "distortion": dist,
        "nonlinear": (np.nan_to_num(dist, nan=0.0) > distortion_limit).astype(np.int8), "dof": dof}
    if frfs[0].transient is not None:
        arrays["transient"] = np.vstack([r.transient for r in frfs])
    if frfs[0].noise_variance is not None:
        arrays["noise_var"] = stack("noise_variance", np.nan)
    tables = {}
    for j, o in enumerate(outs):
        rows = [(float(f[k]), float(H[j, k].real), float(H[j, k].imag), float(np.sqrt(V[j, k])), float(q[j, k]),
                 float(dist[j, k])) for k in range(K)]
        tables["frf" if len(outs) == 1 else f"frf:{o}"] = Table(FRF_COLUMNS, rows)
    units = {"input": exp.signal(input).units, "outputs": [exp.signal(o).units for o in outs]}
    fin = np.isfinite(q)
    diag = {**diag, "n_points": int(K), "frf_method": frfs[0].method, "n_nonlinear": int(arrays["nonlinear"].sum()),
            "min_quality_db": float(np.min(q[fin])) if fin.any() else float("nan"),
            "median_quality_db": float(np.median(q[fin])) if fin.any() else float("nan")}
    return FrfResult(method="frf", settings={**settings, "units": units}, diagnostics=BroadbandFrfDiagnostics(**diag),
                     warnings=tuple(notes),
                     tables=tables, arrays=arrays, inputs=provenance(exp))
