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
