"""KUKA IR 161/60 axes 2-3, rigid-body regressor of eq. 9.6-9.7 (thesis 9.4.1).

Substituting the link equations 9.2/9.3 into the motor equations 9.4/9.5 removes the
springs exactly::

    9.6: Im2 th_m2'' + [A22 th_l2'' + A23 th_l3'' + B2] / r2 + Cm2 th_m2' + Fm2 sgn(th_m2') = T2
    9.7: Im3 th_m3'' + [A23 th_l2'' + Iz3 th_l3'' + B3] / r3 + Cm3 th_m3' + Fm3 sgn(th_m3') = T3

    A22 = A2 + 2 Ac cos th_l3, A23 = Iz3 + Ac cos th_l3,
    B2 = m3gx3c cos(th_l2 + th_l3) + (m3gl2 + m2gx2c) cos th_l2 - Ac th_l3' (2 th_l2' + th_l3') sin th_l3
         - Kcomp (pi/2 - th_l2),
    B3 = m3gx3c cos(th_l2 + th_l3) + Ac th_l2'^2 sin th_l3,

so the motor terms use the motor encoders and the link terms the link encoders (under
the thesis' infinite-stiffness assumption both are the same, ``th_l = th_m / r``). The
hydraulic compensation ``Kcomp (pi/2 - th_l2)`` is a known constant term (eq. 9.1),
counted once (eq. 9.6 adds ``T_comp`` a second time, an erratum) and moved to the
right-hand side; the elbow angle is ``th_l3`` (the text of 9.4.1 prints ``th_l2``).
The parameter ``m3gl2_m2gx2c`` is ``m3 g l2 + m2 g x2c``.

Mass matrix in link coordinates (rigid, ``th_m = r th_l``; rows ``r2 * 9.6``, ``r3 * 9.7``;
declared as ``mass_matrix``)::

    M(th_l3) = [[Im2 r2^2 + A2 + 2 Ac c3, Iz3 + Ac c3], [Iz3 + Ac c3, Im3 r3^2 + Iz3]]
"""

from __future__ import annotations

import math

import numpy as np

from flexid.plants.kuka_ir161 import KukaIR161Params
from flexid.regressors import Equation, MassMatrix, Param, RegressorModel, register_model

__all__ = ["MODEL", "MOTOR_SPRINGS"]


def _e96(s):
    r2, kc = s.c("r2"), s.c("Kcomp")
    l2, l3 = s.x("theta_l2"), s.x("theta_l3")
    a2, a3, v2, v3 = s.a("theta_l2"), s.a("theta_l3"), s.v("theta_l2"), s.v("theta_l3")
    c3, s3 = s.cos("theta_l3"), s.sin("theta_l3")
    cols = {"Im2": s.a("theta_m2"), "A2": a2 / r2,
            "Ac": (2 * c3 * a2 + c3 * a3 - v3 * (2 * v2 + v3) * s3) / r2,
            "Iz3": a3 / r2, "m3gx3c": np.cos(l2 + l3) / r2, "m3gl2_m2gx2c": np.cos(l2) / r2,
            "Cm2": s.v("theta_m2"), "Fm2": s.sgn("theta_m2")}
    return cols, s.u("torque2") + kc * (0.5 * math.pi - l2) / r2


def _e97(s):
    r3 = s.c("r3")
    l2, l3 = s.x("theta_l2"), s.x("theta_l3")
    a2, a3, v2 = s.a("theta_l2"), s.a("theta_l3"), s.v("theta_l2")
    c3, s3 = s.cos("theta_l3"), s.sin("theta_l3")
    cols = {"Im3": s.a("theta_m3"), "Ac": (c3 * a2 + v2 * v2 * s3) / r3, "Iz3": (a2 + a3) / r3,
            "m3gx3c": np.cos(l2 + l3) / r3, "Cm3": s.v("theta_m3"), "Fm3": s.sgn("theta_m3")}
    return cols, s.u("torque3")


_SIG = ("theta_m2", "theta_m3", "theta_l2", "theta_l3")

MODEL = register_model(RegressorModel(
    name="kuka-ir161", setup="kuka-ir161", reference="Adams 1992, 9.4.1, eq. 9.6-9.7, Table 9.3",
    params=(
        Param("A2", "kg*m^2", 0.0, "Iz2 + Iz3 + m3 l2^2"),
        Param("Ac", "kg*m^2", 0.0, "m3 l2 x3c"),
        Param("Iz3", "kg*m^2", 0.0, "inertia of link 3 about joint 3"),
        Param("Im2", "kg*m^2", 0.0, "motor 2 inertia (motor side)"),
        Param("Im3", "kg*m^2", 0.0, "motor 3 inertia (motor side)"),
        Param("m3gx3c", "N*m", None, "m3 g x3c"),
        Param("m3gl2_m2gx2c", "N*m", None, "m3 g l2 + m2 g x2c"),
        Param("Cm2", "N*m*s/rad", 0.0, "viscous friction motor 2"),
        Param("Cm3", "N*m*s/rad", 0.0, "viscous friction motor 3"),
        Param("Fm2", "N*m", 0.0, "Coulomb friction motor 2"),
        Param("Fm3", "N*m", 0.0, "Coulomb friction motor 3"),
    ),
    equations=(
        Equation("9.6", ("Im2", "A2", "Ac", "Iz3", "m3gx3c", "m3gl2_m2gx2c", "Cm2", "Fm2"), _SIG + ("torque2",),
                 _e96, "Im2 th_m2'' + (A22 th_l2'' + A23 th_l3'' + B2)/r2 + Tf2 = T2"),
        Equation("9.7", ("Im3", "Ac", "Iz3", "m3gx3c", "Cm3", "Fm3"), _SIG + ("torque3",),
                 _e97, "Im3 th_m3'' + (A23 th_l2'' + Iz3 th_l3'' + B3)/r3 + Tf3 = T3"),
    ),
    constants={"r2": 166.8, "r3": 129.268, "Kcomp": 3690.0},
    mass_matrix=MassMatrix(("9.6", "9.7"), ({"theta_l2": 1.0, "theta_m2": "r2"}, {"theta_l3": 1.0, "theta_m3": "r3"}),
                           pose=("theta_l3",), row_scale=("r2", "r3")),
))


def _motor(i: int):
    def build(s):
        return ({f"Im{i}": s.a(f"theta_m{i}"), f"Cm{i}": s.v(f"theta_m{i}"), f"Fm{i}": s.sgn(f"theta_m{i}"),
                 f"Kj{i}": -s.x(f"q_j{i}") / s.c(f"r{i}")}, s.u(f"torque{i}"))
    return build


def _motor_params(i: int) -> tuple[Param, ...]:
    return (Param(f"Im{i}", "kg*m^2", 0.0, f"motor {i} inertia"),
            Param(f"Cm{i}", "N*m*s/rad", 0.0, f"viscous friction of motor {i}"),
            Param(f"Fm{i}", "N*m", 0.0, f"Coulomb friction of motor {i}"),
            Param(f"Kj{i}", "N*m/rad", 0.0, f"spring constant of joint {i}"))


#: eq. 9.4-9.5 (the motor equations, springs seen through the deflection encoders): the
#: plant's ``spring_model`` for ``fit_noise_springs`` (thesis 9.4.2)
MOTOR_SPRINGS = register_model(RegressorModel(
    name="kuka-ir161-motor-springs", setup="kuka-ir161", reference="Adams 1992, eq. 9.4-9.5 (motor equations)",
    params=_motor_params(2) + _motor_params(3),
    equations=tuple(Equation(f"9.{2 + i}", (f"Im{i}", f"Cm{i}", f"Fm{i}", f"Kj{i}"),
                             (f"theta_m{i}", f"q_j{i}", f"torque{i}"), _motor(i),
                             f"Im{i} th_m{i}'' + Cm{i} th_m{i}' + Fm{i} sgn(th_m{i}') - Kj{i}/r{i} q_j{i} = T{i}")
                    for i in (2, 3)),
    constants={"r2": KukaIR161Params().r2, "r3": KukaIR161Params().r3},
))
