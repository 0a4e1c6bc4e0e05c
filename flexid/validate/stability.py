"""The largest dominant-pole frequency a one-link design keeps stable on a plant (thesis 6.4.2).

Thesis 6.4.2: "The controller becomes unstable if the dominant poles are larger than
8 Hz." :func:`dominant_pole_limit` finds that frequency for flexid's design rule
(:func:`flexid.control.linear.design_state_feedback`, ``f_dominant``) on a simulated
plant: it designs at a frequency, linearises the sampled loop on the plant at the final
pose (:func:`flexid.validate.closed_loop.closed_loop_poles`: friction off, the law's
linear part, the estimator and the measurement filter in the loop) and bisects on
"largest closed-loop eigenvalue modulus < 1". On the identified model the design is
stable by construction at any frequency; on the plant it is not, because the model
leaves out what the plant has (the second beam mode, the friction's effect on the
identified damping).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from flexid.errors import OptionError
from flexid.results import NoDiagnostics, Result

__all__ = ["dominant_pole_limit", "DominantPoleLimitResult"]


@dataclass(frozen=True, eq=False, repr=False)
class DominantPoleLimitResult(Result):
    """Result of :func:`dominant_pole_limit` (method ``"validate.dominant_pole_limit"``): ``fit``
    the limit and the moduli, ``arrays`` ``f_hz`` and ``modulus``; no diagnostics
    (:class:`~flexid.results.NoDiagnostics`)."""

    diagnostics_type = NoDiagnostics


def dominant_pole_limit(model: Any, plant: Any, task: Any, *, h2: Any = None, f_lo: float = 2.0,
                        f_hi: float = 15.0, tol_hz: float = 0.05, design_options: dict | None = None) -> Result:
    """Bisect the dominant-pole frequency [Hz] at which the loop on ``plant`` turns unstable.

    Parameters
    ----------
    model : Result
        The one-link model (series H1 + H2, or H1 with ``h2``).
    plant : Plant
        The simulated plant the loop is closed on.
    task : str or Task
        A one-link joint task (sets the final pose and the runtime).
    h2 : Result, optional
    f_lo, f_hi : float
        Search interval [Hz], ``0 < f_lo < f_hi`` below Nyquist.
    tol_hz : float
        Width of the final bracket [Hz], > 0.
    design_options : dict, optional
        Further options of :func:`flexid.control.linear.design_state_feedback` (not
        ``f_dominant``).

    Returns
    -------
    Result
        ``method = "validate.dominant_pole_limit"``; ``fit``: ``limit_hz`` (the largest
        stable frequency found, None if ``f_lo`` is already unstable; ``f_hi`` if nothing
        in the interval is), ``modulus_at_lo``, ``modulus_at_hi`` (largest closed-loop
        eigenvalue moduli at the interval ends), ``stable_at_lo``.
    """
    from flexid.control.linear import design_state_feedback
    from flexid.validate.closed_loop import closed_loop_poles

    opts = dict(design_options or {})
    if "f_dominant" in opts:
        raise OptionError("dominant_pole_limit: design_options must not set f_dominant (it is searched)")
    if not (0 < f_lo < f_hi):
        raise OptionError(f"dominant_pole_limit: need 0 < f_lo < f_hi, got f_lo = {f_lo}, f_hi = {f_hi}")
    if not tol_hz > 0:
        raise OptionError(f"dominant_pole_limit: tol_hz must be > 0 Hz, got {tol_hz}")
    tested: list[tuple[float, float]] = []

    def modulus(f: float) -> float:
        c = design_state_feedback(model, h2, f_dominant=f, **opts)
        m = float(np.max(np.abs(closed_loop_poles(c, plant, task))))
        tested.append((f, m))
        return m

    m_lo, m_hi = modulus(f_lo), modulus(f_hi)
    if m_lo >= 1.0:
        limit = None
    elif m_hi < 1.0:
        limit = f_hi
    else:
        lo, hi = f_lo, f_hi
        while hi - lo > tol_hz:
            mid = 0.5 * (lo + hi)
            if modulus(mid) < 1.0:
                lo = mid
            else:
                hi = mid
        limit = lo
    warnings = []
    if limit is None:
        warnings.append(f"the loop is already unstable on the plant at f_lo = {f_lo} Hz (largest |z| = {m_lo:.4f})")
    elif limit == f_hi:
        warnings.append(f"the loop is stable on the plant over the whole interval up to {f_hi} Hz")
    tested.sort()
    return DominantPoleLimitResult(method="validate.dominant_pole_limit", name="dominant_pole_limit",
                  fit={"limit_hz": limit, "modulus_at_lo": m_lo, "modulus_at_hi": m_hi, "stable_at_lo": m_lo < 1.0},
                  arrays={"f_hz": np.array([f for f, _ in tested]), "modulus": np.array([m for _, m in tested])},
                  settings={"plant": plant.name, "task": getattr(task, "name", task), "f_lo": f_lo, "f_hi": f_hi,
                            "tol_hz": tol_hz, "design_options": {k: v for k, v in opts.items() if k != "friction"}},
                  warnings=tuple(warnings), inputs=tuple(getattr(model, "inputs", ())))
