"""Fourier coefficients at one excitation frequency (stepped sine, thesis eq. 3.14).

Convention
----------
For samples ``x_k``, ``k = start ... start+N-1``, taken at ``t_k = (k - start)/fs``
(the time origin is the sample ``start``), the coefficient at ``f`` [Hz] is::

    c = 2/N * sum_k x_k exp(-j 2 pi f t_k) = a + j b

so that ``x(t) = a cos(w t) - b sin(w t) = Re{c exp(j w t)}`` and a pure sine
``A sin(w t + phi)`` gives ``c = A exp(j (phi - pi/2))`` (amplitude ``|c| = A``). The
frequency response is the ratio ``c_y / c_u`` of two coefficients over the same samples
(eq. 3.14), so only consistency matters: use the same ``start``/``stop`` for input and
output.

When ``N`` spans an integer number of periods the coefficient of a pure sine is exact.
Otherwise the negative-frequency image leaks in (see :func:`integer_periods`).

Speed: one pass over the data. The exponential ``exp(-j w k/fs)`` is factored as
``exp(-j w q L/fs) * exp(-j w r/fs)`` with ``k = q L + r`` and ``L ~ sqrt(N)``; the data
reshaped to ``(Q, L)`` (a view, no copy for contiguous data) is multiplied by an
``(L, 2H)`` real matrix of cosines and sines (one BLAS pass), and the phasors themselves
come from ``O(N^(1/4))`` exponentials and outer products. Phases are reduced modulo one
cycle before exponentiation; the result agrees with the direct sum to about 1e-13
(relative) for N = 1e5.
"""

from __future__ import annotations

import math
import numbers
from functools import lru_cache
from typing import Sequence

import numpy as np

from flexid.errors import OptionError

__all__ = ["fourier_coefficient", "integer_periods", "per_period_coefficients"]


def _check_freq(freq_hz: object, fs: object, who: str) -> tuple[float, float]:
    if isinstance(fs, bool) or not isinstance(fs, numbers.Real) or not (math.isfinite(fs) and fs > 0):
        raise OptionError(f"{who}: fs must be a finite sample rate > 0 Hz, got {fs!r}")
    if isinstance(freq_hz, bool) or not isinstance(freq_hz, numbers.Real) or not math.isfinite(freq_hz):
        raise OptionError(f"{who}: freq_hz must be a finite frequency [Hz], got {freq_hz!r}")
    if not (0 < freq_hz < fs / 2):
        raise OptionError(f"{who}: freq_hz={freq_hz:g} must be above 0 and below the Nyquist frequency "
                          f"{fs / 2:g} Hz (fs={fs:g} Hz)")
    return float(freq_hz), float(fs)


def integer_periods(n_samples: int, freq_hz: float, fs: float) -> int:
    """Number of samples, at most ``n_samples``, closest to the largest whole number of periods.

    Parameters
    ----------
    n_samples : int
        Samples available, >= one period.
    freq_hz : float
        Frequency [Hz], ``0 < freq_hz < fs/2``.
    fs : float
        Sample rate [Hz].

    Returns
    -------
    int
        ``m = round(p * fs/freq_hz)`` with ``p = floor(n_samples * freq_hz/fs)`` whole
        periods (``m <= n_samples``). If ``fs/freq_hz`` is not an integer, the window
        misses ``p`` periods by ``delta = m - p fs/f``, ``|delta| <= 1/2`` sample, and
        the coefficient of a pure sine of amplitude ``A`` has an error (leakage of the
        negative-frequency image) of at most
        ``A |sin(2 pi delta f/fs)| / (m |sin(2 pi f/fs)|) <= A / (2 m cos(pi f/fs))``,
        i.e. about ``A/(2m)`` for ``f << fs``; zero when ``delta = 0``.

    Examples
    --------
    >>> integer_periods(1000, 3.0, 200.0)   # 66.67 samples per period, 15 periods
    1000
    >>> integer_periods(1000, 7.3, 200.0)   # 36 periods = 986.3 samples
    986
    """
    freq_hz, fs = _check_freq(freq_hz, fs, "integer_periods")
    if isinstance(n_samples, bool) or not isinstance(n_samples, numbers.Integral) or n_samples < 1:
        raise OptionError(f"integer_periods: n_samples must be an integer >= 1, got {n_samples!r}")
    p = math.floor(n_samples * freq_hz / fs + 1e-9)
    if p < 1:
        raise OptionError(f"integer_periods: {n_samples} samples hold less than one period of "
                          f"{freq_hz:g} Hz ({fs / freq_hz:.4g} samples at fs={fs:g} Hz)")
    return min(int(n_samples), int(round(p * fs / freq_hz)))


def _harmonics(harmonics: int | Sequence[int]) -> tuple[np.ndarray, bool]:
    scalar = isinstance(harmonics, numbers.Integral) and not isinstance(harmonics, bool)
    h = np.atleast_1d(np.asarray(harmonics))
    if h.ndim != 1 or h.size == 0 or not np.issubdtype(h.dtype, np.integer) or np.any(h < 1):
        raise OptionError(f"fourier_coefficient: harmonics must be an integer >= 1 or a sequence of them, "
                          f"got {harmonics!r}")
    return h.astype(int), scalar


def _window(n: int, start: object, stop: object, who: str) -> tuple[int, int]:
    if isinstance(start, bool) or not isinstance(start, numbers.Integral):
        raise OptionError(f"{who}: start must be an integer sample index, got {start!r}")
    if stop is None:
        stop = n
    if isinstance(stop, bool) or not isinstance(stop, numbers.Integral):
        raise OptionError(f"{who}: stop must be an integer sample index or None, got {stop!r}")
    if not (0 <= start < stop <= n):
        raise OptionError(f"{who}: need 0 <= start < stop <= {n} (samples in x), got start={start}, stop={stop}")
    return int(start), int(stop)


@lru_cache(maxsize=128)
def _plan(n: int) -> tuple[int, int, int, int, int, np.ndarray]:
    """Index split k = q L + r, r = a m1 + b, q = c m2 + d for n samples (cached by n)."""
    L = max(1, math.isqrt(n))
    q = n // L
    m1 = max(1, math.isqrt(L))
    u1 = -(-L // m1)
    m2 = max(1, math.isqrt(q))
    u2 = -(-q // m2)
    idx = np.concatenate([np.arange(m1), m1 * np.arange(u1), L * np.arange(m2),
                          L * m2 * np.arange(u2)]).astype(float)
    idx.setflags(write=False)
    return L, q, m1, u1, m2, idx


def _coefficients(x: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """sum_k x[..., k] exp(-2j pi theta_h k) for each theta_h [cycles/sample]; (..., N) -> (..., H)."""
    n = x.shape[-1]
    L, q, m1, u1, m2, idx = _plan(n)
    main = q * L
    H = theta.size
    # every phasor needed comes from ~4 sqrt(sqrt(n)) exponentials and two outer products
    ph = np.exp((-2j * np.pi) * (np.multiply.outer(theta, idx) % 1.0))   # (H, len(idx))
    a, b, c = m1, m1 + u1, m1 + u1 + m2
    er = (ph[:, a:b, None] * ph[:, None, :a]).reshape(H, -1)[:, :L]        # exp(-j th r), (H, L)
    eq = (ph[:, c:, None] * ph[:, None, b:c]).reshape(H, -1)[:, :q]        # exp(-j th q L), (H, Q)
    basis = np.concatenate([er.real, er.imag]).T                           # (L, 2H)
    s = x[..., :main].reshape(x.shape[:-1] + (q, L)) @ basis               # the one pass, (..., Q, 2H)
    if x.ndim == 1 and H == 1:
        total = np.array([(s[:, 0] + 1j * s[:, 1]) @ eq[0]])
    else:
        total = np.einsum("...qh,hq->...h", s[..., :H] + 1j * s[..., H:], eq)
    if main < n:
        k = np.arange(main, n)
        tail = np.exp((-2j * np.pi) * (np.multiply.outer(k, theta) % 1.0))  # (R, H), R < L
        total = total + x[..., main:] @ tail
    return total


def fourier_coefficient(x: np.ndarray, freq_hz: float, fs: float, *, start: int = 0, stop: int | None = None,
                        harmonics: int | Sequence[int] = 1, whole_periods: bool = True) -> complex | np.ndarray:
    """Fourier coefficient(s) ``a + j b`` of ``x`` at ``freq_hz`` and its harmonics (eq. 3.14).

    Parameters
    ----------
    x : array_like, shape (..., n)
        Signal(s), time along the last axis; not modified.
    freq_hz : float
        Fundamental (excitation) frequency [Hz]; every ``h * freq_hz`` must be below
        ``fs/2``.
    fs : float
        Sample rate [Hz].
    start, stop : int
        Sample window ``[start, stop)`` (``stop=None``: end of ``x``). The time origin
        is ``start`` (see the module docstring).
    harmonics : int or sequence of int
        ``1`` (default) for the fundamental; an int gives one coefficient per signal,
        a sequence gives a trailing axis of ``len(harmonics)``.
    whole_periods : bool
        True (default): use the first :func:`integer_periods` samples of the window, an
        integer number of fundamental periods (exact for sines whose period is a whole
        number of samples, leakage bound otherwise). False: use the window as given.

    Returns
    -------
    complex or ndarray of complex
        Shape ``x.shape[:-1]`` (int ``harmonics``) or ``x.shape[:-1] + (H,)``; a Python
        ``complex`` for 1-D ``x`` and an int ``harmonics``. ``A sin(2 pi f t + phi)``
        gives ``A exp(j(phi - pi/2))``.

    Examples
    --------
    >>> t = np.arange(400) / 200.0
    >>> c = fourier_coefficient(2.0 * np.sin(2 * np.pi * 5.0 * t + 0.3), 5.0, 200.0)
    >>> bool(np.isclose(c, 2.0 * np.exp(1j * (0.3 - np.pi / 2))))
    True
    """
    freq_hz, fs = _check_freq(freq_hz, fs, "fourier_coefficient")
    h, scalar = _harmonics(harmonics)
    if np.any(h * freq_hz >= fs / 2):
        bad = int(h[np.argmax(h * freq_hz >= fs / 2)])
        raise OptionError(f"fourier_coefficient: harmonic {bad} of {freq_hz:g} Hz ({bad * freq_hz:g} Hz) must be "
                          f"below the Nyquist frequency {fs / 2:g} Hz (fs={fs:g} Hz)")
    x = np.asarray(x)
    if x.ndim == 0:
        raise OptionError("fourier_coefficient: x must have a time axis, got a scalar")
    if not np.issubdtype(x.dtype, np.floating):
        x = x.astype(float)
    start, stop = _window(x.shape[-1], start, stop, "fourier_coefficient")
    n = stop - start
    if whole_periods:
        n = integer_periods(n, freq_hz, fs)
    seg = x[..., start:start + n]
    c = _coefficients(seg, h * (freq_hz / fs)) * (2.0 / n)
    if scalar:
        c = c[..., 0]
        return complex(c) if c.ndim == 0 else c
    return c


def per_period_coefficients(x: np.ndarray, freq_hz: float, fs: float, start: int = 0, stop: int | None = None,
                            *, harmonic: int = 1) -> np.ndarray:
    """Coefficient of each successive period in ``[start, stop)``, for settling and variance checks.

    Parameters
    ----------
    x : array_like, shape (..., n)
        Signal(s), time along the last axis.
    freq_hz : float
        Fundamental frequency [Hz].
    fs : float
        Sample rate [Hz].
    start, stop : int
        Window; it holds ``p = floor((stop - start) f/fs)`` whole periods.
    harmonic : int
        Harmonic of ``freq_hz`` to evaluate (1: fundamental).

    Returns
    -------
    ndarray of complex, shape (..., p)
        Period ``i`` spans samples ``[start + round(i P), start + round((i+1) P))`` with
        ``P = fs/f``, and uses the same time origin ``start`` as
        :func:`fourier_coefficient`, so a steady sine gives the same value in every
        period (exactly when ``P`` is an integer; otherwise both ends of a period are
        rounded, the window misses ``P`` by less than one sample and the leakage is
        below ``A/m_i``, ``m_i`` the period's samples). The mean over periods approximates :func:`fourier_coefficient`;
        the spread estimates its noise (``var(mean) = var(periods)/p``).
    """
    freq_hz, fs = _check_freq(freq_hz, fs, "per_period_coefficients")
    if isinstance(harmonic, bool) or not isinstance(harmonic, numbers.Integral) or harmonic < 1:
        raise OptionError(f"per_period_coefficients: harmonic must be an integer >= 1, got {harmonic!r}")
    if harmonic * freq_hz >= fs / 2:
        raise OptionError(f"per_period_coefficients: harmonic {harmonic} of {freq_hz:g} Hz must be below the "
                          f"Nyquist frequency {fs / 2:g} Hz (fs={fs:g} Hz)")
    x = np.asarray(x, dtype=float)
    if x.ndim == 0:
        raise OptionError("per_period_coefficients: x must have a time axis, got a scalar")
    start, stop = _window(x.shape[-1], start, stop, "per_period_coefficients")
    n = stop - start
    P = fs / freq_hz
    p = math.floor(n / P + 1e-9)
    if p < 1:
        raise OptionError(f"per_period_coefficients: window of {n} samples holds less than one period of "
                          f"{freq_hz:g} Hz ({P:.4g} samples at fs={fs:g} Hz)")
    edges = np.minimum(np.round(np.arange(p + 1) * P).astype(int), n)
    k = np.arange(edges[-1])
    e = np.exp(-2j * np.pi * ((k * (harmonic * freq_hz / fs)) % 1.0))
    prod = x[..., start:start + edges[-1]] * e
    sums = np.add.reduceat(prod, edges[:-1], axis=-1)
    return sums * (2.0 / np.diff(edges))
