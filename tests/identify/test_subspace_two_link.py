"""Subspace identification of the two-link flexible-joint robot against its linearisation (issue 17).

The truth here is ``Plant.linearize`` at a pose with Coulomb friction off (viscous friction
kept), so the data come from flexid's own integrator (``flexid.simulate.integrate``: RK4
under zero-order-hold torques), not from a generator written for the test: what is tested
is that the identified modes are those of the linearised equations of motion. Small-signal
random torques keep the pose within ~2 mrad (the resonance moves ~0.01 % over that).

Outputs: the forward differences of the two encoder angles ``theta_m1(k+1) - theta_m1(k)``,
``theta_l2(k+1) - theta_l2(k)`` [rad per sample] and the joint deflection ``q_j1`` [rad]. The
robot has two rigid-body coordinates (no spring to ground): the angles integrate, and their
differences cancel the two poles at z = 1 exactly (``C (A - I) v = 0`` for ``A v = v``), so the
model has 4 states: the flexible mode and the two viscous velocity poles, with feedthrough
``C B``. Noise on every signal: 60 dB on the torques and on each output. No quantisation: at
the rig's resolutions (LVDT 4e-5 rad) a small-signal deflection (~3e-6 rad) would be below
one count; quantisation is exercised by the 3-mode tests in test_subspace.py.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from flexid.data import Experiment
from flexid.errors import FlexidWarning
from flexid.identify.subspace import fit_subspace, refine_pem
from flexid.plants import get_plant
from flexid.simulate.integrate import integrate

POSE = [0.3, 0.8]  # theta_l1, theta_l2 [rad]
FS = 100.0  # Hz
OUT = ["dtheta_m1", "dtheta_l2", "q_j1"]


def _record(n: int, seed: int):
    plant = get_plant("two-link-flexible-joint", Fm1=0.0, Fm2=0.0)
    lin = plant.linearize(POSE)
    rng = np.random.default_rng(seed)
    u = 0.003 * rng.standard_normal((2, n)) * np.array([[1.0], [0.3]])  # N*m, small signal
    tr = integrate(plant, fs=FS, n_samples=n + 1, u=np.hstack([u, np.zeros((2, 1))]), pose=POSE, substeps=2)
    q = tr.q
    clean = {"dtheta_m1": np.diff(q[0]), "dtheta_l2": np.diff(q[2]), "q_j1": (q[1] - q[0])[:n]}
    sig = {k: v + 1e-3 * v.std() * rng.standard_normal(n) + off for (k, v), off in zip(clean.items(), (0, 0, 2e-4))}
    sig["torque1"] = u[0] + 1e-3 * u[0].std() * rng.standard_normal(n) + 0.01
    sig["torque2"] = u[1] + 1e-3 * u[1].std() * rng.standard_normal(n) - 0.005
    units = {"torque1": "N*m", "torque2": "N*m", "dtheta_m1": "rad", "dtheta_l2": "rad", "q_j1": "rad"}
    e = Experiment.from_arrays(sig, units=units, sample_rate=FS, name=f"two_link_{seed}")
    s = np.linalg.eigvals(lin.A)
    return e, s[np.abs(s) > 1e-9]


def _check(r, s_lin: np.ndarray, tol: float) -> None:
    s_id = np.log(np.linalg.eigvals(r.ss.A).astype(complex)) * FS
    assert s_id.size == s_lin.size == 4
    for s in s_lin:
        j = int(np.argmin(np.abs(s_id - s)))
        f_lin, f_id = abs(s) / (2 * np.pi), abs(s_id[j]) / (2 * np.pi)
        z_lin, z_id = -s.real / abs(s), -s_id[j].real / abs(s_id[j])
        assert abs(f_id / f_lin - 1) < tol, (s, s_id[j])
        assert abs(z_id / z_lin - 1) < tol, (s, s_id[j])


def _fit(e: Experiment):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlexidWarning)
        return fit_subspace(e, input=["torque1", "torque2"], output=OUT, order=4, feedthrough=True)


def test_subspace_modes_of_the_two_link_robot_match_its_linearisation():
    """3000 samples (30 s): the flexible mode (4.72 Hz, damping 0.010 at this pose) and the two
    velocity poles (0.119 Hz, 0.020 Hz) within 0.5 % in frequency and in damping."""
    e, s_lin = _record(3000, 1)
    _check(_fit(e), s_lin, 0.005)


@pytest.mark.slow
def test_refined_modes_of_the_two_link_robot_match_its_linearisation():
    """6000 samples, subspace then refine_pem (output error): the flexible mode within 0.5 %
    in frequency and damping (its standard error, 5e-6 relative, is below the simulator's own
    error and the pose drift, ~5e-5, so it is not compared); the two velocity poles within 4 of
    their standard errors. (The output-error cost is nearly flat along the
    slow velocity poles, 0.02 and 0.12 Hz: their standard errors are 5-20 %, and the
    refinement can move them further from the truth than the subspace step left them.)"""
    e, s_lin = _record(6000, 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlexidWarning)
        r = refine_pem(_fit(e), e, feedthrough=True)
    s_flex = s_lin[np.argmax(np.abs(s_lin.imag))]
    f_lin, z_lin = abs(s_flex) / (2 * np.pi), -s_flex.real / abs(s_flex)
    (flex,) = [m for m in r.poles if m.damping < 0.5]
    assert abs(flex.freq_hz / f_lin - 1) < 0.005 and abs(flex.damping / z_lin - 1) < 0.005
    real = sorted((m for m in r.poles if m.damping >= 0.5), key=lambda m: m.freq_hz)
    for m, s in zip(real, sorted(abs(x) / (2 * np.pi) for x in s_lin if x.imag == 0)):
        assert abs(m.freq_hz - s) < 4 * m.freq_hz_stderr
