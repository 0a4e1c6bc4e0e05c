"""Two-link robot with a flexible first joint (thesis ch. 8): checks against hand formulas
and the thesis' numbers (Table 8.1, section 8.2)."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flexid.errors import OptionError
from flexid.plants import get_plant, plant_names
from flexid.plants.base import Plant
from flexid.plants.two_link import TwoLinkFlexibleJoint, TwoLinkParams

# Table 8.1, identified column, and the beam lengths of 8.2, typed in by hand
IM1, CM1, FM1, CM2, FM2, KJ1, A2, A1, AC = 1.936, 1.4, 5.28, 0.4, 1.37, 1223.0, 0.853, 6.42, 1.05
L1, L2 = 0.499, 0.566


@pytest.fixture
def robot() -> TwoLinkFlexibleJoint:
    return get_plant("two-link-flexible-joint")


def hand_mass(th2: float) -> np.ndarray:
    c = math.cos(th2)
    return np.array([[IM1, 0, 0], [0, A1 + 2 * AC * c, A2 + AC * c], [0, A2 + AC * c, A2]])


def test_registered_with_table_8_1_defaults(robot):
    assert "two-link-flexible-joint" in plant_names()
    p = robot.params
    assert (p.Im1, p.Cm1, p.Fm1, p.Cm2, p.Fm2, p.Kj1, p.A2, p.A1, p.Ac) == (IM1, CM1, FM1, CM2, FM2, KJ1, A2, A1, AC)
    assert (p.l1, p.l2) == (L1, L2)
    assert robot.nominal() == {"Im1": (1.6, "kg*m^2"), "Kj1": (1150.0, "N*m/rad"), "A2": (0.915, "kg*m^2"),
                               "A1": (7.17, "kg*m^2"), "Ac": (1.085, "kg*m^2")}
    assert robot.default_sample_rate() == 100.0
    assert (robot.max_torque1, robot.max_torque2) == (200.0, 45.0)
    assert robot.truth()["Kj1"] == (1223.0, "N*m/rad")


def test_sensor_resolutions_match_section_8_2(robot):
    # 8.2 prints one pulse = 6.1359e-6 rad (motor 1) and 9.5874e-6 rad (motor 2)
    assert robot.signal_spec("theta_m1").resolution == pytest.approx(6.1359e-6, rel=1e-4)
    assert robot.signal_spec("theta_l2").resolution == pytest.approx(9.5874e-6, rel=1e-4)
    assert robot.signal_spec("q_j1").resolution == 4.071e-5
    assert robot.signal_spec("theta_l1").resolution is None
    roles = [(s.name, s.role, s.units) for s in robot.signal_specs()]
    assert roles[:2] == [("torque1", "input", "N*m"), ("torque2", "input", "N*m")]
    assert {r[0] for r in roles[2:]} == {"theta_m1", "theta_l1", "theta_l2", "q_j1"}
    assert all(r[2] == "rad" for r in roles[2:])


def test_measure_shapes_and_lvdt(robot):
    N = 7
    rng = np.random.default_rng(1)
    q = rng.normal(size=(3, N))
    out = robot.measure(q, np.zeros((3, N)), np.zeros((3, N)), np.zeros((2, N)))
    assert set(out) == {"theta_m1", "theta_l1", "theta_l2", "q_j1"}
    assert all(v.shape == (N,) for v in out.values())
    np.testing.assert_allclose(out["q_j1"], q[1] - q[0])
    np.testing.assert_allclose(out["theta_l1"], out["theta_m1"] + out["q_j1"])
    np.testing.assert_allclose(out["theta_l2"], q[2])


@pytest.mark.parametrize("th2", [0.0, 0.7, math.pi / 2, 2.5, math.pi, -1.2])
def test_mass_matrix_symmetric_positive_definite(robot, th2):
    M = robot.mass_matrix(np.array([0.3, -0.2, th2]))
    np.testing.assert_allclose(M, M.T)
    assert np.all(np.linalg.eigvalsh(M) > 0)
    np.testing.assert_allclose(M, hand_mass(th2), rtol=1e-14)


def test_equations_of_motion_are_8_1_to_8_3_with_velocities_squared(robot):
    rng = np.random.default_rng(2)
    for _ in range(5):
        q = rng.uniform(-3, 3, 3)
        qd = rng.uniform(-4, 4, 3)
        u = rng.uniform(-50, 50, 2)
        qdd = robot.accelerations(q, qd, u)
        tm1, tl1, tl2 = q
        dm1, dl1, dl2 = qd
        am1, al1, al2 = qdd
        s, c = math.sin(tl2), math.cos(tl2)
        tf1 = CM1 * dm1 + FM1 * np.sign(dm1)
        tf2 = CM2 * dl2 + FM2 * np.sign(dl2)
        e81 = IM1 * am1 + tf1 - KJ1 * (tl1 - tm1) - u[0]
        e82 = (A2 + AC * c) * al1 + A2 * al2 + AC * dl1**2 * s + tf2 - u[1]
        e83 = ((A1 + 2 * AC * c) * al1 + (A2 + AC * c) * al2 - 2 * AC * dl1 * dl2 * s - AC * dl2**2 * s
               + KJ1 * (tl1 - tm1))
        np.testing.assert_allclose([e81, e82, e83], 0.0, atol=1e-9)
        # the generic path (mass_matrix + smooth_forces + coulomb) agrees with the fast path
        np.testing.assert_allclose(Plant.accelerations(robot, q, qd, u), qdd, rtol=1e-12, atol=1e-12)


def test_smooth_forces_vectorised(robot):
    rng = np.random.default_rng(3)
    q = rng.normal(size=(3, 5))
    qd = rng.normal(size=(3, 5))
    h = robot.smooth_forces(q, qd)
    assert h.shape == (3, 5)
    for k in range(5):
        np.testing.assert_allclose(h[:, k], robot.smooth_forces(q[:, k], qd[:, k]))


def test_spring_term_and_static_deflection(robot):
    # at rest the only force is the spring: Kj1 * q_j1 on link 1, -Kj1 * q_j1 on motor 1
    d = 0.004
    h = robot.smooth_forces(np.array([0.1, 0.1 + d, 0.9]), np.zeros(3))
    np.testing.assert_allclose(h, [-KJ1 * d, KJ1 * d, 0.0], rtol=1e-12, atol=1e-12)
    # link 1 blocked, constant torque T on motor 1: deflection q_j1 = -T/Kj1 (motor side turns by T/Kj1)
    T = 100.0
    lin = robot.linearize([0.0, 0.4], clamped=["theta_l1", "theta_l2"], outputs=["theta_m1"])
    q_j1 = 0.0 - T * lin.transfer_function("torque1", "theta_m1").dcgain()  # theta_l1 - theta_m1
    assert q_j1 == pytest.approx(-T / KJ1, rel=1e-6)
    # the blocked motor oscillates at sqrt(Kj1/Im1)
    (mode,) = [m for m in lin.pole_modes() if m.freq_hz > 0]
    assert mode.freq_hz == pytest.approx(math.sqrt(KJ1 / IM1) / (2 * math.pi), rel=1e-6)
    # time simulation of the same (more motor damping so that it settles fast): static deflection
    damped = get_plant("two-link-flexible-joint", Cm1=40.0)
    sol = solve_ivp(lambda t, x: np.concatenate([x[3:], _blocked_acc(damped, x, T)]), (0, 10), np.zeros(6),
                    rtol=1e-9, atol=1e-12)
    qj1 = damped.measure(sol.y[:3], sol.y[3:], sol.y[3:], np.zeros((2, sol.y.shape[1])))["q_j1"]
    assert qj1[-1] == pytest.approx(-T / KJ1, rel=1e-4)


def _blocked_acc(robot, x, T):
    # link 1 held at 0 by a reaction, link 2 held too: only motor 1 moves (no Coulomb, below it would stick)
    q, qd = x[:3], x[3:]
    h = robot.smooth_forces(q, qd)
    return np.array([(T - h[0]) / IM1, 0.0, 0.0])


def _hand_resonance(th2, clamped=False, Im1=IM1, Kj1=KJ1):
    c = math.cos(th2)
    J = A1 + 2 * AC * c if clamped else A1 - A2 - AC**2 * c**2 / A2
    return math.sqrt(Kj1 * (1 / Im1 + 1 / J)) / (2 * math.pi), math.sqrt(Kj1 / J) / (2 * math.pi)


@pytest.mark.parametrize("th2", [0.0, 0.5, math.pi / 2, 2.0, math.pi])
def test_linearised_resonance_and_antiresonance(robot, th2):
    f_res, f_anti = _hand_resonance(th2)
    lin = robot.linearize([0.3, th2])
    (f,) = robot.natural_frequencies([0.3, th2])
    assert f == pytest.approx(f_res, rel=1e-6)
    assert robot.resonance_hz(th2) == pytest.approx(f_res, rel=1e-12)
    assert robot.antiresonance_hz(th2) == pytest.approx(f_anti, rel=1e-12)
    # damped poles: the oscillating pair is near the undamped formula
    osc = [m for m in lin.pole_modes() if m.freq_hz > 0.5 and m.damping < 0.5]
    assert len(osc) == 1 and osc[0].freq_hz == pytest.approx(f_res, rel=1e-3)
    # transmission zeros of the collocated torque1 -> theta_m1 (motor 2 free)
    zeros = [m for m in lin.transfer_function("torque1", "theta_m1").zero_modes() if m.freq_hz > 0.5 and m.damping < 0.5]
    assert len(zeros) == 1 and zeros[0].freq_hz == pytest.approx(f_anti, rel=1e-3)
    # motor 2 clamped
    fc, _ = _hand_resonance(th2, clamped=True)
    (f,) = robot.natural_frequencies([0.3, th2], clamped=["theta_l2"])
    assert f == pytest.approx(fc, rel=1e-6)
    assert robot.resonance_hz(th2, link2_clamped=True) == pytest.approx(fc, rel=1e-12)


def test_first_resonance_range_section_8_2(robot):
    # 8.2: "The first resonance frequency varies from 4.6 Hz to 4.8 Hz as a function of the
    # position of the second link". Table 8.1 with motor 2 free gives 4.644 .. 4.822 Hz.
    th2 = np.linspace(-math.pi, math.pi, 73)
    f = np.array([robot.natural_frequencies([0.0, t])[0] for t in th2])
    assert f.min() == pytest.approx(_hand_resonance(math.pi / 2)[0], rel=1e-6)
    assert f.max() == pytest.approx(_hand_resonance(0.0)[0], rel=1e-6)
    assert 4.55 < f.min() < 4.65 and 4.75 < f.max() < 4.85
    assert th2[np.argmin(f)] == pytest.approx(math.pi / 2, abs=0.1) or th2[np.argmin(f)] == pytest.approx(
        -math.pi / 2, abs=0.1)


def _hand_energy(x):
    tm1, tl1, tl2, dm1, dl1, dl2 = x
    c = math.cos(tl2)
    kin = 0.5 * IM1 * dm1**2 + 0.5 * (A1 + 2 * AC * c) * dl1**2 + (A2 + AC * c) * dl1 * dl2 + 0.5 * A2 * dl2**2
    return kin + 0.5 * KJ1 * (tl1 - tm1) ** 2


@pytest.mark.parametrize("path", ["fast", "generic"])
def test_energy_conserved_without_friction(path):
    robot = get_plant("two-link-flexible-joint", Cm1=0.0, Cm2=0.0, Fm1=0.0, Fm2=0.0)
    acc = robot.accelerations if path == "fast" else (lambda q, qd, u: Plant.accelerations(robot, q, qd, u))
    u = np.zeros(2)
    x0 = np.array([0.0, 0.05, 0.4, 2.0, -1.0, 6.0])  # large link-2 speed: Coriolis terms matter

    def rhs(t, x):
        return np.concatenate([x[3:], acc(x[:3], x[3:], u)])

    sol = solve_ivp(rhs, (0.0, 3.0), x0, method="DOP853", rtol=1e-10, atol=1e-12, dense_output=False)
    E = np.array([_hand_energy(sol.y[:, k]) for k in range(sol.y.shape[1])])
    assert np.ptp(sol.y[2]) > 1.0  # link 2 really moved
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-6


def test_energy_method_matches_hand_formula(robot):
    x = np.array([0.1, 0.13, 1.1, 0.5, -0.7, 2.0])
    assert robot.energy(x[:3], x[3:]) == pytest.approx(_hand_energy(x), rel=1e-12)


def test_forward_kinematics_known_points(robot):
    x, y = robot.forward_kinematics(0.0, 0.0)
    assert (x, y) == pytest.approx((L1 + L2, 0.0))
    x, y = robot.forward_kinematics(math.pi / 2, -math.pi / 2)
    assert (x, y) == pytest.approx((L2, L1))
    x, y = robot.forward_kinematics(0.0, math.pi)
    assert (x, y) == pytest.approx((L1 - L2, 0.0))


@pytest.mark.parametrize("elbow", [1, -1])
def test_kinematics_round_trip(robot, elbow):
    rng = np.random.default_rng(4)
    t1 = rng.uniform(-math.pi, math.pi, 50)
    t2 = elbow * rng.uniform(0.05, math.pi - 0.05, 50)
    x, y = robot.forward_kinematics(t1, t2)
    a1, a2 = robot.inverse_kinematics(x, y, elbow=elbow)
    np.testing.assert_allclose(a2, t2, atol=1e-9)
    np.testing.assert_allclose(np.angle(np.exp(1j * (a1 - t1))), 0.0, atol=1e-9)
    # scalar call too
    b1, b2 = robot.inverse_kinematics(float(x[0]), float(y[0]), elbow=elbow)
    assert (float(b1), float(b2)) == pytest.approx((a1[0], a2[0]))


def test_kinematics_errors(robot):
    with pytest.raises(OptionError, match="out of reach"):
        robot.inverse_kinematics(1.2, 0.0)
    with pytest.raises(OptionError, match="out of reach"):
        robot.inverse_kinematics(0.01, 0.0)
    with pytest.raises(OptionError, match="elbow must be 1 or -1"):
        robot.inverse_kinematics(0.5, 0.5, elbow=0)


def test_overrides_and_bad_parameters():
    r = get_plant("two-link-flexible-joint", Kj1=1000.0)
    assert r.params.Kj1 == 1000.0 and r.params.Im1 == IM1
    assert r.resonance_hz(0.0) == pytest.approx(_hand_resonance(0.0, Kj1=1000.0)[0], rel=1e-12)
    assert r.natural_frequencies([0, 0])[0] == pytest.approx(_hand_resonance(0.0, Kj1=1000.0)[0], rel=1e-6)
    r = get_plant("two-link-flexible-joint", params=TwoLinkParams(Im1=1.6))
    assert r.params.Im1 == 1.6
    with pytest.raises(OptionError, match=r"unknown parameter\(s\) \['Kj2'\]"):
        get_plant("two-link-flexible-joint", Kj2=1000.0)
    with pytest.raises(OptionError, match="positive definite"):
        get_plant("two-link-flexible-joint", Ac=3.0)
    with pytest.raises(OptionError, match="Kj1 must be > 0"):
        get_plant("two-link-flexible-joint", Kj1=-1.0)
    with pytest.raises(OptionError, match="pose must list theta_l1, theta_l2"):
        get_plant("two-link-flexible-joint").equilibrium([0.1, 0.2, 0.3])


def test_equilibrium_has_no_deflection(robot):
    eq = robot.equilibrium([0.4, -0.9])
    np.testing.assert_allclose(eq.q, [0.4, 0.4, -0.9])
    np.testing.assert_allclose(eq.u, [0.0, 0.0])
    np.testing.assert_allclose(robot.smooth_forces(eq.q, np.zeros(3)), 0.0)


def test_metadata_on_every_field():
    import dataclasses

    for f in dataclasses.fields(TwoLinkParams):
        assert f.metadata["units"] and f.metadata["source"], f.name
