"""Polynomial point-to-point trajectories (thesis 5.4.3 and Appendix C.2).

The normalised profiles ``p(s)``, ``0 <= s <= 1``, go from 0 to 1 with the first
``(n-1)/2`` derivatives zero at both ends (eq. C.1):

* order 5 (eq. C.2): ``p = 10 s^3 - 15 s^4 + 6 s^5`` - velocity and acceleration zero at
  the ends, jump-free acceleration, jerk steps at the ends;
* order 9 (eq. C.3): ``p = 126 s^5 - 420 s^6 + 540 s^7 - 315 s^8 + 70 s^9`` - velocity,
  acceleration, jerk and snap zero at the ends. Needed for flexible-joint robots because
  the desired motor trajectory (and the feedforward torque) involves the fourth
  derivative of the link trajectory (thesis 5.4.3): a discontinuous snap would put a
  step in the feedforward torque and excite the resonances.

For the same duration the order-9 profile needs higher peak velocity and acceleration
(1.875 vs 2.461 and 5.774 vs 9.372 times ``|q1-q0|/T^k``), so for given limits it takes
longer (5.4.3).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Literal

import numpy as np

from flexid.errors import OptionError

__all__ = ["PolyTrajectory", "TrajectorySamples", "poly5", "poly9", "poly5_limited", "poly_limited",
           "line_profile"]

#: ascending coefficients of p(s), eq. C.2 and C.3
_COEFFS = {
    5: np.array([0, 0, 0, 10, -15, 6], dtype=float),
    9: np.array([0, 0, 0, 0, 0, 126, -420, 540, -315, 70], dtype=float),
}


def _deriv_coeffs(order: int, n: int) -> np.ndarray:
    c = np.polynomial.polynomial.polyder(_COEFFS[order], n) if n else _COEFFS[order]
    return np.atleast_1d(c)


def _peak(order: int, n: int) -> float:
    """max over s in [0, 1] of |p^(n)(s)|."""
    c = _deriv_coeffs(order, n)
    crit = np.polynomial.polynomial.polyroots(np.polynomial.polynomial.polyder(c)) if c.size > 1 else np.array([])
    s = np.concatenate([[0.0, 1.0], crit[(np.abs(crit.imag) < 1e-9) & (crit.real >= 0) & (crit.real <= 1)].real])
    return float(np.max(np.abs(np.polynomial.polynomial.polyval(s, c))))


@dataclass(frozen=True, eq=False)
class TrajectorySamples:
    """A trajectory sampled on a time grid; arrays of shape (m,) or (m, n_axes).

    Attributes
    ----------
    t : ndarray, shape (m,)
        Time [s].
    position, velocity, acceleration, jerk, snap : ndarray
        Derivatives 0 to 4 [unit/s^k].
    """

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    snap: np.ndarray


@dataclass(frozen=True, eq=False)
class PolyTrajectory:
    """A polynomial point-to-point motion ``q(t) = q0 + (q1 - q0) p(t/T)``.

    Build with :func:`poly5`, :func:`poly9`, :func:`poly5_limited` or
    :func:`line_profile`. Before ``t = 0`` it stays at ``q0``, after ``T`` at ``q1``
    (all derivatives zero).

    Attributes
    ----------
    q0, q1 : ndarray, shape () or (n_axes,)
        Start and end positions [unit, e.g. rad or m].
    T : float
        Duration [s].
    order : {5, 9}
        Polynomial order.
    """

    q0: np.ndarray
    q1: np.ndarray
    T: float
    order: int

    @property
    def n_axes(self) -> int | None:
        """Number of axes, None for a scalar trajectory."""
        return None if self.q0.ndim == 0 else int(self.q0.shape[0])

    def path(self, t: np.ndarray | float, n: int = 0) -> np.ndarray:
        """The normalised profile's ``n``-th time derivative ``d^n p(t/T)/dt^n``, shape of ``t``."""
        tt = np.asarray(t, dtype=float)
        s = np.clip(tt / self.T, 0.0, 1.0)
        val = np.polynomial.polynomial.polyval(s, _deriv_coeffs(self.order, n)) / self.T ** n
        if n > 0:
            val = np.where((tt < 0) | (tt > self.T), 0.0, val)
        return val

    def derivative(self, t: np.ndarray | float, n: int) -> np.ndarray:
        """``n``-th derivative (0 to 4 or more) at times ``t`` [s].

        Returns
        -------
        ndarray
            Shape ``t.shape`` for scalar ``q0``, ``t.shape + (n_axes,)`` otherwise
            [unit/s^n].
        """
        if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 0:
            raise OptionError(f"trajectory: derivative order n must be an integer >= 0, got {n!r}")
        p = self.path(t, int(n))
        d = self.q1 - self.q0
        out = np.multiply.outer(p, d)
        return out + self.q0 if n == 0 else out

    def position(self, t: np.ndarray | float) -> np.ndarray:
        """Position at ``t`` [s]; see :meth:`derivative` for the shape."""
        return self.derivative(t, 0)

    def velocity(self, t: np.ndarray | float) -> np.ndarray:
        """Velocity [unit/s]."""
        return self.derivative(t, 1)

    def acceleration(self, t: np.ndarray | float) -> np.ndarray:
        """Acceleration [unit/s^2]."""
        return self.derivative(t, 2)

    def jerk(self, t: np.ndarray | float) -> np.ndarray:
        """Jerk [unit/s^3]."""
        return self.derivative(t, 3)

    def snap(self, t: np.ndarray | float) -> np.ndarray:
        """Snap (fourth derivative) [unit/s^4]."""
        return self.derivative(t, 4)

    def peak(self, n: int) -> np.ndarray:
        """Largest ``|d^n q/dt^n|`` over the motion, per axis [unit/s^n]."""
        return _peak(self.order, n) * np.abs(self.q1 - self.q0) / self.T ** n

    def sample(self, fs: float, *, t_end: float | None = None) -> TrajectorySamples:
        """Evaluate on ``t = arange(0, t_end or T, 1/fs)`` plus the end point.

        Parameters
        ----------
        fs : float
            Sample rate [Hz].
        t_end : float, optional
            Last time [s] (>= 0), default ``T``; beyond ``T`` the trajectory rests at ``q1``.
        """
        if not (isinstance(fs, numbers.Real) and math.isfinite(fs) and fs > 0):
            raise OptionError(f"trajectory: fs must be a finite sample rate > 0 Hz, got {fs!r}")
        end = self.T if t_end is None else float(t_end)
        if not end >= 0:
            raise OptionError(f"trajectory: t_end must be >= 0 s, got {t_end!r}")
        t = np.arange(int(math.floor(end * fs + 1e-9)) + 1) / fs
        return TrajectorySamples(t, *(self.derivative(t, k) for k in range(5)))


def _make(q0: object, q1: object, T: object, order: int, who: str) -> PolyTrajectory:
    a = np.asarray(q0, dtype=float)
    b = np.asarray(q1, dtype=float)
    if a.ndim > 1 or a.shape != b.shape:
        raise OptionError(f"{who}: q0 and q1 must be scalars or 1-D arrays of the same shape, "
                          f"got shapes {a.shape} and {b.shape}")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise OptionError(f"{who}: q0 and q1 must be finite")
    if isinstance(T, bool) or not isinstance(T, numbers.Real) or not (math.isfinite(T) and T > 0):
        raise OptionError(f"{who}: T must be a finite duration > 0 s, got {T!r}")
    return PolyTrajectory(q0=a, q1=b, T=float(T), order=order)


def poly5(q0: float | np.ndarray, q1: float | np.ndarray, T: float) -> PolyTrajectory:
    """Fifth-order point-to-point motion (eq. C.2): zero velocity and acceleration at both ends.

    Parameters
    ----------
    q0, q1 : float or array_like, shape (n_axes,)
        Start and end positions.
    T : float
        Duration [s].

    Examples
    --------
    >>> tr = poly5(0.0, 1.0, 2.0)
    >>> float(tr.position(1.0)), float(tr.velocity(1.0))
    (0.5, 0.9375)
    """
    return _make(q0, q1, T, 5, "poly5")


def poly9(q0: float | np.ndarray, q1: float | np.ndarray, T: float) -> PolyTrajectory:
    """Ninth-order point-to-point motion (eq. C.3): zero velocity, acceleration, jerk, snap at both ends.

    Parameters
    ----------
    q0, q1 : float or array_like, shape (n_axes,)
        Start and end positions.
    T : float
        Duration [s].
    """
    return _make(q0, q1, T, 9, "poly9")


def poly_limited(q0: float | np.ndarray, q1: float | np.ndarray, *, vmax: float | np.ndarray,
                 amax: float | np.ndarray, order: Literal[5, 9] = 5) -> PolyTrajectory:
    """Shortest polynomial motion whose velocity and acceleration stay within limits.

    Parameters
    ----------
    q0, q1 : float or array_like, shape (n_axes,)
        Start and end positions.
    vmax, amax : float or array_like, shape (n_axes,)
        Velocity [unit/s] and acceleration [unit/s^2] limits, > 0, per axis or common.
    order : {5, 9}
        Polynomial order.

    Returns
    -------
    PolyTrajectory
        ``T = max over axes of max(cv |dq|/vmax, sqrt(ca |dq|/amax))`` with the profile's
        peak factors ``cv, ca`` (order 5: 1.875, 10/sqrt(3)); all axes share ``T`` so
        they start and stop together and one axis reaches its limit exactly.
    """
    who = f"poly{order}_limited" if order == 5 else "poly_limited"
    if order not in _COEFFS:
        raise OptionError(f"{who}: order must be 5 or 9, got {order!r}")
    a = np.asarray(q0, dtype=float)
    b = np.asarray(q1, dtype=float)
    if a.shape != b.shape or a.ndim > 1:
        raise OptionError(f"{who}: q0 and q1 must be scalars or 1-D arrays of the same shape, "
                          f"got shapes {a.shape} and {b.shape}")
    d = np.abs(b - a)
    for name, lim in (("vmax", vmax), ("amax", amax)):
        arr = np.asarray(lim, dtype=float)
        if arr.ndim > 1 or (arr.ndim == 1 and arr.shape != d.shape) or not np.all(np.isfinite(arr)) \
                or np.any(arr <= 0):
            raise OptionError(f"{who}: {name} must be > 0, one value or one per axis {d.shape}, "
                              f"got {np.asarray(lim).tolist()}")
    if not np.any(d > 0):
        raise OptionError(f"{who}: q1 equals q0 ({a.tolist()}), there is no motion to time")
    T = float(np.max(np.maximum(_peak(order, 1) * d / np.asarray(vmax, dtype=float),
                                np.sqrt(_peak(order, 2) * d / np.asarray(amax, dtype=float)))))
    return PolyTrajectory(q0=a, q1=b, T=T, order=int(order))


def poly5_limited(q0: float | np.ndarray, q1: float | np.ndarray, *, vmax: float | np.ndarray,
                  amax: float | np.ndarray) -> PolyTrajectory:
    """Shortest fifth-order motion within velocity and acceleration limits (see :func:`poly_limited`)."""
    return poly_limited(q0, q1, vmax=vmax, amax=amax, order=5)


def line_profile(p0: np.ndarray, p1: np.ndarray, T: float, *, order: Literal[5, 9] = 5) -> PolyTrajectory:
    """Straight Cartesian line from ``p0`` to ``p1`` timed by an order-5 or order-9 profile.

    Parameters
    ----------
    p0, p1 : array_like, shape (dim,)
        Start and end points [m] (e.g. tip x, y).
    T : float
        Duration [s].
    order : {5, 9}
        Profile order (9 for flexible-joint robots, thesis App. C).

    Returns
    -------
    PolyTrajectory
        ``position(t)`` has shape ``t.shape + (dim,)`` and lies on the segment
        ``p0 + s (p1 - p0)``; joint angles come from the plants' inverse kinematics.
    """
    a = np.asarray(p0, dtype=float)
    if a.ndim != 1:
        raise OptionError(f"line_profile: p0 and p1 must be points, 1-D arrays of shape (dim,), got shape {a.shape}")
    if order not in _COEFFS:
        raise OptionError(f"line_profile: order must be 5 or 9, got {order!r}")
    return _make(a, p1, T, int(order), "line_profile")
