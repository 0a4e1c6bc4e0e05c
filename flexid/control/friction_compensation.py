"""Coulomb friction compensation torques (thesis 5, 8.4 eq. 8.11 and 8.12).

``T_t = T + T_c(th')``: the controller output ``T`` plus a friction-cancelling torque.

* eq. 8.11 (:func:`coulomb_compensation` with ``ramp=False``): ``0.9 F sgn(th')`` outside
  a velocity dead band ``|th'| > th'_tr``, nothing inside it (no chattering at rest);
* eq. 8.12 (``ramp=True``): inside the band a linear ramp ``0.9 F th' / th'_tr`` instead
  of zero, so the cancelling torque has no jump at the band edge.

The thesis found no improvement of 8.12 over 8.11 and kept the simpler 8.11; 0.9 (90 %
of the identified Coulomb level) leaves a margin so that the compensation never
overcompensates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexid.errors import OptionError

__all__ = ["CoulombCompensation", "coulomb_compensation"]


def coulomb_compensation(velocity: np.ndarray | float, *, F: float | np.ndarray, deadband: float | np.ndarray,
                         fraction: float = 0.9, ramp: bool = False) -> np.ndarray:
    """Coulomb friction cancelling torque [N*m], eq. 8.11 (step) or eq. 8.12 (ramp).

    Parameters
    ----------
    velocity : float or ndarray
        Motor velocity ``th'`` [rad/s]; any shape (per axis on the last axis when
        ``F`` is a vector).
    F : float or ndarray
        Identified Coulomb friction ``F_m`` [N*m] (a friction result's ``Fm<axis>``).
    deadband : float or ndarray
        Velocity threshold ``th'_tr`` [rad/s], > 0.
    fraction : float
        Part of ``F`` compensated (thesis: 0.9).
    ramp : bool
        ``False``: eq. 8.11, zero inside the dead band; ``True``: eq. 8.12, linear ramp
        ``fraction F v / th'_tr`` inside it.

    Returns
    -------
    ndarray
        Same shape as ``velocity`` (broadcast with ``F``).

    Examples
    --------
    >>> coulomb_compensation([-1.0, 0.005, 0.02], F=5.28, deadband=0.01).round(4).tolist()
    [-4.752, 0.0, 4.752]
    >>> round(coulomb_compensation(0.005, F=5.28, deadband=0.01, ramp=True).item(), 4)
    2.376
    """
    v = np.asarray(velocity, float)
    Fa = np.asarray(F, float)
    db = np.asarray(deadband, float)
    if np.any(Fa < 0) or not np.all(np.isfinite(Fa)):
        raise OptionError(f"coulomb_compensation: F must be >= 0 N*m, got {Fa.tolist()}")
    if np.any(db <= 0) or not np.all(np.isfinite(db)):
        raise OptionError(f"coulomb_compensation: deadband must be > 0 rad/s, got {db.tolist()}")
    if not 0 <= fraction <= 1:
        raise OptionError(f"coulomb_compensation: fraction must be in [0, 1], got {fraction}")
    outside = np.abs(v) > db
    level = fraction * Fa
    inside = level * v / db if ramp else np.zeros_like(v * level)
    return np.where(outside, level * np.sign(v), inside)


@dataclass(frozen=True)
class CoulombCompensation:
    """A configured compensator: ``comp(velocity)`` returns the cancelling torque [N*m].

    Attributes
    ----------
    F : tuple of float
        Coulomb levels per axis [N*m].
    deadband : tuple of float
        Velocity thresholds per axis [rad/s].
    fraction : float
        Compensated part (0.9, eq. 8.11).
    ramp : bool
        eq. 8.12 instead of eq. 8.11.
    """

    F: tuple[float, ...]
    deadband: tuple[float, ...]
    fraction: float = 0.9
    ramp: bool = False

    def __post_init__(self) -> None:
        F = tuple(float(x) for x in np.atleast_1d(self.F))
        db = tuple(float(x) for x in np.broadcast_to(np.atleast_1d(np.asarray(self.deadband, float)), (len(F),)))
        object.__setattr__(self, "F", F)
        object.__setattr__(self, "deadband", db)
        coulomb_compensation(np.zeros(len(F)), F=np.array(F), deadband=np.array(db), fraction=self.fraction)

    @classmethod
    def from_result(cls, result, *, deadband: float | tuple[float, ...], fraction: float = 0.9,
                    ramp: bool = False) -> "CoulombCompensation":
        """From a friction result: every parameter named ``F...`` (``Fm1``, ``Fm2``...) in order.

        Asymmetric results (``F..._pos``/``F..._neg``) use the mean of the two levels.
        """
        names = [n for n in result.names if n.startswith("F") and not n.startswith("Fs")]
        if not names:
            raise OptionError(f"CoulombCompensation: result '{result.name}' has no Coulomb parameter "
                              f"(has: {', '.join(result.names)})")
        pos = [n for n in names if n.endswith("_pos")]
        if pos:
            F = [0.5 * (result[n] + result[n[:-4] + "_neg"]) for n in pos]
        else:
            F = [result[n] for n in names if not n.endswith("_neg")]
        return cls(tuple(F), deadband if isinstance(deadband, tuple) else (deadband,) * len(F), fraction, ramp)

    def __call__(self, velocity: np.ndarray | float) -> np.ndarray:
        return coulomb_compensation(velocity, F=np.array(self.F) if len(self.F) > 1 else self.F[0],
                                    deadband=np.array(self.deadband) if len(self.deadband) > 1 else self.deadband[0],
                                    fraction=self.fraction, ramp=self.ramp)
