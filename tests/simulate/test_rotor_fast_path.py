"""The integrator's scalar fast path for plants with decoupled rotors equals its general path.

A small flexible-joint plant is written here: two rotors (inertias J1, J2, viscous and dry
friction) joined by springs and dampers to two coupled links with a constant link mass
block, the links held by springs to ground. ``Toy`` declares the structure
(:meth:`Plant.rotor_dynamics`, scalar equations written out); ``ToyGeneral`` is the same
plant without the declaration, which :func:`integrate` runs through its general numpy loop
(locked-coordinate solve of the Karnopp test). Torques are given in N*m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from flexid.errors import SimulationError
from flexid.plants.base import Plant, RotorDynamics, SignalSpec
from flexid.simulate.integrate import integrate

FS = 100.0  # Hz
SUBSTEPS = 4


@dataclass(frozen=True)
class ToyParams:
    J1: float = 0.02
    J2: float = 0.01
    a11: float = 1.5
    a12: float = 0.4
    a22: float = 0.6
    k1: float = 400.0
    k2: float = 150.0
    c1: float = 0.8
    c2: float = 0.3
    kg: float = 20.0
    Fv1: float = 0.05
    Fv2: float = 0.02
    Fs1: float = 0.4
    Fs2: float = 0.25


class Toy(Plant):
    name = "toy-rotors"
    params_type = ToyParams
    coordinates = ("theta_m1", "theta_m2", "q1", "q2")
    inputs = ("torque1", "torque2")

    def mass_matrix(self, q):
        p = self.params
        return np.array([[p.J1, 0, 0, 0], [0, p.J2, 0, 0], [0, 0, p.a11, p.a12], [0, 0, p.a12, p.a22]], float)

    def smooth_forces(self, q, qd):
        p = self.params
        e1 = p.k1 * (q[0] - q[2]) + p.c1 * (qd[0] - qd[2])
        e2 = p.k2 * (q[1] - q[3]) + p.c2 * (qd[1] - qd[3])
        return np.array([e1 + p.Fv1 * qd[0], e2 + p.Fv2 * qd[1], -e1 + p.kg * q[2], -e2 + p.kg * q[3]])

    def coulomb(self):
        return np.array([self.params.Fs1, self.params.Fs2, 0.0, 0.0])

    def rotor_dynamics(self):
        p = self.params
        det = p.a11 * p.a22 - p.a12 * p.a12

        def acc(q, qd, u, sign, stuck):
            e1 = p.k1 * (q[0] - q[2]) + p.c1 * (qd[0] - qd[2])
            e2 = p.k2 * (q[1] - q[3]) + p.c2 * (qd[1] - qd[3])
            f2, f3 = e1 - p.kg * q[2], e2 - p.kg * q[3]
            b0 = 0.0 if stuck[0] else (u[0] - e1 - p.Fv1 * qd[0] - p.Fs1 * sign[0]) / p.J1
            b1 = 0.0 if stuck[1] else (u[1] - e2 - p.Fv2 * qd[1] - p.Fs2 * sign[1]) / p.J2
            return b0, b1, (p.a22 * f2 - p.a12 * f3) / det, (p.a11 * f3 - p.a12 * f2) / det

        def hold(j, q, qd, u):
            k, c = (p.k1, p.c1) if j == 0 else (p.k2, p.c2)
            return u[j] - (k * (q[j] - q[j + 2]) - c * qd[j + 2])

        return RotorDynamics((0, 1), acc, hold)

    def signal_specs(self):
        return tuple(SignalSpec(c, "rad", "angle", "output") for c in self.coordinates)

    def measure(self, q, qd, qdd, u):
        return {c: q[i] for i, c in enumerate(self.coordinates)}


class ToyGeneral(Toy):
    def rotor_dynamics(self):
        return None


class ToyCoupled(Toy):
    """Declares decoupled rotors but couples rotor 1 to link 1 in M: refused."""

    def mass_matrix(self, q):
        M = super().mass_matrix(q)
        M[0, 2] = M[2, 0] = 0.001
        return M


def _run(cls, u=None, controller=None, n=100):
    q0 = np.array([0.1, -0.2, 0.1, -0.2])  # springs unloaded, links off their ground springs' rest
    return integrate(cls(), fs=FS, n_samples=n, u=u, controller=controller, q0=q0, qd0=np.zeros(4),
                     substeps=SUBSTEPS)


def _equal(a, b, tol=1e-12):
    """q [rad], q' [rad/s], u [N*m] to ``tol``; q'' to ``tol`` of its range (k / J = 4e4 s^-2 amplifies rounding)."""
    for name in ("q", "qd", "u"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=tol, err_msg=name)
    np.testing.assert_allclose(a.qdd, b.qdd, rtol=0, atol=tol * max(1.0, np.abs(b.qdd).max()), err_msg="qdd")


def test_both_rotors_stuck_both_directions_stay_exactly_at_rest():
    """Torques below breakaway (+0.6 Fs1, -0.6 Fs2), links held: the rotors never move (truth: q' = 0 exactly)."""
    p = ToyParams()
    n = 60
    u = np.vstack([np.full(n, 0.6 * p.Fs1), np.full(n, -0.6 * p.Fs2)])
    u[:, :10] = 0.0
    # links start at their spring rest (q = 0) so the springs do not pull the rotors
    q0 = np.zeros(4)
    fast = integrate(Toy(), fs=FS, n_samples=n, u=u, q0=q0, qd0=np.zeros(4), substeps=SUBSTEPS)
    gen = integrate(ToyGeneral(), fs=FS, n_samples=n, u=u, q0=q0, qd0=np.zeros(4), substeps=SUBSTEPS)
    assert np.all(fast.qd[:2] == 0.0) and np.all(fast.q[:2] == 0.0)
    _equal(fast, gen)


def test_stick_slip_both_directions_fast_equals_general():
    """Sinusoidal torques above breakaway with a damping feedback: slip both ways, stops in between."""
    p = ToyParams()
    t = np.arange(100) / FS
    u = np.vstack([1.6 * p.Fs1 * np.sin(2 * np.pi * 3.0 * t), -2.0 * p.Fs2 * np.cos(2 * np.pi * 2.0 * t)])

    def damping(k, tk, q, qd):
        return -0.01 * qd[:2]

    fast = _run(Toy, u, damping)
    gen = _run(ToyGeneral, u, damping)
    _equal(fast, gen)
    for i in (0, 1):  # both directions and stuck samples occurred on each rotor
        v = fast.qd[i]
        assert v.max() > 0.1 and v.min() < -0.1 and np.sum(v == 0.0) >= 5


def test_divergence_reported_alike_on_both_paths():
    def blow_up(k, tk, q, qd):
        return np.array([np.inf if k == 3 else 0.0, 0.0])

    for cls in (Toy, ToyGeneral):
        with np.errstate(invalid="ignore", over="ignore"), pytest.raises(SimulationError, match="plant 'toy-rotors' diverged at t = 0.03 s"):
            _run(cls, controller=blow_up, n=10)


def test_wrong_declaration_refused():
    with pytest.raises(SimulationError, match="declares rotors \\[0, 1\\] decoupled in M"):
        _run(ToyCoupled, n=5)
