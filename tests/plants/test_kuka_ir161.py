"""KUKA IR 161/60 axes 2-3 (thesis ch. 9): checks against hand formulas and the thesis' numbers."""

import math

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp

from flexid.errors import OptionError
from flexid.plants import get_plant
from flexid.plants.kuka_ir161 import (
    KukaIR161Params,
    omega_l,
    omega_p,
    omega_z,
    table_9_5_params,
)

POSE_28 = (0.489, -0.489)  # Table 9.4 / stepped-sine pose
NO_GRAVITY = dict(m3gx3c=0.0, m3gl2_m2gx2c=0.0, Kcomp=0.0)


def _zeros(lin, inp, out):
    """Finite transmission zeros (Rosenbrock pencil) of one SISO channel of a StateSpace."""
    A, B, C, D = lin.A, lin.B[:, [inp]], lin.C[[out], :], lin.D[[out]][:, [inp]]
    n = A.shape[0]
    P = np.block([[A, B], [C, D]])
    E = np.zeros_like(P)
    E[:n, :n] = np.eye(n)
    z = scipy.linalg.eigvals(P, E)
    return z[np.isfinite(z)]


def _hz(w):
    return np.sort(np.abs(w)) / (2 * np.pi)


def test_table_9_2_derived_parameters_from_geometry():
    # Table 9.2: A2 = 593 kg m^2, Ac = 83.2, m3 g x3c = 839 N m, m3 g l2 + m2 g x2c = 4030 N m
    p = KukaIR161Params.from_geometry()
    assert p.A2 == pytest.approx(593.0, rel=1e-3)
    assert p.Ac == pytest.approx(83.2, rel=1e-3)
    assert p.m3gx3c == pytest.approx(839.0, rel=1e-3)
    assert p.m3gl2_m2gx2c == pytest.approx(4030.0, rel=1e-3)
    d = KukaIR161Params()
    assert (d.r2, d.r3, d.Im2, d.Kj2, d.Kj3, d.Fm2, d.Fm3) == (166.8, 129.268, 0.013, 1.722e6, 0.626e6, 0.670, 0.487)


@pytest.mark.parametrize("pose", [POSE_28, (math.pi / 4, -math.pi / 4), (math.pi / 3, -math.pi / 3), (1.2, 0.3)])
def test_static_deflection_is_gravity_torque_over_stiffness(pose):
    kuka = get_plant("kuka-ir161")
    th2, th3 = pose
    # hand formula: gravity of B2/B3 (Table 9.2 values) minus the hydraulic compensation 3690 (pi/2 - th2)
    G3 = 839.0 * math.cos(th2 + th3)
    G2 = G3 + 4030.0 * math.cos(th2) - 3690.0 * (math.pi / 2 - th2)
    eq = kuka.equilibrium(pose)
    qj2 = eq.q[2] - eq.q[0] / 166.8
    qj3 = eq.q[3] - eq.q[1] / 129.268
    assert qj2 == pytest.approx(-G2 / 1.722e6, rel=1e-9)
    assert qj3 == pytest.approx(-G3 / 0.626e6, rel=1e-9)
    assert eq.u == pytest.approx([G2 / 166.8, G3 / 129.268], rel=1e-9)
    assert eq.q[2:] == pytest.approx(pose)
    # and it is a rest point of the full equations
    acc = kuka.accelerations(eq.q, np.zeros(4), eq.u, coulomb_sign=np.zeros(4))
    assert np.max(np.abs(acc)) < 1e-8


def test_compensation_opposes_gravity_within_motor_limits():
    # at 45/-45 deg: 839 + 4030 cos 45 - 3690 pi/4 = 790.5 N m on the link, 4.74 N m at motor 2,
    # well under the 33.2 N m system limit of Table 9.1; links 2 and 3 vertical: no torque at all
    kuka = get_plant("kuka-ir161")
    assert kuka.equilibrium((math.pi / 4, -math.pi / 4)).u[0] == pytest.approx(790.5 / 166.8, rel=2e-3)
    assert kuka.equilibrium((math.pi / 2, 0.0)).u == pytest.approx([0.0, 0.0], abs=1e-9)
    # link 2 vertical, link 3 horizontal: only link 3's m3 g x3c = 839 N m remains on both axes
    assert kuka.equilibrium((math.pi / 2, -math.pi / 2)).u[0] == pytest.approx(839.0 / 166.8, rel=1e-12)
    # sec. 9.4.1: axis 3 holds m3 g x3c cos(th2 + th3) / r3
    assert kuka.equilibrium((1.0, -0.5)).u[1] == pytest.approx(839.0 * math.cos(0.5) / 129.268, rel=1e-12)


@pytest.mark.parametrize("th3", [-math.pi, -1.0, 0.0, 0.489, 2.0])
def test_mass_matrix_symmetric_positive_definite(th3):
    kuka = get_plant("kuka-ir161")
    M = kuka.mass_matrix(np.array([0.0, 0.0, 0.3, th3]))
    assert np.allclose(M, M.T)
    assert np.all(np.linalg.eigvalsh(M) > 0)
    # eq. 9.2: A22 = A2 + 2 Ac cos th3, A23 = Iz3 + Ac cos th3
    assert M[2, 2] == pytest.approx(593.0 + 2 * 83.2 * math.cos(th3))
    assert M[2, 3] == pytest.approx(212.5 + 83.2 * math.cos(th3))


def test_energy_conserved_without_friction():
    kuka = get_plant("kuka-ir161", Fm2=0.0, Fm3=0.0, Cm2=0.0, Cm3=0.0)
    eq = kuka.equilibrium(POSE_28)
    q0 = eq.q + np.array([0.0, 0.0, 2e-3, -3e-3])
    qd0 = np.array([30.0, -40.0, 0.6, -0.9])  # large link speeds: Coriolis terms matter
    u = eq.u

    def rhs(t, x):
        return np.concatenate([x[4:], kuka.accelerations(x[:4], x[4:], u, coulomb_sign=np.zeros(4))])

    sol = solve_ivp(rhs, (0.0, 0.6), np.concatenate([q0, qd0]), method="DOP853", rtol=1e-10, atol=1e-10,
                    dense_output=False, t_eval=np.linspace(0, 0.6, 61))
    assert sol.success
    # the constant torques do work u . theta_m: include it in the conserved quantity
    E = np.array([kuka.energy(x[:4], x[4:]) - u @ x[:2] for x in sol.y.T])
    kin = max(0.5 * x[4:] @ kuka.mass_matrix(x[:4]) @ x[4:] for x in sol.y.T)
    assert np.max(np.abs(E - E[0])) / kin < 1e-6
    assert np.ptp(sol.y[3]) > 0.1  # the elbow really moved


def test_analytical_formulas_match_generic_linearisation_without_gravity():
    kuka = get_plant("kuka-ir161", Cm2=0.0, Cm3=0.0, **NO_GRAVITY)
    p = kuka.params
    th3 = POSE_28[1]
    wz, wp3, wp2, wl = omega_z(p, th3), omega_p(p, th3, 3), omega_p(p, th3, 2), omega_l(p)
    two_pi = 2 * np.pi
    # eq. 9.8: first resonance with both motors clamped
    f = kuka.natural_frequencies(POSE_28, clamped=["theta_m2", "theta_m3"])
    assert f[0] == pytest.approx(wz / two_pi, rel=1e-6)
    # eq. 9.9: resonance of T3 -> theta_m3 with motor 2 clamped; analogue for motor 2
    assert kuka.natural_frequencies(POSE_28, clamped=["theta_m2"])[0] == pytest.approx(wp3 / two_pi, rel=1e-6)
    assert kuka.natural_frequencies(POSE_28, clamped=["theta_m3"])[0] == pytest.approx(wp2 / two_pi, rel=1e-6)
    # anti-resonances: omega_z is the zero of T3 -> theta_m3 (motor 2 clamped) and of T2 -> theta_m2
    lin3 = kuka.linearize(POSE_28, clamped=["theta_m2"], outputs=["theta_m3"])
    assert _hz(_zeros(lin3, 1, 0))[0] == pytest.approx(wz / two_pi, rel=1e-6)
    lin2 = kuka.linearize(POSE_28, clamped=["theta_m3"], outputs=["theta_m2", "theta_l2"])
    assert _hz(_zeros(lin2, 0, 0))[0] == pytest.approx(wz / two_pi, rel=1e-6)
    # eq. 9.10: zero of T2 -> theta_l2 with motor 3 clamped is sqrt(Kj3 / Iz3)
    assert _hz(_zeros(lin2, 0, 1)) == pytest.approx([wl / two_pi] * 2, rel=1e-6)
    assert wl == pytest.approx(math.sqrt(0.626e6 / 212.5))


def test_gravity_stiffness_is_negligible_as_the_thesis_says():
    kuka = get_plant("kuka-ir161")
    fa = kuka.analytical_frequencies(POSE_28)
    assert kuka.natural_frequencies(POSE_28, clamped=["theta_m2", "theta_m3"])[0] == pytest.approx(fa.wz_hz, rel=1e-3)
    assert kuka.natural_frequencies(POSE_28, clamped=["theta_m2"])[0] == pytest.approx(fa.wp3_hz, rel=1e-3)


def test_table_9_4_comparison():
    # seed README: quasi-static inertia with stepped-sine K give about 6.1 / 7.6 / 8.9 Hz
    p = table_9_5_params("stepped-sine", table_9_5_params("quasi-static"))
    k = 1 / (2 * np.pi)
    assert omega_z(p, -0.489) * k == pytest.approx(6.1, abs=0.05)
    assert omega_p(p, -0.489) * k == pytest.approx(7.6, abs=0.05)
    assert omega_l(p) * k == pytest.approx(8.9, abs=0.05)
    # defaults (Table 9.2 inertia, stepped-sine K) against Table 9.4 (6.6-6.7 / 8.0 / 8.4 Hz): within 8 %
    f = get_plant("kuka-ir161").analytical_frequencies()
    assert f.wz_hz == pytest.approx(6.65, rel=0.08)
    assert f.wp3_hz == pytest.approx(8.0, rel=0.08)
    assert f.wl_hz == pytest.approx(8.4, rel=0.08)


@pytest.mark.parametrize("column", ["quasi-static", "noise", "stepped-sine", "static"])
def test_motor2_resonance_above_antiresonance_for_every_column(column):
    # collocated T2 -> theta_m2: a resonance always lies above the first anti-resonance, so the
    # 6.5 Hz resonance below the 6.7 Hz anti-resonance of Table 9.4 fits no parameter set
    p = table_9_5_params(column)
    assert omega_p(p, -0.489, motor=2) > omega_z(p, -0.489)


def test_motor_dc_gain_with_links_clamped_is_r2_over_stiffness():
    # T2 -> theta_m2 with both links held: Kj2 / r2^2 is the stiffness felt at the motor
    kuka = get_plant("kuka-ir161")
    lin = kuka.linearize(POSE_28, clamped=["theta_l2", "theta_l3"])
    dc = -lin.C @ np.linalg.solve(lin.A, lin.B)
    assert dc[0, 0] == pytest.approx(166.8**2 / 1.722e6, rel=1e-6)
    assert dc[1, 1] == pytest.approx(129.268**2 / 0.626e6, rel=1e-6)


def test_measure_shapes_and_deflection():
    kuka = get_plant("kuka-ir161")
    N = 5
    q = np.vstack([np.linspace(80, 81, N), np.linspace(-63, -62, N), np.full(N, 0.49), np.full(N, -0.48)])
    out = kuka.measure(q, np.zeros((4, N)), np.zeros((4, N)), np.zeros((2, N)))
    names = {s.name for s in kuka.signal_specs() if s.role == "output"}
    assert set(out) == names
    assert all(v.shape == (N,) for v in out.values())
    assert out["q_j2"] == pytest.approx(0.49 - q[0] / 166.8)
    assert out["q_j3"] == pytest.approx(-0.48 - q[1] / 129.268)
    # motor encoder: 4096 pulses/rev (Table 9.1's 108736.7 imp/rad is per link radian)
    assert kuka.signal_spec("theta_m2").resolution == pytest.approx(2 * np.pi / 4096)
    assert 1 / kuka.signal_spec("theta_l2").resolution == pytest.approx(108736.7, rel=1e-4)
    assert 1 / kuka.signal_spec("theta_l3").resolution == pytest.approx(84269.83, rel=1e-4)


def test_nominal_is_table_9_3_analytical():
    nom = get_plant("kuka-ir161").nominal()
    assert nom["A2"] == (597.0, "kg*m^2")
    assert nom["Ac"][0] == 91.3 and nom["Iz3"][0] == 214.0
    assert nom["m3gx3c"] == (835.0, "N*m") and nom["m3gl2_m2gx2c"][0] == 4030.0


def test_closed_form_accelerations_match_generic_solve():
    from flexid.plants.base import Plant

    kuka = get_plant("kuka-ir161")
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, qd, u = rng.normal(size=4) * [50, 50, 1, 1], rng.normal(size=4), rng.normal(size=2) * 10
        sgn = rng.uniform(-1, 1, 4)
        assert kuka.accelerations(q, qd, u, sgn) == pytest.approx(Plant.accelerations(kuka, q, qd, u, sgn), rel=1e-8)
        assert kuka.accelerations(q, qd, u) == pytest.approx(Plant.accelerations(kuka, q, qd, u), rel=1e-8)


def test_bad_parameters_raise():
    with pytest.raises(OptionError, match="unknown parameter.*Kj4"):
        get_plant("kuka-ir161", Kj4=1.0)
    with pytest.raises(OptionError, match="'Kj2' must be > 0"):
        get_plant("kuka-ir161", Kj2=-1.0)
    with pytest.raises(OptionError, match="no column 'dynamic'"):
        table_9_5_params("dynamic")
    with pytest.raises(OptionError, match="pose must be"):
        get_plant("kuka-ir161").equilibrium([0.1, 0.2, 0.3])
