"""Two-link robot with a flexible first joint: eq. 8.1-8.3, 8.5-8.6 as regressor columns.

Equations (velocities squared in 8.2/8.3, the erratum of the seed README)::

    stand1: Im1 th_m1'' + Cm1 th_m1' + Fm1 sgn(th_m1') = T1       (motor 1 on its stand, 8.3 step 1)
    stand2: Im2 th_l2'' + Cm2 th_l2' + Fm2 sgn(th_l2') = T2       (motor 2 on its stand)
    8.1:    Im1 th_m1'' + Cm1 th_m1' + Fm1 sgn(th_m1') - Kj1 (th_l1 - th_m1) = T1
    8.2:    (A2 + Ac cos th_l2) th_l1'' + A2 th_l2'' + Ac th_l1'^2 sin th_l2
            + Cm2 th_l2' + Fm2 sgn(th_l2') = T2
    8.3:    (A1 + 2 Ac cos th_l2) th_l1'' + (A2 + Ac cos th_l2) th_l2''
            - Ac (2 th_l1' th_l2' + th_l2'^2) sin th_l2 + Kj1 (th_l1 - th_m1) = 0

``th_l1`` has no sensor: it is derived as ``th_m1 + q_j1`` (motor encoder plus LVDT)
before differentiation, so its noise is the measured one.

Motor 2 (``Im2``): the assembled robot has no separate motor-2 inertia; it is part of
``A2 = Im2 + Ib2 + Ip + mp l2^2``. ``Im2`` is therefore a parameter of the motor-2 stand
equation only (the thesis identifies it there, "on two separate set ups"); the robot
equations never use it, and the stand's ``Cm2``, ``Fm2`` are moved to the right-hand
side of eq. 8.2.
"""

from __future__ import annotations

from flexid.regressors import Equation, MassMatrix, Param, RegressorModel, register_model

__all__ = ["MODEL"]


def _stand1(s):
    return {"Im1": s.a("theta_m1"), "Cm1": s.v("theta_m1"), "Fm1": s.sgn("theta_m1")}, s.u("torque1")


def _stand2(s):
    return {"Im2": s.a("theta_l2"), "Cm2": s.v("theta_l2"), "Fm2": s.sgn("theta_l2")}, s.u("torque2")


def _e81(s):
    return {"Im1": s.a("theta_m1"), "Cm1": s.v("theta_m1"), "Fm1": s.sgn("theta_m1"),
            "Kj1": -s.x("q_j1")}, s.u("torque1")


def _e82(s):
    c, sn = s.cos("theta_l2"), s.sin("theta_l2")
    a1, a2, v1 = s.a("theta_l1"), s.a("theta_l2"), s.v("theta_l1")
    return {"A2": a1 + a2, "Ac": c * a1 + sn * v1 * v1, "Cm2": s.v("theta_l2"),
            "Fm2": s.sgn("theta_l2")}, s.u("torque2")


def _e83(s):
    c, sn = s.cos("theta_l2"), s.sin("theta_l2")
    a1, a2, v1, v2 = s.a("theta_l1"), s.a("theta_l2"), s.v("theta_l1"), s.v("theta_l2")
    return {"A1": a1, "A2": a2, "Ac": 2 * c * a1 + c * a2 - sn * (2 * v1 * v2 + v2 * v2),
            "Kj1": s.x("q_j1")}, 0.0


MODEL = register_model(RegressorModel(
    name="two-link-flexible-joint", setup="two-link-flexible-joint",
    reference="Adams 1992, ch. 8, eq. 8.1-8.6, Table 8.1",
    params=(
        Param("Im1", "kg*m^2", 0.0, "rotor inertia of motor 1"),
        Param("Cm1", "N*m*s/rad", 0.0, "viscous friction of motor 1"),
        Param("Fm1", "N*m", 0.0, "Coulomb friction of motor 1"),
        Param("Im2", "kg*m^2", 0.0, "rotor inertia of motor 2 (stand only; contained in A2 on the robot)"),
        Param("Cm2", "N*m*s/rad", 0.0, "viscous friction of motor 2"),
        Param("Fm2", "N*m", 0.0, "Coulomb friction of motor 2"),
        Param("Kj1", "N*m/rad", 0.0, "spring constant of joint 1"),
        Param("A1", "kg*m^2", 0.0, "Ib1 + Ib2 + Im2 + Ip + (mb2 + mm2 + mp) l1^2 + mp l2^2"),
        Param("A2", "kg*m^2", 0.0, "Im2 + Ib2 + Ip + mp l2^2"),
        Param("Ac", "kg*m^2", 0.0, "l1 l2 (mb2/2 + mp)"),
    ),
    equations=(
        Equation("stand1", ("Im1", "Cm1", "Fm1"), ("theta_m1", "torque1"), _stand1,
                 "Im1 th_m1'' + Cm1 th_m1' + Fm1 sgn(th_m1') = T1 (motor-1 stand)"),
        Equation("stand2", ("Im2", "Cm2", "Fm2"), ("theta_l2", "torque2"), _stand2,
                 "Im2 th_l2'' + Cm2 th_l2' + Fm2 sgn(th_l2') = T2 (motor-2 stand)"),
        Equation("8.1", ("Im1", "Cm1", "Fm1", "Kj1"), ("theta_m1", "q_j1", "torque1"), _e81,
                 "Im1 th_m1'' + Tf1 - Kj1 (th_l1 - th_m1) = T1"),
        Equation("8.2", ("A2", "Ac", "Cm2", "Fm2"), ("theta_l1", "theta_l2", "torque2"), _e82,
                 "(A2 + Ac cos th_l2) th_l1'' + A2 th_l2'' + Ac th_l1'^2 sin th_l2 + Tf2 = T2"),
        Equation("8.3", ("A1", "A2", "Ac", "Kj1"), ("theta_l1", "theta_l2", "q_j1"), _e83,
                 "(A1 + 2 Ac cos th_l2) th_l1'' + (A2 + Ac cos th_l2) th_l2'' "
                 "- Ac (2 th_l1' th_l2' + th_l2'^2) sin th_l2 + Kj1 (th_l1 - th_m1) = 0"),
    ),
    derived={"theta_l1": (("theta_m1", "q_j1"), lambda m, q: m + q)},
    # the link mass matrix [[A1 + 2 Ac c2, A2 + Ac c2], [A2 + Ac c2, A2]] (rows 8.3, 8.2)
    mass_matrix=MassMatrix(("8.3", "8.2"), ({"theta_l1": 1.0}, {"theta_l2": 1.0}), pose=("theta_l2",)),
))
