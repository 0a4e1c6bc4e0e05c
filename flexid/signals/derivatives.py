"""Velocity and acceleration estimates from sampled positions.

* :func:`gear5` - the fifth-order backward (Gear / BDF) differentiator of the thesis,
  eq. 8.4: ``ydot_k = [137 y_k - 300 y_k-1 + 300 y_k-2 - 200 y_k-3 + 75 y_k-4
  - 12 y_k-5] fs/60``; causal, truncation error ``h^5/6 * y^(6)``.
* :func:`central_difference` - second-order accurate central differences, one-sided
  second-order formulas at the two end samples.
* :func:`filtered_derivative` - zero-phase Butterworth smoothing, then central
  differences (for noisy or quantised encoder signals).
* :func:`savgol_derivative` - Savitzky-Golay (local polynomial) derivative.
* :func:`kalman_derivative` - Rauch-Tung-Striebel smoother on a white-jerk state model
  (filterpy), noise from the encoder step, jerk PSD by maximum likelihood; zero lag,
  with the variance of every sample.
* :func:`derivatives` - one dispatcher returning velocity and acceleration.

All functions take the time along ``axis`` (last by default), never modify the input
and return float arrays of the input's shape.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import scipy.linalg
from scipy import optimize, signal

from flexid.errors import OptionError
from flexid.signals.filters import butterworth

__all__ = [
    "Derivatives",
    "gear5",
    "central_difference",
    "filtered_derivative",
    "savgol_derivative",
    "kalman_derivative",
    "KalmanDetails",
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
    position : ndarray or None
        Smoothed position [unit] (``"kalman"`` only).
    position_variance, velocity_variance, acceleration_variance : ndarray or None
        Variance of every estimate [unit^2, unit^2/s^2, unit^2/s^4], shape of the
        input (``"kalman"`` only: the RTS smoother's covariance diagonal).
    details : KalmanDetails or None
        The noise model the smoother used (``"kalman"`` only).
    """

    velocity: np.ndarray
    acceleration: np.ndarray
    method: str
    fs: float
    position: np.ndarray | None = None
    position_variance: np.ndarray | None = None
    velocity_variance: np.ndarray | None = None
    acceleration_variance: np.ndarray | None = None
    details: "KalmanDetails | None" = None



# --------------------------------------------------------------------------------------
# Kalman (Rauch-Tung-Striebel) smoother on a white-jerk state model
# --------------------------------------------------------------------------------------

#: Q of the white-jerk model in sample units (state p, v h, a h^2), times q h^5
def _model(nx: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """F, Q / (q h^(2 nx - 1) / r) and H of the nx-state integrator chain, sample units.

    State ``[p, v h, a h^2, ...]`` (derivative ``i`` times ``h^i``), white noise on the
    ``nx``-th derivative: ``F_ij = 1/(j-i)!``, ``Q_ij = 1 / ((m-i)! (m-j)! (2m+1-i-j))``
    with ``m = nx - 1`` (exact discretisation).
    """
    from math import factorial

    m = nx - 1
    F = np.array([[1.0 / factorial(j - i) if j >= i else 0.0 for j in range(nx)] for i in range(nx)])
    Q = np.array([[1.0 / (factorial(m - i) * factorial(m - j) * (2 * m + 1 - i - j)) for j in range(nx)]
                  for i in range(nx)])
    H = np.zeros((1, nx))
    H[0, 0] = 1.0
    return F, Q, H


#: states of the model: 3 = [p, v, a] with white jerk, 4 = [p, v, a, j] with white snap
_STATES = {"acceleration": 3, "jerk": 4}


@dataclass(frozen=True, eq=False)
class KalmanDetails:
    """What :func:`kalman_derivative` estimated for each row (signal).

    Attributes
    ----------
    model : str
        ``"jerk"`` (states p, v, a, j; white snap) or ``"acceleration"`` (p, v, a;
        white jerk).
    q : ndarray, shape (m,)
        Power spectral density of the driving noise [unit^2/s^7] (``"jerk"``) or
        [unit^2/s^5]: maximum likelihood of the innovations unless given.
    r : ndarray, shape (m,)
        Measurement noise variance [unit^2]: ``resolution^2 / 12`` or estimated.
    r_source : tuple of str
        Per row ``"resolution"`` (``resolution^2 / 12``: the quantisation step's
        noise, the floor) or ``"ml"`` (estimated jointly with ``q``, above the floor).
    log_likelihood : ndarray, shape (m,)
        Innovations log-likelihood at the estimate (over the ML samples, after the
        filter's start-up, without the ``-n/2 log 2 pi`` term); NaN when ``q`` is given.
    ml_samples : int
        Samples per row the likelihood was evaluated on (a central segment).
    bandwidth_hz : ndarray, shape (m,)
        ``(q / (r h))^(1/(2 nx)) / (2 pi)`` [Hz] (``nx`` states) (``r h`` is the measurement noise PSD): the
        frequency where signal and noise spectra cross, about the smoother's -6 dB point.
    """

    model: str
    q: np.ndarray
    r: np.ndarray
    r_source: tuple[str, ...]
    log_likelihood: np.ndarray
    ml_samples: int
    bandwidth_hz: np.ndarray


class _SteadyState:
    """Steady-state Kalman filter and RTS smoother of the integrator-chain model, r = 1, sample units.

    Away from the record's ends the gains are constant and both passes are linear
    time-invariant filters of the samples: the filter ``x_k = A x_k-1 + K z_k`` has the
    transfer function ``N_f(q^-1) / D_f(q^-1)`` (``D_f = det(I - A q^-1)``), the
    smoother ``x_k|n = C x_k+1|n + B x_k|k`` runs the same form backwards
    (``D_b = det(I - C q)``). So every smoothed state is ``y2 = z / (D_f(q^-1) D_b(q))``
    (two ``sosfilt`` passes, forward and backward) followed by a two-sided FIR of
    ``2 nx + 1`` taps: a handful of passes over the data.
    """

    def __init__(self, lam: float, nx: int, smoother: bool = True) -> None:
        F, Q, H = _model(nx)
        Q = lam * Q
        Pp = _filter_riccati(F, Q, H)
        S = float(Pp[0, 0]) + 1.0
        K = Pp[:, :1] / S
        self.A = A = (np.eye(nx) - K @ H) @ F  # x_k|k = A x_k-1|k-1 + K z_k
        self.F, self.H, self.nx, self.S = F, H, nx, S
        # the prediction H F x_k-1 as a transfer function of z (ascending powers of the delay):
        # a single-output system without feedthrough has num = det(zI - A + K HF) - det(zI - A)
        self.den_pred = np.poly(A)
        self.num_pred = (np.poly(A - K @ H @ F) - self.den_pred)[None, :]
        if not smoother:  # enough for the likelihood
            return
        zeros = np.zeros(nx)
        self.sos_f = signal.zpk2sos(zeros, np.linalg.eigvals(A), 1.0)  # 1 / D_f(q^-1)
        Pf = Pp - K @ Pp[:1, :]
        Pf = 0.5 * (Pf + Pf.T)
        C = Pf @ F.T @ np.linalg.inv(Pp)
        Ps = scipy.linalg.solve_discrete_lyapunov(C, Pf - C @ Pp @ C.T)
        self.Pf, self.Pp, self.C = Pf, Pp, C
        self.Ps = 0.5 * (Ps + Ps.T)
        self.B = B = np.eye(nx) - C @ F  # x_k|n = C x_k+1|n + B x_k|k
        self.sos_b = signal.zpk2sos(zeros, np.linalg.eigvals(C), 1.0)  # 1 / D_b, run backwards
        self.num_f = signal.ss2tf(A, K, A, K)[0]  # the filtered states
        # two-sided FIR of each smoothed state on y2: taps for offsets -nx .. nx
        self.fir = np.zeros((nx, 2 * nx + 1))
        for m in range(nx):
            num_b = signal.ss2tf(C, B[:, m:m + 1], C, B[:, m:m + 1])[0]
            for r in range(nx):
                self.fir[r] += np.convolve(num_b[r], self.num_f[m][::-1])

    def forward(self, z: np.ndarray) -> np.ndarray:
        """``z / D_f(q^-1)``, started in the steady state of the first sample."""
        return signal.sosfilt(self.sos_f, z, zi=signal.sosfilt_zi(self.sos_f) * z[0])[0]

    def backward(self, y1: np.ndarray) -> np.ndarray:
        """``y1 / D_b(q)`` (backwards in time), started in the steady state of the last sample."""
        return signal.sosfilt(self.sos_b, y1[::-1], zi=signal.sosfilt_zi(self.sos_b) * y1[-1])[0][::-1]

    def nll(self, z: np.ndarray, r_known: bool) -> tuple[float, float, int]:
        """Negative log-likelihood of the innovations of z (r = 1 units, without the
        ``log 2 pi`` term), r's ML factor, and the number of innovations used."""
        # (direct form: the likelihood needs no more than a few digits)
        e = z - signal.lfilter(self.num_pred[0], self.den_pred, z, zi=signal.lfilter_zi(self.num_pred[0],
                                                                                       self.den_pred) * z[0])[0]
        burn = max(_settle(self.A, len(e)), self.nx + 1)
        e = e[burn:]
        m = len(e)
        if r_known:
            return 0.5 * (m * np.log(self.S) + float(e @ e) / self.S), 1.0, m
        rhat = float(e @ e) / (m * self.S)
        return 0.5 * m * (np.log(rhat * self.S) + 1.0), rhat, m


def _filter_riccati(F: np.ndarray, Q: np.ndarray, H: np.ndarray) -> np.ndarray:
    """Predicted steady-state covariance of the filter (measurement ``H = [1 0 0]``, r = 1).

    ``P = F P F^T - F P H^T (H P H^T + 1)^-1 H P F^T + Q`` by the structured doubling
    algorithm (quadratic convergence; ~100x faster than ``scipy.linalg.solve_discrete_are``
    on 3x3, which the likelihood search calls some 30 times).
    """
    A, G, X = F.T.copy(), H.T @ H, Q.copy()
    eye = np.eye(len(F))
    nx = len(F)
    for _ in range(100):
        WV = np.linalg.solve(eye + G @ X, np.hstack([A, G]))  # (I + G X)^-1 [A G]
        W, V = WV[:, :nx], WV[:, nx:]
        X_new = X + A.T @ X @ W
        G = G + A @ V @ A.T
        A = A @ W
        if np.max(np.abs(X_new - X)) <= 1e-15 * np.max(np.abs(X_new)):
            X = X_new
            break
        X = X_new
    else:  # pragma: no cover - the pair (F, H) is observable: doubling always converges
        X = scipy.linalg.solve_discrete_are(F.T, H.T, Q, np.eye(1))
    return 0.5 * (X + X.T)


def _settle(M: np.ndarray, n: int, tol: float = 1e-6) -> int:
    """Samples until a transient of x_k = M x_k-1 has decayed to ``tol`` (at most n // 4)."""
    rho = float(np.max(np.abs(np.linalg.eigvals(M))))
    k = int(np.ceil(np.log(tol) / np.log(rho))) if 0 < rho < 1 else n
    return min(k, n // 4)


def _kalman_filterpy(lam: float, nx: int, z: np.ndarray):
    """filterpy KalmanFilter of the integrator-chain model in sample units (r = 1), with
    the prior of the first sample ``z[0]``."""
    from filterpy.kalman import KalmanFilter

    F, Q, H = _model(nx)
    kf = KalmanFilter(dim_x=nx, dim_z=1)
    kf.F, kf.H, kf.R, kf.Q = F, H, np.eye(1), lam * Q
    # prior of the first sample: the position to the measurement noise; each derivative
    # (x h^i) diffuse on the scale of the first samples' differences (10 times their largest,
    # not more: a needlessly vague prior costs digits in the first covariance updates)
    head = z[:64]
    spread = [10.0 * (float(np.max(np.abs(np.diff(head, i)))) + 1.0) if len(head) > i else 1e4
              for i in range(1, nx)]
    kf.P = np.diag([1.0] + [s * s for s in spread])
    kf.x = np.zeros((nx, 1))
    kf.x[0, 0] = z[0]
    return kf


def _smooth_row(z: np.ndarray, lam: float, exact: bool, nx: int) -> tuple[np.ndarray, np.ndarray]:
    """Smoothed p, v h, a h^2 (3, n) and their variances (3, n) of one row, sample units, r = 1.

    The time-varying filter and smoother (filterpy ``batch_filter`` / ``rts_smoother``)
    run where the result differs from the steady state (the first samples, where the
    prior is forgotten, and the last ones, where the smoother starts); in between, the
    steady-state smoother (:class:`_SteadyState`) runs vectorised. The switch points
    are where the transients have decayed to 1e-13, so the two agree to rounding.
    ``exact=True``: the time-varying recursions on the whole record.
    """
    n = len(z)
    kf = _kalman_filterpy(lam, nx, z)
    ss = None if exact else _SteadyState(lam, nx)
    if not exact:
        head = 2 * nx + 8 + _settle(ss.A, 4 * n, tol=1e-13)
        tail = 2 * nx + 8 + _settle(ss.C, 4 * n, tol=1e-13)
    if exact or head + 2 * tail >= n:
        mu, cov, _, _ = kf.batch_filter(z, update_first=True)
        xs, Ps, _, _ = kf.rts_smoother(mu[:, :, 0], cov)
        return xs[:, :3].T, np.einsum("kii->ik", Ps)[:3]
    y1 = ss.forward(z)
    y2 = ss.backward(y1)
    xs = np.empty((3, n))
    for r in range(3):
        xs[r, nx:n - nx] = np.correlate(y2, ss.fir[r], "valid")
    # tail: filtered states (steady there), then the time-varying RTS from the last sample
    seg = y1[n - tail - nx:]
    xf_tail = np.column_stack([np.convolve(seg, ss.num_f[m], "valid") for m in range(nx)])
    xs_tail, Ps_tail, _, _ = kf.rts_smoother(xf_tail, np.broadcast_to(ss.Pf, (tail, nx, nx)).copy())
    # head: the time-varying filter, and the RTS ending in the steady smoothed state of sample `head`
    mu, cov, _, _ = kf.batch_filter(z[:head], update_first=True)
    first = ss.fir @ y2[head - nx:head + nx + 1]
    xs_head, Ps_head, _, _ = kf.rts_smoother(np.vstack([mu[:, :, 0], first]), np.concatenate([cov, ss.Ps[None]]))
    xs[:, :head] = xs_head[:-1, :3].T
    xs[:, n - tail:] = xs_tail[:, :3].T
    var = np.empty((3, n))
    var[:, :head] = np.einsum("kii->ik", Ps_head[:-1])[:3]
    var[:, head:n - tail] = np.diag(ss.Ps)[:3, None]
    var[:, n - tail:] = np.einsum("kii->ik", Ps_tail)[:3]
    return xs, var


def _fit_lambda(z: np.ndarray, r_known: bool, nx: int) -> tuple[float, float, float, int]:
    """ML of ``lam = q h^(2nx-1) / r`` (and of r's factor when r is unknown) on scaled samples z.

    The search variable is the log of the bandwidth per sample, ``u = ln(lam) / (2 nx) =
    ln(omega_c h)``, between one cycle per record and the Nyquist frequency. The
    likelihood has more than one local maximum (a signal with a strong resonance is also
    "explained" as all noise with a slow trend), so a grid of 12 values comes first and a
    bounded Brent search refines the best one.
    """
    def f(u: float) -> float:
        try:
            return _SteadyState(float(np.exp(2 * nx * u)), nx, smoother=False).nll(z, r_known)[0]
        except (np.linalg.LinAlgError, ValueError):
            return float("inf")

    lo, hi = np.log(2 * np.pi / len(z)), np.log(np.pi)
    grid = np.linspace(lo, hi, 12)
    vals = [f(u) for u in grid]
    k = int(np.argmin(vals))
    step = grid[1] - grid[0]
    res = optimize.minimize_scalar(f, bounds=(max(grid[k] - step, lo), min(grid[k] + step, hi)), method="bounded",
                                   options={"xatol": 3e-3})
    u = float(res.x) if res.fun <= vals[k] else float(grid[k])
    lam = float(np.exp(2 * nx * u))
    nll, rfac, m = _SteadyState(lam, nx, smoother=False).nll(z, r_known)
    return lam, rfac, -nll, m


def kalman_derivative(y: np.ndarray, fs: float, *, resolution: Any = None, q: Any = None,
                      model: Literal["jerk", "acceleration"] = "jerk", ml_samples: int = 10_000, exact: bool = False,
                      axis: int = -1) -> Derivatives:
    """Position, velocity and acceleration by a Kalman (Rauch-Tung-Striebel) smoother.

    State model (per signal), ``model="jerk"`` (default, the constant-jerk model):
    ``x = [p, v, a, j]``, ``p' = v``, ``v' = a``, ``a' = j``, ``j' = w`` with white
    snap ``w`` of power spectral density ``q``; ``model="acceleration"`` (the
    constant-acceleration / Wiener-process-acceleration model): ``x = [p, v, a]``
    with white jerk. Exact discretisation at ``h = 1/fs``; measurement
    ``y_k = p_k + e_k``, ``var(e) = r``. The smoother is zero-phase (no lag) and gives
    the covariance of every estimate.

    Parameters
    ----------
    y : array_like, shape (..., n, ...)
        Positions [unit], ``n >= 8`` along ``axis``.
    fs : float
        Sample rate [Hz].
    resolution : float or sequence of float or None
        Encoder quantisation step [unit] per signal (one value, or one per signal
        in the flattened leading dimensions, or None). ``r`` is estimated with
        ``q`` (joint maximum likelihood), and ``resolution^2 / 12`` (the uniform
        quantisation noise) is its floor: when the likelihood's ``r`` is below it, ``r``
        is fixed there and ``q`` estimated alone. With ``q`` given, ``r`` is the
        quantisation noise and ``resolution`` is required.
    q : float or None
        PSD of the driving noise [unit^2/s^7] (``"jerk"``) or [unit^2/s^5]
        (``"acceleration"``); None (default): maximum likelihood of the innovations
        (``scipy.optimize.minimize_scalar`` over ``log q``), reported.
    model : {"jerk", "acceleration"}
        State model (above).
    ml_samples : int
        Longest (central) segment the likelihood is evaluated on [samples].
    exact : bool
        Time-varying filter and smoother (filterpy) on every sample. Default: the
        time-varying recursions at the two ends only, the steady-state ones
        (vectorised) in between; the two agree to 1e-9 relative.
    axis : int
        Time axis.

    Returns
    -------
    Derivatives
        ``velocity`` [unit/s], ``acceleration`` [unit/s^2], ``position`` (smoothed)
        and the variances ``position_variance``, ``velocity_variance``,
        ``acceleration_variance`` of every sample, shapes of ``y``; ``details``
        (:class:`KalmanDetails`): ``q``, ``r`` and how they were obtained, per signal.
    """
    x, fs = _prep(y, fs, axis, 8, "kalman_derivative")
    if isinstance(ml_samples, bool) or not isinstance(ml_samples, numbers.Integral) or ml_samples < 100:
        raise OptionError(f"kalman_derivative: ml_samples must be an integer >= 100, got {ml_samples!r}")
    shape = x.shape
    X = x.reshape(-1, shape[-1])
    m, n = X.shape
    res = list(np.broadcast_to(np.asarray(resolution, dtype=object), (m,))) if np.ndim(resolution) == 0 \
        else list(resolution)
    if len(res) != m:
        raise OptionError(f"kalman_derivative: resolution has {len(res)} entries for {m} signals")
    for rv in res:
        if rv is not None and (isinstance(rv, bool) or not isinstance(rv, numbers.Real) or not (np.isfinite(rv)
                                                                                                and rv > 0)):
            raise OptionError(f"kalman_derivative: resolution must be a finite step > 0 or None, got {rv!r}")
    if q is not None and (isinstance(q, bool) or not isinstance(q, numbers.Real) or not (np.isfinite(q) and q > 0)):
        raise OptionError(f"kalman_derivative: q must be a finite noise PSD > 0 or None, got {q!r}")
    if model not in _STATES:
        raise OptionError(f"kalman_derivative: model must be one of {', '.join(_STATES)}, got {model!r}")
    nx = _STATES[model]
    h = 1.0 / fs
    out = np.empty((6, m, n))
    qs, rs, lls, src = np.empty(m), np.empty(m), np.full(m, np.nan), []
    nml = min(n, int(ml_samples))
    for i in range(m):
        zi = X[i]
        if not np.all(np.isfinite(zi)):
            raise OptionError(f"kalman_derivative: signal {i} has non-finite samples")
        off = zi[0]
        r_q = float(res[i]) ** 2 / 12.0 if res[i] is not None else 0.0  # quantisation noise
        if q is not None:
            r, src_i = (r_q, "resolution") if res[i] is not None else (None, "ml")
            if r is None:
                raise OptionError("kalman_derivative: q given needs the resolution of every signal "
                                  f"(signal {i} has none)")
            lam = float(q) * h ** (2 * nx - 1) / r
        else:
            # joint ML of q and r (r concentrated out); the quantisation noise is the floor of r
            d3 = np.diff(zi, 3)
            r0 = max(float(np.mean(d3 * d3)) / 20.0, r_q, 1e-300)  # scale only
            lo = (n - nml) // 2
            seg = (zi[lo:lo + nml] - off) / np.sqrt(r0)
            lam, rfac, ll, used = _fit_lambda(seg, False, nx)
            r, src_i = r0 * rfac, "ml"
            if r < r_q:  # below the encoder step's noise: fix r there and fit q alone
                seg = (zi[lo:lo + nml] - off) / np.sqrt(r_q)
                lam, _, ll, used = _fit_lambda(seg, True, nx)
                r, r0, src_i = r_q, r_q, "resolution"
            lls[i] = ll - 0.5 * used * np.log(r0)  # back to [unit] (the segment was divided by sqrt(r0))
        src.append(src_i)
        sd = np.sqrt(r)
        z = (zi - off) / sd
        xs, var = _smooth_row(z, lam, exact, nx)
        scale = np.array([sd, sd / h, sd / h ** 2])
        out[0, i] = xs[0] * scale[0] + off
        out[1, i] = xs[1] * scale[1]
        out[2, i] = xs[2] * scale[2]
        for j in range(3):
            out[3 + j, i] = var[j] * scale[j] ** 2
        qs[i], rs[i] = lam * r / h ** (2 * nx - 1), r
    back = [np.moveaxis(o.reshape(shape), -1, axis) for o in out]
    bw = (qs / (rs * h)) ** (1 / (2 * nx)) / (2 * np.pi)  # the measurement noise PSD is r h
    return Derivatives(velocity=back[1], acceleration=back[2], method="kalman", fs=fs, position=back[0],
                       position_variance=back[3], velocity_variance=back[4], acceleration_variance=back[5],
                       details=KalmanDetails(model, qs, rs, tuple(src), lls, nml, bw))

_METHOD_OPTIONS = {
    "gear5": set(),
    "central": set(),
    "filtered": {"cutoff_hz", "order"},
    "savgol": {"window", "polyorder"},
    "kalman": {"resolution", "q", "model", "ml_samples", "exact"},
}


def derivatives(y: np.ndarray, fs: float, *,
                method: Literal["gear5", "central", "filtered", "savgol", "kalman"] = "gear5",
                axis: int = -1, **options: Any) -> Derivatives:
    """Velocity and acceleration of ``y`` with one estimator.

    Parameters
    ----------
    y : array_like, shape (..., n, ...)
        Positions.
    fs : float
        Sample rate [Hz].
    method : {"gear5", "central", "filtered", "savgol", "kalman"}
        ``"gear5"``: eq. 8.4 applied once for the velocity and twice for the
        acceleration (causal). ``"central"``: :func:`central_difference` of order 1
        and 2. ``"filtered"``: :func:`filtered_derivative` (options ``cutoff_hz``,
        required, and ``order``). ``"savgol"``: :func:`savgol_derivative` (options
        ``window``, required, and ``polyorder``). ``"kalman"``:
        :func:`kalman_derivative` (options ``resolution``, ``q``, ``model``,
        ``ml_samples``, ``exact``); the result also carries the smoothed position and the variance
        of every sample.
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
    elif method == "kalman":
        return kalman_derivative(y, fs, axis=axis, **options)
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
