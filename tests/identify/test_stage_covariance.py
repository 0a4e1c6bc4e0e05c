"""Covariance carried between regression stages (issue 18.2): a later stage that moves an
earlier stage's estimates to its right-hand side is correlated with them, and a stage
whose known values come from two stages needs their cross-covariance. Checked against
Monte Carlo on a linear model generated here (fixed regressors, fresh white noise on every
measured signal each run)."""

from __future__ import annotations

import numpy as np
import pytest

from flexid.data import Experiment, Recording
from flexid.identify.regression import (Equation, Job, Param, Processing, RegressorModel, Selection, StageConfig,
                                        register_model, run_job)

P, Q, R = 2.0, -1.0, 0.5
N = 200


def _e1(s):
    return {"P": s.x("z1")}, s.u("torque1")


def _e2(s):
    return {"Q": s.x("z2"), "P": s.x("z3")}, s.u("torque2")


def _e3(s):
    return {"R": s.x("z4"), "P": s.x("z5"), "Q": s.x("z6")}, s.u("torque3")


MODEL = register_model(RegressorModel(
    name="test-stage-covariance", params=(Param("P", "1"), Param("Q", "1"), Param("R", "1")),
    equations=(Equation("e1", ("P",), ("z1", "torque1"), _e1), Equation("e2", ("Q", "P"), ("z2", "z3", "torque2"), _e2),
               Equation("e3", ("R", "P", "Q"), ("z4", "z5", "z6", "torque3"), _e3))))

_Z = np.random.default_rng(0).normal(size=(6, N))
_Z[2] += 0.8 * _Z[1]  # z3 with z2: Q's estimate leans on P
_Z[4] += 0.6 * _Z[3]
_Z[5] -= 0.7 * _Z[3]


def _exp(name, arrays):
    # every signal enters as is (role input): the test is about the covariance, not derivatives
    return Experiment.from_arrays(arrays, units={k: "N*m" if k.startswith("torque") else "rad" for k in arrays},
                                  roles={k: "input" for k in arrays}, sample_rate=100.0, name=name)


def _recording(rng):
    z = _Z
    t1 = P * z[0] + rng.normal(0, 0.3, N)
    t2 = Q * z[1] + P * z[2] + rng.normal(0, 0.3, N)
    t3 = R * z[3] + P * z[4] + Q * z[5] + rng.normal(0, 0.3, N)
    exps = [_exp("a", {"z1": z[0], "torque1": t1}), _exp("b", {"z2": z[1], "z3": z[2], "torque2": t2}),
            _exp("c", {"z4": z[3], "z5": z[4], "z6": z[5], "torque3": t3})]
    return Recording(exps, setup=None)


def _job():
    pr = Processing(prefilter_order=None, prefilter_cutoff_hz=None, zoh_inputs=False, trim=0)
    return Job(model="test-stage-covariance", stages=(
        StageConfig("s1", ("e1",), ("P",), Selection(names=("a",)), covariance="iid", processing=pr),
        StageConfig("s2", ("e2",), ("Q",), Selection(names=("b",)), known=("P",), covariance="iid", processing=pr),
        StageConfig("s3", ("e3",), ("R",), Selection(names=("c",)), known=("P", "Q"), covariance="iid",
                    processing=pr)))


def test_joint_covariance_of_the_stages_matches_monte_carlo():
    rng = np.random.default_rng(1)
    job = _job()
    est, covs = [], []
    for _ in range(200):
        r = run_job(job, _recording(rng))
        est.append(r.values)
        covs.append(r.covariance)
    est = np.array(est)
    assert list(r.names) == ["P", "Q", "R"]
    mc = np.cov(est.T)
    rep = np.mean(covs, axis=0)
    # variances within 25 % (200 runs: the sample variance's relative sd is 10 %)
    assert np.allclose(np.diag(rep), np.diag(mc), rtol=0.25)
    # correlations within 0.15 (their sd over 200 runs is <= 0.07); P-Q is -0.68 here:
    # without the cross-covariance it was reported as 0, and R's variance 24 % too small
    rho = lambda c: c / np.sqrt(np.outer(np.diag(c), np.diag(c)))  # noqa: E731
    assert rho(mc)[0, 1] < -0.3
    assert np.abs(rho(rep) - rho(mc)).max() < 0.15
    assert np.mean(est, axis=0) == pytest.approx([P, Q, R], abs=0.05)
