"""Run-down, breakaway and friction-map fits on simulated truth (thesis 8.3, 9.4.1), compensation (eq. 8.11-8.12)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexid.control import CoulombCompensation, coulomb_compensation
from flexid.data import Experiment, Signal
from flexid.errors import IdentificationError, OptionError
from flexid.identify.friction import detect_rundown, fit_breakaway, fit_friction_map, fit_rundown, stribeck_torque
from flexid.plants import get_plant
from flexid.simulate import simulate_experiment

RES = {"theta": 2 * math.pi / 2**20}
NOISE = {"theta": 2 * math.pi / 2**20}  # one count of the 2^20 encoder, plus quantisation
I, C, F = 1.936, 1.4, 5.28


@pytest.fixture(scope="module")
def rundowns():
    p = get_plant("motor-stand")
    return [simulate_experiment(p, "rundown", seed=i, velocity=v, resolution=RES, noise=NOISE, name=f"rd{i}")
            for i, v in enumerate([5.0, -3.0, 8.0, -6.0])]


@pytest.fixture(scope="module")
def asym_rundowns():
    # asymmetric truth: simulate +v with F = 5.0 and -v with F = 5.6 (two plants)
    out = []
    for i, (v, f) in enumerate([(5.0, 5.0), (-5.0, 5.6), (8.0, 5.0), (-8.0, 5.6)]):
        p = get_plant("motor-stand", F=f)
        out.append(simulate_experiment(p, "rundown", seed=10 + i, velocity=v, resolution=RES, noise=NOISE,
                                       name=f"a{i}"))
    return out


def test_detect_rundown(rundowns):
    s = detect_rundown(rundowns[0])
    assert s.start == 100  # torque off at 1.0 s, fs = 100 Hz
    t_stop = I / C * math.log1p(5.0 * C / F) + 1.0
    assert abs(s.stop / 100.0 - t_stop) < 0.03
    assert s.direction == 1 and detect_rundown(rundowns[1]).direction == -1


@pytest.mark.parametrize("method", ["ls", "trajectory"])
def test_rundown_within_1pct(rundowns, method):
    r = fit_rundown(rundowns, inertia=I, method=method)
    assert r.method == "friction.rundown" and r.names == ("Cm1", "Fm1")
    assert r.units == ("N*m*s/rad", "N*m")
    assert abs(r["Cm1"] / C - 1) < 0.01
    assert abs(r["Fm1"] / F - 1) < 0.01
    assert np.all(r.stderr > 0)
    assert len(r.tables["rundowns"].rows) == 4
    # single run-down, both methods
    r1 = fit_rundown(rundowns[0], inertia=I, method=method)
    assert abs(r1["Cm1"] / C - 1) < 0.01 and abs(r1["Fm1"] / F - 1) < 0.01


def test_trajectory_more_precise_than_ls(rundowns):
    a = fit_rundown(rundowns, inertia=I, method="ls")
    b = fit_rundown(rundowns, inertia=I, method="trajectory")
    assert b.stderr[0] < a.stderr[0]


@pytest.mark.parametrize("method", ["ls", "trajectory"])
def test_rundown_asymmetric(asym_rundowns, method):
    r = fit_rundown(asym_rundowns, inertia=I, method=method, asymmetric=True)
    assert r.names == ("Cm1", "Fm1_pos", "Fm1_neg")
    assert abs(r["Cm1"] / C - 1) < 0.01
    assert abs(r["Fm1_pos"] / 5.0 - 1) < 0.01
    assert abs(r["Fm1_neg"] / 5.6 - 1) < 0.01


def test_rundown_no_zero_torque_segment():
    fs = 100.0
    t = np.arange(300) / fs
    e = Experiment("drive", "rundown", {"torque": Signal("torque", np.full(300, 2.0), "N*m", "torque", 1, None, "input"),
                                        "theta": Signal("theta", t, "rad", "angle", 1, 1e-6, "output")},
                   sample_rate=fs)
    with pytest.raises(IdentificationError, match="no zero-torque segment"):
        fit_rundown(e, inertia=I)


def test_rundown_no_stop():
    p = get_plant("motor-stand")
    e = simulate_experiment(p, "rundown", velocity=5.0, resolution=RES, noise={}, duration=2.0)
    with pytest.raises(IdentificationError, match="does not come to rest"):
        fit_rundown(e, inertia=I)


def test_rundown_asymmetric_needs_both_directions(rundowns):
    with pytest.raises(IdentificationError, match="both directions"):
        fit_rundown([rundowns[0], rundowns[2]], inertia=I, asymmetric=True)


def test_rundown_bad_options(rundowns):
    with pytest.raises(OptionError, match="inertia must be > 0"):
        fit_rundown(rundowns, inertia=-1.0)
    with pytest.raises(OptionError, match="method must be"):
        fit_rundown(rundowns, inertia=I, method="magic")
    with pytest.raises(OptionError, match="unknown option"):
        fit_rundown(rundowns, inertia=I, colour="red")


@pytest.mark.parametrize("noise", [{}, None])
def test_breakaway_within_2pct(noise):
    p = get_plant("motor-stand")
    e = simulate_experiment(p, "breakaway", seed=1, resolution=RES, noise=noise)
    r = fit_breakaway(e, threshold_counts=2)
    assert r.method == "friction.breakaway" and r.names[0] == "Fm1"
    assert abs(r["Fm1"] / F - 1) < 0.02
    assert r.stderr[0] > 0
    raw = fit_breakaway(e, threshold_counts=2, refine=False)  # plain threshold: still within ~2 %
    assert abs(raw["Fm1"] / F - 1) < 0.025


def test_breakaway_no_onset():
    p = get_plant("motor-stand")
    e = simulate_experiment(p, "breakaway", seed=1, resolution=RES, noise={}, amplitude=3.0)  # below F
    with pytest.raises(IdentificationError, match="no motion onset detected"):
        fit_breakaway(e)


def test_friction_map_coulomb_viscous():
    p = get_plant("motor-stand")
    e = simulate_experiment(p, "constant_velocity", seed=3, resolution=RES)
    r = fit_friction_map(e)
    assert r.names == ("Cm1", "Fm1")
    assert abs(r["Cm1"] / C - 1) < 0.01 and abs(r["Fm1"] / F - 1) < 0.01
    ci = r.conf_int()
    assert ci[0, 0] < r["Cm1"] < ci[0, 1]
    assert len(r.tables["map"].rows) == 10


def test_friction_map_stribeck():
    rng = np.random.default_rng(0)
    fs = 100.0
    levels = np.array([s * v for v in (0.02, 0.05, 0.1, 0.2, 0.4, 0.8, 1.6) for s in (1, -1)])
    n = 200
    sp = np.repeat(levels, n)
    t = np.arange(sp.size) / fs
    theta = np.cumsum(sp) / fs
    true = dict(C=1.4, Fc=5.28, Fs=7.0, vs=0.1)
    tq = stribeck_torque(sp, **true) + 0.01 * rng.standard_normal(sp.size)
    e = Experiment("cv", "constant_velocity",
                   {"torque": Signal("torque", tq, "N*m", "torque", 1, None, "input"),
                    "theta": Signal("theta", theta, "rad", "angle", 1, None, "output"),
                    "velocity_setpoint": Signal("velocity_setpoint", sp, "rad/s", "velocity", 1, None, "input")},
                   sample_rate=fs)
    del t
    r = fit_friction_map(e, stribeck=True)
    assert r.names == ("Cm1", "Fm1", "Fsm1", "vsm1")
    for name, key in zip(r.names, ("C", "Fc", "Fs", "vs")):
        lo, hi = r.conf_int(0.999)[r.names.index(name)]
        assert lo < true[key] < hi, (name, r[name], lo, hi)
    assert r.stages[0].name == "coulomb_viscous"
    assert r.fit["rms_residual_Nm"] < r.fit["rms_residual_coulomb_viscous_Nm"]


def test_compensation_8_11_and_8_12():
    v = np.array([-1.0, -0.01, -0.005, 0.0, 0.005, 0.01, 0.02])
    step = coulomb_compensation(v, F=F, deadband=0.01)
    assert np.allclose(step, [-0.9 * F, 0, 0, 0, 0, 0, 0.9 * F])
    ramp = coulomb_compensation(v, F=F, deadband=0.01, ramp=True)
    assert np.allclose(ramp, [-0.9 * F, -0.9 * F, -0.45 * F, 0, 0.45 * F, 0.9 * F, 0.9 * F])
    with pytest.raises(OptionError, match="deadband must be > 0"):
        coulomb_compensation(v, F=F, deadband=0.0)


def test_compensation_from_result(rundowns):
    r = fit_rundown(rundowns, inertia=I)
    comp = CoulombCompensation.from_result(r, deadband=0.01)
    assert np.isclose(comp(1.0), 0.9 * r["Fm1"])
    two = CoulombCompensation((5.28, 0.67), 0.01, ramp=True)
    assert np.allclose(two(np.array([0.005, -1.0])), [0.45 * 5.28, -0.9 * 0.67])


def test_breakaway_on_a_stiff_joint_from_separate_records():
    """KUKA axis 2 under gravity: one record per direction, each ramped from the holding torque.

    In one record the stiff joint keeps an elastic preload after the first slip and the
    second direction breaks away early; separate records from rest recover Fm2 within 2 %.
    """
    p = get_plant("kuka-ir161")
    # ramps 0 -> 1 N m -> 0 at 0.6 N m/s, 3x the default (time is the simulation): Fm2 within 0.22 %
    # (default 0.2 N m/s: 0.42 %), the offset within 0.05 % (0.3 %)
    es = [simulate_experiment(p, "breakaway", excited=["torque2"], directions=[d], name=f"b{d}", seed=i,
                              ramp_rate=0.6) for i, d in enumerate([1, -1])]
    r = fit_breakaway(es, torque="torque2", angle="theta_m2")
    assert abs(r["Fm2"] / p.params.Fm2 - 1) < 0.02
    # the offset is the torque that holds the axis against gravity (equilibrium of the pose)
    assert r["T_offset"] == pytest.approx(p.equilibrium(p.default_pose()).u[0], rel=0.01)
    with pytest.raises(IdentificationError, match="no negative torque ramp"):
        fit_breakaway(es[:1], torque="torque2", angle="theta_m2")
