"""Excitation signals: band-limited noise, multisine, stepped sine, torque ramps and steps.

The stepped sine (thesis 3.3.2) measures one frequency at a time; its advantage is "the
possibility to use a variable distribution of frequency points such that interesting
areas (e.g. resonance and anti resonance frequencies) are measured with a higher
frequency resolution". :func:`stepped_sine_plan` builds such a grid (log-spaced base
points plus clusters around given resonances/anti-resonances), chooses per frequency the
settling and measured periods and lays the segments out in samples;
:func:`stepped_sine_signal` renders it.

Ramps (:func:`ramp`) are the slowly changing motor torques of the breakaway (Coulomb
friction) test of thesis 9.3; steps (:func:`steps`) the small quasi-static torque
increments of the spring-constant measurements of thesis 9.4.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np

from flexid.data.model import same_rate
from flexid.errors import OptionError, check_int
from flexid.signals.filters import butterworth

__all__ = [
    "band_limited_noise",
    "multisine",
    "OddMultisine",
    "random_odd_multisine",
    "SteppedSinePlan",
    "SteppedSineSegments",
    "SteppedSineSignal",
    "stepped_sine_plan",
    "stepped_sine_signal",
    "ramp",
    "steps",
]


def _pos(name: str, value: object, who: str, *, allow_zero: bool = False) -> float:
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or (value < 0 if allow_zero else value <= 0):
        rule = ">= 0" if allow_zero else "> 0"
        raise OptionError(f"{who}: {name} must be a finite number {rule}, got {value!r}")
    return float(value)


def _rng(rng: object, who: str) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, numbers.Integral) and not isinstance(rng, bool) and rng >= 0:
        return np.random.default_rng(int(rng))
    raise OptionError(f"{who}: rng must be a numpy.random.Generator or a seed integer >= 0, got {rng!r}")


def band_limited_noise(n: int, fs: float, *, cutoff_hz: float, rms: float, rng: np.random.Generator | int,
                       order: int = 4, mean: float = 0.0) -> np.ndarray:
    """White Gaussian noise low-pass filtered by a Butterworth filter, scaled to ``rms``.

    Parameters
    ----------
    n : int
        Number of samples.
    fs : float
        Sample rate [Hz].
    cutoff_hz : float
        Butterworth cut-off [Hz], ``0 < cutoff_hz < fs/2`` (thesis 8.4.1: 20 Hz).
    rms : float
        Root-mean-square of the returned signal about ``mean`` [signal unit], exact.
    rng : numpy.random.Generator or int
        Random source or seed (required: excitations must be reproducible).
    order : int
        Butterworth order.
    mean : float
        Constant added after scaling (e.g. a gravity-compensating torque).

    Returns
    -------
    ndarray, shape (n,)
        The causal filter is run from rest over ``edge_samples()`` extra samples that are
        discarded, so the start has no filter transient.
    """
    who = "band_limited_noise"
    n = check_int(who, "n", n, 2)
    fs = _pos("fs", fs, who)
    rms = _pos("rms", rms, who)
    gen = _rng(rng, who)
    filt = butterworth(order, cutoff_hz, fs)
    warm = filt.edge_samples()
    x = filt.apply(gen.standard_normal(n + warm))[warm:]
    x = x - x.mean()
    return x * (rms / np.sqrt(np.mean(x * x))) + float(mean)


def multisine(n: int, fs: float, *, freqs_hz: Sequence[float], rms: float,
              phases: Literal["schroeder", "random", "zero"] = "schroeder",
              rng: np.random.Generator | int | None = None) -> np.ndarray:
    """Sum of equal-amplitude sines, scaled to ``rms``.

    Parameters
    ----------
    n : int
        Number of samples.
    fs : float
        Sample rate [Hz].
    freqs_hz : sequence of float
        Component frequencies [Hz], each in ``(0, fs/2)``. For leakage-free analysis
        choose multiples of ``fs/n``.
    rms : float
        RMS of the result [signal unit].
    phases : {"schroeder", "random", "zero"}
        Schroeder phases ``-pi k (k-1)/K`` (low crest factor), uniform random phases
        (needs ``rng``), or all zero.
    rng : numpy.random.Generator or int, optional
        Random source for ``phases="random"``.

    Returns
    -------
    ndarray, shape (n,)
        ``sum_k sin(2 pi f_k t + phi_k)``, ``t = arange(n)/fs``, scaled to ``rms``.
    """
    who = "multisine"
    n = check_int(who, "n", n, 2)
    fs = _pos("fs", fs, who)
    rms = _pos("rms", rms, who)
    f = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
    if f.ndim != 1 or f.size == 0 or not np.all(np.isfinite(f)) or np.any(f <= 0) or np.any(f >= fs / 2):
        raise OptionError(f"{who}: freqs_hz must be a non-empty list of frequencies in (0, {fs / 2:g}) Hz "
                          f"(fs={fs:g} Hz), got {np.asarray(freqs_hz).tolist()}")
    k = np.arange(1, f.size + 1)
    if phases == "schroeder":
        phi = -np.pi * k * (k - 1) / f.size
    elif phases == "random":
        if rng is None:
            raise OptionError(f"{who}: phases='random' needs rng (a Generator or a seed)")
        phi = _rng(rng, who).uniform(0, 2 * np.pi, f.size)
    elif phases == "zero":
        phi = np.zeros(f.size)
    else:
        raise OptionError(f"{who}: phases must be 'schroeder', 'random' or 'zero', got {phases!r}")
    t = np.arange(n) / fs
    x = np.sin(2 * np.pi * np.outer(t, f) + phi).sum(axis=1)
    return x * (rms / np.sqrt(np.mean(x * x)))


@dataclass(frozen=True, eq=False)
class OddMultisine:
    """A periodic random-phase odd multisine (:func:`random_odd_multisine`).

    Attributes
    ----------
    values : ndarray, shape (periods * period_samples,)
        The signal [signal unit].
    fs : float
        Sample rate [Hz].
    period_samples : int
        Samples per period ``N_p``; line ``k`` is the frequency ``k fs / N_p``.
    excited_lines : ndarray of int
        Excited DFT lines of one period (odd).
    detection_lines : ndarray of int
        Odd lines inside the band left out on purpose (they show odd nonlinearities);
        every even line in the band shows even ones.
    """

    values: np.ndarray
    fs: float
    period_samples: int
    excited_lines: np.ndarray
    detection_lines: np.ndarray

    @property
    def freqs_hz(self) -> np.ndarray:
        """Excited frequencies [Hz], shape (K,)."""
        return self.excited_lines * (self.fs / self.period_samples)

    @property
    def periods(self) -> int:
        """Number of periods in ``values``."""
        return self.values.size // self.period_samples


def random_odd_multisine(period_samples: int, fs: float, *, f_min: float, f_max: float, rms: float,
                         periods: int = 1, group: int = 3, rng: np.random.Generator | int) -> OddMultisine:
    """Random-phase odd multisine with detection lines (Pintelon and Schoukens 2012, sec. 3.7).

    Only odd lines ``k = 1, 3, 5 ...`` of the period are excited, so even nonlinearities
    show at the even lines; of every ``group`` consecutive odd lines in the band one,
    chosen at random, is left out, so odd nonlinearities (a cubic spring, friction)
    show there. Equal amplitudes, phases uniform in [0, 2 pi).

    Parameters
    ----------
    period_samples : int
        Samples per period ``N_p`` (frequency resolution ``fs / N_p``).
    fs : float
        Sample rate [Hz].
    f_min, f_max : float
        Band [Hz] of the excited lines, ``0 < f_min <= f_max < fs/2``.
    rms : float
        RMS of the signal [signal unit], exact.
    periods : int
        Number of identical periods.
    group : int
        One odd line of every ``group`` left out (``1``: none left out, a plain odd
        multisine).
    rng : numpy.random.Generator or int
        Random source or seed.

    Returns
    -------
    OddMultisine

    Examples
    --------
    >>> m = random_odd_multisine(256, 256.0, f_min=1.0, f_max=40.0, rms=1.0, periods=2, rng=0)
    >>> bool(np.all(m.excited_lines % 2 == 1)), m.values.shape
    (True, (512,))
    """
    who = "random_odd_multisine"
    Np = check_int(who, "period_samples", period_samples, 8)
    fs = _pos("fs", fs, who)
    rms = _pos("rms", rms, who)
    P = check_int(who, "periods", periods, 1)
    g = check_int(who, "group", group, 1)
    lo, hi = _pos("f_min", f_min, who), _pos("f_max", f_max, who)
    if not (lo <= hi < fs / 2):
        raise OptionError(f"{who}: need 0 < f_min <= f_max < fs/2 = {fs / 2:g} Hz, got f_min={lo:g}, f_max={hi:g}")
    gen = _rng(rng, who)
    k = np.arange(1, (Np + 1) // 2, 2)
    f = k * fs / Np
    odd = k[(f >= lo - 1e-9 * fs) & (f <= hi + 1e-9 * fs)]
    if odd.size == 0:
        raise OptionError(f"{who}: no odd line of {fs / Np:g} Hz spacing in [{lo:g}, {hi:g}] Hz; "
                          f"widen the band or lengthen the period")
    drop = np.zeros(odd.size, bool)
    if g > 1:
        for s in range(0, odd.size - g + 1, g):
            drop[s + int(gen.integers(g))] = True
    exc = odd[~drop]
    X = np.zeros(Np // 2 + 1, complex)
    X[exc] = np.exp(1j * gen.uniform(0, 2 * np.pi, exc.size))
    x = np.fft.irfft(X, Np)
    x = x * (rms / np.sqrt(np.mean(x * x)))
    return OddMultisine(np.tile(x, P), fs, Np, exc, odd[drop])


# -- stepped sine ------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class SteppedSineSegments:
    """The sample layout of a stepped-sine experiment, one row per frequency.

    Segments are contiguous: ``start[i+1] == stop[i]``, ``start[0] == 0``; ``stop`` is
    exclusive. Segment ``i`` is ``settle_periods[i]`` periods to let transients decay
    (``[start, measure_start)``), then ``periods[i]`` measured periods
    (``[measure_start, stop)``), which hold exactly ``periods[i] * fs/freq_hz[i]``
    samples.

    Attributes
    ----------
    freq_hz : ndarray of float, shape (m,)
        Frequency of each segment [Hz] (snapped so that the measured part is a whole
        number of samples).
    start, measure_start, stop : ndarray of int, shape (m,)
        Sample indices.
    periods, settle_periods : ndarray of int, shape (m,)
        Measured and settling periods.
    continuous : ndarray of bool, shape (m,)
        True if the segment holds an integer number of periods exactly, so the sine ends
        at phase 0 and joins the next segment without a jump.
    """

    freq_hz: np.ndarray
    start: np.ndarray
    measure_start: np.ndarray
    stop: np.ndarray
    periods: np.ndarray
    settle_periods: np.ndarray
    continuous: np.ndarray

    def __len__(self) -> int:
        return int(self.freq_hz.size)

    @property
    def n_samples(self) -> int:
        """Total length of the experiment [samples]."""
        return int(self.stop[-1]) if len(self) else 0

    def to_dict(self) -> dict:
        """Columns as lists, keys with units (``freq_hz``, sample indices)."""
        return {
            "freq_hz": self.freq_hz.tolist(),
            "start": self.start.tolist(),
            "measure_start": self.measure_start.tolist(),
            "stop": self.stop.tolist(),
            "periods": self.periods.tolist(),
            "settle_periods": self.settle_periods.tolist(),
            "continuous": self.continuous.tolist(),
        }


@dataclass(frozen=True, eq=False)
class SteppedSinePlan:
    """A stepped-sine frequency grid laid out in samples (build with :func:`stepped_sine_plan`).

    Attributes
    ----------
    fs : float
        Sample rate [Hz].
    segments : SteppedSineSegments
        One row per frequency, ascending.
    requested_hz : ndarray, shape (m,)
        Frequencies before snapping [Hz].
    """

    fs: float
    segments: SteppedSineSegments
    requested_hz: np.ndarray

    @property
    def freq_hz(self) -> np.ndarray:
        return self.segments.freq_hz

    @property
    def duration_s(self) -> float:
        """Total duration [s]."""
        return self.segments.n_samples / self.fs


@dataclass(frozen=True, eq=False)
class SteppedSineSignal:
    """A rendered stepped sine.

    Attributes
    ----------
    u : ndarray, shape (n_samples,)
        The excitation [unit of ``amplitude``].
    segments : SteppedSineSegments
        Where each frequency is.
    fs : float
        Sample rate [Hz].
    """

    u: np.ndarray
    segments: SteppedSineSegments
    fs: float


def _grid(f_min: float, f_max: float, n_base: int, centres: np.ndarray, width: float, n_dense: int) -> np.ndarray:
    pts = [np.geomspace(f_min, f_max, n_base)]
    for fc in centres:
        lo, hi = max(f_min, fc * (1 - width)), min(f_max, fc * (1 + width))
        if n_dense > 0 and lo < hi:
            pts.append(np.geomspace(lo, hi, n_dense) if n_dense > 1 else np.array([fc]))
    f = np.unique(np.concatenate(pts))
    keep = np.concatenate([[True], np.diff(np.log(f)) > 1e-4])
    return f[keep]


def _layout(f: float, fs: float, p: int, s: int, freq_tol: float) -> tuple[float, int, int, int, bool]:
    """Snap f and choose settle periods; returns (f_snapped, m_settle, m_meas, s, exact)."""
    m0 = max(1, round(p * fs / f))
    best = None
    dm_max = int(freq_tol * m0)
    for dm in sorted(range(-dm_max, dm_max + 1), key=abs):
        m = m0 + dm
        if m < 2 * p + 1:  # keep below Nyquist
            continue
        step = p // math.gcd(m, p)
        s2 = -(-s // step) * step if s > 0 else 0
        if s2 - s <= max(1, s):
            cost = (s2 - s) * m / p
            if best is None or cost < best[0] - 1e-9:
                best = (cost, m, s2)
    if best is not None:
        _, m, s2 = best
        return p * fs / m, s2 * m // p, m, s2, True
    m = m0
    return p * fs / m, round(s * m / p), m, s, s == 0


def stepped_sine_plan(f_min: float, f_max: float, *, fs: float, n_base: int = 20,
                      resonances: Sequence[float] = (), antiresonances: Sequence[float] = (),
                      dense_width: float = 0.15, n_dense: int = 7, periods: int = 10,
                      measure_time: float | None = None, settle_periods: int | None = None,
                      settle_time: float | None = None, freq_tol: float = 2e-3) -> SteppedSinePlan:
    """Frequency grid and sample layout of a stepped-sine experiment.

    Parameters
    ----------
    f_min, f_max : float
        Band [Hz], ``0 < f_min < f_max < fs/2``.
    fs : float
        Sample rate [Hz].
    n_base : int
        Log-spaced base points from ``f_min`` to ``f_max`` (>= 2).
    resonances, antiresonances : sequence of float
        Frequencies [Hz] (e.g. from a first coarse sweep or an analytical model) around
        which ``n_dense`` extra log-spaced points are placed within
        ``f (1 +- dense_width)`` (clipped to the band).
    dense_width : float
        Relative half width of each dense cluster, in (0, 1).
    n_dense : int
        Points per cluster (>= 0).
    periods : int
        Measured periods per frequency (>= 1).
    measure_time : float, optional
        Minimum measured time per frequency [s]; raises the period count at high
        frequencies to ``ceil(measure_time f)`` (more averaging where periods are short).
    settle_periods, settle_time : int or float, optional
        Transient to discard before measuring, in periods or in seconds
        (``ceil(settle_time f)`` periods); give at most one. Default 3 periods. Lightly
        damped modes need ``settle_time`` of a few ``1/(zeta 2 pi f_n)``.
    freq_tol : float
        Largest relative shift of a frequency allowed when snapping it so that the
        segment holds a whole number of periods (continuous signal). Independently of
        this, every frequency is snapped so that the measured part is exactly
        ``periods`` periods: shift ``<= 1/(2 m)`` relative, ``m`` its samples.

    Returns
    -------
    SteppedSinePlan
        Ascending frequencies. When no snap within ``freq_tol`` (and at most doubling
        the settle periods) makes the segment an exact number of periods, the settle
        part is rounded to whole samples and the value jump at the end of the segment is
        at most ``amplitude * sin(pi f/fs)`` (``continuous`` is False for that row).
    """
    who = "stepped_sine_plan"
    fs = _pos("fs", fs, who)
    f_min = _pos("f_min", f_min, who)
    f_max = _pos("f_max", f_max, who)
    if not f_min < f_max:
        raise OptionError(f"{who}: f_min={f_min:g} Hz must be below f_max={f_max:g} Hz")
    if f_max >= fs / 2:
        raise OptionError(f"{who}: f_max={f_max:g} must be below the Nyquist frequency {fs / 2:g} Hz (fs={fs:g} Hz)")
    n_base = check_int(who, "n_base", n_base, 2)
    n_dense = check_int(who, "n_dense", n_dense, 0)
    periods = check_int(who, "periods", periods, 1)
    if not (isinstance(dense_width, numbers.Real) and 0 < dense_width < 1):
        raise OptionError(f"{who}: dense_width must be a relative width in (0, 1), got {dense_width!r}")
    if not (isinstance(freq_tol, numbers.Real) and 0 <= freq_tol < 0.1):
        raise OptionError(f"{who}: freq_tol must be in [0, 0.1), got {freq_tol!r}")
    centres = []
    for name, vals in (("resonances", resonances), ("antiresonances", antiresonances)):
        for v in np.atleast_1d(np.asarray(vals, dtype=float)):
            if not (np.isfinite(v) and f_min <= v <= f_max):
                raise OptionError(f"{who}: {name} must lie in the band [{f_min:g}, {f_max:g}] Hz, got {v:g}")
            centres.append(float(v))
    if settle_periods is not None and settle_time is not None:
        raise OptionError(f"{who}: give settle_periods or settle_time, not both "
                          f"(got settle_periods={settle_periods!r}, settle_time={settle_time!r})")
    if settle_periods is not None:
        settle_periods = check_int(who, "settle_periods", settle_periods, 0)
    if settle_time is not None:
        settle_time = _pos("settle_time", settle_time, who, allow_zero=True)
    if measure_time is not None:
        measure_time = _pos("measure_time", measure_time, who)
    req = _grid(f_min, f_max, n_base, np.array(centres), float(dense_width), n_dense)
    rows = []
    pos = 0
    for f in req:
        p = periods if measure_time is None else max(periods, math.ceil(measure_time * f - 1e-9))
        if settle_time is not None:
            s = math.ceil(settle_time * f - 1e-9)
        else:
            s = 3 if settle_periods is None else settle_periods
        fsnap, m_settle, m_meas, s, exact = _layout(float(f), fs, p, s, float(freq_tol))
        if rows and fsnap <= rows[-1][0] * (1 + 1e-9):
            continue  # two requested points snapped onto one frequency
        rows.append((fsnap, pos, pos + m_settle, pos + m_settle + m_meas, p, s, exact, f))
        pos += m_settle + m_meas
    cols = list(zip(*rows))
    seg = SteppedSineSegments(
        freq_hz=np.array(cols[0], dtype=float), start=np.array(cols[1], dtype=np.int64),
        measure_start=np.array(cols[2], dtype=np.int64), stop=np.array(cols[3], dtype=np.int64),
        periods=np.array(cols[4], dtype=np.int64), settle_periods=np.array(cols[5], dtype=np.int64),
        continuous=np.array(cols[6], dtype=bool))
    return SteppedSinePlan(fs=fs, segments=seg, requested_hz=np.array(cols[7], dtype=float))


def stepped_sine_signal(plan: SteppedSinePlan, *, amplitude: float | Sequence[float],
                        fs: float | None = None) -> SteppedSineSignal:
    """Render a stepped-sine plan.

    Parameters
    ----------
    plan : SteppedSinePlan
        From :func:`stepped_sine_plan`.
    amplitude : float or sequence of float
        Sine amplitude [signal unit], one value or one per segment (e.g. lower near
        resonances).
    fs : float, optional
        If given, must equal ``plan.fs`` (a guard against mixing rates).

    Returns
    -------
    SteppedSineSignal
        In segment ``i``: ``u = A_i sin(2 pi f_i (k - start_i)/fs)``, phase 0 at the
        segment start.
    """
    who = "stepped_sine_signal"
    if not isinstance(plan, SteppedSinePlan):
        raise OptionError(f"{who}: plan must be a SteppedSinePlan, got {type(plan).__name__}")
    if fs is not None and not same_rate(fs, plan.fs):
        raise OptionError(f"{who}: fs={fs!r} Hz differs from the plan's fs={plan.fs:g} Hz")
    seg = plan.segments
    amp = np.broadcast_to(np.asarray(amplitude, dtype=float), (len(seg),)) \
        if np.ndim(amplitude) == 0 else np.asarray(amplitude, dtype=float)
    if amp.shape != (len(seg),) or not np.all(np.isfinite(amp)) or np.any(amp <= 0):
        raise OptionError(f"{who}: amplitude must be > 0, one value or {len(seg)} (one per segment), "
                          f"got {np.asarray(amplitude).tolist()}")
    n = seg.n_samples
    idx = np.arange(n)
    which = np.repeat(np.arange(len(seg)), seg.stop - seg.start)
    local = idx - seg.start[which]
    cyc = (local * (seg.freq_hz[which] / plan.fs)) % 1.0
    u = amp[which] * np.sin(2 * np.pi * cyc)
    return SteppedSineSignal(u=u, segments=seg, fs=plan.fs)


# -- ramps and steps ---------------------------------------------------------------------

def ramp(fs: float, *, peak: float, rise_time: float, hold_time: float = 0.0, pause_time: float = 0.0,
         directions: Sequence[int] = (1, -1), offset: float = 0.0) -> np.ndarray:
    """Slow up-and-down ramps (breakaway test: find the torque that starts a motion).

    Parameters
    ----------
    fs : float
        Sample rate [Hz].
    peak : float
        Ramp height [signal unit, e.g. N m], > 0.
    rise_time : float
        Duration of each ramp from 0 to ``peak`` (and back) [s], > 0.
    hold_time, pause_time : float
        Time at the peak, and at zero after each ramp pair [s], >= 0.
    directions : sequence of {1, -1}
        Sign of each successive ramp pair (default: positive then negative).
    offset : float
        Added constant (e.g. a gravity compensation torque).

    Returns
    -------
    ndarray, shape (n,)
        For each direction ``d``: ``0 -> d*peak`` linearly, hold, ``-> 0``, pause; starts
        and ends at ``offset``.
    """
    who = "ramp"
    fs = _pos("fs", fs, who)
    peak = _pos("peak", peak, who)
    rise = _pos("rise_time", rise_time, who)
    hold = _pos("hold_time", hold_time, who, allow_zero=True)
    pause = _pos("pause_time", pause_time, who, allow_zero=True)
    dirs = list(directions)
    if not dirs or any(d not in (1, -1) or isinstance(d, bool) for d in dirs):
        raise OptionError(f"{who}: directions must be a non-empty sequence of 1 and -1, got {directions!r}")
    nr = max(1, round(rise * fs))
    up = np.arange(nr + 1) / nr
    one = np.concatenate([up, np.ones(round(hold * fs)), up[::-1][1:], np.zeros(round(pause * fs))])
    return np.concatenate([d * peak * one for d in dirs]) + float(offset)


def steps(fs: float, *, step: float, n_steps: int, hold_time: float, both_directions: bool = True,
          offset: float = 0.0) -> np.ndarray:
    """A staircase of small quasi-static steps up and back down.

    Parameters
    ----------
    fs : float
        Sample rate [Hz].
    step : float
        Step height [signal unit], nonzero (its sign is the first direction).
    n_steps : int
        Steps from 0 to the extreme level ``n_steps * step`` (>= 1).
    hold_time : float
        Time each level is held [s] (long enough for the structure to settle).
    both_directions : bool
        Also go to ``-n_steps * step`` and back.
    offset : float
        Added constant.

    Returns
    -------
    ndarray, shape (n,)
        Levels ``0, 1, ..., n, n-1, ..., 0`` (then ``-1, ..., -n, ..., 0``) times
        ``step``, each held ``round(hold_time fs)`` samples.
    """
    who = "steps"
    fs = _pos("fs", fs, who)
    if not (isinstance(step, numbers.Real) and math.isfinite(step) and step != 0):
        raise OptionError(f"{who}: step must be a finite nonzero number, got {step!r}")
    n_steps = check_int(who, "n_steps", n_steps, 1)
    hold = _pos("hold_time", hold_time, who)
    up = np.arange(0, n_steps + 1)
    levels = np.concatenate([up, up[::-1][1:]])
    if both_directions:
        levels = np.concatenate([levels, -up[1:], -up[::-1][1:]])
    nh = max(1, round(hold * fs))
    return np.repeat(levels * float(step), nh) + float(offset)
