"""KUKA IR 161/60 industrial robot, axes 2 and 3 with flexible joints (thesis ch. 9).

Coordinates ``q = [theta_m2, theta_m3, theta_l2, theta_l3]``: the two motor rotor angles
(before the gearbox, rad) and the two link angles (rad). ``theta_l2`` is measured from
the horizontal, ``theta_l3`` relative to link 2. Inputs: the motor torques ``torque2``,
``torque3`` [N*m] (motor side).

Equations of motion (thesis eq. 9.2-9.5)::

    A22 th_l2'' + A23 th_l3'' + B2 + Kj2 (th_l2 - th_m2/r2) = 0                  (9.2)
    A23 th_l2'' + Iz3 th_l3'' + B3 + Kj3 (th_l3 - th_m3/r3) = 0                  (9.3)
    Im2 th_m2'' + T_f2 - Kj2/r2 (th_l2 - th_m2/r2) = T2                          (9.4)
    Im3 th_m3'' + T_f3 - Kj3/r3 (th_l3 - th_m3/r3) = T3                          (9.5)

    A22 = A2 + 2 Ac cos th_l3,  A23 = Iz3 + Ac cos th_l3
    B2  = m3gx3c cos(th_l2 + th_l3) + (m3gl2 + m2gx2c) cos th_l2
          - Ac th_l3' (2 th_l2' + th_l3') sin th_l3 - Kcomp (pi/2 - th_l2)
    B3  = m3gx3c cos(th_l2 + th_l3) + Ac th_l2'^2 sin th_l3
    T_fi = Cmi th_mi' + Fmi sgn(th_mi')

Deviations from the printed text (follow the physics):

* **Sign of the hydraulic compensation.** The thesis defines
  ``T_comp = -3690 (pi/2 - th_l2)`` (eq. 9.1) and writes ``- T_comp`` in B2, which would
  *add* 3690 (pi/2 - th_l2) to the gravity torque instead of cancelling it. The piston
  compensates gravity: with the sign used here the net static torque on axis 2 at
  28 deg is 3558 - 3992 = -434 N*m (-2.6 N*m at the motor), whereas the printed sign
  would need 7550 N*m, i.e. 45 N*m at the motor, above the 33.2 N*m system limit of
  Table 9.1. So B2 holds ``- Kcomp (pi/2 - th_l2)`` (a restoring torque with stiffness
  +Kcomp around the vertical), included once (eq. 9.6 adds T_comp a second time, an
  erratum). The compensation is specified for 40-130 deg only; it is extrapolated
  linearly outside (the seed's own test poses, 28 and 45 deg, are partly outside).
* B2 is printed without the ``+`` between its first two terms.
* The text of 9.4.1 writes cos th_l2 where eq. 9.6/9.7 have cos th_l3 (the inertia
  depends on the elbow angle th_l3, as in eq. 9.2).

Default parameters: rigid-body values of Table 9.2 (KUKA specification), gear ratios
of Table 9.1, spring constants of the *stepped-sine* column of Table 9.5, Coulomb
(breakaway) and viscous motor friction identified in 9.4.1. :func:`table_9_5_params`
gives the other columns.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np

from flexid.errors import OptionError
from flexid.plants.base import Equilibrium, Plant, SignalSpec, register

__all__ = [
    "KukaIR161Params",
    "KukaIR161",
    "KukaFrequencies",
    "omega_z",
    "omega_p",
    "omega_l",
    "table_9_5_params",
    "TABLE_9_5",
    "TABLE_9_4_HZ",
]

#: motor encoder: 4096 pulses per motor revolution. Table 9.1 lists 108736.7 and
#: 84269.83 "imp/rad", which are per radian of *link* rotation: 108736.7 / 166.8 =
#: 84269.83 / 129.268 = 651.9 imp/rad = 4096 / (2 pi) at the motor.
MOTOR_ENCODER_RES = 2.0 * math.pi / 4096.0


def _f(default: float, units: str, source: str, doc: str = "") -> float:
    return field(default=default, metadata={"units": units, "source": source, "doc": doc})


@dataclass(frozen=True)
class KukaIR161Params:
    """Parameters of axes 2 and 3 of the KUKA IR 161/60 (thesis ch. 9).

    The rigid-body parameters are the combinations that appear in eq. 9.2-9.7 (the ones
    the thesis identifies, Table 9.3/9.5), not the individual masses and lengths; use
    :meth:`from_geometry` to build them from Table 9.2's masses and distances.

    Attributes
    ----------
    A2 : float
        ``Iz2 + Iz3 + m3 l2^2`` [kg*m^2], Table 9.2 (593).
    Ac : float
        ``m3 l2 x3c`` [kg*m^2], Table 9.2 (83.2; printed with units "Nm").
    Iz3 : float
        Inertia of link 3 with tool about joint 3 [kg*m^2], Table 9.2.
    Im2, Im3 : float
        Motor and drive inertia, reduced to the motor [kg*m^2], Table 9.2.
    m3gx3c : float
        Gravity coefficient ``m3 g x3c`` [N*m], Table 9.2.
    m3gl2_m2gx2c : float
        Gravity coefficient ``m3 g l2 + m2 g x2c`` [N*m], Table 9.2.
    Kcomp : float
        Stiffness of the hydraulic gravity compensation, eq. 9.1 [N*m/rad].
    r2, r3 : float
        Transmission ratios, Table 9.1 [1].
    Kj2, Kj3 : float
        Joint spring constants [N*m/rad], Table 9.5, stepped-sine column.
    Fm2, Fm3 : float
        Coulomb (breakaway) friction of the motors [N*m], sec. 9.4.1.
    Cm2, Cm3 : float
        Linear viscous friction of the motors [N*m*s/rad], sec. 9.4.1.
    """

    A2: float = _f(593.0, "kg*m^2", "Table 9.2")
    Ac: float = _f(83.2, "kg*m^2", "Table 9.2")
    Iz3: float = _f(212.5, "kg*m^2", "Table 9.2")
    Im2: float = _f(0.013, "kg*m^2", "Table 9.2")
    Im3: float = _f(0.013, "kg*m^2", "Table 9.2")
    m3gx3c: float = _f(839.0, "N*m", "Table 9.2")
    m3gl2_m2gx2c: float = _f(4030.0, "N*m", "Table 9.2")
    Kcomp: float = _f(3690.0, "N*m/rad", "eq. 9.1")
    r2: float = _f(166.8, "1", "Table 9.1")
    r3: float = _f(129.268, "1", "Table 9.1")
    Kj2: float = _f(1.722e6, "N*m/rad", "Table 9.5 (stepped sine)")
    Kj3: float = _f(0.626e6, "N*m/rad", "Table 9.5 (stepped sine)")
    Fm2: float = _f(0.670, "N*m", "sec. 9.4.1 (breakaway)")
    Fm3: float = _f(0.487, "N*m", "sec. 9.4.1 (breakaway)")
    Cm2: float = _f(0.006, "N*m*s/rad", "sec. 9.4.1")
    Cm3: float = _f(0.005, "N*m*s/rad", "sec. 9.4.1")

    def __post_init__(self) -> None:
        for name in ("A2", "Iz3", "Im2", "Im3", "r2", "r3", "Kj2", "Kj3"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise OptionError(f"kuka-ir161: parameter '{name}' must be > 0, got {v}")
        for name in ("Fm2", "Fm3", "Cm2", "Cm3", "Kcomp"):
            v = getattr(self, name)
            if not (v >= 0 and math.isfinite(v)):
                raise OptionError(f"kuka-ir161: parameter '{name}' must be >= 0, got {v}")
        # positive definite link inertia at every elbow angle: A22 Iz3 - A23^2 > 0 for all cos
        for c in (-1.0, 1.0):
            if (self.A2 + 2 * self.Ac * c) * self.Iz3 - (self.Iz3 + self.Ac * c) ** 2 <= 0:
                raise OptionError(f"kuka-ir161: A2={self.A2}, Ac={self.Ac}, Iz3={self.Iz3} give a link "
                                  f"mass matrix that is not positive definite (need (A2 + 2 Ac c) Iz3 > "
                                  f"(Iz3 + Ac c)^2 for c = +-1)")

    @classmethod
    def from_geometry(cls, *, m2: float = 225.0, m3: float = 275.0, x2c: float = 0.637,
                      x3c: float = 0.311, l2: float = 0.9728, Iz2: float = 120.0,
                      Iz3: float = 212.5, g: float = 9.81, **others: float) -> "KukaIR161Params":
        """Parameters from masses, distances and inertias (Table 9.2's definitions).

        Parameters
        ----------
        m2, m3 : float
            Mass of link 2 and of link 3 with tool [kg].
        x2c, x3c : float
            Centre-of-mass distances from joints 2 and 3 [m].
        l2 : float
            Distance between joints 2 and 3 [m].
        Iz2, Iz3 : float
            Inertias about the joint axes [kg*m^2].
        g : float
            Gravity [m/s^2].
        **others : float
            Any other field of :class:`KukaIR161Params`.
        """
        return cls(A2=Iz2 + Iz3 + m3 * l2**2, Ac=m3 * l2 * x3c, Iz3=Iz3, m3gx3c=m3 * g * x3c,
                   m3gl2_m2gx2c=m3 * g * l2 + m2 * g * x2c, **others)


#: Columns of Table 9.5 (identified and analytical parameters); "—" entries left out.
TABLE_9_5: dict[str, dict[str, float]] = {
    "analytical": {"A2": 597.0, "Ac": 91.3, "Iz3": 214.0, "Im2": 0.013, "Im3": 0.013,
                   "m3gx3c": 835.0, "m3gl2_m2gx2c": 4030.0},
    "quasi-static": {"A2": 576.0, "Ac": 115.0, "Iz3": 199.0, "Im2": 0.0158, "Im3": 0.0158,
                     "m3gx3c": 782.0, "m3gl2_m2gx2c": 4090.0, "Kj2": 1.35e6, "Kj3": 0.612e6},
    "noise": {"Iz3": 217.0, "Im2": 0.0126, "Im3": 0.00899, "m3gx3c": 779.0,
              "m3gl2_m2gx2c": 4090.0, "Kj2": 1.328e6, "Kj3": 0.582e6},
    "stepped-sine": {"Kj2": 1.722e6, "Kj3": 0.626e6},
    "static": {"Kj2": 2.90e6, "Kj3": 1.56e6},
}

#: Table 9.4, measured at theta_l2 = 28 deg, theta_l3 = -28 deg [Hz].
TABLE_9_4_HZ: dict[str, float] = {
    "omega_z (T2 -> theta_m2 anti-resonance)": 6.7,
    "T2 -> q_j2 resonance": 6.5,
    "omega_t (theta_l3 / theta_l2 anti-resonance)": 8.4,
    "omega_z (T3 -> theta_m3 anti-resonance)": 6.6,
    "omega_p (T3 -> theta_m3 resonance)": 8.0,
    "omega_p (T3 -> q_j3 resonance)": 7.9,
}


def table_9_5_params(column: str, base: KukaIR161Params | None = None) -> KukaIR161Params:
    """The default parameters with the values of one column of Table 9.5 substituted.

    Parameters
    ----------
    column : {"analytical", "quasi-static", "noise", "stepped-sine", "static"}
        Table 9.5 column; entries the table leaves empty keep ``base``'s values.
    base : KukaIR161Params, optional
        Starting point (default: :class:`KukaIR161Params()`).
    """
    if column not in TABLE_9_5:
        raise OptionError(f"kuka-ir161: Table 9.5 has no column '{column}' (has: {', '.join(TABLE_9_5)})")
    return dataclasses.replace(base if base is not None else KukaIR161Params(), **TABLE_9_5[column])


# ---------------------------------------------------------------------- analytical modes
def _link_inertia(p: KukaIR161Params, theta_l3: float) -> tuple[float, float, float]:
    c = math.cos(theta_l3)
    A22 = p.A2 + 2.0 * p.Ac * c
    A23 = p.Iz3 + p.Ac * c
    mcc = A22 * p.Iz3 - A23**2
    return A22, A23, mcc


def omega_z(p: KukaIR161Params, theta_l3: float) -> float:
    """First anti-resonance of T2 -> theta_m2 (and of T3 -> theta_m3), eq. 9.8 [rad/s].

    Equal to the first resonance with both motors clamped (thesis fig. 9.2 remark).
    Gravity stiffness neglected, as in the thesis.

    Parameters
    ----------
    p : KukaIR161Params
    theta_l3 : float
        Elbow angle [rad].
    """
    A22, _, mcc = _link_inertia(p, theta_l3)
    mcf = A22 * p.Kj3 + p.Kj2 * p.Iz3
    w2 = (mcf - math.sqrt(mcf**2 - 4.0 * mcc * p.Kj2 * p.Kj3)) / (2.0 * mcc)
    return math.sqrt(w2)


def omega_p(p: KukaIR161Params, theta_l3: float, motor: int = 3) -> float:
    """First resonance with one motor free and the other clamped, eq. 9.9 [rad/s].

    ``motor=3`` is eq. 9.9: resonance of T3 -> theta_m3 (and of T3 -> q_j3) with motor 2
    clamped. ``motor=2`` is the same derivation with the roles swapped (not printed in
    the thesis): resonance of T2 -> theta_m2 / q_j2 with motor 3 clamped,
    ``w^2 = (mcp - sqrt(mcp^2 - 4 mcc Im2 Kj2 Kj3 (Im2 + A22/r2^2))) / (2 Im2 mcc)``,
    ``mcp = Im2 mcf + Kj2 mcc / r2^2``. The rigid-body mode of the free axis (zero
    frequency without gravity) is not counted.
    """
    A22, _, mcc = _link_inertia(p, theta_l3)
    mcf = A22 * p.Kj3 + p.Kj2 * p.Iz3
    if motor == 3:
        Im, K, r, Mrest = p.Im3, p.Kj3, p.r3, p.Iz3
    elif motor == 2:
        Im, K, r, Mrest = p.Im2, p.Kj2, p.r2, A22
    else:
        raise OptionError(f"kuka-ir161: omega_p motor must be 2 or 3, got {motor}")
    mcp = Im * mcf + K * mcc / r**2
    c0 = p.Kj2 * p.Kj3 * (Im + Mrest / r**2)
    w2 = (mcp - math.sqrt(mcp**2 - 4.0 * mcc * Im * c0)) / (2.0 * Im * mcc)
    return math.sqrt(w2)


def omega_l(p: KukaIR161Params) -> float:
    """Anti-resonance of the link-2 response with motor 3 clamped, eq. 9.10 [rad/s].

    ``sqrt(Kj3 / Iz3)``: the zero of T2 -> theta_l2 (the pole of theta_l3/theta_l2),
    independent of the pose. Called omega_l in the text and omega_t in Table 9.4.
    """
    return math.sqrt(p.Kj3 / p.Iz3)


@dataclass(frozen=True)
class KukaFrequencies:
    """Analytical frequencies of eq. 9.8-9.10 at one pose [Hz].

    Attributes
    ----------
    wz_hz : float
        eq. 9.8, anti-resonance of T2 -> theta_m2 and T3 -> theta_m3 (both clamped resonance).
    wp3_hz : float
        eq. 9.9, resonance of T3 -> theta_m3 with motor 2 clamped.
    wp2_hz : float
        Analogue of eq. 9.9 for motor 2 (motor 3 clamped); not in the thesis.
    wl_hz : float
        eq. 9.10, anti-resonance of T2 -> theta_l2 with motor 3 clamped.
    """

    wz_hz: float
    wp3_hz: float
    wp2_hz: float
    wl_hz: float

    def to_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


# ---------------------------------------------------------------------- the plant
@register
class KukaIR161(Plant):
    """KUKA IR 161/60, axes 2 and 3 with flexible joints (thesis ch. 9, eq. 9.2-9.5).

    See the module docstring for the equations and the deviations from the printed text.

    Examples
    --------
    >>> from flexid.plants import get_plant
    >>> kuka = get_plant("kuka-ir161")
    >>> f = kuka.analytical_frequencies()          # at 28 deg / -28 deg
    >>> round(f.wl_hz, 2)
    8.64
    """

    name = "kuka-ir161"
    aliases = ("kuka",)
    datasets = ("kuka_ir161",)
    friction_params = ("Fm2", "Fm3")
    regressor_module = "flexid.plants.regressors.kuka_ir161"
    spring_model = "kuka-ir161-motor-springs"
    params_type = KukaIR161Params
    coordinates = ("theta_m2", "theta_m3", "theta_l2", "theta_l3")
    inputs = ("torque2", "torque3")
    reference = "Adams (1992) thesis ch. 9, eq. 9.1-9.10, Tables 9.1-9.5"

    params: KukaIR161Params

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q), shape (4, 4): diag(Im2, Im3) and the link block [[A22, A23], [A23, Iz3]]."""
        p = self.params
        c = math.cos(q[3])
        A22 = p.A2 + 2.0 * p.Ac * c
        A23 = p.Iz3 + p.Ac * c
        return np.array([[p.Im2, 0.0, 0.0, 0.0],
                         [0.0, p.Im3, 0.0, 0.0],
                         [0.0, 0.0, A22, A23],
                         [0.0, 0.0, A23, p.Iz3]])

    def gravity(self, theta_l2: float, theta_l3: float) -> tuple[float, float]:
        """Static part of B2, B3 (gravity minus hydraulic compensation) [N*m]."""
        p = self.params
        g3 = p.m3gx3c * math.cos(theta_l2 + theta_l3)
        g2 = g3 + p.m3gl2_m2gx2c * math.cos(theta_l2) - p.Kcomp * (0.5 * math.pi - theta_l2)
        return g2, g3

    def smooth_forces(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """h(q, q'), shape (4,): springs, gravity and compensation, Coriolis, viscous friction."""
        p = self.params
        th2, th3 = float(q[2]), float(q[3])
        w2, w3 = float(qd[2]), float(qd[3])
        qj2 = th2 - q[0] / p.r2
        qj3 = th3 - q[1] / p.r3
        s3 = math.sin(th3)
        g2, g3 = self.gravity(th2, th3)
        tau2 = p.Kj2 * qj2
        tau3 = p.Kj3 * qj3
        return np.array([
            p.Cm2 * qd[0] - tau2 / p.r2,
            p.Cm3 * qd[1] - tau3 / p.r3,
            g2 - p.Ac * w3 * (2.0 * w2 + w3) * s3 + tau2,
            g3 + p.Ac * w2 * w2 * s3 + tau3,
        ])

    def accelerations(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray,
                      coulomb_sign: np.ndarray | None = None) -> np.ndarray:
        """q'' in closed form (motors decoupled, 2x2 link block via W of sec. 9.5), shape (4,)."""
        p = self.params
        h = self.smooth_forces(q, qd)
        if coulomb_sign is None:
            s0, s1 = float(np.sign(qd[0])), float(np.sign(qd[1]))
        else:
            s0, s1 = float(coulomb_sign[0]), float(coulomb_sign[1])
        c = math.cos(q[3])
        A22 = p.A2 + 2.0 * p.Ac * c
        A23 = p.Iz3 + p.Ac * c
        mcc = A22 * p.Iz3 - A23 * A23
        r2, r3 = -h[2], -h[3]
        return np.array([(float(u[0]) - h[0] - p.Fm2 * s0) / p.Im2,
                         (float(u[1]) - h[1] - p.Fm3 * s1) / p.Im3,
                         (p.Iz3 * r2 - A23 * r3) / mcc,
                         (A22 * r3 - A23 * r2) / mcc])

    def coulomb(self) -> np.ndarray:
        """[Fm2, Fm3, 0, 0] [N*m]: Coulomb friction on the motors only."""
        return np.array([self.params.Fm2, self.params.Fm3, 0.0, 0.0])

    def energy(self, q: np.ndarray, qd: np.ndarray) -> float:
        """Kinetic + potential energy [J] (springs, gravity, compensation), for checks."""
        p = self.params
        q = np.asarray(q, float)
        qd = np.asarray(qd, float)
        kin = 0.5 * float(qd @ self.mass_matrix(q) @ qd)
        qj2 = q[2] - q[0] / p.r2
        qj3 = q[3] - q[1] / p.r3
        pot = (0.5 * p.Kj2 * qj2**2 + 0.5 * p.Kj3 * qj3**2
               + p.m3gl2_m2gx2c * math.sin(q[2]) + p.m3gx3c * math.sin(q[2] + q[3])
               + 0.5 * p.Kcomp * (0.5 * math.pi - q[2]) ** 2)
        return kin + pot

    # ------------------------------------------------------------------ equilibria
    def pose_names(self) -> tuple[str, ...]:
        return ("theta_l2", "theta_l3")

    def default_pose(self) -> np.ndarray:
        """theta_l2 = 0.489 rad (28 deg), theta_l3 = -0.489 rad: the stepped-sine pose (Table 9.4)."""
        return np.array([0.489, -0.489])

    def equilibrium(self, pose: Sequence[float] | None = None) -> Equilibrium:
        """Rest with the links at ``pose`` and the joints statically deflected.

        ``q_ji = -G_i / Kji`` with ``G_i`` the static part of B2, B3 (gravity minus
        compensation), ``theta_mi = ri (theta_li - q_ji)`` and ``Ti = G_i / ri``
        (eq. 9.2-9.5 at rest, friction left out; cf. the reference states of sec. 9.5).
        """
        p = self.params
        th = self.default_pose() if pose is None else np.asarray(pose, float)
        if th.shape != (2,):
            raise OptionError(f"kuka-ir161: pose must be [theta_l2, theta_l3] in rad, got {th.tolist()}")
        g2, g3 = self.gravity(th[0], th[1])
        qj2, qj3 = -g2 / p.Kj2, -g3 / p.Kj3
        q = np.array([p.r2 * (th[0] - qj2), p.r3 * (th[1] - qj3), th[0], th[1]])
        return Equilibrium(q=q, u=np.array([g2 / p.r2, g3 / p.r3]))

    # ------------------------------------------------------------------ analytical modes
    def analytical_frequencies(self, pose: Sequence[float] | None = None) -> KukaFrequencies:
        """Eq. 9.8-9.10 (and the motor-2 analogue of 9.9) at ``pose`` [Hz].

        Only the elbow angle ``theta_l3`` enters (gravity stiffness neglected, as in the
        thesis); compare with :data:`TABLE_9_4_HZ` at the default pose.
        """
        th = self.default_pose() if pose is None else np.asarray(pose, float)
        p = self.params
        k = 1.0 / (2.0 * math.pi)
        return KukaFrequencies(wz_hz=omega_z(p, th[1]) * k, wp3_hz=omega_p(p, th[1], 3) * k,
                               wp2_hz=omega_p(p, th[1], 2) * k, wl_hz=omega_l(p) * k)

    def resonance_formulas(self) -> dict[str, Callable[[Sequence[float] | None], float]]:
        """Eq. 9.8-9.10 one by one, ``{"wz", "wp3", "wp2", "wl": f(pose) -> Hz}`` (see
        :meth:`analytical_frequencies`); a formula raises ValueError where it is complex."""
        p = self.params

        def th3(pose: Sequence[float] | None) -> float:
            return float(np.asarray(pose if pose is not None else self.default_pose(), float)[1])

        return {"wz": lambda pose: omega_z(p, th3(pose)) / (2 * math.pi),
                "wp3": lambda pose: omega_p(p, th3(pose), 3) / (2 * math.pi),
                "wp2": lambda pose: omega_p(p, th3(pose), 2) / (2 * math.pi),
                "wl": lambda pose: omega_l(p) / (2 * math.pi)}

    # ------------------------------------------------------------------ sensors
    def signal_specs(self) -> tuple[SignalSpec, ...]:
        """Inputs torque2/3; motor encoders (4096 pulses/rev), link encoders, deflections.

        The link ("extra") encoders' resolution is not given in the thesis; they are
        given the motor encoders' resolution seen at the link, 1/108736.7 and
        1/84269.83 rad (Table 9.1's "imp/rad"), a documented choice.
        """
        p = self.params
        return (
            SignalSpec("torque2", "N*m", "torque", "input", 2, None, "motor 2 torque (motor side)"),
            SignalSpec("torque3", "N*m", "torque", "input", 3, None, "motor 3 torque (motor side)"),
            SignalSpec("theta_m2", "rad", "angle", "output", 2, MOTOR_ENCODER_RES,
                       "motor 2 rotor angle (encoder, 4096 pulses/rev)"),
            SignalSpec("theta_m3", "rad", "angle", "output", 3, MOTOR_ENCODER_RES,
                       "motor 3 rotor angle (encoder, 4096 pulses/rev)"),
            SignalSpec("theta_l2", "rad", "angle", "output", 2, MOTOR_ENCODER_RES / p.r2,
                       "link 2 angle from the horizontal (extra encoder)"),
            SignalSpec("theta_l3", "rad", "angle", "output", 3, MOTOR_ENCODER_RES / p.r3,
                       "link 3 angle relative to link 2 (extra encoder)"),
            SignalSpec("q_j2", "rad", "deflection", "output", 2, None,
                       "joint 2 deflection theta_l2 - theta_m2/r2"),
            SignalSpec("q_j3", "rad", "deflection", "output", 3, None,
                       "joint 3 deflection theta_l3 - theta_m3/r3"),
        )

    def measure(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, u: np.ndarray) -> dict[str, np.ndarray]:
        """Noise-free outputs; ``q`` shape (4, N) -> ``{name: (N,)}``."""
        p = self.params
        q = np.asarray(q, float)
        return {
            "theta_m2": q[0].copy(),
            "theta_m3": q[1].copy(),
            "theta_l2": q[2].copy(),
            "theta_l3": q[3].copy(),
            "q_j2": q[2] - q[0] / p.r2,
            "q_j3": q[3] - q[1] / p.r3,
        }

    # ------------------------------------------------------------------ truth
    def nominal(self) -> Mapping[str, tuple[float, str]]:
        """Analytical column of Table 9.3 (rigid-body parameters from the KUKA data)."""
        units = {f.name: f.metadata["units"] for f in dataclasses.fields(KukaIR161Params)}
        return {k: (v, units[k]) for k, v in TABLE_9_5["analytical"].items()}

    def default_sample_rate(self) -> float:
        """1/0.006 s = 166.7 Hz, the sample period of the control experiments (sec. 9.5)."""
        return 1.0 / 0.006
