"""Stepped sine on the simulated one-link beam with Coulomb friction (issue 4 acceptance).

The beam's motor has 6 N m Coulomb friction (stick-slip). A sine that makes the motor
reverse measures a friction describing function, not the linear plant; riding the sine
on a constant velocity turns the friction into a constant torque. The truth is the
plant's linearisation, sampled with zero-order hold (the recorded torque is held).
"""

from __future__ import annotations

import functools
import warnings

import numpy as np
import pytest
from scipy.signal import cont2discrete

from flexid.data import read
from flexid.errors import OptionError
from flexid.identify.stepped_sine import fit_stepped_sine, measure_frf
from flexid.plants import get_plant
from flexid.plants.one_link_beam import antiresonance_hz, resonance_hz
from flexid.simulate import simulate_experiment
from flexid.simulate.datasets import dataset_path


def _true_frf(plant, freq_hz, fs, output="theta_m"):
    lin = plant.linearize()
    Ad, Bd, Cd, Dd, _ = cont2discrete((lin.A, lin.B, lin.C, lin.D), 1 / fs, "zoh")
    io = list(lin.outputs).index(output)
    z = np.exp(2j * np.pi * np.asarray(freq_hz) / fs)
    return np.array([(Cd @ np.linalg.solve(zi * np.eye(Ad.shape[0]) - Ad, Bd) + Dd)[io, 0] for zi in z])


@functools.lru_cache(maxsize=None)
def _frf(bias):
    # periods and settling periods per line (the simulation is most of these tests' time). Biased: 6 + 14
    # settles every line to SNR >= 53.8 dB, errors 0.016 % / 0.008 deg (10 + 30: 54.9 dB, 0.008 % / 0.008 deg).
    # Unbiased: 3 + 6 shows the distortion (0.33 / 17.7 deg near the antiresonance, 5 lines flagged; 10 + 30:
    # 0.29 / 17.6 deg, 5) and is not a transient: biased with 3 + 6, the lines near the antiresonance are within 0.05 %.
    periods, settle = (6, 14) if bias else (3, 6)
    plant = get_plant("one-link-beam")
    e = simulate_experiment(plant, "stepped_sine", seed=3, f_min=1.5, f_max=8.0, periods=periods,
                            settle_periods=settle, amplitude=60.0, velocity_bias=bias)
    return plant, e, measure_frf(e, input="torque", output="theta_m")


def _errors(bias):
    plant, e, f = _frf(bias)
    ratio = f.response() / _true_frf(plant, f.freq_hz, e.sample_rate)
    return np.abs(np.abs(ratio) - 1), np.abs(np.degrees(np.angle(ratio))), f


def test_velocity_bias_gives_the_linear_plant_frf():
    mag, ph, f = _errors(10.0)
    # the point accuracy where SNR >= 40 dB: 0.5 % and 0.5 deg (reached: ~0.01 % / 0.01 deg)
    good = f.arrays["quality_db"][0] >= 40
    assert good.all()
    assert mag.max() < 0.005 and ph.max() < 0.5
    assert f.arrays["nonlinear"].sum() == 0


def test_without_the_bias_friction_distorts_the_frf_near_the_antiresonance():
    mag, ph, f = _errors(None)
    anti = antiresonance_hz(get_plant("one-link-beam").params)[0]
    near = np.abs(f.freq_hz - anti) < 0.3
    assert mag[near].max() > 0.05 or ph[near].max() > 3.0   # a describing function, not the plant
    assert f.arrays["nonlinear"][0][near].any()              # and the distortion flag says so


@pytest.mark.parametrize("plant, kw, message", [
    # motor 2 turns link 2, and the arm's inertia depends on that angle (motor 1 alone would be fine:
    # the horizontal arm's dynamics do not depend on theta_1)
    ("two-link-flexible-joint", {"excited": ["torque2"]}, "depend on the pose of the driven coordinate"),
    ("one-link-beam", {"feedback": False}, "needs the stabilising feedback"),
    # viscous friction 1.4 N m s/rad at 1000 rad/s is far above motor 1's torque limit
    ("two-link-flexible-joint", {"velocity_bias": 1e3}, "at or above the torque limit"),
    ("one-link-beam", {"velocity_bias": float("inf")}, "finite speed"),
])
def test_velocity_bias_bad_input(plant, kw, message):
    kw = {"velocity_bias": 5.0, **kw}
    with pytest.raises(OptionError, match=message):
        simulate_experiment(plant, "stepped_sine", f_min=1.0, f_max=2.0, periods=2, settle_periods=2, **kw)


def test_embedded_beam_dataset_meets_the_tolerances():
    # issue 4 "done when": resonance within 0.2 % in frequency and 5 % in damping, likewise the
    # anti-resonance, from the embedded dataset; ZOH structure: 4 poles, 3 zeros, one delay
    p = get_plant("one-link-beam").params
    f_res, f_anti = resonance_hz(p)[0], antiresonance_hz(p)[0]
    z_res = p.zeta1
    z_anti = z_res / np.sqrt(1 + p.dPsi1 ** 2)  # eq. 3.4 with viscous modal damping (module docstring)
    e = read(dataset_path("one_link_beam")).experiments["stepped_sine"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = fit_stepped_sine(e, input="torque", output="theta_m", na=4, nb=3, nk=1, domain="z")
    poles = [m for m in r.poles if abs(m.freq_hz - f_res) < 0.5]
    zeros = [m for m in r.zeros if abs(m.freq_hz - f_anti) < 0.5]
    assert len(poles) == 1 and len(zeros) == 1
    assert abs(poles[0].freq_hz / f_res - 1) < 0.002 and abs(poles[0].damping / z_res - 1) < 0.05
    assert abs(zeros[0].freq_hz / f_anti - 1) < 0.002 and abs(zeros[0].damping / z_anti - 1) < 0.05
    assert r.fit["chi2_per_dof"] < 3.0  # the model explains the FRF within its noise


def test_known_double_integrator_factor_on_the_embedded_dataset():
    # thesis 3.3.1's a-priori known coefficients, for the FRF fit: the free beam's 1 -2 1
    p = get_plant("one-link-beam").params
    f_res, f_anti = resonance_hz(p)[0], antiresonance_hz(p)[0]
    e = read(dataset_path("one_link_beam")).experiments["stepped_sine"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = fit_stepped_sine(e, input="torque", output="theta_m", na=2, nb=3, nk=1, domain="z",
                             den_factor=[1.0, -2.0, 1.0])
    np.testing.assert_allclose(np.polynomial.polynomial.polyval(1.0, r.model.den), 0.0, atol=1e-12)  # F(1) A(1) = 0
    rigid = [m for m in r.poles if m.freq_hz == 0.0]
    assert len(rigid) == 2 and all(m.freq_hz_stderr == 0.0 for m in rigid)
    res = [m for m in r.poles if abs(m.freq_hz - f_res) < 0.5][0]
    anti = [m for m in r.zeros if abs(m.freq_hz - f_anti) < 0.5][0]
    assert abs(res.freq_hz / f_res - 1) < 0.002 and abs(res.damping / p.zeta1 - 1) < 0.05
    assert abs(anti.freq_hz / f_anti - 1) < 0.002
    assert not any("unstable" in w for w in r.warnings)
    assert r.fit["chi2_per_dof"] < 3.0 and r.settings["den_factor"] == [1.0, -2.0, 1.0]


@pytest.mark.parametrize("factor, message", [
    ([0.0, 1.0], "nonzero leading"),
    ([1.0], "at least 2 finite coefficients"),
    (["a", "b"], "must be a list of numbers"),
])
def test_den_factor_bad_input(factor, message):
    _, e, f = _frf(10.0)
    from flexid.identify.stepped_sine import fit_frf

    with pytest.raises(OptionError, match=message):
        fit_frf(f, na=2, nb=3, nk=1, den_factor=factor)
