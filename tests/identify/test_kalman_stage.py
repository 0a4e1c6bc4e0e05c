"""processing.derivative = "kalman" in a regression stage (issue 18), on a motor generated
here: J theta'' + B theta' + Fc sgn(theta') = u, quantised encoder (its resolution on the
signal), noise on the torque, both directions."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flexid.data import Experiment, Recording
from flexid.identify.regression import (Equation, Param, Processing, RegressorModel, Selection, StageConfig,
                                        register_model, run_stage)

J, B, FC = 0.05, 0.2, 0.3
RES = 2 * np.pi / 4096  # a coarse encoder: quantisation matters at 100 Hz


def _motor(s):
    return {"J": s.a("theta"), "B": s.v("theta"), "Fc": s.sgn("theta")}, s.u("torque")


MODEL = register_model(RegressorModel(
    name="test-kalman-motor", params=(Param("J", "kg*m^2"), Param("B", "N*m*s/rad"), Param("Fc", "N*m")),
    equations=(Equation("motor", ("J", "B", "Fc"), ("theta", "torque"), _motor),)))


def _record(fs=100.0, seconds=30.0, seed=0):
    t = np.arange(int(seconds * fs)) / fs
    comps = [(1.0, 0.2, 0.0), (0.3, 0.9, 1.0), (0.05, 3.1, 2.0)]
    th = sum(a * np.sin(2 * np.pi * f * t + p) for a, f, p in comps)
    v = sum(a * 2 * np.pi * f * np.cos(2 * np.pi * f * t + p) for a, f, p in comps)
    acc = sum(-a * (2 * np.pi * f) ** 2 * np.sin(2 * np.pi * f * t + p) for a, f, p in comps)
    rng = np.random.default_rng(seed)
    u = J * acc + B * v + FC * np.sign(v) + rng.normal(0, 0.01, t.size)
    y = np.round(th / RES) * RES
    e = Experiment.from_arrays({"theta": y, "torque": u}, units={"theta": "rad", "torque": "N*m"},
                               sample_rate=fs, name="r")
    sig = dataclasses.replace(e.signals["theta"], resolution=RES)
    return Recording([dataclasses.replace(e, signals={**e.signals, "theta": sig})], setup=None)


def test_stage_with_kalman_derivatives_recovers_the_motor():
    rec = _record()
    cfg = StageConfig("s", ("motor",), ("J", "B", "Fc"), Selection(names=("r",)),
                      # the dead zone fixed at 0.01 rad/s, as written: the test is about the derivative;
                      # the data-scaled default (3x the velocity noise) keeps other rows and moved Fc
                      # to +0.30 % (J, B unchanged), which the dead-zone tests of the regression cover
                      processing=Processing(derivative="kalman", zoh_inputs=False, deadzone=0.01))
    r = run_stage(cfg, rec, model="test-kalman-motor")
    # measured: J -0.035 %, B +0.025 %, Fc +0.032 % (central differences 0.19 / 0.07 / 0.12 %,
    # Gear eq. 8.4 0.42 / -2.6 / 5.4 %, same stage)
    assert r.value("J") == pytest.approx(J, rel=0.002)
    assert r.value("B") == pytest.approx(B, rel=0.002)
    assert r.value("Fc") == pytest.approx(FC, rel=0.002)


def _zoh_motor(fs=100.0, seconds=40.0, seed=3):
    """J theta'' + B theta' + Fc sgn(theta') = u with u held over each sample (ZOH), a random
    torque band-limited to 20 Hz (thesis 8.3) on a slow sine (both directions), integrated by
    RK4 with 10 substeps; quantised encoder (resolution on the signal), noise on the torque."""
    from scipy import signal as sps

    rng = np.random.default_rng(seed)
    n = int(seconds * fs)
    t = np.arange(n) / fs
    sos = sps.butter(4, 20.0, fs=fs, output="sos")
    u = 1.5 * sps.sosfilt(sos, rng.normal(0, 1, n)) / 0.45 + 2.0 * np.sin(2 * np.pi * 0.3 * t)
    sub = 10
    dt = 1.0 / (fs * sub)
    th = np.empty(n)
    p, v = 0.0, 0.0

    def f(vv, uu):
        return (uu - B * vv - FC * np.sign(vv)) / J

    for k in range(n):
        th[k] = p
        for _ in range(sub):
            k1v, k1p = f(v, u[k]), v
            k2v, k2p = f(v + 0.5 * dt * k1v, u[k]), v + 0.5 * dt * k1v
            k3v, k3p = f(v + 0.5 * dt * k2v, u[k]), v + 0.5 * dt * k2v
            k4v, k4p = f(v + dt * k3v, u[k]), v + dt * k3v
            v += dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
            p += dt / 6 * (k1p + 2 * k2p + 2 * k3p + k4p)
    y = np.round(th / RES) * RES
    um = u + rng.normal(0, 0.01, n)
    e = Experiment.from_arrays({"theta": y, "torque": um}, units={"theta": "rad", "torque": "N*m"},
                               sample_rate=fs, name="r")
    sig = dataclasses.replace(e.signals["theta"], resolution=RES)
    return Recording([dataclasses.replace(e, signals={**e.signals, "theta": sig})], setup=None)


@pytest.fixture(scope="module")
def zoh_record():
    return _zoh_motor()


def test_kalman_stage_aligns_zoh_torque_with_the_smoothed_acceleration(zoh_record):
    # the smoother's acceleration is that of the band-limited interpolant: the held torque,
    # averaged over two samples, is divided by sinc^2(omega h / 2) (zoh_align). Measured with the
    # 10 Hz prefilter: J -0.02 %, B -0.003 %, Fc +0.05 %; with the plain two-sample average
    # J -1.07 %, B -0.14 %, Fc +0.60 % (20 Hz prefilter: +0.19 % against -2.9 % for J)
    cfg = StageConfig("s", ("motor",), ("J", "B", "Fc"), Selection(names=("r",)),
                      processing=Processing(derivative="kalman"))
    r = run_stage(cfg, zoh_record, model="test-kalman-motor")
    assert r.value("J") == pytest.approx(J, rel=0.002)
    assert r.value("B") == pytest.approx(B, rel=0.005)
    assert r.value("Fc") == pytest.approx(FC, rel=0.005)


def test_zoh_align_is_the_two_sample_average_for_central_differences():
    from flexid.identify.regression.stages import zoh_align

    u = np.random.default_rng(1).normal(size=50)
    assert np.allclose(zoh_align(u, "central")[1:], 0.5 * (u[1:] + u[:-1]), rtol=0, atol=1e-15)
    # a sine of an integer number of periods: the smoother's torque is the average / sinc^2
    n, f = 400, 0.1  # cycles per sample
    k = np.arange(n)
    s = np.sin(2 * np.pi * f * k)
    x = np.pi * f
    expect = np.cos(x) * np.sin(2 * np.pi * f * (k - 0.5)) / (np.sin(x) / x) ** 2
    assert np.allclose(zoh_align(s, "kalman")[5:-5], expect[5:-5], atol=1e-2)
