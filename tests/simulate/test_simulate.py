"""The simulator against physics and against a tight-tolerance reference integrator."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flexid.errors import OptionError
from flexid.plants import get_plant
from flexid.simulate import integrate, simulate, simulate_experiment
from flexid.simulate.sensors import quantize


def _reference(plant, u, fs, q0, qd0):
    """solve_ivp DOP853 rtol 1e-11 interval by interval (ZOH input, no Coulomb friction)."""
    n = plant.n
    x = np.concatenate([q0, qd0])
    out = [x]
    for k in range(u.shape[1] - 1):
        uk = u[:, k]
        sol = solve_ivp(lambda t, z: np.concatenate([z[n:], plant.accelerations(z[:n], z[n:], uk)]),
                        (0, 1 / fs), x, method="DOP853", rtol=1e-11, atol=1e-13)
        x = sol.y[:, -1]
        out.append(x)
    return np.array(out).T


def test_integration_error_against_tight_reference():
    """Two-link, friction off: RK4 with ZOH inputs agrees with DOP853 (rtol 1e-11) to 1e-5 of the motion.

    Measured: 2.4e-6 relative with the default substeps (2 at 100 Hz), 1.5e-7 with 4.
    """
    plant = get_plant("two-link-flexible-joint", Fm1=0.0, Fm2=0.0)
    fs = 100.0
    rng = np.random.default_rng(1)
    N = 200
    u = np.vstack([20 * rng.standard_normal(N), 5 * rng.standard_normal(N)])
    q0 = np.zeros(3)
    tr = integrate(plant, fs=fs, n_samples=N, u=u, q0=q0)
    ref = _reference(plant, u, fs, q0, np.zeros(3))
    err = np.abs(tr.q - ref[:3]).max()
    scale = np.abs(ref[:3]).max()
    assert scale > 1e-2  # the motion is not trivial
    assert err / scale < 1e-5, err / scale
    # doubling the substeps shrinks the error by ~2^4 (RK4): the documented order holds
    tr2 = integrate(plant, fs=fs, n_samples=N, u=u, q0=q0, substeps=2 * tr.substeps)
    err2 = np.abs(tr2.q - ref[:3]).max()
    assert err2 < err / 8


def test_small_motion_matches_linearised_frequency_response():
    """A small sine on the beam (friction off) has the amplitude and phase of the linearised FRF."""
    plant = get_plant("one-link-beam", Fm=0.0)
    fs, f = 200.0, 3.5
    exp = simulate_experiment(plant, "sine", frequency=f, amplitude=0.5, periods=40, settle_periods=200,
                              noise={}, quantize=False, feedback=False, fs=fs)
    u = exp["torque"]
    y = exp["strain"]
    n_per = int(round(fs / f * 40))
    # steady state: the last 40 periods (fs/f = 57.14 samples: use an integer number of samples close to it)
    seg = slice(len(u) - 4000, len(u))
    t = np.arange(len(u))[seg] / fs
    basis = np.column_stack([np.cos(2 * np.pi * f * t), np.sin(2 * np.pi * f * t), np.ones_like(t), t])
    cu = np.linalg.lstsq(basis, u[seg], rcond=None)[0]
    cy = np.linalg.lstsq(basis, y[seg], rcond=None)[0]
    H_meas = complex(cy[0], -cy[1]) / complex(cu[0], -cu[1])
    lin = plant.linearize(outputs=["strain"])
    # the ZOH held input is a staircase: compare with the exact discrete (ZOH) response
    H_true = lin.discretize(1 / fs).freqresp([f])[0, 0, 0]
    assert abs(H_meas / H_true - 1) < 2e-3, (H_meas, H_true)
    del n_per


def test_static_deflection_is_torque_over_stiffness():
    plant = get_plant("two-link-flexible-joint")
    loads = [[10.0, 0.0], [-25.0, 0.0], [50.0, 0.0]]
    e = simulate_experiment(plant, "static", loads=loads, noise={}, quantize=False)
    np.testing.assert_allclose(e["q_j1"], np.array(loads)[:, 0] / plant.params.Kj1, rtol=1e-9)


def test_kuka_static_deflection_gravity_over_stiffness():
    plant = get_plant("kuka-ir161")
    eq = plant.equilibrium(plant.default_pose())
    qd = np.zeros(plant.n)
    # at equilibrium the spring torque balances gravity (incl. compensation) on each link
    f = plant.smooth_forces(eq.q, qd)
    np.testing.assert_allclose(f[2:], 0.0, atol=1e-6)
    e = simulate_experiment(plant, "static", loads=[[0.0, 0.0], [1000.0, 0.0]], noise={}, quantize=False)
    d = np.diff(e["q_j2"])[0]
    # a 1000 N m external link torque on axis 2 (axis 3 free) deflects joint 2 by ~1000/Kj2
    assert d == pytest.approx(1000.0 / plant.params.Kj2, rel=0.05)


@pytest.mark.parametrize("v0", [4.0, -2.5])
def test_rundown_matches_closed_form(v0):
    plant = get_plant("motor-stand")
    fs = 1000.0
    tr = integrate(plant, fs=fs, n_samples=2000, qd0=np.array([v0]), substeps=4)  # stops by 1.0 s: >= 1 s at rest
    x, v = plant.rundown_closed_form(tr.t, v0)
    assert np.abs(tr.q[0] - x).max() < 2e-6
    t_stop = plant.params.I / plant.params.C * math.log1p(abs(v0) * plant.params.C / plant.params.F)
    moving = tr.t < t_stop - 2 / fs
    assert np.abs(tr.qd[0][moving] - v[moving]).max() < 1e-6
    # after the stop it stays exactly at rest (stick): no creep, no chatter
    stopped = tr.t > t_stop + 2 / fs
    assert np.all(tr.qd[0][stopped] == 0.0)
    assert np.ptp(tr.q[0][stopped]) == 0.0


def test_no_motion_below_breakaway_torque():
    plant = get_plant("motor-stand")
    u = np.full((1, 2000), 0.95 * plant.params.F)
    tr = integrate(plant, fs=1000.0, n_samples=2000, u=u)
    assert np.all(tr.q == 0.0)
    u = np.full((1, 2000), 1.05 * plant.params.F)
    tr = integrate(plant, fs=1000.0, n_samples=2000, u=u)
    # slips: I a = T - F at first
    a0 = (1.05 - 1.0) * plant.params.F / plant.params.I
    assert tr.qd[0, 10] == pytest.approx(a0 * 10 / 1000.0, rel=0.02)


def test_quantisation_and_noise_models():
    res = 2 * math.pi / 1024000
    x = np.array([0.0, 0.4 * res, 0.6 * res, -1.6 * res])
    np.testing.assert_array_equal(quantize(x, res), np.array([0.0, 0.0, 1.0, -2.0]) * res)
    rec = simulate("two-link-flexible-joint", "random", duration=5.0, seed=3)
    e = rec["random"]
    steps = e["theta_m1"] / res
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)
    assert e.signal("theta_m1").resolution == pytest.approx(res)
    # the recorded torque includes the stabilising feedback: it is not the pure band-limited noise
    assert rec.truth["Kj1"].value == 1223.0 and rec.nominal["Kj1"].value == 1150.0
    # seeded: same seed, same data; other seed, other data
    e2 = simulate("two-link-flexible-joint", "random", duration=5.0, seed=3)["random"]
    np.testing.assert_array_equal(e["torque1"], e2["torque1"])
    e3 = simulate("two-link-flexible-joint", "random", duration=5.0, seed=4)["random"]
    assert not np.array_equal(e["torque1"], e3["torque1"])


def test_stepped_sine_has_segments_dense_near_resonance():
    # the grid is checked, not the motion: one settling period per line (was 4) and no stick-slip (Fm = 0;
    # the linearisation the grid is planned on does not depend on it) keep the 34 lines, 9 near the
    # resonance and 3 near 8 Hz, in a quarter of the time
    plant = get_plant("one-link-beam", Fm=0.0)
    e = simulate_experiment(plant, "stepped_sine", f_min=1.0, f_max=10.0, periods=4, settle_periods=1, noise={})
    f = e.segments.frequency
    assert e.kind == "stepped_sine" and len(f) >= 10
    e.validate()
    fr = plant.natural_frequencies()[0]
    near = np.sum(np.abs(f / fr - 1) < 0.15)
    far = np.sum(np.abs(f / 8.0 - 1) < 0.15)
    assert near > far


def test_every_kind_runs_on_the_two_link_plant():
    for kind in ["random", "sine", "rundown", "breakaway", "static", "quasi_static", "constant_velocity",
                 "trajectory", "step", "free"]:
        # short records (each kind's layout and validation do not depend on the length)
        kw = {"frequency": 2.0, "periods": 2, "settle_periods": 2} if kind == "sine" else {}
        if kind in ("random", "quasi_static", "constant_velocity"):
            kw["duration"] = 3.0
        if kind == "breakaway":  # 1 s ramps to 1.5x motor 1's 5.28 N m Coulomb friction (default: 5 s ramps)
            kw.update(amplitude=8.0, ramp_rate=8.0)
        e = simulate_experiment("two-link-flexible-joint", kind, **kw)
        e.validate()
        assert e.kind == kind


def test_bad_options_are_named():
    with pytest.raises(OptionError, match="--experiment must be one of"):
        simulate_experiment("one-link-beam", "wobble")
    with pytest.raises(OptionError, match="frequency 150.0 Hz must be below the Nyquist frequency 100.0 Hz"):
        simulate_experiment("one-link-beam", "sine", frequency=150.0)
    with pytest.raises(OptionError, match="duration must be > 0 s"):
        simulate_experiment("one-link-beam", "random", duration=-1)
    with pytest.raises(OptionError, match=r"has no input\(s\) \['torque9'\]"):
        simulate_experiment("one-link-beam", "random", excited=["torque9"], duration=1.0)
    with pytest.raises(OptionError, match=r"sensor: unknown signal\(s\) \['nope'\]"):
        simulate_experiment("one-link-beam", "random", noise={"nope": 1.0}, duration=1.0)


def test_low_frequency_inertia_is_what_the_motor_drives():
    """Velocity loops are tuned on the inertia below the flexible modes, not the rotor alone."""
    from flexid.simulate.experiments import low_frequency_inertia

    assert low_frequency_inertia(get_plant("motor-stand")) == pytest.approx(1.936, rel=1e-9)
    beam = get_plant("one-link-beam")
    assert low_frequency_inertia(beam) == pytest.approx(beam.params.It, rel=0.005)
    scara = get_plant("scara-s600")
    # the SCARA's joint-1 motor carries both links: far more than its 0.02 kg m^2 rotor
    assert low_frequency_inertia(scara) > 50 * scara.mass_matrix(scara.equilibrium().q)[0, 0]


# ----------------------------------------------------------------------------- options that do not apply
def test_an_option_the_kind_does_not_read_is_refused():
    """simulate_experiment used to accept loads=, directions=(7,), frequency=-3.0 for a random
    experiment and ignore them without a word (issue 14)."""
    from flexid.errors import OptionError
    from flexid.simulate.experiments import simulate_experiment

    for opt, val, takers in (("loads", [[1.0, 0.0]], "static"), ("directions", (7,), "breakaway"),
                             ("frequency", -3.0, "sine")):
        with pytest.raises(OptionError, match=f"a 'random' experiment does not use option '{opt}' "
                                              f".*it applies to: {takers}"):
            simulate_experiment("one-link-beam", "random", duration=0.1, **{opt: val})
    with pytest.raises(OptionError, match="a 'static' experiment does not use option 'fs'"):
        simulate_experiment("kuka-ir161", "static", fs=100.0)


def test_shared_options_go_to_the_kinds_that_read_them():
    from flexid.errors import OptionError
    from flexid.simulate.experiments import simulate

    rec = simulate("motor-stand", ["random", "rundown"], duration=2.0, velocity=3.0, cutoff_hz=10.0)
    assert rec["random"].attrs["cutoff_hz"] == 10.0 and rec["rundown"].attrs["velocity0"] == 3.0
    with pytest.raises(OptionError, match="none of the experiments random, rundown uses option 'target'"):
        simulate("motor-stand", ["random", "rundown"], duration=2.0, target=[1.0])


def test_every_option_of_simulate_experiment_is_read_by_some_kind_and_no_kind_reads_an_unknown_one():
    """The per-kind generators and the public signature agree: an option no generator reads
    would be accepted and ignored; a generator parameter the signature lacks would crash."""
    import inspect

    from flexid.simulate.experiments import EXPERIMENT_KINDS, kind_options, simulate_experiment

    public = {p.name for p in inspect.signature(simulate_experiment).parameters.values()
              if p.kind is p.KEYWORD_ONLY} - {"seed", "name"}
    read = {o for k in EXPERIMENT_KINDS for o in kind_options(k)}
    assert read - public == set()
    assert public - read == set()
    # a time-free kind does not read the sample rate
    assert "fs" not in kind_options("static") and "fs" in kind_options("random")
