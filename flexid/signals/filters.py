"""Butterworth prefilters whose transfer function can be appended to a model.

The thesis (sec. 6.3, eq. 6.5; sec. 8.3) prefilters inputs and outputs with a
second-order digital low-pass Butterworth filter before ARX identification and adds the
same filter to the model used for control. :func:`butterworth` designs such a filter,
:meth:`Prefilter.apply` runs it (causal or zero phase) and
:meth:`Prefilter.transfer_function` returns it as a discrete
:class:`flexid.lti.TransferFunction` (ascending powers of ``z^-1``).

Seed note: eq. 6.5 prints the last denominator coefficient as ``6.41 z^-2``; the
Butterworth design (2nd order, 10 Hz, fs = 200 Hz) gives ``0.641`` (and ``-1.561`` for
the printed ``-1.56``): ``b = [0.0201 0.0402 0.0201]``, ``a = [1 -1.561 0.641]``.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import signal

from flexid.errors import OptionError
from flexid.lti.models import TransferFunction

__all__ = ["Prefilter", "butterworth", "parse_prefilter"]

BType = Literal["low", "high", "bandpass", "bandstop"]


@dataclass(frozen=True, eq=False)
class Prefilter:
    """A digital Butterworth filter (build it with :func:`butterworth`).

    Attributes
    ----------
    sos : ndarray, shape (n_sections, 6)
        Second-order sections, the form used to filter (numerically robust).
    b, a : ndarray, shape (n + 1,)
        Numerator and denominator in ascending powers of ``z^-1``, ``a[0] = 1``.
    order : int
        Filter order (per edge for band filters).
    cutoff_hz : float or tuple of float
        -3 dB frequency [Hz] of the causal filter (a pair for band filters).
    fs : float
        Sample rate [Hz].
    btype : {"low", "high", "bandpass", "bandstop"}
        Filter type.
    """

    sos: np.ndarray
    b: np.ndarray
    a: np.ndarray
    order: int
    cutoff_hz: float | tuple[float, float]
    fs: float
    btype: BType = "low"

    def apply(self, x: np.ndarray, *, zero_phase: bool = False, axis: int = -1) -> np.ndarray:
        """Filter ``x`` along ``axis``.

        Parameters
        ----------
        x : array_like, shape (..., n, ...)
            Signal(s), sampled at ``fs``; not modified.
        zero_phase : bool
            False: causal filter (:func:`scipy.signal.sosfilt`, initial state zero), the
            filter the model is extended with. True: forward-backward filtering
            (:func:`scipy.signal.sosfiltfilt`, odd-extension padding), no phase lag, the
            magnitude response is squared (-6 dB at ``cutoff_hz``).
        axis : int
            Time axis.

        Returns
        -------
        ndarray
            Filtered signal, same shape as ``x``, float.
        """
        x = np.asarray(x, dtype=float)
        if x.ndim == 0:
            raise OptionError("prefilter: x must have at least one dimension, got a scalar")
        if not zero_phase:
            return signal.sosfilt(self.sos, x, axis=axis)
        n = x.shape[axis]
        padlen = 3 * (2 * len(self.sos) + 1 - min((self.sos[:, 2] == 0).sum(), (self.sos[:, 5] == 0).sum()))
        if n <= padlen:
            raise OptionError(f"prefilter: zero-phase filtering needs more than {padlen} samples "
                              f"along axis {axis}, got {n}")
        return signal.sosfiltfilt(self.sos, x, axis=axis)

    def transfer_function(self, *, input: str = "u", output: str = "y") -> TransferFunction:
        """The causal filter as a discrete transfer function (``dt = 1/fs``).

        Returns
        -------
        TransferFunction
            ``num = b``, ``den = a`` in ascending powers of ``z^-1``, ready for
            :meth:`TransferFunction.series` with an identified model.
        """
        return TransferFunction(self.b.copy(), self.a.copy(), 1.0 / self.fs, input, output)

    def freqresp(self, freq_hz: np.ndarray) -> np.ndarray:
        """Complex response of the causal filter at ``freq_hz`` [Hz], shape like the input."""
        f = np.asarray(freq_hz, dtype=float)
        _, h = signal.sosfreqz(self.sos, worN=np.atleast_1d(f).ravel(), fs=self.fs)
        return h.reshape(f.shape)

    def edge_samples(self, *, tol: float = 1e-3) -> int:
        """Samples to discard at each end of a filtered record because of filter settling.

        Parameters
        ----------
        tol : float
            Relative level, in (0, 1): the count is the index after which the impulse
            response stays below ``tol`` times its peak magnitude.

        Returns
        -------
        int
            Number of samples, >= 1. For zero-phase filtering trim this many samples at
            both ends; for causal filtering the start transient lasts this long.
        """
        if not (0 < tol < 1):
            raise OptionError(f"prefilter: edge_samples tol must be in (0, 1), got {tol}")
        r = float(np.max(np.abs(np.roots(self.a)))) if len(self.a) > 1 else 0.0
        if r <= 0:
            n = len(self.b)
        else:
            n = int(np.ceil(np.log(tol) / np.log(r))) + len(self.b)
        n = max(16, 2 * n)
        imp = np.zeros(n)
        imp[0] = 1.0
        h = np.abs(signal.sosfilt(self.sos, imp))
        above = np.flatnonzero(h > tol * h.max())
        return int(above[-1] + 1)


def _check_order(order: object) -> int:
    if isinstance(order, bool) or not isinstance(order, numbers.Integral) or order < 1:
        raise OptionError(f"prefilter: order must be an integer >= 1, got {order!r}")
    return int(order)


def butterworth(order: int, cutoff_hz: float | tuple[float, float], fs: float, *,
                btype: BType = "low") -> Prefilter:
    """Design a digital Butterworth filter.

    Parameters
    ----------
    order : int
        Filter order, >= 1 (the thesis uses 2).
    cutoff_hz : float or (float, float)
        -3 dB frequency [Hz], ``0 < cutoff_hz < fs/2``; an increasing pair for
        ``"bandpass"``/``"bandstop"``.
    fs : float
        Sample rate [Hz], > 0.
    btype : {"low", "high", "bandpass", "bandstop"}
        Filter type.

    Returns
    -------
    Prefilter

    Examples
    --------
    >>> f = butterworth(2, 10.0, 200.0)
    >>> np.round(f.b, 4).tolist(), np.round(f.a, 3).tolist()
    ([0.0201, 0.0402, 0.0201], [1.0, -1.561, 0.641])
    """
    order = _check_order(order)
    if not (isinstance(fs, numbers.Real) and np.isfinite(fs) and fs > 0):
        raise OptionError(f"prefilter: fs must be a finite sample rate > 0 Hz, got {fs!r}")
    fs = float(fs)
    nyq = fs / 2
    if btype in ("low", "high"):
        if not isinstance(cutoff_hz, numbers.Real):
            raise OptionError(f"prefilter: cutoff_hz must be one frequency [Hz] for btype={btype!r}, "
                              f"got {cutoff_hz!r}")
        edges: tuple[float, ...] = (float(cutoff_hz),)
    elif btype in ("bandpass", "bandstop"):
        try:
            edges = tuple(float(c) for c in cutoff_hz)  # type: ignore[union-attr]
        except TypeError:
            edges = ()
        if len(edges) != 2 or not edges[0] < edges[1]:
            raise OptionError(f"prefilter: cutoff_hz must be an increasing pair (low, high) [Hz] for "
                              f"btype={btype!r}, got {cutoff_hz!r}")
    else:
        raise OptionError(f"prefilter: btype must be one of 'low', 'high', 'bandpass', 'bandstop', "
                          f"got {btype!r}")
    for c in edges:
        if not (np.isfinite(c) and c > 0):
            raise OptionError(f"prefilter: cutoff_hz={c:g} must be above 0 Hz")
        if c >= nyq:
            raise OptionError(f"prefilter: cutoff_hz={c:g} must be below the Nyquist frequency "
                              f"{nyq:g} Hz (fs={fs:g} Hz)")
    wn = edges[0] if len(edges) == 1 else list(edges)
    sos = signal.butter(order, wn, btype=btype, fs=fs, output="sos")
    b, a = signal.sos2tf(sos)
    a0 = a[0]
    return Prefilter(sos=sos, b=b / a0, a=a / a0, order=order,
                     cutoff_hz=edges[0] if len(edges) == 1 else (edges[0], edges[1]),
                     fs=fs, btype=btype)


def parse_prefilter(text: str) -> tuple[int, float]:
    """Parse the CLI form ``"ORDER:CUTOFF_HZ"`` (e.g. ``"2:10"``) of a low-pass prefilter.

    Parameters
    ----------
    text : str
        Order (integer >= 1), a colon, the cut-off frequency [Hz] (> 0).

    Returns
    -------
    (int, float)
        ``(order, cutoff_hz)``; the Nyquist check happens in :func:`butterworth`.

    Examples
    --------
    >>> parse_prefilter("2:10")
    (2, 10.0)
    """
    hint = "expected 'ORDER:CUTOFF_HZ' such as '2:10'"
    if not isinstance(text, str):
        raise OptionError(f"prefilter: {hint}, got {text!r}")
    parts = text.strip().split(":")
    if len(parts) != 2:
        raise OptionError(f"prefilter: {hint}, got {text!r}")
    try:
        order = int(parts[0])
    except ValueError:
        raise OptionError(f"prefilter: order in {text!r} must be an integer >= 1 ({hint}), "
                          f"got {parts[0]!r}") from None
    try:
        cutoff = float(parts[1])
    except ValueError:
        raise OptionError(f"prefilter: cutoff in {text!r} must be a frequency in Hz ({hint}), "
                          f"got {parts[1]!r}") from None
    if order < 1:
        raise OptionError(f"prefilter: order in {text!r} must be an integer >= 1, got {order}")
    if not (np.isfinite(cutoff) and cutoff > 0):
        raise OptionError(f"prefilter: cutoff in {text!r} must be > 0 Hz, got {cutoff:g}")
    return order, cutoff
