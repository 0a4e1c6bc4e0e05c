"""Motion tasks: the thesis' test motions, their references, workspace and torque checks.

* ``"one-link-6.4.3"`` (thesis 6.4.3): one motor revolution, ``2 pi`` rad (5.28 m of tip
  arc length with the 0.84 m beam) in 1.34 s, then rest. The thesis used the fifth-order
  "parabolic acceleration profile" (App. C, eq. C.2); the default here is order 9: with
  quasi-static desired states (eq. 6.11-6.12) the motor reference contains the strain,
  i.e. the acceleration, so its velocity contains the jerk, which a fifth-order profile
  steps at both ends - a 0.52 rad/s step of the motor reference at 1.34 s that stops the
  motor abruptly on its Coulomb friction and rings the beam (the argument of 5.4.3 for
  flexible joints applies to the tip-tracking one-link law as well).
* ``"one-link-6.4.3-poly5"``: the same motion with the thesis' own fifth-order profile.
* ``"two-link-line"`` (thesis 8.5): a 0.858 m straight line in the x-y plane in 1.0 s,
  starting with the arm almost completely extended, timed by a ninth-order profile
  (8.4.2: order 9 so that the snap, which the motor reference needs, is continuous);
  link angles through inverse kinematics (App. C).

Seed inconsistency: 6.4.3 quotes 8.0 m/s and 24.2 m/s^2 as the peaks of the 5.28 m /
1.34 s motion; a fifth-order (parabolic-acceleration) profile gives 7.39 m/s and
17.0 m/s^2 (peak factors 1.875 and 5.774). The task keeps distance and duration.
The thesis does not give the line's end points; the defaults below start at 0.99 of the
reach (``|p0| = 1.054 m`` for ``l1 + l2 = 1.065 m``) and stay inside the torque limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flexid.errors import NotFoundError, OptionError
from flexid.signals.trajectories import PolyTrajectory, line_profile, poly5, poly9

__all__ = ["Task", "LinkReference", "TASKS", "get_task", "one_link_task", "two_link_line_task",
           "link_reference", "check_workspace"]


@dataclass(frozen=True)
class Task:
    """A point-to-point motion to validate a controller on.

    Attributes
    ----------
    name : str
    plant : str
        Setup the task is for.
    kind : {"joint", "line"}
        ``joint``: the motor angle [rad] goes from ``start`` to ``end``; ``line``: the
        tip [m] moves on a straight line from ``start`` to ``end`` (x, y).
    start, end : tuple of float
    T : float
        Motion duration [s].
    settle : float
        Time simulated after the motion [s].
    order : {5, 9}
        Polynomial profile order.
    elbow : int
        Inverse-kinematics branch (``line`` only), sign of ``theta_l2``.
    tolerance : float
        Settling tolerance of the tip [m].
    residual_after : float, optional
        Time after ``T`` [s] from which the remaining tip oscillation is measured
        (``residual_oscillation_m`` of the closed-loop validation); thesis 6.4.3: 0.86 s.
    """

    name: str
    plant: str
    kind: str
    start: tuple[float, ...]
    end: tuple[float, ...]
    T: float
    settle: float
    order: int = 5
    elbow: int = 1
    tolerance: float = 0.5e-3
    residual_after: float | None = None
    description: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        if self.kind not in ("joint", "line"):
            raise OptionError(f"task '{self.name}': kind must be 'joint' or 'line', got {self.kind!r}")
        if not (self.T > 0 and math.isfinite(self.T)):
            raise OptionError(f"task '{self.name}': duration T must be > 0 s, got {self.T}")
        if not self.settle >= 0:
            raise OptionError(f"task '{self.name}': settle must be >= 0 s, got {self.settle}")
        object.__setattr__(self, "start", tuple(float(v) for v in np.atleast_1d(self.start)))
        object.__setattr__(self, "end", tuple(float(v) for v in np.atleast_1d(self.end)))

    @property
    def duration(self) -> float:
        """Simulated time [s]: motion plus settling."""
        return self.T + self.settle

    def n_samples(self, dt: float) -> int:
        return int(round(self.duration / dt)) + 1

    def profile(self) -> PolyTrajectory:
        """The timed motion (motor angle [rad] or tip position [m])."""
        if self.kind == "line":
            return line_profile(np.array(self.start), np.array(self.end), self.T, order=self.order)
        a = np.array(self.start)
        b = np.array(self.end)
        a = a[0] if a.size == 1 else a
        b = b[0] if b.size == 1 else b
        return (poly5 if self.order == 5 else poly9)(a, b, self.T)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "plant": self.plant, "kind": self.kind, "start": list(self.start),
                "end": list(self.end), "T_s": self.T, "settle_s": self.settle, "order": self.order,
                "elbow": self.elbow, "tolerance_m": self.tolerance, "residual_after_s": self.residual_after,
                "description": self.description}


def one_link_task(*, revolutions: float = 1.0, T: float = 1.34, settle: float = 2.66, order: int = 9) -> Task:
    """Thesis 6.4.3: ``revolutions`` motor turns (1 = 5.28 m of tip arc) in ``T`` s.

    ``order=9`` by default (see the module docstring); ``order=5`` is the thesis' profile
    (task ``"one-link-6.4.3-poly5"``). The remaining oscillation is measured from 0.86 s
    after the motion, where 6.4.3 bounds it by 0.1 mm.
    """
    name = "one-link-6.4.3" if order == 9 else f"one-link-6.4.3-poly{order}"
    return Task(name, "one-link-beam", "joint", (0.0,), (2 * math.pi * revolutions,), T, settle, order,
                tolerance=0.5e-3, residual_after=0.86,
                description=f"thesis 6.4.3: 5.28 m (one motor revolution) in 1.34 s, order-{order} profile")


#: default line: 0.858 m long, from 0.99 of the reach
_P0 = (1.02, -0.27)
_DIR = np.array([-0.60, 0.80])


def two_link_line_task(*, p0: tuple[float, float] = _P0, p1: tuple[float, float] | None = None,
                       T: float = 1.0, settle: float = 3.0, order: int = 9, elbow: int = 1) -> Task:
    """Thesis 8.5: 0.858 m straight line in 1.0 s (order 9); tolerance 2 mm, the error the thesis reports
    for generalized decoupling after 1.3 s (fig. 8.7), not a bound it puts on the maximum error."""
    if p1 is None:
        p1 = tuple(float(v) for v in np.asarray(p0) + 0.858 * _DIR)
    return Task("two-link-line", "two-link-flexible-joint", "line", p0, p1, T, settle, order, elbow, 2e-3,
                "thesis 8.5: 0.858 m straight line in 1.0 s from an almost extended arm")


TASKS = {"one-link-6.4.3": one_link_task, "one-link-6.4.3-poly5": lambda: one_link_task(order=5),
         "two-link-line": two_link_line_task}


def get_task(name: str | Task) -> Task:
    """A task by name (:data:`TASKS`) or the task itself."""
    if isinstance(name, Task):
        return name
    if name not in TASKS:
        raise NotFoundError(f"get_task: unknown task '{name}' (has: {', '.join(TASKS)})")
    return TASKS[name]()


@dataclass(frozen=True, eq=False)
class LinkReference:
    """Desired link motion of a ``line`` task on a sample grid.

    Attributes
    ----------
    t : ndarray, shape (N,)
    theta : ndarray, shape (5, 2, N)
        ``theta[j]`` is the j-th time derivative of ``[theta_l1, theta_l2]`` [rad/s^j].
    tip : ndarray, shape (2, N)
        Desired tip position [m].
    tangent : ndarray, shape (2,)
        Unit vector along the line.
    """

    t: np.ndarray
    theta: np.ndarray
    tip: np.ndarray
    tangent: np.ndarray


def _ik(task: Task, l1: float, l2: float, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from flexid.plants.kinematics import planar_inverse_kinematics

    t1, t2 = planar_inverse_kinematics(x, y, l1, l2, elbow=task.elbow, who=f"task '{task.name}'")
    t1 = np.unwrap(t1)
    return t1, t2


def check_workspace(task: Task, l1: float, l2: float, *, margin: float = 0.005) -> None:
    """Raise OptionError naming the task if the path leaves the reachable annulus (with ``margin`` [m])."""
    if task.kind != "line":
        return
    s = np.linspace(0.0, 1.0, 401)
    p = np.outer(1 - s, task.start) + np.outer(s, task.end)
    r = np.hypot(p[:, 0], p[:, 1])
    lo, hi = abs(l1 - l2) + margin, l1 + l2 - margin
    bad = (r > hi) | (r < lo)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise OptionError(f"task '{task.name}': the line passes through ({p[i, 0]:.4f}, {p[i, 1]:.4f}) m at "
                          f"distance {r[i]:.4f} m, outside the workspace [{lo:.3f}, {hi:.3f}] m "
                          f"(l1 = {l1} m, l2 = {l2} m, margin {margin} m to the singular boundary)")


def link_reference(task: Task, l1: float, l2: float, dt: float, n_samples: int, *, t0: float = 0.0) -> LinkReference:
    """Link angles and their derivatives 0..4 for a ``line`` task (inverse kinematics, App. C).

    The angles are computed on a fine grid (1 kHz or finer) and interpolated by a degree-9
    spline, whose derivatives give velocity to snap; after ``T`` the arm rests. The grid
    is ``t0 + k dt`` (``t0 = dt/2`` gives the mid-sample values a zero-order hold needs).
    """
    from scipy.interpolate import make_interp_spline

    if task.kind != "line":
        raise OptionError(f"link_reference: task '{task.name}' is a '{task.kind}' task, not a Cartesian line")
    check_workspace(task, l1, l2, margin=0.0)
    prof = task.profile()
    nf = max(1001, int(task.T * 2000) + 1)
    tf = np.linspace(0.0, task.T, nf)
    p = prof.position(tf)
    t1, t2 = _ik(task, l1, l2, p[:, 0], p[:, 1])
    spl = make_interp_spline(tf, np.vstack([t1, t2]).T, k=9)
    t = t0 + np.arange(n_samples) * dt
    tc = np.clip(t, 0.0, task.T)
    theta = np.empty((5, 2, n_samples))
    for j in range(5):
        v = (spl.derivative(j)(tc) if j else spl(tc)).T
        if j:
            v = np.where((t > task.T) | (t <= 0.0), 0.0, v)
        theta[j] = v
    tip = prof.position(t).T
    d = np.asarray(task.end) - np.asarray(task.start)
    return LinkReference(t, theta, tip, d / np.linalg.norm(d))
