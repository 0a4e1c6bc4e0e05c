"""Coverage of the regression stages' 95 % intervals (issue 18.2) on records generated
here: a motor with stick-slip friction, ``J theta'' + B theta' + Fc sgn(theta') = u``, the
torque held over each sample (ZOH) at 100 Hz, band-limited to 20 Hz (thesis 8.3), the
motor sticking whenever it stops and the torque is below ``Fc``; a quantised encoder with
its resolution on the signal, noise on the torque. Two stages as on the two-link motor
stands: J, B, Fc from the random record, then B, Fc from run-downs in both directions with
J known (its covariance carried). Each run draws fresh parameters (+-20 %) and records."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest

from flexid.data import Experiment, Recording
from flexid.errors import FlexidWarning
from flexid.identify.regression import (Equation, Job, Param, Processing, RegressorModel, Selection, StageConfig,
                                        register_model, run_job)

FS = 100.0
RES = 2 * np.pi / 2 ** 16


def _motor(s):
    return {"J": s.a("theta"), "B": s.v("theta"), "Fc": s.sgn("theta")}, s.u("torque")


MODEL = register_model(RegressorModel(
    name="test-coverage-motor", params=(Param("J", "kg*m^2"), Param("B", "N*m*s/rad"), Param("Fc", "N*m")),
    equations=(Equation("motor", ("J", "B", "Fc"), ("theta", "torque"), _motor),)))


def _simulate(u, J, B, Fc, v0=0.0, sub=10):
    """Exact integration of the motor between sign changes (the friction is constant
    while it slides), ``sub`` steps per sample; a stop inside a step is located exactly
    and the motor then sticks until ``|u| > Fc``."""
    dt = 1.0 / (FS * sub)
    beta = B / J
    e_dt = math.exp(-beta * dt)
    th = np.empty(len(u))
    p, v, stuck = 0.0, v0, v0 == 0.0
    for k, uk in enumerate(u):
        th[k] = p
        for _ in range(sub):
            if stuck:
                if abs(uk) <= Fc:
                    continue
                stuck = False
            s = math.copysign(1.0, v) if v != 0.0 else math.copysign(1.0, uk)
            vinf = (uk - Fc * s) / B
            vn = vinf + (v - vinf) * e_dt
            if v != 0.0 and vn * v < 0.0 and abs(uk) <= Fc:  # stops inside the step
                tau = -math.log(vinf / (vinf - v)) / beta
                p += vinf * tau + (v - vinf) * (1.0 - math.exp(-beta * tau)) / beta
                v, stuck = 0.0, True
                continue
            p += vinf * dt + (v - vinf) * (1.0 - e_dt) / beta
            v = vn
    return th


def _experiment(name, th, u, rng):
    y = np.round(th / RES) * RES
    e = Experiment.from_arrays({"theta": y, "torque": u + rng.normal(0, 0.01, len(u))},
                               units={"theta": "rad", "torque": "N*m"}, sample_rate=FS, name=name)
    return dataclasses.replace(e, signals={**e.signals,
                                           "theta": dataclasses.replace(e.signals["theta"], resolution=RES)})


def _record(seed):
    from scipy import signal as sps

    rng = np.random.default_rng(seed)
    truth = {k: v * (1 + rng.uniform(-0.2, 0.2)) for k, v in (("J", 0.5), ("B", 0.2), ("Fc", 0.3))}
    n = 2000
    w = sps.sosfilt(sps.butter(4, 20.0, fs=FS, output="sos"), rng.normal(0, 1, n))
    u = 1.5 * w / np.std(w)
    exps = [_experiment("random", _simulate(u, **truth), u, rng)]
    for nm, v0 in (("rundown_pos", 8.0), ("rundown_neg", -6.0)):
        z = np.zeros(600)
        exps.append(_experiment(nm, _simulate(z, v0=v0, **truth), z, rng))
    return Recording(exps, setup=None), truth


def _job():
    pr = Processing(derivative="kalman")
    return Job(model="test-coverage-motor", stages=(
        StageConfig("random", ("motor",), ("J", "B", "Fc"), Selection(names=("random",)), processing=pr,
                    repeat=False),
        StageConfig("rundown", ("motor",), ("B", "Fc"), Selection(names=("rundown_pos", "rundown_neg")),
                    known=("J",), processing=pr, repeat=False)))


def _z_scores(seeds):
    """(estimate - truth) / stderr of J (first stage), B and Fc (run-down stage) per run."""
    z = []
    for sd in seeds:
        rec, truth = _record(sd)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FlexidWarning)  # the stiction rule's share of rows
            r = run_job(_job(), rec)
        z.append([(v - truth[n]) / s for n, v, s in zip(r.names, r.values, r.stderr)])
    return np.array(z)


def test_intervals_cover_the_truth_on_five_fresh_records():
    # 5 runs x (J, B, Fc) = 15 intervals (fast: the 100-run test is below); measured: all 15
    # cover (largest |z| 1.10). Bound: at least 12; at a true 95 % coverage 11 or fewer of 15
    # has probability 0.5 %
    z = _z_scores(range(5))
    assert z.shape == (5, 3)
    assert np.count_nonzero(np.abs(z) < 1.96) >= 12


@pytest.mark.slow
def test_intervals_cover_the_truth_in_90_to_99_pct_of_100_runs():
    # issue 18.2: 100 runs x 3 parameters = 300 intervals; measured 93.7 % (J 93, B 93,
    # Fc 95 %); 440 s on a loaded 2-core machine
    z = _z_scores(range(100))
    cover = float(np.mean(np.abs(z) < 1.96))
    assert 0.90 <= cover <= 0.99
