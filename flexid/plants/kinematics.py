"""Planar two-link kinematics: the one inverse kinematics of flexid.

The two-link robot of thesis ch. 8, the SCARA of Farah et al. (eq. 1) and the Cartesian
line tasks of ``flexid.control.tasks`` all have two revolute joints in a plane, with
link lengths ``l1`` and ``l2``:

    x = l1 cos q1 + l2 cos(q1 + q2),   y = l1 sin q1 + l2 sin(q1 + q2)

and the inverse ``cos q2 = (x^2 + y^2 - l1^2 - l2^2) / (2 l1 l2)``, ``q2 = elbow *
arccos(.)``, ``q1 = atan2(y, x) - atan2(l2 sin q2, l1 + l2 cos q2)``.
"""

from __future__ import annotations

import numpy as np

from flexid.errors import OptionError

__all__ = ["planar_inverse_kinematics"]


def planar_inverse_kinematics(x: float | np.ndarray, y: float | np.ndarray, l1: float, l2: float, *,
                              elbow: int, who: str) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles ``(q1, q2)`` [rad] that put the tip of a planar two-link arm at ``(x, y)``.

    Parameters
    ----------
    x, y : float or ndarray
        Tip position [m], same shape.
    l1, l2 : float
        Link lengths [m].
    elbow : {1, -1}
        Sign of ``q2`` (which of the two solutions).
    who : str
        Start of the error message (the plant or task).

    Returns
    -------
    q1, q2 : ndarray
        ``q2`` in [-pi, pi]; ``q1`` as ``atan2 - atan2`` (in (-2 pi, 2 pi), not wrapped:
        a plant wraps it, a path unwraps it).

    Raises
    ------
    OptionError
        A bad ``elbow``, or a point outside the annulus ``|l1 - l2| <= r <= l1 + l2``
        (the message gives the first such point and the workspace).
    """
    if elbow not in (1, -1):
        raise OptionError(f"{who}: elbow must be 1 or -1 (the sign of q2), got {elbow!r}")
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    r2 = x * x + y * y
    c2 = (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    bad = (c2 > 1.0 + 1e-12) | (c2 < -1.0 - 1e-12)
    if np.any(bad):
        i = np.unravel_index(int(np.argmax(bad)), np.shape(bad)) if np.ndim(bad) else ()
        xi, yi = float(np.broadcast_to(x, np.shape(bad))[i]), float(np.broadcast_to(y, np.shape(bad))[i])
        raise OptionError(f"{who}: tip point ({xi:.4f}, {yi:.4f}) m at distance {np.hypot(xi, yi):.4f} m is out of "
                          f"reach, outside the workspace [{abs(l1 - l2):.4f}, {l1 + l2:.4f}] m of the arm "
                          f"(l1 = {l1:g} m, l2 = {l2:g} m)")
    q2 = float(elbow) * np.arccos(np.clip(c2, -1.0, 1.0))
    q1 = np.arctan2(y, x) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
    return q1, q2
