"""Adept Cobra S600 SCARA (Farah et al. 2021, eq. 2, 3) as regressor columns.

Farah eq. 2 lists 10 physical parameters (m1 m2 Lc1 Lc2 I1 I2 Fs1 Fs2 Fv1 Fv2), but the
inertial ones enter only through three combinations (the base parameters of a planar
two-link arm), which is what a torque regression can identify::

    ZZ1 = m1 Lc1^2 + I1 + m2 L1^2,   ZZ2 = m2 Lc2^2 + I2,   MXL = m2 L1 Lc2

(Lc2 in the coupling terms, the erratum of the seed README). With the link angles
``q1, q2`` and the motor angles ``theta_m1, theta_m2`` (link side), the motor torque is
exactly (substituting the link equation of eq. 3)::

    joint1: Jm1 th_m1'' + (ZZ1 + ZZ2 + 2 MXL cos q2) q1'' + (ZZ2 + MXL cos q2) q2''
            - MXL sin q2 (2 q1' q2' + q2'^2) + Fv1 th_m1' + Fs1 sgn(th_m1') = torque1
    joint2: Jm2 th_m2'' + (ZZ2 + MXL cos q2) q1'' + ZZ2 q2'' + MXL sin q2 q1'^2
            + Fv2 th_m2' + Fs2 sgn(th_m2') = torque2

``Jm1``, ``Jm2`` are the plant's assumed motor-side inertias (not in the paper).

Mass matrix (rigid, ``theta_m = q``; declared as ``mass_matrix``, computed from the
columns above)::

    M(q2) = [[Jm1 + ZZ1 + ZZ2 + 2 MXL c2, ZZ2 + MXL c2], [ZZ2 + MXL c2, Jm2 + ZZ2]]
          = T [[ZZ1, MXL c2], [MXL c2, ZZ2]] T^T + diag(Jm1, Jm2),   T = [[1, 1], [0, 1]]

so, with the motor inertias neglected, ``M(q2) >= 0`` for every ``q2`` exactly when
``[[ZZ1, MXL], [MXL, ZZ2]] >= 0`` (the matrix is affine in ``c2 = cos q2``; the grid's
poses ``q2 = 0`` and ``pi`` are its two ends).
"""

from __future__ import annotations

from flexid.regressors import Equation, MassMatrix, Param, RegressorModel, register_model

__all__ = ["MODEL"]


def _j1(s):
    c, sn = s.cos("q2"), s.sin("q2")
    a1, a2, v1, v2 = s.a("q1"), s.a("q2"), s.v("q1"), s.v("q2")
    return {"Jm1": s.a("theta_m1"), "ZZ1": a1, "ZZ2": a1 + a2,
            "MXL": 2 * c * a1 + c * a2 - sn * (2 * v1 * v2 + v2 * v2),
            "Fv1": s.v("theta_m1"), "Fs1": s.sgn("theta_m1")}, s.u("torque1")


def _j2(s):
    c, sn = s.cos("q2"), s.sin("q2")
    a1, a2, v1 = s.a("q1"), s.a("q2"), s.v("q1")
    return {"Jm2": s.a("theta_m2"), "ZZ2": a1 + a2, "MXL": c * a1 + sn * v1 * v1,
            "Fv2": s.v("theta_m2"), "Fs2": s.sgn("theta_m2")}, s.u("torque2")


MODEL = register_model(RegressorModel(
    name="scara-s600", setup="scara-s600", reference="Farah et al. 2021, sec. 2.4.2, eq. 2, 5, 6, Table 2",
    params=(
        Param("ZZ1", "kg*m^2", 0.0, "m1 Lc1^2 + I1 + m2 L1^2"),
        Param("ZZ2", "kg*m^2", 0.0, "m2 Lc2^2 + I2"),
        Param("MXL", "kg*m^2", None, "m2 L1 Lc2"),
        Param("Jm1", "kg*m^2", 0.0, "motor-side inertia 1 (assumed in the plant)"),
        Param("Jm2", "kg*m^2", 0.0, "motor-side inertia 2 (assumed in the plant)"),
        Param("Fv1", "N*m*s/rad", 0.0, "viscous friction 1"),
        Param("Fs1", "N*m", 0.0, "dry friction 1"),
        Param("Fv2", "N*m*s/rad", 0.0, "viscous friction 2"),
        Param("Fs2", "N*m", 0.0, "dry friction 2"),
    ),
    equations=(
        Equation("joint1", ("Jm1", "ZZ1", "ZZ2", "MXL", "Fv1", "Fs1"),
                 ("q1", "q2", "theta_m1", "torque1"), _j1, "Farah eq. 2, row 1 (+ motor inertia)"),
        Equation("joint2", ("Jm2", "ZZ2", "MXL", "Fv2", "Fs2"),
                 ("q1", "q2", "theta_m2", "torque2"), _j2, "Farah eq. 2, row 2 (+ motor inertia)"),
    ),
    mass_matrix=MassMatrix(("joint1", "joint2"), ({"q1": 1.0, "theta_m1": 1.0}, {"q2": 1.0, "theta_m2": 1.0}),
                           pose=("q2",)),
))
