"""How well a model's simulation matches a record: one convention for every caller.

``fit_arx`` (estimation and ``validate_on`` records), ``validate_model`` and the report's
time-domain plot all compute the simulation fit here, so the same model on the same
record gives the same figure everywhere.

The simulation runs the model's difference equation on the recorded input with its
**initial state estimated** by least squares from the record (as MATLAB's ``compare``
with ``InitialCondition = 'estimate'``): a record that does not start at rest (or at
zero output) is not charged for the transient the unknown initial state causes. The
free response of a model with ``n = max(len(num), len(den)) - 1`` states is a linear
combination of ``n`` basis responses (``scipy.signal.lfilter`` from each unit initial
state); their weights are fitted to ``y - B/A u``. Before this module the three callers
used a zero state, the first sample as an offset, and the mean of the first 50
samples, which on a record that does not start at zero gave 62 % where the model's
fit is 81 %.

The fit is the normalised root-mean-square error fit of MATLAB's ``compare``:
``100 (1 - ||y - y_sim|| / ||y - mean(y)||)`` [%]; 100 is perfect, 0 is no better than
the mean, negative is worse.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import lfilter

__all__ = ["fit_percent", "simulate_response"]


def fit_percent(y: np.ndarray, y_model: np.ndarray) -> float:
    """NRMSE fit ``100 (1 - ||y - y_model|| / ||y - mean y||)`` [%]; NaN for a constant ``y``.

    Parameters
    ----------
    y, y_model : ndarray, shape (N,)
        Measured and modelled output, in the same units.
    """
    y = np.asarray(y, float)
    d = np.linalg.norm(y - np.mean(y))
    if not d > 0:
        return float("nan")
    return float(100.0 * (1.0 - np.linalg.norm(y - np.asarray(y_model, float)) / d))


def simulate_response(num: np.ndarray, den: np.ndarray, u: np.ndarray, y: np.ndarray | None = None, *,
                      initial: str = "estimate") -> np.ndarray:
    """Simulated output of ``num/den`` (ascending powers of ``z^-1``) driven by ``u``.

    Parameters
    ----------
    num, den : ndarray
        Numerator and denominator coefficients in ascending powers of ``z^-1``
        (``den[0] != 0``).
    u : ndarray, shape (N,)
        Input samples.
    y : ndarray, shape (N,), optional
        Measured output; needed for ``initial="estimate"``.
    initial : {"estimate", "zero"}
        ``"estimate"``: the initial state that best fits ``y`` (least squares over the
        whole record; module docstring). ``"zero"``: the model starts at rest.

    Returns
    -------
    ndarray, shape (N,)
        Simulated output.
    """
    if initial not in ("estimate", "zero"):
        raise ValueError(f"simulate_response: initial must be 'estimate' or 'zero', got {initial!r}")
    num = np.atleast_1d(np.asarray(num, float))
    den = np.atleast_1d(np.asarray(den, float))
    u = np.asarray(u, float)
    ys = lfilter(num, den, u)
    n = max(num.size, den.size) - 1
    if initial == "zero" or y is None or n == 0 or u.size <= n:
        return ys
    y = np.asarray(y, float)
    zero = np.zeros(u.size)
    basis = np.empty((u.size, n))
    for j in range(n):
        zi = np.zeros(n)
        zi[j] = 1.0
        basis[:, j] = lfilter(num, den, zero, zi=zi)[0]
    if not np.all(np.isfinite(basis)):  # an unstable model's free response overflows: start at rest
        return ys
    c, *_ = np.linalg.lstsq(basis, y - ys, rcond=None)
    return ys + basis @ c
