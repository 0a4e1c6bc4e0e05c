"""Offsets and trends removed from signals before a fit, with what was removed kept.

A record taken at an operating point (a motor already turning, an arm held against
gravity, a sensor with a bias) does not start at rest. A linear model fitted to the raw
values then explains the operating point with its dynamics and comes out wrong (a time
constant several times too slow on a torque step on top of a bias torque). The usual cure
(MATLAB ``detrend``) is to remove a constant or a straight line from each signal first,
and to record what was removed so that the model's predictions can be put back on the
measured scale. :func:`detrend` is the one place flexid does this; the pipelines'
``detrend`` options and ``flexid prep`` call it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from flexid.errors import OptionError

__all__ = ["DETREND_KINDS", "Trend", "detrend"]

DetrendKind = Literal["none", "constant", "linear"]
DETREND_KINDS: tuple[str, ...] = ("none", "constant", "linear")


@dataclass(frozen=True)
class Trend:
    """What :func:`detrend` removed from one signal.

    Attributes
    ----------
    kind : {"none", "constant", "linear"}
        The trend model.
    offset : float
        Value of the removed trend at the first sample, in the signal's unit.
    slope : float
        Slope of the removed trend, in the signal's unit per sample (0 unless ``kind`` is
        ``"linear"``).
    """

    kind: str
    offset: float
    slope: float = 0.0

    def values(self, n: int) -> np.ndarray:
        """The removed trend at samples ``0 .. n-1``, shape (n,)."""
        return self.offset + self.slope * np.arange(n, dtype=float)

    def to_dict(self) -> dict[str, float | str]:
        """The trend as a JSON-ready mapping (``kind``, ``offset``, ``slope``)."""
        return {"kind": self.kind, "offset": float(self.offset), "slope": float(self.slope)}


def detrend(x, kind: DetrendKind = "constant", *, who: str = "detrend") -> tuple[np.ndarray, Trend]:
    """Remove a constant or a least-squares straight line from a signal.

    Parameters
    ----------
    x : array_like, shape (n,)
        Samples of one signal, in any unit.
    kind : {"none", "constant", "linear"}
        ``"constant"`` removes the mean, ``"linear"`` the least-squares line through the
        samples (as :func:`scipy.signal.detrend`), ``"none"`` nothing.
    who : str
        Prefix of the error message (the option or signal the caller names).

    Returns
    -------
    y : ndarray, shape (n,)
        ``x`` minus the trend (a new array; ``x`` is not modified).
    trend : Trend
        What was removed (offset at the first sample and slope per sample).

    Raises
    ------
    OptionError
        ``kind`` is not one of :data:`DETREND_KINDS`, or ``x`` is not one-dimensional.
    """
    if kind not in DETREND_KINDS:
        raise OptionError(f"{who}: detrend must be one of {', '.join(DETREND_KINDS)}; got {kind!r}")
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise OptionError(f"{who}: detrend needs a 1-D signal; got shape {x.shape}")
    n = x.size
    if kind == "none" or n == 0:
        return x.copy(), Trend(kind, 0.0, 0.0)
    if kind == "constant" or n == 1:
        m = float(np.mean(x))
        return x - m, Trend(kind, m, 0.0)
    # least-squares line about the centre sample (well conditioned for long records)
    k = np.arange(n, dtype=float)
    kc = k - (n - 1) / 2.0
    mean = float(np.mean(x))
    slope = float(np.dot(kc, x - mean) / np.dot(kc, kc))
    offset = mean - slope * (n - 1) / 2.0
    return x - (offset + slope * k), Trend(kind, offset, slope)
