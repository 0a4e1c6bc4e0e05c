"""Adept Cobra S600 SCARA, first two axes with flexible joints (Farah et al. 2021).

Coordinates ``q = [theta_m1, theta_m2, q1, q2]``: the motor-side angles and the link
angles, all in rad and all on the *link side* of the gearbox (Farah eq. 3 writes the
spring as ``K (q - q_e)`` with no reduction ratio, i.e. the motor angle ``q`` of the
paper is already divided by the ratio). The paper's ``q`` (motor) is ``theta_m`` here
and its ``q_e`` (link) is ``q1, q2``. Inputs: the joint-level motor torques ``torque1``,
``torque2`` [N*m] (Farah's Gamma_m, measured as current times K_j, eq. 5). The arm
moves in the horizontal plane: no gravity.

Equations of motion (Farah eq. 2 and 3, written as M q'' + h + F sgn = B u)::

    Jm theta_m'' + k (theta_m - q) + c (theta_m' - q') + Fv theta_m' + Fs sgn(theta_m') = Gamma_m
    A(q) q'' + C(q, q') q' + k (q - theta_m) + c (q' - theta_m') = 0

    A11 = m1 Lc1^2 + m2 (L1^2 + Lc2^2 + 2 L1 Lc2 cos q2) + I1 + I2
    A12 = m2 (Lc2^2 + L1 Lc2 cos q2) + I2,   A22 = m2 Lc2^2 + I2
    C q' = m2 L1 Lc2 sin q2 [-(2 q1' q2' + q2'^2), q1'^2]

Deviations from the printed text:

* Farah eq. 2 prints ``Lc1`` in the coupling terms (``2 L1 m2 Lc1 cos q2``...); the
  two-link Lagrangian has ``Lc2`` (``2 m2 L1 Lc2 cos q2``), used here.
* The identified L2 is printed as "L1 = 275.019 mm" (sec. 2.3).
* Table 2 gives the inertias in "N m^2"; they are kg*m^2, about the centres of mass.
* Eq. 3 has no motor-side inertia (the motor side is massless, which makes the model
  differential-algebraic; the authors' Adams model added 0.15 kg segments for that).
  A small reflected rotor inertia ``Jm1``, ``Jm2`` (assumed 0.02 kg*m^2, not in the
  paper) keeps M positive definite; the modal analysis of eq. 4 corresponds to clamped
  motors and does not depend on it.
* Table 3's initial end-effector position (Px = 0.324489, Py = 0.275019 m for
  q = (pi/2, -pi/2)) has x and y swapped with respect to eq. 1, which gives
  (0.275019, 0.324489) m; the desired position of Table 3 agrees with eq. 1.

Defaults: Table 2 (dynamic parameters, stiffnesses), sec. 2.3 (lengths), sec. 2.4.3
(damping). Table 2's parameters do not reproduce Table 1's frequencies at every pose
(see :meth:`ScaraS600.modal_frequencies`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import scipy.linalg

from flexid.errors import OptionError
from flexid.plants.base import Equilibrium, Plant, RotorDynamics, SignalSpec, register

__all__ = ["ScaraS600Params", "ScaraS600", "TABLE_1", "modal_damping"]

#: Farah Table 1, modal analysis: {q2 [deg]: ((f1, f2) [Hz], (zeta1, zeta2) or None)}.
TABLE_1: dict[float, tuple[tuple[float, float], tuple[float, float] | None]] = {
    0.0: ((20.33, 81.96), (0.0951, 0.0218)),
    45.0: ((24.0, 80.0), None),
    90.0: ((31.98, 75.01), None),
}


def _f(default: float, units: str, source: str) -> float:
    return field(default=default, metadata={"units": units, "source": source})


@dataclass(frozen=True)
class ScaraS600Params:
    """Parameters of the first two axes of the Adept Cobra S600 (Farah et al. 2021).

    Attributes
    ----------
    m1, m2 : float
        Link masses [kg], Table 2.
    Lc1, Lc2 : float
        Joint-to-centre-of-mass distances [m], Table 2.
    I1, I2 : float
        Link inertias about their centres of mass, z axis [kg*m^2], Table 2
        (printed "N m^2").
    L1, L2 : float
        Identified arm lengths [m], sec. 2.3 (L2 printed as "L1 = 275.019 mm").
    Fs1, Fs2 : float
        Dry friction [N*m], Table 2, on the motor side (eq. 3).
    Fv1, Fv2 : float
        Viscous friction [N*m*s/rad], Table 2, on the motor side.
    k1, k2 : float
        Joint stiffnesses [N*m/rad], Table 2.
    c1, c2 : float
        Joint damping [N*m*s/rad], sec. 2.4.3.
    Jm1, Jm2 : float
        Motor-side (reflected rotor) inertia [kg*m^2]; not in the paper (eq. 3 is
        massless there), a small assumed value.
    Kt1, Kt2 : float
        Current-to-joint-torque constants ``K_j = R_j g_j K_T`` of eq. 5 [N*m/A]; the
        paper gives no values: assumed 10 N*m/A.
    """

    m1: float = _f(12.0, "kg", "Table 2")
    m2: float = _f(6.21, "kg", "Table 2")
    Lc1: float = _f(0.12, "m", "Table 2")
    Lc2: float = _f(0.225, "m", "Table 2")
    I1: float = _f(0.082, "kg*m^2", "Table 2")
    I2: float = _f(0.212, "kg*m^2", "Table 2")
    L1: float = _f(0.324489, "m", "sec. 2.3")
    L2: float = _f(0.275019, "m", "sec. 2.3 (printed as L1)")
    Fs1: float = _f(2.73, "N*m", "Table 2")
    Fs2: float = _f(3.61, "N*m", "Table 2")
    Fv1: float = _f(23.12, "N*m*s/rad", "Table 2")
    Fv2: float = _f(8.915, "N*m*s/rad", "Table 2")
    k1: float = _f(124743.0, "N*m/rad", "Table 2")
    k2: float = _f(12062.0, "N*m/rad", "Table 2")
    c1: float = _f(57.484, "N*m*s/rad", "sec. 2.4.3")
    c2: float = _f(12.983, "N*m*s/rad", "sec. 2.4.3")
    Jm1: float = _f(0.02, "kg*m^2", "assumed (eq. 3 has none)")
    Jm2: float = _f(0.02, "kg*m^2", "assumed (eq. 3 has none)")
    Kt1: float = _f(10.0, "N*m/A", "assumed (eq. 5, no values given)")
    Kt2: float = _f(10.0, "N*m/A", "assumed (eq. 5, no values given)")

    def __post_init__(self) -> None:
        for name in ("m2", "L1", "L2", "k1", "k2", "Jm1", "Jm2", "Kt1", "Kt2"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise OptionError(f"scara-s600: parameter '{name}' must be > 0, got {v}")
        for name in ("m1", "Lc1", "Lc2", "I1", "I2", "Fs1", "Fs2", "Fv1", "Fv2", "c1", "c2"):
            v = getattr(self, name)
            if not (v >= 0 and math.isfinite(v)):
                raise OptionError(f"scara-s600: parameter '{name}' must be >= 0, got {v}")
        if not self.I2 > 0:  # then det A(q) >= m2 L1^2 I2 > 0 at every q2
            raise OptionError(f"scara-s600: parameter 'I2' must be > 0 for a positive definite A(q), got {self.I2}")


def modal_damping(K: np.ndarray, A: np.ndarray, zeta: Sequence[float]) -> np.ndarray:
    """Joint damping from modal damping ratios, Farah sec. 2.4.3 ``C = 2 zeta sqrt(K A)``.

    Read as: mass-normalised modes ``Phi`` (``Phi^T A Phi = I``, ``Phi^T K Phi =
    diag(w^2)``), modal damping ``diag(2 zeta_i w_i)``, back-transformed
    ``C = Phi^-T diag(2 zeta w) Phi^-1``; the joint dampers are its diagonal. With Table
    2 and Table 1's extended-arm ratios this gives 57.9 / 13.0 N*m*s/rad against the
    published c1 = 57.484, c2 = 12.983 (the per-joint reading ``2 zeta_i sqrt(k_i A_ii)``
    gives about 103 and 3.5).

    Parameters
    ----------
    K, A : ndarray, shape (2, 2)
        Joint stiffness and link mass matrix at the pose of the modal test.
    zeta : sequence of float, shape (2,)
        Measured damping ratios of modes 1 and 2 [1].

    Returns
    -------
    ndarray, shape (2, 2)
        Full damping matrix [N*m*s/rad]; ``np.diag`` of it gives (c1, c2).
    """
    w2, phi = scipy.linalg.eigh(np.asarray(K, float), np.asarray(A, float))
    z = np.asarray(zeta, float)
    if z.shape != w2.shape:
        raise OptionError(f"modal_damping: need {w2.size} damping ratios, got {z.tolist()}")
    pinv = np.linalg.inv(phi)
    return pinv.T @ np.diag(2.0 * z * np.sqrt(w2)) @ pinv


@register
class ScaraS600(Plant):
    """Adept Cobra S600, axes 1-2 with flexible joints (Farah et al. 2021, eq. 1-5).

    See the module docstring for the equations and the deviations from the printed text.

    Examples
    --------
    >>> from flexid.plants import get_plant
    >>> scara = get_plant("scara-s600")
    >>> [round(float(f), 1) for f in scara.modal_frequencies([0.0, 0.0])]
    [20.7, 91.1]
    """

    name = "scara-s600"
    aliases = ("scara",)
    datasets = ("scara_s600",)
    friction_params = ("Fs1", "Fs2")
    regressor_module = "flexid.plants.regressors.scara_s600"
    state_laws = ("mbc", "rigid-ct", "ff-pd")   # Farah et al. (flexid.control.scara)
    params_type = ScaraS600Params
    coordinates = ("theta_m1", "theta_m2", "q1", "q2")
    inputs = ("torque1", "torque2")
    reference = "Farah, Chanal, Bouton, Gagnol, Mechanics & Industry 22, 38 (2021), eq. 1-5, Tables 1-2"

    params: ScaraS600Params

    # ------------------------------------------------------------------ rigid model
    def link_mass_matrix(self, q2: float) -> np.ndarray:
        """A(q), shape (2, 2), the link inertia matrix of Farah eq. 2 (Lc2 coupling) [kg*m^2].

        It depends on the elbow angle ``q2`` [rad] only; used in eq. 4 ``(K - w^2 A) Q = 0``.
        """
        p = self.params
        cpl = p.m2 * p.L1 * p.Lc2 * math.cos(q2)
        a22 = p.m2 * p.Lc2**2 + p.I2
        a11 = p.m1 * p.Lc1**2 + p.m2 * p.L1**2 + p.I1 + a22 + 2.0 * cpl
        a12 = a22 + cpl
        return np.array([[a11, a12], [a12, a22]])

    def coriolis(self, q2: float, dq1: float, dq2: float) -> np.ndarray:
        """C(q, q') q', shape (2,) [N*m] (Farah eq. 2 with Lc2)."""
        hc = self.params.m2 * self.params.L1 * self.params.Lc2 * math.sin(q2)
        return np.array([-hc * (2.0 * dq1 * dq2 + dq2 * dq2), hc * dq1 * dq1])

    def rigid_torque(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Inverse dynamics of the rigid robot, Farah eq. 2 [N*m].

        Parameters
        ----------
        q, qd, qdd : ndarray, shape (2,) or (2, N)
            Joint positions [rad], velocities [rad/s], accelerations [rad/s^2].

        Returns
        -------
        ndarray, shape like ``q``
            ``A(q) q'' + C q' + Fv q' + Fs sgn(q')``.
        """
        p = self.params
        q, qd, qdd = (np.asarray(a, float) for a in (q, qd, qdd))
        c, s = np.cos(q[1]), np.sin(q[1])
        hcc = p.m2 * p.L1 * p.Lc2
        a22 = p.m2 * p.Lc2**2 + p.I2
        a11 = p.m1 * p.Lc1**2 + p.m2 * p.L1**2 + p.I1 + a22 + 2.0 * hcc * c
        a12 = a22 + hcc * c
        t1 = (a11 * qdd[0] + a12 * qdd[1] - hcc * s * (2.0 * qd[0] * qd[1] + qd[1] ** 2)
              + p.Fv1 * qd[0] + p.Fs1 * np.sign(qd[0]))
        t2 = a12 * qdd[0] + a22 * qdd[1] + hcc * s * qd[0] ** 2 + p.Fv2 * qd[1] + p.Fs2 * np.sign(qd[1])
        return np.stack([t1, t2])

    # ------------------------------------------------------------------ flexible model
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q), shape (4, 4): diag(Jm1, Jm2) and A(q2)."""
        p = self.params
        cpl = p.m2 * p.L1 * p.Lc2 * math.cos(q[3])
        a22 = p.m2 * p.Lc2**2 + p.I2
        a11 = p.m1 * p.Lc1**2 + p.m2 * p.L1**2 + p.I1 + a22 + 2.0 * cpl
        a12 = a22 + cpl
        return np.array([[p.Jm1, 0.0, 0.0, 0.0],
                         [0.0, p.Jm2, 0.0, 0.0],
                         [0.0, 0.0, a11, a12],
                         [0.0, 0.0, a12, a22]])

    def smooth_forces(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """h(q, q'), shape (4,): joint springs and dampers, viscous friction, Coriolis."""
        p = self.params
        e1 = p.k1 * (q[0] - q[2]) + p.c1 * (qd[0] - qd[2])
        e2 = p.k2 * (q[1] - q[3]) + p.c2 * (qd[1] - qd[3])
        hc = p.m2 * p.L1 * p.Lc2 * math.sin(q[3])
        w1, w2 = float(qd[2]), float(qd[3])
        return np.array([
            e1 + p.Fv1 * qd[0],
            e2 + p.Fv2 * qd[1],
            -hc * (2.0 * w1 * w2 + w2 * w2) - e1,
            hc * w1 * w1 - e2,
        ])

    def accelerations(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray,
                      coulomb_sign: np.ndarray | None = None) -> np.ndarray:
        """q'' in closed form (motors decoupled, then a 2x2 solve for the links), shape (4,)."""
        p = self.params
        h = self.smooth_forces(q, qd)
        if coulomb_sign is None:
            s0, s1 = float(np.sign(qd[0])), float(np.sign(qd[1]))
        else:
            s0, s1 = float(coulomb_sign[0]), float(coulomb_sign[1])
        cpl = p.m2 * p.L1 * p.Lc2 * math.cos(q[3])
        a22 = p.m2 * p.Lc2**2 + p.I2
        a11 = p.m1 * p.Lc1**2 + p.m2 * p.L1**2 + p.I1 + a22 + 2.0 * cpl
        a12 = a22 + cpl
        r2, r3 = -h[2], -h[3]
        det = a11 * a22 - a12 * a12
        return np.array([(float(u[0]) - h[0] - p.Fs1 * s0) / p.Jm1,
                         (float(u[1]) - h[1] - p.Fs2 * s1) / p.Jm2,
                         (a22 * r2 - a12 * r3) / det,
                         (a11 * r3 - a12 * r2) / det])

    def rotor_dynamics(self) -> RotorDynamics:
        """The motors are decoupled in M (diag(Jm1, Jm2) beside A(q2)): the integrator's scalar fast path.

        The accelerations are :meth:`accelerations` in scalars (same equations), the
        holding torque of motor i is ``Gamma_m,i - k_i (theta_m,i - q_i) + c_i q_i'``.
        """
        p = self.params
        hcc = p.m2 * p.L1 * p.Lc2
        a22 = p.m2 * p.Lc2 ** 2 + p.I2
        a11c = p.m1 * p.Lc1 ** 2 + p.m2 * p.L1 ** 2 + p.I1 + a22
        k1, k2, c1, c2 = p.k1, p.k2, p.c1, p.c2
        fv1, fv2, fs1, fs2 = p.Fv1, p.Fv2, p.Fs1, p.Fs2
        ij1, ij2 = 1.0 / p.Jm1, 1.0 / p.Jm2
        sin, cos = math.sin, math.cos

        def accelerations(q, qd, u, sign, stuck):
            x0, x1, x2, x3 = q
            v0, v1, v2, v3 = qd
            e1 = k1 * (x0 - x2) + c1 * (v0 - v2)
            e2 = k2 * (x1 - x3) + c2 * (v1 - v3)
            sn, cs = sin(x3), cos(x3)
            r2 = hcc * sn * (2.0 * v2 * v3 + v3 * v3) + e1
            r3 = -hcc * sn * v2 * v2 + e2
            a12 = a22 + hcc * cs
            a11 = a11c + 2.0 * hcc * cs
            det = a11 * a22 - a12 * a12
            b0 = 0.0 if stuck[0] else (u[0] - e1 - fv1 * v0 - fs1 * sign[0]) * ij1
            b1 = 0.0 if stuck[1] else (u[1] - e2 - fv2 * v1 - fs2 * sign[1]) * ij2
            return b0, b1, (a22 * r2 - a12 * r3) / det, (a11 * r3 - a12 * r2) / det

        def holding_torque(j, q, qd, u):
            if j == 0:
                return u[0] - (k1 * (q[0] - q[2]) - c1 * qd[2])
            return u[1] - (k2 * (q[1] - q[3]) - c2 * qd[3])

        return RotorDynamics((0, 1), accelerations, holding_torque)

    def coulomb(self) -> np.ndarray:
        """[Fs1, Fs2, 0, 0] [N*m]: dry friction on the motor side (eq. 3)."""
        return np.array([self.params.Fs1, self.params.Fs2, 0.0, 0.0])

    def energy(self, q: np.ndarray, qd: np.ndarray) -> float:
        """Kinetic + spring energy [J] (horizontal arm), for checks."""
        p = self.params
        q = np.asarray(q, float)
        qd = np.asarray(qd, float)
        return (0.5 * float(qd @ self.mass_matrix(q) @ qd)
                + 0.5 * p.k1 * (q[0] - q[2]) ** 2 + 0.5 * p.k2 * (q[1] - q[3]) ** 2)

    # ------------------------------------------------------------------ modal analysis
    def modal_frequencies(self, pose: Sequence[float] | None = None) -> np.ndarray:
        """Natural frequencies of eq. 4, ``det(K - w^2 A(q)) = 0``, motors clamped [Hz].

        Parameters
        ----------
        pose : sequence of float, optional
            ``[q1, q2]`` [rad] (only q2 matters); default :meth:`default_pose`.

        Returns
        -------
        ndarray, shape (2,)
            Ascending. With the defaults: 20.7 / 91.1 Hz at q2 = 0, 21.3 / 75.3 at 45 deg,
            22.8 / 62.2 at 90 deg, against Table 1's 20.33 / 81.96, 24 / 80, 31.98 / 75.01.
        """
        pose = self.default_pose() if pose is None else np.asarray(pose, float)
        K = np.diag([self.params.k1, self.params.k2])
        w2 = scipy.linalg.eigh(K, self.link_mass_matrix(float(pose[1])), eigvals_only=True)
        return np.sqrt(w2) / (2.0 * math.pi)

    def modal_damping(self, zeta: Sequence[float], pose: Sequence[float] | None = None) -> np.ndarray:
        """Joint damping (c1, c2) [N*m*s/rad] from modal ratios at ``pose`` (:func:`modal_damping`)."""
        pose = np.zeros(2) if pose is None else np.asarray(pose, float)
        K = np.diag([self.params.k1, self.params.k2])
        return np.diag(modal_damping(K, self.link_mass_matrix(float(pose[1])), zeta)).copy()

    # ------------------------------------------------------------------ kinematics
    def forward_kinematics(self, q1, q2):
        """End-effector position, Farah eq. 1.

        Parameters
        ----------
        q1, q2 : float or ndarray
            Link angles [rad].

        Returns
        -------
        x, y : float or ndarray
            Position in the base frame R(O1, x, y) [m].
        """
        p = self.params
        q1 = np.asarray(q1, float)
        q12 = q1 + np.asarray(q2, float)
        x = p.L1 * np.cos(q1) + p.L2 * np.cos(q12)
        y = p.L1 * np.sin(q1) + p.L2 * np.sin(q12)
        return (x[()], y[()])

    def inverse_kinematics(self, x, y, *, elbow: int = -1):
        """Link angles that put the end effector at (x, y), inverse of eq. 1.

        Parameters
        ----------
        x, y : float or ndarray
            Position [m].
        elbow : {-1, 1}
            Sign of q2 in the solution (default -1: both poses of Farah Table 3 have q2 < 0;
            same convention as the two-link plant).

        Returns
        -------
        q1, q2 : float or ndarray
            [rad], q1 in (-pi, pi], q2 in [-pi, pi].

        Raises
        ------
        OptionError
            A point outside the annulus |L1 - L2| <= r <= L1 + L2, or a bad ``elbow``.
        """
        from flexid.plants.kinematics import planar_inverse_kinematics

        p = self.params
        q1, q2 = planar_inverse_kinematics(x, y, p.L1, p.L2, elbow=elbow, who="scara-s600: inverse kinematics")
        q1 = np.angle(np.exp(1j * q1))  # wrap to (-pi, pi]
        return (q1[()], q2[()])

    # ------------------------------------------------------------------ equilibria
    def pose_names(self) -> tuple[str, ...]:
        return ("q1", "q2")

    def default_pose(self) -> np.ndarray:
        """q = (pi/2, -pi/2): arms perpendicular, Farah Table 3's initial pose."""
        return np.array([0.5 * math.pi, -0.5 * math.pi])

    def equilibrium(self, pose: Sequence[float] | None = None) -> Equilibrium:
        """Rest at ``pose``: no gravity (horizontal arm), motors = links, zero torque."""
        th = self.default_pose() if pose is None else np.asarray(pose, float)
        if th.shape != (2,):
            raise OptionError(f"scara-s600: pose must be [q1, q2] in rad, got {th.tolist()}")
        return Equilibrium(q=np.concatenate([th, th]), u=np.zeros(2))

    # ------------------------------------------------------------------ sensors
    def signal_specs(self) -> tuple[SignalSpec, ...]:
        """Torque inputs; motor encoders, link angles, motor currents (eq. 5), tool position.

        Encoder resolutions are not given in the paper (left unquantised). ``x_tip``,
        ``y_tip`` are what the laser tracker measures (15 um accuracy, 5 ms period).
        """
        return (
            SignalSpec("torque1", "N*m", "torque", "input", 1, None, "joint 1 motor torque (link side)"),
            SignalSpec("torque2", "N*m", "torque", "input", 2, None, "joint 2 motor torque (link side)"),
            SignalSpec("theta_m1", "rad", "angle", "output", 1, None, "motor 1 angle, link side (encoder)"),
            SignalSpec("theta_m2", "rad", "angle", "output", 2, None, "motor 2 angle, link side (encoder)"),
            SignalSpec("q1", "rad", "angle", "output", 1, None, "link 1 angle"),
            SignalSpec("q2", "rad", "angle", "output", 2, None, "link 2 angle relative to link 1"),
            SignalSpec("current1", "A", "current", "output", 1, None, "motor 1 current, torque1 / Kt1 (eq. 5)"),
            SignalSpec("current2", "A", "current", "output", 2, None, "motor 2 current, torque2 / Kt2 (eq. 5)"),
            SignalSpec("x_tip", "m", "position", "output", None, None, "end-effector x (eq. 1)"),
            SignalSpec("y_tip", "m", "position", "output", None, None, "end-effector y (eq. 1)"),
        )

    def measure(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, u: np.ndarray) -> dict[str, np.ndarray]:
        """Noise-free outputs; ``q`` shape (4, N), ``u`` shape (2, N) -> ``{name: (N,)}``."""
        p = self.params
        q = np.asarray(q, float)
        u = np.asarray(u, float)
        x, y = self.forward_kinematics(q[2], q[3])
        return {
            "theta_m1": q[0].copy(),
            "theta_m2": q[1].copy(),
            "q1": q[2].copy(),
            "q2": q[3].copy(),
            "current1": u[0] / p.Kt1,
            "current2": u[1] / p.Kt2,
            "x_tip": np.asarray(x, float).reshape(q.shape[1:]),
            "y_tip": np.asarray(y, float).reshape(q.shape[1:]),
        }

    def default_sample_rate(self) -> float:
        """1000 Hz, a typical control rate; the paper gives none (its laser tracker ran at 200 Hz)."""
        return 1000.0
