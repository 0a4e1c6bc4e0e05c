"""Covariance carried between regression stages (issue 18.2): a later stage that moves an
earlier stage's estimates to its right-hand side is correlated with them, and a stage
whose known values come from two stages needs their cross-covariance. Checked against
Monte Carlo on a linear model generated here (fixed regressors, fresh white noise on every
measured signal each run)."""

from __future__ import annotations

import numpy as np
import pytest

from flexid.data import Experiment, Recording
from flexid.identify.regression import (Equation, RegressionPlan, Param, Processing, RegressorModel, Selection, StageConfig,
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
    return RegressionPlan(model="test-stage-covariance", stages=(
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


# ------------------------------------------------------------------ shared records
# Two stages on the SAME experiment (as the two-link spring and link stages share the
# robot records): stage 1 ``t1 = P z1 + e1``, stage 2 ``t2 = Q z2 + P z3 + e2`` with P
# known, and ``e1, e2`` correlated (rho) at the same instant, white in time. With the
# regressors fixed the covariance is exact:
#   var P = s1^2 / z1'z1,
#   Q - Q0 = (z2'e2 - z2'z3 (P - P0)) / z2'z2, cov(z2'e2, P) = rho s1 s2 z1'z2 / z1'z1,
# so var Q and cov(P, Q) carry a cross term that independent stages would not have. A
# third equation ``t4 = P z4 + e4`` (e4 correlated with e1) fitted with e1 in one stage
# checks the rows of two equations at the same instants: var P = (s^2 z1'z1 + s^2 z4'z4
# + 2 rho s^2 z1'z4) / (z1'z1 + z4'z4)^2.

S1, S2, RHO, NS = 0.3, 0.5, 0.8, 2000


def _f1(s):
    return {"P": s.x("z1")}, s.u("torque1")


def _f2(s):
    return {"Q": s.x("z2"), "P": s.x("z3")}, s.u("torque2")


def _f4(s):
    return {"P": s.x("z4")}, s.u("torque4")


SHARED = register_model(RegressorModel(
    name="test-stage-covariance-shared", params=(Param("P", "1"), Param("Q", "1")),
    equations=(Equation("f1", ("P",), ("z1", "torque1"), _f1), Equation("f2", ("Q", "P"), ("z2", "z3", "torque2"), _f2),
               Equation("f4", ("P",), ("z4", "torque4"), _f4))))

_W = np.random.default_rng(5).normal(size=(4, NS))
_W[1] += 0.9 * _W[0]  # z2 with z1: the stages' scores correlate
_W[2] += 0.9 * _W[1]  # z3 with z2: Q leans on P
_W[3] += 0.7 * _W[0]


def _shared_run(rng, equations):
    z1, z2, z3, z4 = _W
    e1 = rng.normal(0, 1, NS)
    e2 = RHO * e1 + np.sqrt(1 - RHO ** 2) * rng.normal(0, 1, NS)
    sig = {"z1": z1, "z2": z2, "z3": z3, "z4": z4, "torque1": P * z1 + S1 * e1,
           "torque2": Q * z2 + P * z3 + S2 * e2, "torque4": P * z4 + S1 * e2}
    pr = Processing(prefilter_order=None, prefilter_cutoff_hz=None, zoh_inputs=False, trim=0)
    if equations == "two stages":
        stages = (StageConfig("s1", ("f1",), ("P",), Selection(names=("a",)), processing=pr),
                  StageConfig("s2", ("f2",), ("Q",), Selection(names=("a",)), known=("P",), processing=pr))
    else:
        stages = (StageConfig("s1", ("f1", "f4"), ("P",), Selection(names=("a",)), processing=pr),)
    return run_job(RegressionPlan(model="test-stage-covariance-shared", stages=stages), Recording([_exp("a", sig)], setup=None))


def test_stages_on_the_same_records_carry_their_cross_covariance():
    z1, z2, z3, z4 = _W
    a11, a22, a12, a23 = z1 @ z1, z2 @ z2, z1 @ z2, z2 @ z3
    vp = S1 ** 2 / a11
    cross = RHO * S1 * S2 * a12 / a11
    vq = (S2 ** 2 * a22 + a23 ** 2 * vp - 2 * a23 * cross) / a22 ** 2
    cpq = (cross - a23 * vp) / a22
    vq_indep = (S2 ** 2 * a22 + a23 ** 2 * vp) / a22 ** 2
    assert vq / vq_indep < 0.6  # the case is one where the cross term matters (0.50 here)
    rng = np.random.default_rng(7)
    covs = [_shared_run(rng, "two stages").covariance for _ in range(12)]
    rep = np.mean(covs, axis=0)
    # 12 runs x 200 blocks of 10 rows: the mean batch-means variance has a relative sd of
    # about 3 %; within 12 %
    assert rep[0, 0] == pytest.approx(vp, rel=0.12)
    assert rep[1, 1] == pytest.approx(vq, rel=0.12)
    assert rep[0, 1] == pytest.approx(cpq, rel=0.12)
    # two equations of one stage, their rows at the same instants
    a44, a14 = z4 @ z4, z1 @ z4
    v1 = S1 ** 2 * (a11 + a44 + 2 * RHO * a14) / (a11 + a44) ** 2
    assert v1 / (S1 ** 2 / (a11 + a44)) > 1.3  # 1.43: the rows' correlation matters
    rep1 = np.mean([_shared_run(rng, "one stage").covariance[0, 0] for _ in range(12)])
    assert rep1 == pytest.approx(v1, rel=0.12)


def test_short_stage_bartlett_sum_matches_the_spread_of_the_estimate():
    # a run-down-like regression: two records of 40 rows, columns a smooth decay and a
    # constant (v and sgn v), errors a zero-phase 10 Hz filtered white noise at 100 Hz
    # (correlated over ~10 rows). The variance of theta_hat over 400 seeded records is the
    # truth; the mean reported variance must match it within 15 % (measured 1.06, 1.04; 0.62,
    # 0.61 without the fixed-b division; 0.17 with the iid formula the motor-2 run-downs had)
    from scipy import signal as sps

    from flexid.identify.regression.stages import Influence

    rng = np.random.default_rng(7)
    T, L = 40, 20
    t = np.arange(T) / 100.0
    A1 = np.column_stack([5.0 * np.exp(-1.6 * t) - 1.0, np.ones(T)])
    A = np.vstack([A1, -A1])
    inv = np.linalg.inv(A.T @ A)
    sos = sps.butter(2, 10.0, fs=100.0, output="sos")
    est, rep, iid = [], [], []
    for _ in range(400):
        e = np.concatenate([sps.sosfiltfilt(sos, rng.normal(0, 1, T + 60))[30:-30] for _ in range(2)])
        th = inv @ A.T @ e
        r = e - A @ th
        inf = Influence(("pos", "neg"), np.repeat([0, 1], T), np.tile(np.arange(T), 2), (A * r[:, None]) @ inv, 40)
        est.append(th)
        rep.append(np.diag(inf.bartlett(L)))
        iid.append(np.diag(r @ r / (2 * T - 2) * inv))
    true = np.var(np.array(est), axis=0)
    assert np.mean(rep, axis=0) == pytest.approx(true, rel=0.15)
    assert np.all(np.mean(iid, axis=0) < 0.5 * true)
