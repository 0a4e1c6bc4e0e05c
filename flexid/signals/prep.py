"""Preprocessing of experiments before a fit: slice, split, detrend, resample (``flexid prep``).

Each function takes an :class:`~flexid.data.Experiment` and returns a NEW experiment
(experiments are immutable; the input file is never touched). What was done is kept in
the experiment's attributes, so that a result fitted on the output can be traced back:

* ``source_experiment``: the experiment of the input file the samples come from;
* ``source_time_s``: ``[t0, t1]`` [s], the time span of the source experiment the samples
  cover (invariant under resampling);
* ``split_part``: ``"estimation"`` or ``"validation"`` after a split;
* ``prep``: the steps applied, in order, as text (``"slice 0:4000; detrend linear"``);
* ``trend_kind``, ``trend_offset.SIGNAL`` [signal unit at the first sample] and
  ``trend_slope.SIGNAL`` [signal unit per s]: what :func:`detrend_experiment` removed
  (the measured signal is the stored one plus ``offset + slope * t``);
* ``resample_band_hz``, ``resample_power_fraction`` and ``power_removed.SIGNAL``: the
  excited band the resampling kept and the share of each signal's power the anti-alias
  filter removed.

The trend itself is removed by the one shared :func:`flexid.signals.preprocess.detrend`.
The rate change uses :func:`scipy.signal.resample_poly` (a polyphase FIR filter with a
Kaiser window, which is the anti-alias filter) or :func:`scipy.signal.decimate` (an
order-8 Chebyshev or FIR low-pass, zero phase, integer factors only), and is refused
when the input's excited band (where ``power_fraction`` of its power lies, from the
periodogram) does not fit below :data:`PASSBAND` times the new Nyquist frequency.
"""

from __future__ import annotations

import math
import numbers
import warnings
from dataclasses import dataclass
from fractions import Fraction
from typing import Any, Literal, Sequence

import numpy as np

from flexid.data.model import Experiment, Recording, Segments, same_rate
from flexid.errors import FlexidWarning, OptionError
from flexid.signals.preprocess import DETREND_KINDS, detrend

__all__ = ["PASSBAND", "RESAMPLE_METHODS", "Band", "Split", "excited_band", "slice_experiment", "split_experiment",
           "detrend_experiment", "resample_experiment", "prepare"]

#: the excited band must lie below this fraction of the new Nyquist frequency (the
#: anti-alias filters' transition band starts about there)
PASSBAND = 0.8
RESAMPLE_METHODS = ("poly", "decimate")
#: a signal losing more than this share of its power to the anti-alias filter is warned about
_WARN_REMOVED = 0.05


@dataclass(frozen=True)
class Band:
    """The band an experiment's inputs excite (:func:`excited_band`).

    Attributes
    ----------
    edge_hz : float
        [Hz] the frequency below which ``power_fraction`` of the power lies (the highest
        over ``signals``).
    power_fraction : float
        The share of the power (of the mean-removed signal) the band holds, in (0, 1].
    signals : tuple of str
        The signals measured (the inputs, or every signal when none has role input).
    """

    edge_hz: float
    power_fraction: float
    signals: tuple[str, ...]


@dataclass(frozen=True)
class Split:
    """An experiment split in two (:func:`split_experiment`).

    Attributes
    ----------
    estimation, validation : Experiment
        The parts, named ``NAME_est`` and ``NAME_val`` unless names were given.
    """

    estimation: Experiment
    validation: Experiment


def _inputs(exp: Experiment) -> list[str]:
    ins = [k for k, s in exp.signals.items() if s.role == "input"]
    return ins or list(exp.signals)


def _power_below(x: np.ndarray, fs: float, f_cut: float) -> float:
    """Share of the periodogram power of mean-removed ``x`` at frequencies <= ``f_cut`` [Hz] (1 when x is constant)."""
    p = np.abs(np.fft.rfft(x - np.mean(x))) ** 2
    tot = float(p.sum())
    if tot <= 0:
        return 1.0
    f = np.fft.rfftfreq(x.size, 1.0 / fs)
    return float(p[f <= f_cut].sum() / tot)


def excited_band(exp: Experiment, *, power_fraction: float = 0.99, signals: Sequence[str] | None = None) -> Band:
    """The band where the experiment's inputs carry ``power_fraction`` of their power.

    The periodogram of each mean-removed signal is accumulated from 0 Hz; the band edge
    is the first frequency at which the running sum reaches ``power_fraction`` of the
    total, and the result the highest edge over the signals.

    Parameters
    ----------
    exp : Experiment
        Needs a sample rate.
    power_fraction : float
        In (0, 1]; 0.99 by default.
    signals : sequence of str, optional
        Signals to measure; default the signals with role ``"input"``, or every signal
        when none has a role.

    Returns
    -------
    Band
    """
    if not (0 < power_fraction <= 1):
        raise OptionError(f"excited_band: power_fraction must be in (0, 1], got {power_fraction!r}")
    fs = exp.sample_rate
    if not fs:
        raise OptionError(f"excited_band: experiment '{exp.name}' (kind {exp.kind}) has no sample rate; cannot "
                          "estimate its band")
    names = list(signals) if signals else _inputs(exp)
    edge = 0.0
    for n in names:
        x = exp[n]
        p = np.abs(np.fft.rfft(x - np.mean(x))) ** 2
        tot = float(p.sum())
        if tot <= 0:
            continue  # a constant input excites nothing
        f = np.fft.rfftfreq(x.size, 1.0 / fs)
        k = int(np.searchsorted(np.cumsum(p) / tot, power_fraction * (1 - 1e-12)))
        edge = max(edge, float(f[min(k, f.size - 1)]))
    return Band(edge, float(power_fraction), tuple(names))


def _with(exp: Experiment, signals: dict, *, sample_rate: float | None = None, segments: Segments | None = None,
          name: str | None = None, step: str, attrs: dict[str, Any] | None = None) -> Experiment:
    a = dict(exp.attrs)
    a.setdefault("source_experiment", exp.name)
    a.setdefault("source_time_s", [0.0, float(exp.duration)] if exp.sample_rate else [0.0, 0.0])
    a["prep"] = f"{a['prep']}; {step}" if a.get("prep") else step
    a.update(attrs or {})
    return Experiment(name or exp.name, exp.kind, signals, sample_rate or exp.sample_rate, exp.pose, exp.clamped,
                      exp.excited, exp.notes, segments, a)


def _sample_range(exp: Experiment, samples: tuple[int | None, int | None] | None,
                  time: tuple[float | None, float | None] | None) -> tuple[int, int]:
    n = exp.n_samples
    if samples is not None and time is not None:
        raise OptionError("slice_experiment: give either samples or time, not both")
    if time is not None:
        if not exp.sample_rate:
            raise OptionError(f"slice_experiment: experiment '{exp.name}' has no sample rate; slice it by samples")
        t0, t1 = time
        fs = exp.sample_rate
        a = 0 if t0 is None else int(math.ceil(t0 * fs - 1e-9))
        b = n if t1 is None else int(math.ceil(t1 * fs - 1e-9))
        what = f"time {t0 if t0 is not None else ''}:{t1 if t1 is not None else ''} s"
        limit = f"0 <= t0 < t1 <= {exp.duration:g} s"
    else:
        a, b = (None, None) if samples is None else samples
        a = 0 if a is None else int(a)
        b = n if b is None else int(b)
        what = f"samples {a}:{b}"
        limit = f"0 <= start < stop <= {n}"
    if not 0 <= a < b <= n:
        raise OptionError(f"slice_experiment: {what} is outside experiment '{exp.name}' ({n} samples; need {limit})")
    return a, b


def slice_experiment(exp: Experiment, *, samples: tuple[int | None, int | None] | None = None,
                     time: tuple[float | None, float | None] | None = None, name: str | None = None) -> Experiment:
    """Samples ``start:stop`` (or the times ``[t0, t1)``) of an experiment as a new one.

    Parameters
    ----------
    exp : Experiment
    samples : (int or None, int or None), optional
        0-based sample range, stop exclusive; None ends mean the record's ends.
    time : (float or None, float or None), optional
        [s] time range ``[t0, t1)`` from the first sample (t = 0).
    name : str, optional
        Name of the new experiment (default: the same name).

    Returns
    -------
    Experiment
        With provenance attributes (module docstring). A stepped-sine segments table
        keeps the segments that lie wholly inside the range, shifted; dropping any is
        warned about.
    """
    a, b = _sample_range(exp, samples, time)
    sigs = {k: s.with_values(s.values[a:b]) for k, s in exp.signals.items()}
    seg = None
    if exp.segments is not None:
        keep = (exp.segments.start >= a) & (exp.segments.stop <= b)
        if not keep.any():
            raise OptionError(f"slice_experiment: samples {a}:{b} of experiment '{exp.name}' hold none of its "
                              f"{len(exp.segments)} stepped-sine segments whole")
        if not keep.all():
            warnings.warn(f"prep: slicing experiment '{exp.name}' to samples {a}:{b} drops {int((~keep).sum())} of "
                          f"{len(exp.segments)} stepped-sine segments (not wholly inside)", FlexidWarning, stacklevel=2)
        seg = Segments(exp.segments.frequency[keep], exp.segments.start[keep] - a, exp.segments.stop[keep] - a,
                       exp.segments.settle_periods)
    attrs: dict[str, Any] = {}
    if exp.sample_rate:
        t0 = float(exp.attrs.get("source_time_s", [0.0])[0]) if "source_time_s" in exp.attrs else 0.0
        attrs["source_time_s"] = [t0 + a / exp.sample_rate, t0 + b / exp.sample_rate]
        for k in list(exp.attrs):  # a recorded trend is referred to the new first sample
            if k.startswith("trend_offset."):
                sig = k.removeprefix("trend_offset.")
                attrs[k] = float(exp.attrs[k]) + float(exp.attrs.get(f"trend_slope.{sig}", 0.0)) * a / exp.sample_rate
    return _with(exp, sigs, segments=seg, name=name, step=f"slice {a}:{b}", attrs=attrs)


def split_experiment(exp: Experiment, *, at: int | None = None, fraction: float | None = None,
                     first: Literal["estimation", "validation"] = "estimation",
                     names: tuple[str, str] | None = None) -> Split:
    """Split an experiment into an estimation and a validation part at one sample.

    Parameters
    ----------
    exp : Experiment
    at : int, optional
        First sample of the second part.
    fraction : float, optional
        Share of the samples in the first part, in (0, 1) (``at = round(fraction * N)``).
        Exactly one of ``at`` and ``fraction``.
    first : {"estimation", "validation"}
        Which part comes first in time (the Silverbox benchmark's validation "arrow"
        precedes its estimation multisines).
    names : (str, str), optional
        Names of the (estimation, validation) parts; default ``NAME_est``, ``NAME_val``.

    Returns
    -------
    Split
        Both parts carry the provenance attributes of :func:`slice_experiment`.
    """
    if (at is None) == (fraction is None):
        raise OptionError("split_experiment: give exactly one of split_at (a sample) and split_fraction (a share)")
    if first not in ("estimation", "validation"):
        raise OptionError(f"split_experiment: split_first must be 'estimation' or 'validation', got {first!r}")
    n = exp.n_samples
    if fraction is not None:
        if not (0 < fraction < 1):
            raise OptionError(f"split_experiment: split_fraction must be in (0, 1), got {fraction!r}")
        at = int(round(fraction * n))
    if not 2 <= int(at) <= n - 2:
        raise OptionError(f"split_experiment: split at sample {at} leaves a part of experiment '{exp.name}' shorter "
                          "than 2 "
                          f"samples (it has {n}; need 2 <= split_at <= {n - 2})")
    at = int(at)
    est_name, val_name = names or (f"{exp.name}_est", f"{exp.name}_val")
    head, tail = (est_name, val_name) if first == "estimation" else (val_name, est_name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlexidWarning)  # segments across the cut: counted below
        p1 = slice_experiment(exp, samples=(0, at), name=head) if _has_segments(exp, 0, at) else None
        p2 = slice_experiment(exp, samples=(at, n), name=tail) if _has_segments(exp, at, n) else None
    if p1 is None or p2 is None:
        raise OptionError(f"split_experiment: splitting experiment '{exp.name}' at sample {at} leaves a part with "
                          "no whole "
                          "stepped-sine segment")
    if exp.segments is not None:
        lost = len(exp.segments) - len(p1.segments) - len(p2.segments)
        if lost:
            warnings.warn(f"prep: splitting experiment '{exp.name}' at sample {at} drops {lost} stepped-sine "
                          "segment(s) that cross the cut", FlexidWarning, stacklevel=2)
    est, val = (p1, p2) if first == "estimation" else (p2, p1)
    return Split(_add_attrs(est, split_part="estimation"), _add_attrs(val, split_part="validation"))


def _add_attrs(e: Experiment, **attrs: Any) -> Experiment:
    return Experiment(e.name, e.kind, e.signals, e.sample_rate, e.pose, e.clamped, e.excited, e.notes, e.segments,
                      {**e.attrs, **attrs})


def _has_segments(exp: Experiment, a: int, b: int) -> bool:
    s = exp.segments
    return s is None or bool(((s.start >= a) & (s.stop <= b)).any())


def detrend_experiment(exp: Experiment, kind: Literal["none", "constant", "linear"] = "constant", *,
                       signals: Sequence[str] | None = None) -> Experiment:
    """Remove a constant or a straight line from signals of an experiment, recording it.

    Parameters
    ----------
    exp : Experiment
    kind : {"none", "constant", "linear"}
        As :func:`flexid.signals.preprocess.detrend`.
    signals : sequence of str, optional
        Signals to detrend (default: every signal).

    Returns
    -------
    Experiment
        With attributes ``trend_kind``, ``trend_offset.SIGNAL`` [unit, at the first sample]
        and ``trend_slope.SIGNAL`` [unit/s] (added to what an earlier detrend removed).
    """
    if kind not in DETREND_KINDS:
        raise OptionError(f"detrend_experiment: detrend must be one of {', '.join(DETREND_KINDS)}; got {kind!r}")
    names = list(signals) if signals else list(exp.signals)
    for n in names:
        exp.signal(n)  # NotFoundError listing the signals
    if kind == "none":
        return exp
    fs = exp.sample_rate or 1.0
    sigs = dict(exp.signals)
    before = exp.attrs.get("trend_kind")
    attrs: dict[str, Any] = {"trend_kind": "linear" if "linear" in (kind, before) else "constant"}
    for n in names:
        y, tr = detrend(exp[n], kind, who=f"detrend_experiment: experiment '{exp.name}' signal '{n}'")
        sigs[n] = exp.signal(n).with_values(y)
        attrs[f"trend_offset.{n}"] = float(exp.attrs.get(f"trend_offset.{n}", 0.0)) + tr.offset
        attrs[f"trend_slope.{n}"] = float(exp.attrs.get(f"trend_slope.{n}", 0.0)) + tr.slope * fs
    return _with(exp, sigs, step=f"detrend {kind} ({', '.join(names)})", attrs=attrs)


def resample_experiment(exp: Experiment, *, sample_rate: float, resample_method: Literal["poly", "decimate"] = "poly",
                        power_fraction: float = 0.99) -> Experiment:
    """Change the sample rate with an anti-alias filter; refuse a rate that aliases the excited band.

    Parameters
    ----------
    exp : Experiment
    sample_rate : float
        [Hz] the new rate; ``new / old`` must be a ratio ``p/q`` with ``q <= 1000``.
    resample_method : {"poly", "decimate"}
        :func:`scipy.signal.resample_poly` (any rational ratio; linear padding at the ends)
        or :func:`scipy.signal.decimate` (integer down-sampling factors only, zero-phase).
    power_fraction : float
        Share of the inputs' power that defines the excited band (:func:`excited_band`).

    Returns
    -------
    Experiment
        With attributes ``resample_band_hz``, ``resample_power_fraction`` and
        ``power_removed.SIGNAL`` (share of each signal's power above the new Nyquist
        frequency's passband, which the filter removes; above 5 % it is warned about).

    Raises
    ------
    OptionError
        A bad rate or method, or a rate whose passband (``PASSBAND`` x new Nyquist) lies
        below the excited band; the message gives the lowest rate that would do.
    """
    import scipy.signal as ss

    if resample_method not in RESAMPLE_METHODS:
        raise OptionError(f"resample_experiment: resample_method must be one of {', '.join(RESAMPLE_METHODS)}; got "
                          f"{resample_method!r}")
    fs = exp.sample_rate
    if not fs:
        raise OptionError(f"resample_experiment: experiment '{exp.name}' (kind {exp.kind}) has no sample rate to "
                          "change")
    if not (isinstance(sample_rate, numbers.Real) and math.isfinite(sample_rate) and sample_rate > 0):
        raise OptionError(f"resample_experiment: sample_rate must be a finite number > 0 Hz, got {sample_rate!r}")
    ratio = Fraction(sample_rate / fs).limit_denominator(1000)
    if ratio == 0 or not same_rate(float(ratio) * fs, sample_rate):
        raise OptionError(f"resample_experiment: sample_rate {sample_rate:.10g} Hz is not a ratio p/q (q <= 1000) "
                          "of the "
                          f"{fs:.10g} Hz of experiment '{exp.name}'")
    up, down = ratio.numerator, ratio.denominator
    if resample_method == "decimate" and up != 1:
        raise OptionError(f"resample_experiment: resample_method 'decimate' needs an integer factor; {fs:g} Hz / "
                          f"{sample_rate:g} Hz "
                          f"= {fs / sample_rate:g} (use resample_method 'poly')")
    if up == down:
        return exp
    new_fs = fs * up / down
    attrs: dict[str, Any] = {}
    if down > up:  # a lower rate: the excited band must fit below the new passband
        band = excited_band(exp, power_fraction=power_fraction)
        passband = PASSBAND * new_fs / 2
        if band.edge_hz > passband:
            need = band.edge_hz / PASSBAND * 2
            raise OptionError(f"resample_experiment: resampling experiment '{exp.name}' from {fs:g} Hz to "
                              f"{new_fs:g} Hz would alias its "
                              f"excited band: {100 * power_fraction:g} % of the power of {', '.join(band.signals)} lies "
                              f"below {band.edge_hz:.4g} Hz, above {PASSBAND:g} x the new Nyquist frequency "
                              f"({passband:.4g} Hz); use a sample rate of at least {need:.4g} Hz")
        attrs["resample_band_hz"] = band.edge_hz
        attrs["resample_power_fraction"] = band.power_fraction
        removed = {k: 1.0 - _power_below(s.values, fs, passband) for k, s in exp.signals.items()}
        for k, r in removed.items():
            attrs[f"power_removed.{k}"] = r
        big = {k: r for k, r in removed.items() if r > _WARN_REMOVED}
        if big:
            warnings.warn(f"prep: resampling experiment '{exp.name}' to {new_fs:g} Hz removes "
                          + ", ".join(f"{100 * r:.1f} % of the power of '{k}'" for k, r in big.items())
                          + f" (above {passband:.4g} Hz)", FlexidWarning, stacklevel=2)
    sigs = {}
    for k, s in exp.signals.items():
        if resample_method == "decimate":
            y = ss.decimate(s.values, down, ftype="fir", zero_phase=True)
        else:
            y = ss.resample_poly(s.values, up, down, padtype="line")
        sigs[k] = s.with_values(y)
    seg = None
    if exp.segments is not None:
        n_new = len(next(iter(sigs.values())))
        st = np.minimum(np.round(exp.segments.start * up / down).astype(np.int64), n_new)
        sp = np.minimum(np.round(exp.segments.stop * up / down).astype(np.int64), n_new)
        seg = Segments(exp.segments.frequency, st, sp, exp.segments.settle_periods)
    return _with(exp, sigs, sample_rate=new_fs, segments=seg, attrs=attrs,
                 step=f"resample {fs:g} Hz -> {new_fs:g} Hz ({resample_method})")


def prepare(recording: Recording, *, experiments: Sequence[str] | None = None,
            samples: tuple[int | None, int | None] | None = None, time: tuple[float | None, float | None] | None = None,
            detrend: Literal["none", "constant", "linear"] = "none", detrend_signals: Sequence[str] | None = None,
            sample_rate: float | None = None, resample_method: Literal["poly", "decimate"] = "poly",
            power_fraction: float = 0.99, split_at: int | None = None, split_fraction: float | None = None,
            split_first: Literal["estimation", "validation"] = "estimation") -> Recording:
    """Preprocess experiments of a recording into a new recording (``flexid prep``).

    The steps run in this order, each only when asked for: slice (``samples`` or
    ``time``), detrend, resample, split. The samples and time of the split refer to the
    sliced and resampled experiment.

    Parameters
    ----------
    recording : Recording
        The input (not modified).
    experiments : sequence of str, optional
        Experiments to process and keep (default: all).
    samples, time :
        See :func:`slice_experiment`.
    detrend, detrend_signals :
        See :func:`detrend_experiment` (``kind`` and ``signals``).
    sample_rate, resample_method, power_fraction :
        See :func:`resample_experiment`.
    split_at, split_fraction, split_first :
        See :func:`split_experiment` (``at``, ``fraction``, ``first``).

    Returns
    -------
    Recording
        The processed experiments (a split gives ``NAME_est`` and ``NAME_val``), with
        ``source_file`` and ``source_sha256`` attributes naming the input file when it
        was read from one; same setup, nominal and truth.
    """
    names = list(experiments) if experiments else list(recording.experiments)
    out: list[Experiment] = []
    for n in names:
        e = recording.experiment(n)
        if samples is not None or time is not None:
            e = slice_experiment(e, samples=samples, time=time)
        e = detrend_experiment(e, detrend, signals=detrend_signals)
        if sample_rate is not None:
            e = resample_experiment(e, sample_rate=sample_rate, resample_method=resample_method,
                                    power_fraction=power_fraction)
        parts = [e]
        if split_at is not None or split_fraction is not None:
            sp = split_experiment(e, at=split_at, fraction=split_fraction, first=split_first)
            parts = [sp.estimation, sp.validation]
        src = {k: v for k, v in (("source_file", recording.path), ("source_sha256", recording.sha256)) if v}
        out += [_add_attrs(p, **src) for p in parts]
    seen = [e.name for e in out]
    dup = sorted({s for s in seen if seen.count(s) > 1})
    if dup:
        raise OptionError(f"prepare: the output would hold experiment name(s) {dup} twice")
    return recording.with_experiments(out)
