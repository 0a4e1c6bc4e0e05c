"""Velocity and acceleration estimates from sampled positions.

* :func:`gear5` - the fifth-order backward (Gear / BDF) differentiator of the thesis,
  eq. 8.4: ``ydot_k = [137 y_k - 300 y_k-1 + 300 y_k-2 - 200 y_k-3 + 75 y_k-4
  - 12 y_k-5] fs/60``; causal, truncation error ``h^5/6 * y^(6)``.
* :func:`central_difference` - second-order accurate central differences, one-sided
  second-order formulas at the two end samples.
* :func:`filtered_derivative` - zero-phase Butterworth smoothing, then central
  differences (for noisy or quantised encoder signals).
* :func:`savgol_derivative` - Savitzky-Golay (local polynomial) derivative.
* :func:`derivatives` - one dispatcher returning velocity and acceleration.

All functions take the time along ``axis`` (last by default), never modify the input
and return float arrays of the input's shape.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from scipy import signal

from flexid.errors import OptionError
from flexid.signals.filters import butterworth

__all__ = [
    "Derivatives",
    "gear5",
    "central_difference",
    "filtered_derivative",
    "savgol_derivative",
    "derivatives",
]

#: eq. 8.4 weights of y_k, y_k-1, ..., y_k-5 (times fs/60)
GEAR5_WEIGHTS = np.array([137.0, -300.0, 300.0, -200.0, 75.0, -12.0]) / 60.0


def _prep(y: Any, fs: Any, axis: int, min_n: int, who: str) -> tuple[np.ndarray, float]:
    if isinstance(fs, bool) or not isinstance(fs, numbers.Real) or not (np.isfinite(fs) and fs > 0):
        raise OptionError(f"{who}: fs must be a finite sample rate > 0 Hz, got {fs!r}")
    y = np.asarray(y, dtype=float)
    if y.ndim == 0:
        raise OptionError(f"{who}: y must have a time axis, got a scalar")
    try:
        n = y.shape[axis]
    except IndexError:
        raise OptionError(f"{who}: axis={axis} is out of range for y of shape {y.shape}") from None
    if n < min_n:
        raise OptionError(f"{who}: y needs at least {min_n} samples along axis {axis}, got {n}")
    return np.moveaxis(y, axis, -1), float(fs)


def _stencil(offsets: np.ndarray, deriv: int) -> np.ndarray:
    """Finite-difference weights (unit step) for derivative ``deriv`` at offset 0."""
    m = len(offsets)
    v = np.vander(offsets.astype(float), m, increasing=True).T  # v[p, j] = offsets_j ** p
    rhs = np.zeros(m)
    rhs[deriv] = float(np.prod(np.arange(1, deriv + 1)))
    return np.linalg.solve(v, rhs)


def gear5(y: np.ndarray, fs: float, *, axis: int = -1) -> np.ndarray:
    """Fifth-order Gear (backward) differentiator, thesis eq. 8.4.

    Parameters
    ----------
    y : array_like, shape (..., n, ...)
        Samples [any unit], ``n >= 6`` along ``axis``.
    fs : float
        Sample rate [Hz].
    axis : int
        Time axis.

    Returns
    -------
    ndarray, same shape as ``y``
        Derivative [unit/s]. For ``k >= 5`` exactly eq. 8.4 (causal, uses ``y_k ...
        y_k-5``). The first five samples have no five past samples; they use the
        six-point polynomial stencil on ``y_0 ... y_5`` evaluated at ``k`` (same fifth
        order of accuracy, no NaN; these five values are the only non-causal ones).

    Notes
    -----
    The truncation error is ``h^5/6 * y^(6)`` (``h = 1/fs``): on a sine of angular
    frequency ``w`` the relative error is about ``(w h)^5 / 6``. The noise gain is
    large (sum of squared weights ``* fs^2`` = ``51.3 fs^2``), so quantised or noisy
    signals are better prefiltered (:func:`filtered_derivative`).

    Examples
    --------
    >>> t = np.arange(50) / 100.0
    >>> bool(np.allclose(gear5(t**2, 100.0), 2 * t))
    True
    """
    x, fs = _prep(y, fs, axis, 6, "gear5")
    n = x.shape[-1]
    out = np.empty_like(x)
    w = GEAR5_WEIGHTS
    out[..., 5:] = (w[0] * x[..., 5:] + w[1] * x[..., 4:n - 1] + w[2] * x[..., 3:n - 2]
                    + w[3] * x[..., 2:n - 3] + w[4] * x[..., 1:n - 4] + w[5] * x[..., 0:n - 5])
    head = x[..., :6]
    for k in range(5):
        out[..., k] = head @ _stencil(np.arange(6) - k, 1)
    return np.moveaxis(out * fs, -1, axis)


def central_difference(y: np.ndarray, fs: float, *, order: Literal[1, 2] = 1, axis: int = -1) -> np.ndarray:
    """Second-order accurate central difference of order 1 (velocity) or 2 (acceleration).

    Parameters
    ----------
    y : array_like, shape (..., n, ...)
        Samples, ``n >= 3`` (``order=1``) or ``n >= 4`` (``order=2``).
    fs : float
        Sample rate [Hz].
    order : {1, 2}
        Which derivative.
    axis : int
        Time axis.

    Returns
    -------
    ndarray, same shape as ``y``
        ``(y_k+1 - y_k-1) fs/2`` or ``(y_k+1 - 2 y_k + y_k-1) fs^2`` inside; at the
        ends the one-sided second-order formulas ``(-3 y0 + 4 y1 - y2) fs/2`` and
        ``(2 y0 - 5 y1 + 4 y2 - y3) fs^2`` (mirrored at the last sample). Non-causal
        (one sample ahead); the truncation error is ``h^2/6 y'''`` resp. ``h^2/12 y''''``
        inside.
    """
    if order not in (1, 2) or isinstance(order, bool):
        raise OptionError(f"central_difference: order must be 1 or 2, got {order!r}")
    x, fs = _prep(y, fs, axis, 2 + order, "central_difference")
    out = np.empty_like(x)
    if order == 1:
        out[..., 1:-1] = (x[..., 2:] - x[..., :-2]) * (fs / 2)
        out[..., 0] = (-3 * x[..., 0] + 4 * x[..., 1] - x[..., 2]) * (fs / 2)
        out[..., -1] = (3 * x[..., -1] - 4 * x[..., -2] + x[..., -3]) * (fs / 2)
    else:
        f2 = fs * fs
        out[..., 1:-1] = (x[..., 2:] - 2 * x[..., 1:-1] + x[..., :-2]) * f2
        out[..., 0] = (2 * x[..., 0] - 5 * x[..., 1] + 4 * x[..., 2] - x[..., 3]) * f2
        out[..., -1] = (2 * x[..., -1] - 5 * x[..., -2] + 4 * x[..., -3] - x[..., -4]) * f2
    return np.moveaxis(out, -1, axis)


def filtered_derivative(y: np.ndarray, fs: float, *, cutoff_hz: float, order: int = 2,
                        n: Literal[1, 2] = 1, axis: int = -1) -> np.ndarray:
    """Zero-phase Butterworth smoothing followed by a central difference.

    Parameters
    ----------
    y : array_like, shape (..., n_samples, ...)
        Samples.
    fs : float
        Sample rate [Hz].
    cutoff_hz : float
        Cut-off of the Butterworth low-pass [Hz], ``0 < cutoff_hz < fs/2``. Because the
        filter runs forward and backward the magnitude is squared: -6 dB at
        ``cutoff_hz``, no phase lag.
    order : int
        Butterworth order (per pass).
    n : {1, 2}
        Derivative order: 1 velocity, 2 acceleration.
    axis : int
        Time axis.

    Returns
    -------
    ndarray, same shape as ``y``
        The derivative [unit/s^n]. Near both ends the filter's padding dominates; see
        :meth:`Prefilter.edge_samples` for how many samples to distrust.
    """
    if n not in (1, 2) or isinstance(n, bool):
        raise OptionError(f"filtered_derivative: n must be 1 or 2, got {n!r}")
    x, fs = _prep(y, fs, axis, 4, "filtered_derivative")
    filt = butterworth(order, cutoff_hz, fs)
    smooth = filt.apply(x, zero_phase=True, axis=-1)
    return np.moveaxis(central_difference(smooth, fs, order=n, axis=-1), -1, axis)


def savgol_derivative(y: np.ndarray, fs: float, *, window: int, polyorder: int = 3,
                      n: Literal[1, 2] = 1, axis: int = -1) -> np.ndarray:
    """Savitzky-Golay derivative (:func:`scipy.signal.savgol_filter`, ``mode="interp"``).

    Parameters
    ----------
    y : array_like, shape (..., n_samples, ...)
        Samples, at least ``window`` along ``axis``.
    fs : float
        Sample rate [Hz].
    window : int
        Odd window length [samples], ``> polyorder``.
    polyorder : int
        Degree of the local polynomial, ``>= n``.
    n : {1, 2}
        Derivative order.
    axis : int
        Time axis.

    Returns
    -------
    ndarray, same shape as ``y``
        The derivative [unit/s^n]; zero phase, exact for polynomials of degree
        ``<= polyorder``.
    """
    if n not in (1, 2) or isinstance(n, bool):
        raise OptionError(f"savgol_derivative: n must be 1 or 2, got {n!r}")
    if isinstance(window, bool) or not isinstance(window, numbers.Integral) or window < 3 or window % 2 == 0:
        raise OptionError(f"savgol_derivative: window must be an odd integer >= 3 samples, got {window!r}")
    if isinstance(polyorder, bool) or not isinstance(polyorder, numbers.Integral) or not (n <= polyorder < window):
        raise OptionError(f"savgol_derivative: polyorder must be an integer with n={n} <= polyorder < "
                          f"window={window}, got {polyorder!r}")
    x, fs = _prep(y, fs, axis, int(window), "savgol_derivative")
    d = signal.savgol_filter(x, int(window), int(polyorder), deriv=n, delta=1.0 / fs, axis=-1, mode="interp")
    return np.moveaxis(d, -1, axis)


@dataclass(frozen=True, eq=False)
class Derivatives:
    """Velocity and acceleration estimated from one position signal.

    Attributes
    ----------
    velocity : ndarray
        First derivative [unit/s], shape of the input.
    acceleration : ndarray
        Second derivative [unit/s^2], shape of the input.
    method : str
        The estimator used.
    fs : float
        Sample rate [Hz].
    """

    velocity: np.ndarray
    acceleration: np.ndarray
    method: str
    fs: float


_METHOD_OPTIONS = {
    "gear5": set(),
    "central": set(),
    "filtered": {"cutoff_hz", "order"},
    "savgol": {"window", "polyorder"},
}


def derivatives(y: np.ndarray, fs: float, *,
                method: Literal["gear5", "central", "filtered", "savgol"] = "gear5",
                axis: int = -1, **options: Any) -> Derivatives:
    """Velocity and acceleration of ``y`` with one estimator.

    Parameters
    ----------
    y : array_like, shape (..., n, ...)
        Positions.
    fs : float
        Sample rate [Hz].
    method : {"gear5", "central", "filtered", "savgol"}
        ``"gear5"``: eq. 8.4 applied once for the velocity and twice for the
        acceleration (causal). ``"central"``: :func:`central_difference` of order 1
        and 2. ``"filtered"``: :func:`filtered_derivative` (options ``cutoff_hz``,
        required, and ``order``). ``"savgol"``: :func:`savgol_derivative` (options
        ``window``, required, and ``polyorder``).
    axis : int
        Time axis.
    **options
        The method's options listed above; any other keyword raises
        :class:`~flexid.errors.OptionError`.

    Returns
    -------
    Derivatives
    """
    if method not in _METHOD_OPTIONS:
        raise OptionError(f"derivatives: method must be one of {sorted(_METHOD_OPTIONS)}, got {method!r}")
    unknown = sorted(set(options) - _METHOD_OPTIONS[method])
    if unknown:
        allowed = ", ".join(sorted(_METHOD_OPTIONS[method])) or "none"
        raise OptionError(f"derivatives: method={method!r} does not take option(s) {', '.join(unknown)} "
                          f"(allowed: {allowed})")
    if method == "gear5":
        v = gear5(y, fs, axis=axis)
        a = gear5(v, fs, axis=axis)
    elif method == "central":
        v = central_difference(y, fs, order=1, axis=axis)
        a = central_difference(y, fs, order=2, axis=axis)
    elif method == "filtered":
        if "cutoff_hz" not in options:
            raise OptionError("derivatives: method='filtered' needs cutoff_hz [Hz]")
        v = filtered_derivative(y, fs, n=1, axis=axis, **options)
        a = filtered_derivative(y, fs, n=2, axis=axis, **options)
    else:
        if "window" not in options:
            raise OptionError("derivatives: method='savgol' needs window [samples, odd]")
        v = savgol_derivative(y, fs, n=1, axis=axis, **options)
        a = savgol_derivative(y, fs, n=2, axis=axis, **options)
    return Derivatives(velocity=v, acceleration=a, method=method, fs=float(fs))
