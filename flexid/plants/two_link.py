"""Two-link planar robot with a flexible first joint (thesis ch. 8, eq. 8.1-8.3, Table 8.1).

Two beams (0.499 m and 0.566 m) driven by direct-drive motors in the horizontal plane
(no gravity); beam 1 is connected to motor 1 by springs (the flexible joint), beam 2 is
mounted directly on motor 2 (``theta_l2`` = motor-2 position, measured relative to
beam 1). Generalized coordinates ``q = [theta_m1, theta_l1, theta_l2]``. Lagrange's
equations (thesis eq. 8.1-8.3, with the erratum below):

    Im1 theta_m1'' + Tf1 - Kj1 (theta_l1 - theta_m1) = T1                           (8.1)

    (A2 + Ac cos theta_l2) theta_l1'' + A2 theta_l2''
        + Ac theta_l1'^2 sin theta_l2 + Tf2 = T2                                      (8.2)

    (A1 + 2 Ac cos theta_l2) theta_l1'' + (A2 + Ac cos theta_l2) theta_l2''
        - 2 Ac theta_l1' theta_l2' sin theta_l2 - Ac theta_l2'^2 sin theta_l2
        + Kj1 (theta_l1 - theta_m1) = 0                                               (8.3)

    Tf1 = Cm1 theta_m1' + Fm1 sgn(theta_m1'),  Tf2 = Cm2 theta_l2' + Fm2 sgn(theta_l2')   (8.5, 8.6)

Erratum: the printed eq. 8.2 and 8.3 have ``Ac theta_l1''^2 sin`` and ``-Ac theta_l2''^2
sin`` (accelerations squared); they are velocities squared, as in eq. 8.7 and as
Lagrange's equations with the kinetic energy
``Im1/2 theta_m1'^2 + A11/2 theta_l1'^2 + A12 theta_l1' theta_l2' + A2/2 theta_l2'^2``
(``A11 = A1 + 2 Ac cos theta_l2``, ``A12 = A2 + Ac cos theta_l2``) give.

The first (only) flexible mode: with ``J`` the inertia beam 1 carries about joint 1,

* motor 2 free (T2 = 0): ``J = m_cc/A2 = A1 - A2 - Ac^2 cos^2 theta_l2 / A2``;
* motor 2 held (theta_l2 clamped): ``J = A11 = A1 + 2 Ac cos theta_l2``;

the resonance is ``sqrt(Kj1 (1/Im1 + 1/J))/(2 pi)`` and the anti-resonance of the
collocated ``torque1 -> theta_m1`` (motor 1 held) is ``sqrt(Kj1/J)/(2 pi)``.

With Table 8.1's identified values and motor 2 free the resonance runs from 4.64 Hz
(theta_l2 = +-pi/2) to 4.82 Hz (theta_l2 = 0 or pi), the "4.6 Hz to 4.8 Hz as a function
of the position of the second link" of 8.2. (With motor 2 held it would run from 4.43 Hz
to 4.81 Hz; with the analytical column, motor 2 free, from 4.78 Hz to 4.91 Hz.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar, Mapping, Sequence

import numpy as np

from flexid.errors import OptionError
from flexid.plants.base import Equilibrium, Plant, SignalSpec, register

__all__ = ["TwoLinkParams", "TwoLinkFlexibleJoint"]

_T81 = "Table 8.1 (identified)"


@dataclass(frozen=True)
class TwoLinkParams:
    """Parameters of the two-link robot with a flexible first joint (thesis eq. 8.1-8.6).

    Defaults are Table 8.1's identified values; :meth:`TwoLinkFlexibleJoint.nominal`
    gives its analytical column.

    Attributes
    ----------
    Im1 : float
        Rotor inertia of motor 1 [kg m^2].
    Cm1, Cm2 : float
        Viscous friction of motor 1 and 2 [N m s/rad] (Table 8.1 prints kg m^2/s).
    Fm1, Fm2 : float
        Coulomb friction of motor 1 and 2 [N m] (eq. 8.5, 8.6).
    Kj1 : float
        Spring constant of joint 1 [N m/rad].
    A1 : float
        ``Ib1 + Ib2 + Im2 + Ip + (mb2 + mm2 + mp) l1^2 + mp l2^2`` [kg m^2].
    A2 : float
        ``Im2 + Ib2 + Ip + mp l2^2``: total inertia 2 [kg m^2].
    Ac : float
        ``l1 l2 (mb2/2 + mp)``: coupling inertia [kg m^2].
    l1, l2 : float
        Beam lengths [m] (8.2), for the tip kinematics.
    """

    Im1: float = field(default=1.936, metadata={"units": "kg*m^2", "source": _T81})
    Cm1: float = field(default=1.4, metadata={"units": "N*m*s/rad", "source": _T81})
    Fm1: float = field(default=5.28, metadata={"units": "N*m", "source": _T81})
    Cm2: float = field(default=0.4, metadata={"units": "N*m*s/rad", "source": _T81})
    Fm2: float = field(default=1.37, metadata={"units": "N*m", "source": _T81})
    Kj1: float = field(default=1223.0, metadata={"units": "N*m/rad", "source": _T81})
    A2: float = field(default=0.853, metadata={"units": "kg*m^2", "source": _T81})
    A1: float = field(default=6.42, metadata={"units": "kg*m^2", "source": _T81})
    Ac: float = field(default=1.05, metadata={"units": "kg*m^2", "source": _T81})
    l1: float = field(default=0.499, metadata={"units": "m", "source": "8.2 (length of the first beam)"})
    l2: float = field(default=0.566, metadata={"units": "m", "source": "8.2 (length of the second beam)"})


#: Table 8.1, analytical column ("given characteristics of motors and springs and ...
#: geometrical properties"); the friction coefficients have no analytical value.
_NOMINAL = {"Im1": (1.6, "kg*m^2"), "Kj1": (1150.0, "N*m/rad"), "A2": (0.915, "kg*m^2"),
            "A1": (7.17, "kg*m^2"), "Ac": (1.085, "kg*m^2")}


@register
class TwoLinkFlexibleJoint(Plant):
    """Two-link robot with a flexible first joint, thesis ch. 8 (see the module docstring).

    Coordinates ``theta_m1, theta_l1, theta_l2`` [rad]; inputs ``torque1`` (motor 1, acts
    on theta_m1) and ``torque2`` (motor 2, acts on theta_l2) [N m]. Outputs: the encoders
    ``theta_m1`` and ``theta_l2`` [rad], the LVDT deflection ``q_j1 = theta_l1 - theta_m1``
    [rad], and ``theta_l1 = theta_m1 + q_j1`` [rad] (derived, no sensor of its own).

    Examples
    --------
    >>> from flexid.plants import get_plant
    >>> robot = get_plant("two-link-flexible-joint")
    >>> round(float(robot.resonance_hz(0.0)), 2), round(float(robot.resonance_hz(1.5708)), 2)
    (4.82, 4.64)
    """

    name: ClassVar[str] = "two-link-flexible-joint"
    aliases = ("two-link",)
    datasets = ("two_link",)
    friction_params = ("Fm1", "Fm2")
    regressor_module = "flexid.plants.regressors.two_link"
    params_type: ClassVar[type] = TwoLinkParams
    coordinates: ClassVar[tuple[str, ...]] = ("theta_m1", "theta_l1", "theta_l2")
    inputs: ClassVar[tuple[str, ...]] = ("torque1", "torque2")
    reference: ClassVar[str] = "Adams 1992, ch. 8 (eq. 8.1-8.7, Table 8.1)"

    #: motor-1 encoder resolution [rad]: 1024000 pulses/rev (8.2)
    encoder1_resolution: ClassVar[float] = 2 * math.pi / 1024000
    #: motor-2 encoder resolution [rad]: 655360 pulses/rev (8.2)
    encoder2_resolution: ClassVar[float] = 2 * math.pi / 655360
    #: LVDT + bridge + A/D calibration [rad per bit] (8.2)
    lvdt_resolution: ClassVar[float] = 4.071e-5
    #: maximum motor torques [N m] (8.2)
    max_torque1: ClassVar[float] = 200.0
    max_torque2: ClassVar[float] = 45.0

    def __init__(self, params: TwoLinkParams | None = None) -> None:
        super().__init__(params)
        p = self.params
        for nm in ("Im1", "Kj1", "A1", "A2", "l1", "l2"):
            if not getattr(p, nm) > 0:
                raise OptionError(f"plant '{self.name}': parameter {nm} must be > 0, got {getattr(p, nm)}")
        for nm in ("Cm1", "Cm2", "Fm1", "Fm2"):
            if getattr(p, nm) < 0:
                raise OptionError(f"plant '{self.name}': parameter {nm} must be >= 0, got {getattr(p, nm)}")
        if not p.A2 * (p.A1 - p.A2) > p.Ac**2:
            raise OptionError(f"plant '{self.name}': the link mass matrix must be positive definite, "
                              f"i.e. A2 (A1 - A2) > Ac^2; got A1={p.A1}, A2={p.A2}, Ac={p.Ac}")
        self._F = np.array([p.Fm1, 0.0, p.Fm2])
        self._B = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(theta_l2) = [[Im1, 0, 0], [0, A11, A12], [0, A12, A2]], shape (3, 3) [kg m^2]."""
        p = self.params
        c = math.cos(float(q[2]))
        a12 = p.A2 + p.Ac * c
        return np.array([[p.Im1, 0.0, 0.0], [0.0, p.A1 + 2 * p.Ac * c, a12], [0.0, a12, p.A2]])

    def smooth_forces(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """h(q, q'), shape (3,) or (3, N) [N m]: viscous friction, spring, Coriolis/centrifugal.

        ``h = [Cm1 theta_m1' - Kj1 q_j1,
               -Ac sin theta_l2 (2 theta_l1' theta_l2' + theta_l2'^2) + Kj1 q_j1,
               Ac sin theta_l2 theta_l1'^2 + Cm2 theta_l2']`` with ``q_j1 = theta_l1 - theta_m1``.
        """
        p = self.params
        s = p.Ac * np.sin(q[2])
        spring = p.Kj1 * (q[1] - q[0])
        return np.array([p.Cm1 * qd[0] - spring,
                         -s * (2.0 * qd[1] * qd[2] + qd[2] * qd[2]) + spring,
                         s * qd[1] * qd[1] + p.Cm2 * qd[2]])

    def coulomb(self) -> np.ndarray:
        """[Fm1, 0, Fm2] [N m] (eq. 8.5, 8.6)."""
        return self._F.copy()

    def input_matrix(self) -> np.ndarray:
        """B: torque1 acts on theta_m1, torque2 on theta_l2, shape (3, 2)."""
        return self._B.copy()

    def accelerations(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray,
                      coulomb_sign: np.ndarray | None = None) -> np.ndarray:
        """q'' in closed form (motor 1 decoupled, then a 2x2 solve for the links), shape (3,)."""
        p = self.params
        th2 = float(q[2])
        w0, w1, w2 = float(qd[0]), float(qd[1]), float(qd[2])
        if coulomb_sign is None:
            s0, s2 = math.copysign(1.0, w0) if w0 else 0.0, math.copysign(1.0, w2) if w2 else 0.0
        else:
            s0, s2 = float(coulomb_sign[0]), float(coulomb_sign[2])
        c, sn = math.cos(th2), p.Ac * math.sin(th2)
        spring = p.Kj1 * (float(q[1]) - float(q[0]))
        r0 = float(u[0]) - p.Cm1 * w0 + spring - p.Fm1 * s0
        r1 = sn * (2.0 * w1 * w2 + w2 * w2) - spring
        r2 = float(u[1]) - sn * w1 * w1 - p.Cm2 * w2 - p.Fm2 * s2
        a11 = p.A1 + 2.0 * p.Ac * c
        a12 = p.A2 + p.Ac * c
        mcc = p.A2 * a11 - a12 * a12
        return np.array([r0 / p.Im1, (p.A2 * r1 - a12 * r2) / mcc, (a11 * r2 - a12 * r1) / mcc])

    def energy(self, q: np.ndarray, qd: np.ndarray) -> float:
        """Kinetic plus spring energy [J] at one state (``q``, ``qd`` shape (3,))."""
        M = self.mass_matrix(q)
        return float(0.5 * qd @ M @ qd + 0.5 * self.params.Kj1 * (q[1] - q[0]) ** 2)

    # ------------------------------------------------------------------ equilibria
    def pose_names(self) -> tuple[str, ...]:
        return ("theta_l1", "theta_l2")

    def equilibrium(self, pose: Sequence[float] | None = None) -> Equilibrium:
        """Rest with the links at ``pose = [theta_l1, theta_l2]`` [rad]: no deflection, no torque."""
        if pose is None:
            pose = self.default_pose()
        pose = np.atleast_1d(np.asarray(pose, float))
        if pose.shape != (2,):
            raise OptionError(f"plant '{self.name}': pose must list theta_l1, theta_l2 [rad], got {pose.tolist()}")
        return Equilibrium(q=np.array([pose[0], pose[0], pose[1]]), u=np.zeros(2))

    # ------------------------------------------------------------------ sensors
    def signal_specs(self) -> tuple[SignalSpec, ...]:
        return (
            SignalSpec("torque1", "N*m", "torque", "input", 1, None, "motor-1 torque (max 200 N m)"),
            SignalSpec("torque2", "N*m", "torque", "input", 2, None, "motor-2 torque (max 45 N m)"),
            SignalSpec("theta_m1", "rad", "angle", "output", 1, self.encoder1_resolution,
                       "motor-1 encoder, 1024000 pulses/rev"),
            SignalSpec("theta_l1", "rad", "angle", "output", 1, None,
                       "beam-1 angle, derived as theta_m1 + q_j1 (no sensor of its own)"),
            SignalSpec("theta_l2", "rad", "angle", "output", 2, self.encoder2_resolution,
                       "beam-2 angle relative to beam 1 = motor-2 encoder, 655360 pulses/rev"),
            SignalSpec("q_j1", "rad", "deflection", "output", 1, self.lvdt_resolution,
                       "joint-1 spring deflection theta_l1 - theta_m1, LVDT, 4.071e-5 rad/bit"),
        )

    def measure(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, u: np.ndarray) -> dict[str, np.ndarray]:
        q = np.asarray(q, float).reshape(3, -1)
        return {"theta_m1": q[0].copy(), "theta_l1": q[1].copy(), "theta_l2": q[2].copy(), "q_j1": q[1] - q[0]}

    # ------------------------------------------------------------------ analytical modes
    def _link1_inertia(self, theta_l2: float | np.ndarray, link2_clamped: bool) -> np.ndarray:
        p = self.params
        c = np.cos(np.asarray(theta_l2, float))
        if link2_clamped:
            return p.A1 + 2 * p.Ac * c
        return p.A1 - p.A2 - p.Ac**2 * c**2 / p.A2

    def resonance_hz(self, theta_l2: float | np.ndarray, *, link2_clamped: bool = False) -> np.ndarray:
        """Undamped first resonance [Hz] at ``theta_l2`` [rad]: ``sqrt(Kj1 (1/Im1 + 1/J))/(2 pi)``.

        ``J = A1 - A2 - Ac^2 cos^2(theta_l2)/A2`` with motor 2 free, ``A1 + 2 Ac cos(theta_l2)``
        with it clamped (see the module docstring). Shape like ``theta_l2``.
        """
        J = self._link1_inertia(theta_l2, link2_clamped)
        return np.sqrt(self.params.Kj1 * (1.0 / self.params.Im1 + 1.0 / J)) / (2 * np.pi)

    def antiresonance_hz(self, theta_l2: float | np.ndarray, *, link2_clamped: bool = False) -> np.ndarray:
        """Undamped anti-resonance [Hz] of ``torque1 -> theta_m1``: ``sqrt(Kj1/J)/(2 pi)``."""
        J = self._link1_inertia(theta_l2, link2_clamped)
        return np.sqrt(self.params.Kj1 / J) / (2 * np.pi)

    # ------------------------------------------------------------------ kinematics
    def forward_kinematics(self, theta_l1: float | np.ndarray,
                           theta_l2: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tip position ``(x, y)`` [m] of beam 2 for link angles [rad] (``theta_l2`` relative).

        ``x = l1 cos theta_l1 + l2 cos(theta_l1 + theta_l2)``, ``y`` likewise with sin.
        """
        t1 = np.asarray(theta_l1, float)
        t12 = t1 + np.asarray(theta_l2, float)
        p = self.params
        return p.l1 * np.cos(t1) + p.l2 * np.cos(t12), p.l1 * np.sin(t1) + p.l2 * np.sin(t12)

    def inverse_kinematics(self, x: float | np.ndarray, y: float | np.ndarray, *,
                           elbow: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Link angles ``(theta_l1, theta_l2)`` [rad] that put the tip at ``(x, y)`` [m].

        Parameters
        ----------
        x, y : float or ndarray
            Tip position [m], same shape.
        elbow : {1, -1}
            Sign of ``theta_l2`` (the two solutions), +1 for ``theta_l2`` in [0, pi].

        Raises
        ------
        OptionError
            If ``elbow`` is not +-1 or a point is outside the annulus
            ``|l1 - l2| <= r <= l1 + l2``.
        """
        from flexid.plants.kinematics import planar_inverse_kinematics

        p = self.params
        t1, t2 = planar_inverse_kinematics(x, y, p.l1, p.l2, elbow=elbow,
                                           who="two-link-flexible-joint: inverse kinematics")
        t1 = (t1 + np.pi) % (2 * np.pi) - np.pi
        return t1, t2

    # ------------------------------------------------------------------ truth
    def nominal(self) -> Mapping[str, tuple[float, str]]:
        """Table 8.1's analytical column ``{name: (value, units)}`` (no friction values)."""
        return dict(_NOMINAL)

    def default_sample_rate(self) -> float:
        """100 Hz (thesis 8.3: identification and control)."""
        return 100.0
