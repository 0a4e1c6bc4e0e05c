"""A single motor on a test stand: ``I q'' + C q' + F sgn(q') = T`` (thesis 8.3, step 1).

The thesis identifies the motor inertias and friction of the two-link setup "on two
separate set ups" before the robot is assembled; this 1-DOF plant is that stand. Its
run-down solution is closed-form (see :meth:`MotorStand.rundown_closed_form`), which the
simulator is tested against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flexid.plants.base import Plant, SignalSpec, register

__all__ = ["MotorStandParams", "MotorStand"]


@dataclass(frozen=True)
class MotorStandParams:
    """Parameters of one motor on a stand (defaults: motor 1 of the two-link setup, Table 8.1)."""

    I: float = field(default=1.936, metadata={"units": "kg*m^2", "source": "Table 8.1 Im1 (identified)"})
    C: float = field(default=1.4, metadata={"units": "N*m*s/rad", "source": "Table 8.1 Cm1"})
    F: float = field(default=5.28, metadata={"units": "N*m", "source": "Table 8.1 Fm1"})
    counts_per_rev: float = field(default=1024000.0, metadata={"units": "counts", "source": "thesis 8.2 encoder 1"})
    torque_limit: float = field(default=200.0, metadata={"units": "N*m", "source": "thesis 8.2 motor 1"})


@register
class MotorStand(Plant):
    """One motor with inertia, viscous and Coulomb friction; input ``torque``, output ``theta``."""

    name = "motor-stand"
    friction_params = ("F",)
    regressor_module = "flexid.plants.regressors.motor_stand"
    params_type = MotorStandParams
    coordinates = ("theta",)
    inputs = ("torque",)
    reference = "thesis 8.3 step 1, eq. 8.5"

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        return np.array([[self.params.I]])

    def smooth_forces(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return self.params.C * np.asarray(qd, float)

    def coulomb(self) -> np.ndarray:
        return np.array([self.params.F])

    def accelerations(self, q, qd, u, coulomb_sign=None):
        p = self.params
        s = np.sign(qd) if coulomb_sign is None else coulomb_sign
        return (np.asarray(u, float) - p.C * np.asarray(qd, float) - p.F * s) / p.I

    def signal_specs(self) -> tuple[SignalSpec, ...]:
        res = 2 * math.pi / self.params.counts_per_rev
        return (SignalSpec("torque", "N*m", "torque", "input", 1, None, "motor torque"),
                SignalSpec("theta", "rad", "angle", "output", 1, res, "motor encoder"))

    def measure(self, q, qd, qdd, u):
        return {"theta": np.asarray(q)[0]}

    def rundown_closed_form(self, t: np.ndarray, v0: float, theta0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Angle [rad] and speed [rad/s] of a run-down from speed ``v0`` at t = 0, torque off.

        With ``tau = I/C`` and ``v_F = F/C``: ``v(t) = (v0 + v_F) exp(-t/tau) - v_F`` until
        it reaches zero at ``t_stop = tau ln(1 + v0/v_F)``, then 0 (for v0 > 0; mirrored
        for v0 < 0).
        """
        p = self.params
        sgn = 1.0 if v0 >= 0 else -1.0
        v0a = abs(v0)
        tau = p.I / p.C
        vf = p.F / p.C
        t_stop = tau * math.log1p(v0a / vf)
        tt = np.minimum(np.asarray(t, float), t_stop)
        v = (v0a + vf) * np.exp(-tt / tau) - vf
        x = (v0a + vf) * tau * (1 - np.exp(-tt / tau)) - vf * tt
        return theta0 + sgn * x, sgn * np.where(np.asarray(t) < t_stop, v, 0.0)

    def default_sample_rate(self) -> float:
        return 100.0
