"""Motor on a test stand, ``I theta'' + C theta' + F sgn(theta') = T`` (thesis 8.3 step 1, eq. 8.5)."""

from __future__ import annotations

from flexid.regressors import Equation, Param, RegressorModel, register_model

__all__ = ["MODEL"]


def _stand(s):
    return {"I": s.a("theta"), "C": s.v("theta"), "F": s.sgn("theta")}, s.u("torque")


MODEL = register_model(RegressorModel(
    name="motor-stand", setup="motor-stand", reference="Adams 1992, 8.3 step 1, eq. 8.5",
    params=(Param("I", "kg*m^2", 0.0, "rotor inertia"), Param("C", "N*m*s/rad", 0.0, "viscous friction"),
            Param("F", "N*m", 0.0, "Coulomb friction")),
    equations=(Equation("8.5", ("I", "C", "F"), ("theta", "torque"), _stand,
                        "I theta'' + C theta' + F sgn(theta') = torque"),),
))
