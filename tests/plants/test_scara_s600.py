"""Adept Cobra S600 (Farah et al. 2021): checks against hand formulas and the paper's numbers."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flexid.errors import OptionError
from flexid.plants import get_plant
from flexid.plants.scara_s600 import TABLE_1

# Table 2 and sec. 2.3, typed in again here
m1, m2, Lc1, Lc2, I1, I2 = 12.0, 6.21, 0.12, 0.225, 0.082, 0.212
L1, L2 = 0.324489, 0.275019
k1, k2 = 124743.0, 12062.0


def hand_A(q2):
    """Standard two-link inertia matrix (Lc2 in the coupling, the erratum of eq. 2)."""
    a11 = m1 * Lc1**2 + m2 * (L1**2 + Lc2**2 + 2 * L1 * Lc2 * math.cos(q2)) + I1 + I2
    a12 = m2 * (Lc2**2 + L1 * Lc2 * math.cos(q2)) + I2
    a22 = m2 * Lc2**2 + I2
    return a11, a12, a22


def hand_freqs_hz(q2):
    """Roots of det(K - w^2 A) = 0: (a11 a22 - a12^2) w^4 - (k1 a22 + k2 a11) w^2 + k1 k2 = 0."""
    a11, a12, a22 = hand_A(q2)
    a, b, c = a11 * a22 - a12**2, -(k1 * a22 + k2 * a11), k1 * k2
    d = math.sqrt(b * b - 4 * a * c)
    return [math.sqrt((-b - d) / (2 * a)) / (2 * math.pi), math.sqrt((-b + d) / (2 * a)) / (2 * math.pi)]


@pytest.mark.parametrize("q2", [-2.5, -math.pi / 2, 0.0, math.pi / 4, math.pi / 2, math.pi])
def test_link_mass_matrix_and_full_mass_matrix(q2):
    scara = get_plant("scara-s600")
    a11, a12, a22 = hand_A(q2)
    assert scara.link_mass_matrix(q2) == pytest.approx(np.array([[a11, a12], [a12, a22]]), rel=1e-12)
    M = scara.mass_matrix(np.array([0.1, q2, 0.1, q2]))
    assert np.allclose(M, M.T)
    assert np.all(np.linalg.eigvalsh(M) > 0)


@pytest.mark.parametrize("deg", [0.0, 45.0, 90.0])
def test_modal_frequencies_eq4_vs_hand_and_generic_linearisation(deg):
    scara = get_plant("scara-s600")
    pose = [0.3, math.radians(deg)]
    f = scara.modal_frequencies(pose)
    assert f == pytest.approx(hand_freqs_hz(pose[1]), rel=1e-10)
    # motors clamped in the generic linearisation = Farah eq. 4
    assert scara.natural_frequencies(pose, clamped=["theta_m1", "theta_m2"]) == pytest.approx(f, rel=1e-6)


def test_modal_frequencies_against_table_1():
    scara = get_plant("scara-s600")
    f0 = scara.modal_frequencies([0.0, 0.0])
    f45 = scara.modal_frequencies([0.0, math.pi / 4])
    f90 = scara.modal_frequencies([0.0, math.pi / 2])
    # extended arm: first mode within 2 % of the measured 20.33 Hz; second 11 % high (91.1 vs 81.96)
    assert f0[0] == pytest.approx(TABLE_1[0.0][0][0], rel=0.02)
    assert f0[1] == pytest.approx(91.08, abs=0.05)
    # seed README: about 22.8 Hz at 90 deg against the measured 31.98 Hz
    assert f90[0] == pytest.approx(22.8, abs=0.05)
    assert f90[0] < 0.75 * TABLE_1[90.0][0][0]
    assert f45 == pytest.approx([21.30, 75.26], abs=0.01)


def test_damping_rule_reproduces_published_c1_c2():
    scara = get_plant("scara-s600")
    zeta = TABLE_1[0.0][1]  # extended arm: 9.51 %, 2.18 %
    c = scara.modal_damping(zeta, [0.0, 0.0])
    assert c == pytest.approx([57.484, 12.983], rel=0.01)
    # the per-joint reading 2 zeta_i sqrt(k_i A_ii) does not (about 103 and 3.5)
    a11, _, a22 = hand_A(0.0)
    assert 2 * zeta[0] * math.sqrt(k1 * a11) == pytest.approx(102.8, abs=0.1)


def test_energy_conserved_without_damping_and_friction():
    scara = get_plant("scara-s600", c1=0.0, c2=0.0, Fv1=0.0, Fv2=0.0, Fs1=0.0, Fs2=0.0)
    q0 = np.array([0.3, -1.0, 0.3 + 1e-3, -1.0 - 2e-3])
    qd0 = np.array([2.0, -3.0, 2.5, -2.0])

    def rhs(t, x):
        return np.concatenate([x[4:], scara.accelerations(x[:4], x[4:], np.zeros(2), coulomb_sign=np.zeros(4))])

    sol = solve_ivp(rhs, (0.0, 0.3), np.concatenate([q0, qd0]), method="DOP853", rtol=1e-10, atol=1e-12,
                    t_eval=np.linspace(0, 0.3, 31))
    assert sol.success
    E = np.array([scara.energy(x[:4], x[4:]) for x in sol.y.T])
    # hand value of the initial energy: rotors, links (Lagrangian of eq. 2), springs
    a11, a12, a22 = hand_A(-1.0 - 2e-3)
    E0 = (0.5 * 0.02 * (2.0**2 + 3.0**2) + 0.5 * (a11 * 2.5**2 + 2 * a12 * 2.5 * -2.0 + a22 * 2.0**2)
          + 0.5 * k1 * 1e-3**2 + 0.5 * k2 * 2e-3**2)
    assert E[0] == pytest.approx(E0, rel=1e-12)
    assert np.max(np.abs(E - E0)) / E0 < 1e-6
    assert np.ptp(sol.y[3]) > 0.3  # the elbow really moved


def test_rigid_torque_is_eq2_with_lc2():
    scara = get_plant("scara-s600")
    q, qd, qdd = np.array([0.4, 0.7]), np.array([1.5, -2.0]), np.array([3.0, 4.0])
    a11, a12, a22 = hand_A(0.7)
    h = m2 * L1 * Lc2 * math.sin(0.7)
    t1 = a11 * 3 + a12 * 4 - h * (2 * 1.5 * -2.0 + 4.0) + 23.12 * 1.5 + 2.73
    t2 = a12 * 3 + a22 * 4 + h * 1.5**2 + 8.915 * -2.0 - 3.61
    assert scara.rigid_torque(q, qd, qdd) == pytest.approx([t1, t2], rel=1e-12)
    # vectorised over time
    out = scara.rigid_torque(np.tile(q[:, None], 3), np.tile(qd[:, None], 3), np.tile(qdd[:, None], 3))
    assert out.shape == (2, 3)


def test_static_deflection_is_torque_over_stiffness():
    # links held (clamped), constant motor torque: motor angle moves by torque / k
    scara = get_plant("scara-s600")
    lin = scara.linearize([0.2, -0.5], clamped=["q1", "q2"])
    dc = -lin.C @ np.linalg.solve(lin.A, lin.B)
    assert dc == pytest.approx(np.diag([1 / k1, 1 / k2]), rel=1e-6, abs=1e-15)
    eq = scara.equilibrium([0.2, -0.5])
    assert eq.q == pytest.approx([0.2, -0.5, 0.2, -0.5]) and eq.u == pytest.approx([0.0, 0.0])


def test_forward_kinematics_against_table_3():
    scara = get_plant("scara-s600")
    # desired pose of Table 3: q = (3 pi/4, -1) -> (-0.1709, 0.498) m
    x, y = scara.forward_kinematics(3 * math.pi / 4, -1.0)
    assert (x, y) == pytest.approx((-0.1709, 0.498), abs=3e-4)
    # initial pose (pi/2, -pi/2): eq. 1 gives (L2, L1); Table 3 prints them swapped (0.324489, 0.275019)
    x, y = scara.forward_kinematics(math.pi / 2, -math.pi / 2)
    assert (x, y) == pytest.approx((0.275019, 0.324489), abs=1e-12)


@pytest.mark.parametrize("elbow", [-1, 1])
def test_kinematics_round_trip(elbow):
    scara = get_plant("scara-s600")
    rng = np.random.default_rng(3)
    q1 = rng.uniform(-3.0, 3.0, 50)
    q2 = elbow * rng.uniform(0.05, 3.0, 50)
    x, y = scara.forward_kinematics(q1, q2)
    r1, r2 = scara.inverse_kinematics(x, y, elbow=elbow)
    assert r2 == pytest.approx(q2, abs=1e-9)
    assert np.angle(np.exp(1j * (r1 - q1))) == pytest.approx(np.zeros(50), abs=1e-9)
    # scalar in, scalar out; independent check of the reach: |tip| from the law of cosines
    xs, ys = scara.forward_kinematics(0.0, 1.0)
    assert math.hypot(xs, ys) == pytest.approx(math.sqrt(L1**2 + L2**2 + 2 * L1 * L2 * math.cos(1.0)))
    assert float(scara.inverse_kinematics(xs, ys, elbow=1)[1]) == pytest.approx(1.0)


def test_measure_currents_and_tip():
    scara = get_plant("scara-s600", Kt1=8.0, Kt2=4.0)
    N = 4
    q = np.vstack([np.zeros(N), np.zeros(N), np.linspace(0, 1, N), np.full(N, math.pi / 2)])
    u = np.vstack([np.full(N, 16.0), np.full(N, -2.0)])
    out = scara.measure(q, np.zeros((4, N)), np.zeros((4, N)), u)
    assert set(out) == {s.name for s in scara.signal_specs() if s.role == "output"}
    assert all(v.shape == (N,) for v in out.values())
    assert out["current1"] == pytest.approx(np.full(N, 2.0))  # eq. 5: torque = current * K_j
    assert out["current2"] == pytest.approx(np.full(N, -0.5))
    th = np.linspace(0, 1, N)
    assert out["x_tip"] == pytest.approx(L1 * np.cos(th) - L2 * np.sin(th))
    assert out["y_tip"] == pytest.approx(L1 * np.sin(th) + L2 * np.cos(th))


def test_closed_form_accelerations_match_generic_solve():
    from flexid.plants.base import Plant

    scara = get_plant("scara-s600")
    rng = np.random.default_rng(7)
    for _ in range(5):
        q, qd, u = rng.normal(size=4), rng.normal(size=4), rng.normal(size=2) * 10
        sgn = rng.uniform(-1, 1, 4)
        assert scara.accelerations(q, qd, u, sgn) == pytest.approx(Plant.accelerations(scara, q, qd, u, sgn), rel=1e-9)
        assert scara.accelerations(q, qd, u) == pytest.approx(Plant.accelerations(scara, q, qd, u), rel=1e-9)


def test_bad_inputs_raise():
    with pytest.raises(OptionError, match="unknown parameter.*L3"):
        get_plant("scara-s600", L3=0.1)
    with pytest.raises(OptionError, match="'k1' must be > 0"):
        get_plant("scara-s600", k1=0.0)
    scara = get_plant("scara-s600")
    with pytest.raises(OptionError, match="out of reach"):
        scara.inverse_kinematics(1.0, 0.0)
    with pytest.raises(OptionError, match="elbow must be"):
        scara.inverse_kinematics(0.3, 0.2, elbow=0)
    with pytest.raises(OptionError, match="pose must be"):
        scara.equilibrium([0.1])
