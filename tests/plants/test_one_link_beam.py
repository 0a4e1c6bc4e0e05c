"""Flexible one-link robot (thesis eq. 3.4-3.6, ch. 6): checks against hand formulas and
the thesis' identified numbers (6.3.2-6.3.4, eq. 6.3-6.11)."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flexid.errors import NotFoundError, OptionError
from flexid.plants import get_plant, plant_names
from flexid.plants.base import Plant
from flexid.plants.one_link_beam import OneLinkBeam, OneLinkBeamParams, antiresonance_hz, resonance_hz

KU = 0.05  # V/(N m): the documented torque constant assumption (10 V <-> 200 N m)


@pytest.fixture
def beam() -> OneLinkBeam:
    return get_plant("one-link-beam")


def oscillating(modes, fmin=0.5):
    return [m for m in modes if m.freq_hz > fmin and m.damping < 0.5]


def test_registered_and_seed_settings(beam):
    assert "one-link-beam" in plant_names()
    assert beam.default_sample_rate() == 200.0  # 6.3.2
    assert beam.coordinates == ("theta_m", "q1")
    assert beam.inputs == ("torque",)
    assert beam.params.Fm == 6.0 and beam.params.l == 0.84
    # 6.2: one encoder pulse = 6.1359e-6 rad
    assert beam.signal_spec("theta_m").resolution == pytest.approx(6.1359e-6, rel=1e-4)
    units = {s.name: (s.role, s.units) for s in beam.signal_specs()}
    assert units["torque"] == ("input", "N*m")
    assert units["theta_m"] == ("output", "rad")
    assert units["strain"] == ("output", "1")
    assert units["y_tip"] == ("output", "m")
    assert beam.max_torque == 200.0


def test_resonance_and_antiresonance_are_the_seeds(beam):
    # 6.3.2: resonance 4.89 Hz, damping 0.03; anti-resonance 2.87 Hz
    lin = beam.linearize(outputs=["theta_m", "strain", "y_tip"])
    (pole,) = oscillating(lin.pole_modes())
    assert pole.freq_hz == pytest.approx(4.89, rel=1e-9)
    assert pole.damping == pytest.approx(0.03, rel=1e-9)
    (zero,) = oscillating(lin.transfer_function("torque", "theta_m").zero_modes())
    assert zero.freq_hz == pytest.approx(2.87, rel=1e-9)
    # eq. 3.4 ties the anti-resonance damping to zeta/sqrt(1 + dPsi^2) = 0.03 * 2.87/4.89
    # (the thesis quotes 0.008, which this linear model cannot give together with 0.03)
    assert zero.damping == pytest.approx(0.03 * 2.87 / 4.89, rel=1e-6)
    np.testing.assert_allclose(resonance_hz(beam.params), [4.89])
    np.testing.assert_allclose(antiresonance_hz(beam.params), [2.87], rtol=1e-12)
    np.testing.assert_allclose(beam.antiresonance_hz(), [2.87], rtol=1e-12)
    # motor clamped: the clamped-free mode is the anti-resonance
    np.testing.assert_allclose(beam.natural_frequencies(clamped=["theta_m"]), [2.87], rtol=1e-9)
    np.testing.assert_allclose(beam.natural_frequencies(), [4.89], rtol=1e-9)


def test_two_modes_against_hand_polynomial():
    beam = get_plant("one-link-beam", n_modes=2)
    p = beam.params
    assert beam.coordinates == ("theta_m", "q1", "q2")
    w1, w2 = 2 * math.pi * p.f1, 2 * math.pi * p.f2
    d1, d2 = p.dPsi1, p.dPsi2
    # theta/T * It s^2 (s^2+w1^2)(s^2+w2^2) = (s^2+w1^2)(s^2+w2^2) + d1^2 s^2 (s^2+w2^2) + d2^2 s^2 (s^2+w1^2)
    P1, P2, S2 = np.array([1, 0, w1**2]), np.array([1, 0, w2**2]), np.array([1, 0, 0])
    num = np.polymul(P1, P2) + d1**2 * np.polymul(S2, P2) + d2**2 * np.polymul(S2, P1)
    zeros_hz = np.sort(np.abs(np.roots(num)))[::2] / (2 * math.pi)
    np.testing.assert_allclose(antiresonance_hz(p), zeros_hz, rtol=1e-9)
    np.testing.assert_allclose(beam.natural_frequencies(clamped=["theta_m"]), zeros_hz, rtol=1e-9)
    np.testing.assert_allclose(resonance_hz(p), [4.89, 38.0])
    np.testing.assert_allclose(beam.natural_frequencies(), [4.89, 38.0], rtol=1e-9)
    lin = beam.linearize(outputs=["theta_m"])
    z = oscillating(lin.transfer_function("torque", "theta_m").zero_modes())
    np.testing.assert_allclose([m.freq_hz for m in z], zeros_hz, rtol=1e-6)


def test_discrete_denominator_matches_eq_6_4(beam):
    # eq. 6.4 (with the erratum 5.92 -> 5.93): 1 - 3.97 z^-1 + 5.93 z^-2 - 3.95 z^-3 + 0.990 z^-4,
    # eq. 6.3 (H1): 1 - 1.97 z^-1 + 0.990 z^-2; printed to 3 digits
    d = beam.linearize(outputs=["theta_m"]).discretize(1 / 200.0)
    den = d.transfer_function("torque", "theta_m").den
    np.testing.assert_allclose(den, [1, -3.97, 5.93, -3.95, 0.990], atol=0.006)
    flex = np.polydiv(den, [1, -2, 1])[0]
    np.testing.assert_allclose(flex, [1, -1.97, 0.990], atol=0.006)


def test_static_relations_eq_6_6_and_quasi_static_strain(beam):
    p = beam.params
    lin = beam.linearize(outputs=["theta_m", "strain", "y_tip"])
    f_low = 1e-4  # Hz, quasi-static
    H = lin.freqresp(np.array([f_low]))[:, 0, 0]
    s = 2j * math.pi * f_low
    # quasi-static strain per volt: eq. 6.11 = 170.96 (um/m)/V, negative as in eq. 6.3 (b11 = -3.80)
    assert (H[1].real / KU) * 1e6 == pytest.approx(-170.96, rel=1e-6)
    # modal "torque / stiffness": q1 = dPsi1 T / (It w1^2)
    w1 = 2 * math.pi * 4.89
    assert H[1].real == pytest.approx(p.k_eps1 * p.dPsi1 / (p.It * w1**2), rel=1e-6)
    # rigid-body tip acceleration per volt: eq. 6.10, 1/N_a = 0.1577 mm per V per sample^2 at 200 Hz
    assert (s**2 * H[2]).real / KU == pytest.approx(0.1577e-3 * 200**2, rel=1e-6)
    # eq. 6.6: y_tip = a_p1 eps + a_p2 theta_m, a_p1 = 0.1234 mm/(um/m), a_p2 = 840 mm, any state
    rng = np.random.default_rng(5)
    q = rng.normal(size=(2, 11)) * [[1.0], [0.01]]
    out = beam.measure(q, np.zeros_like(q), np.zeros_like(q), np.zeros((1, 11)))
    np.testing.assert_allclose(out["y_tip"], 0.1234e-3 / 1e-6 * out["strain"] + 0.84 * out["theta_m"],
                               rtol=1e-12, atol=1e-15)
    assert all(v.shape == (11,) for v in out.values())
    assert set(out) == {"theta_m", "strain", "y_tip", "q1"}


def test_tip_is_eq_3_6(beam):
    p = beam.params
    q = np.array([[0.3], [0.02]])  # theta_m, q1
    alpha = 0.3 - p.dPsi1 * 0.02  # eq. 3.5
    out = beam.measure(q, 0 * q, 0 * q, np.zeros((1, 1)))
    assert out["y_tip"][0] == pytest.approx(p.l * alpha + p.Psi1_l * 0.02, rel=1e-12)  # eq. 3.6
    assert out["strain"][0] == pytest.approx(p.k_eps1 * 0.02, rel=1e-12)


@pytest.mark.parametrize("n_modes", [1, 2])
def test_mass_matrix_symmetric_positive_definite(n_modes):
    beam = get_plant("one-link-beam", n_modes=n_modes)
    p = beam.params
    d = np.array([p.dPsi1, p.dPsi2])[:n_modes]
    for pose in ([0.0], [1.0], [-2.5]):
        M = beam.mass_matrix(beam.equilibrium(pose).q)
        np.testing.assert_allclose(M, M.T)
        assert np.all(np.linalg.eigvalsh(M) > 0)
    hand = p.It * np.block([[np.ones((1, 1)), -d[None]], [-d[:, None], np.eye(n_modes) + np.outer(d, d)]])
    np.testing.assert_allclose(M, hand, rtol=1e-14)


@pytest.mark.parametrize("n_modes", [1, 2])
def test_equations_are_eq_3_4(n_modes):
    # in alpha coordinates (eq. 3.4): It alpha'' = T - Tf, It (q'' + 2 z w q' + w^2 q) = dPsi (T - Tf),
    # Tf = Cm theta_m' + Fm sgn(theta_m') the motor friction, theta_m = alpha + dPsi.q (eq. 3.5)
    beam = get_plant("one-link-beam", n_modes=n_modes, Cm=0.7)
    p = beam.params
    w = 2 * math.pi * np.array([p.f1, p.f2])[:n_modes]
    z = np.array([p.zeta1, p.zeta2])[:n_modes]
    d = np.array([p.dPsi1, p.dPsi2])[:n_modes]
    rng = np.random.default_rng(6)
    for _ in range(4):
        q = rng.normal(size=n_modes + 1)
        qd = rng.normal(size=n_modes + 1)
        T = rng.uniform(-100, 100)
        qdd = beam.accelerations(q, qd, np.array([T]))
        Tf = 0.7 * qd[0] + 6.0 * np.sign(qd[0])
        alpha_dd = qdd[0] - d @ qdd[1:]
        assert p.It * alpha_dd == pytest.approx(T - Tf, rel=1e-10)
        np.testing.assert_allclose(p.It * (qdd[1:] + 2 * z * w * qd[1:] + w**2 * q[1:]), d * (T - Tf),
                                   rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(Plant.accelerations(beam, q, qd, np.array([T])), qdd, rtol=1e-12, atol=1e-12)
    # vectorised smooth_forces
    Q = rng.normal(size=(n_modes + 1, 4))
    assert beam.smooth_forces(Q, Q).shape == (n_modes + 1, 4)


@pytest.mark.parametrize("n_modes", [1, 2])
def test_energy_conserved_without_damping(n_modes):
    beam = get_plant("one-link-beam", n_modes=n_modes, zeta1=0.0, zeta2=0.0, Cm=0.0, Fm=0.0)
    p = beam.params
    w = 2 * math.pi * np.array([p.f1, p.f2])[:n_modes]
    d = np.array([p.dPsi1, p.dPsi2])[:n_modes]
    n = n_modes + 1

    def hand_energy(x):  # eq. 3.4's energy in alpha coordinates: It/2 (alpha'^2 + q'^2 + w^2 q^2)
        q, qd = x[:n], x[n:]
        alpha_d = qd[0] - d @ qd[1:]
        return 0.5 * p.It * (alpha_d**2 + qd[1:] @ qd[1:] + (w**2) @ q[1:] ** 2)

    x0 = np.concatenate([[0.0], 0.01 * np.ones(n_modes), [1.0], -0.2 * np.ones(n_modes)])
    sol = solve_ivp(lambda t, x: np.concatenate([x[n:], beam.accelerations(x[:n], x[n:], np.zeros(1))]),
                    (0.0, 2.0), x0, method="DOP853", rtol=1e-10, atol=1e-12)
    E = np.array([hand_energy(sol.y[:, k]) for k in range(sol.y.shape[1])])
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-6
    assert beam.energy(x0[:n], x0[n:]) == pytest.approx(hand_energy(x0), rel=1e-12)


def test_overrides_and_bad_parameters():
    b = get_plant("one-link-beam", f1=5.5)
    np.testing.assert_allclose(b.natural_frequencies(), [5.5], rtol=1e-9)
    np.testing.assert_allclose(b.antiresonance_hz(), [5.5 / math.sqrt(1 + b.params.dPsi1**2)], rtol=1e-12)
    b = get_plant("one-link-beam", params=OneLinkBeamParams(Fm=0.0))
    np.testing.assert_allclose(b.coulomb(), [0.0, 0.0])
    np.testing.assert_allclose(get_plant("one-link-beam").coulomb(), [6.0, 0.0])
    with pytest.raises(OptionError, match=r"unknown parameter\(s\) \['omega1'\]"):
        get_plant("one-link-beam", omega1=30.0)
    with pytest.raises(OptionError, match="n_modes must be 1 or 2, got 3"):
        get_plant("one-link-beam", n_modes=3)
    with pytest.raises(OptionError, match="It must be > 0"):
        get_plant("one-link-beam", It=0.0)
    with pytest.raises(OptionError, match="pose lists theta_m only"):
        get_plant("one-link-beam").equilibrium([0.0, 1.0])
    with pytest.raises(NotFoundError, match="no output 'tip'"):
        get_plant("one-link-beam").linearize(outputs=["tip"])
    with pytest.raises(NotFoundError, match="cannot clamp"):
        get_plant("one-link-beam").linearize(clamped=["alpha"])


def test_metadata_on_every_field():
    import dataclasses

    for f in dataclasses.fields(OneLinkBeamParams):
        assert f.metadata["units"] and f.metadata["source"], f.name
