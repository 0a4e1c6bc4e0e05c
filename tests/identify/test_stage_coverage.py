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
from flexid.identify.regression import (Equation, RegressionPlan, Param, Processing, RegressorModel, Selection, StageConfig,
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
    return RegressionPlan(model="test-coverage-motor", stages=(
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
    # cover (largest |z| 1.24; 1.10 before the time-blocked covariance). Bound: at least 12;
    # at a true 95 % coverage 11 or fewer of 15 has probability 0.5 %
    z = _z_scores(range(5))
    assert z.shape == (5, 3)
    assert np.count_nonzero(np.abs(z) < 1.96) >= 12


@pytest.mark.slow
def test_intervals_cover_the_truth_in_90_to_99_pct_of_100_runs():
    # issue 18.2: 100 runs x 3 parameters = 300 intervals; measured 93.0 % (J 94, B 91,
    # Fc 94 %; 93.7 %, J 93, B 93, Fc 95 % with the earlier row-run blocks); 300-440 s on a
    # loaded 2-core machine
    z = _z_scores(range(100))
    cover = float(np.mean(np.abs(z) < 1.96))
    assert 0.90 <= cover <= 0.99


# --------------------------------------------------------------------------- two-link
# The built-in two-link template (thesis 8.3) on records generated here at the thesis'
# 100 Hz: the two motor stands (random torque, run-downs both directions, the motor model
# above) and the robot of eq. 8.1-8.3 at three poses, integrated by RK4 (20 steps per
# sample, ZOH torque, Coulomb friction sgn(v)) under a PD feedback at the sample rate (the
# recorded torque includes it); encoders and the LVDT quantised at the setup's
# resolutions with half a count of noise before the rounding, an offset on the motor-1
# encoder, noise on both torques. Table 8.1 values perturbed by up to +-20 % per run.

TL_TRUTH = {"Im1": 1.936, "Cm1": 1.4, "Fm1": 5.28, "Im2": 0.25, "Cm2": 0.4, "Fm2": 1.37, "Kj1": 1223.0,
            "A1": 6.42, "A2": 0.853, "Ac": 1.05}
TL_RES = {"theta_m1": 2 * np.pi / 1024000, "theta_l2": 2 * np.pi / 655360, "q_j1": 4.071e-5}
TL_POSES = ((0.0, 0.0), (0.0, np.pi / 2), (0.0, -np.pi / 3))


def _band(rng, n, rms):
    from scipy import signal as sps

    w = sps.sosfilt(sps.butter(4, 20.0, fs=FS, output="sos"), rng.normal(0, 1, n))
    return rms * w / np.std(w)


def _robot(p, u_ext, pose, sub=20):
    """RK4 of eq. 8.1-8.3 (``p`` arrays of shape (m,), one per trajectory), ``u_ext`` shape
    (2, m, n) [N m] plus PD feedback about ``pose`` (shape (2, m)) held over each sample.
    Returns theta_m1, q_j1, theta_l2 and the applied torques, each shape (m, n)."""
    m, n = u_ext.shape[1:]
    h = 1.0 / (FS * sub)
    x = np.zeros((6, m))
    x[0] = x[1] = pose[0]
    x[2] = pose[1]

    def f(x, u1, u2):
        q0, q1, q2, w0, w1, w2 = x
        c, sn = np.cos(q2), p["Ac"] * np.sin(q2)
        spring = p["Kj1"] * (q1 - q0)
        r0 = u1 - p["Cm1"] * w0 + spring - p["Fm1"] * np.sign(w0)
        r1 = sn * (2.0 * w1 * w2 + w2 * w2) - spring
        r2 = u2 - sn * w1 * w1 - p["Cm2"] * w2 - p["Fm2"] * np.sign(w2)
        a11, a12 = p["A1"] + 2.0 * p["Ac"] * c, p["A2"] + p["Ac"] * c
        mcc = p["A2"] * a11 - a12 * a12
        return np.array([w0, w1, w2, r0 / p["Im1"], (p["A2"] * r1 - a12 * r2) / mcc, (a11 * r2 - a12 * r1) / mcc])

    out = np.empty((5, m, n))
    for k in range(n):
        u1 = u_ext[0, :, k] - 300.0 * (x[0] - pose[0]) - 30.0 * x[3]
        u2 = u_ext[1, :, k] - 20.0 * (x[2] - pose[1]) - 3.0 * x[5]
        out[:, :, k] = x[0], x[1] - x[0], x[2], u1, u2
        for _ in range(sub):
            k1 = f(x, u1, u2)
            k2 = f(x + 0.5 * h * k1, u1, u2)
            k3 = f(x + 0.5 * h * k2, u1, u2)
            k4 = f(x + h * k3, u1, u2)
            x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return out


def _quantised(rng, y, res):
    return np.round((y + rng.normal(0, 0.5 * res, y.shape)) / res) * res


def _two_link_records(seeds, n_stand=3000, n_robot=3000):
    """One Recording and its truth per seed (the robot trajectories of all seeds at once)."""
    rngs = [np.random.default_rng(1000 + s) for s in seeds]
    truths = [{k: v * (1 + r.uniform(-0.2, 0.2)) for k, v in TL_TRUTH.items()} for r in rngs]
    m = len(seeds) * len(TL_POSES)
    p = {k: np.repeat([t[k] for t in truths], len(TL_POSES)) for k in TL_TRUTH}
    u_ext = np.empty((2, m, n_robot))
    for i, r in enumerate(rngs):
        for j in range(len(TL_POSES)):
            u_ext[0, i * len(TL_POSES) + j] = _band(r, n_robot, 20.0)
            u_ext[1, i * len(TL_POSES) + j] = _band(r, n_robot, 4.5)
    pose = np.array(TL_POSES * len(seeds)).T
    rob = _robot(p, u_ext, pose)
    out = []
    for i, (r, t) in enumerate(zip(rngs, truths)):
        exps = []
        for ax, (inn, cc, ff, sig, rms, v0) in enumerate((("Im1", "Cm1", "Fm1", "theta_m1", 20.0, 8.0),
                                                          ("Im2", "Cm2", "Fm2", "theta_l2", 4.5, 12.0)), 1):
            for nm, u, vel in (("random", _band(r, n_stand, rms), 0.0), ("rundown_pos", np.zeros(600), v0),
                               ("rundown_neg", np.zeros(600), -v0)):
                th = _simulate(u, t[inn], t[cc], t[ff], v0=vel)
                tq = u + r.normal(0, 0.02 * rms, len(u))
                e = Experiment.from_arrays({f"torque{ax}": tq, sig: _quantised(r, th, TL_RES[sig])},
                                           units={f"torque{ax}": "N*m", sig: "rad"}, sample_rate=FS,
                                           name=f"stand{ax}_{nm}", kind="random" if nm == "random" else "rundown",
                                           stand=ax)
                exps.append(_with_resolution(e))
        for j, ps in enumerate(TL_POSES):
            q0, qj, q2, u1, u2 = rob[:, i * len(TL_POSES) + j]
            sigs = {"torque1": u1 + r.normal(0, 0.4, len(u1)), "torque2": u2 + r.normal(0, 0.09, len(u2)),
                    "theta_m1": _quantised(r, q0 + 0.37, TL_RES["theta_m1"]),
                    "theta_l2": _quantised(r, q2, TL_RES["theta_l2"]), "q_j1": _quantised(r, qj, TL_RES["q_j1"])}
            e = Experiment.from_arrays(sigs, units={k: "N*m" if k.startswith("torque") else "rad" for k in sigs},
                                       sample_rate=FS, name=f"noise_pose{j}", kind="random", pose=list(ps))
            exps.append(_with_resolution(e))
        out.append((Recording(exps, setup=None), t))
    return out


def _with_resolution(e):
    return dataclasses.replace(e, signals={k: dataclasses.replace(s, resolution=TL_RES[k]) if k in TL_RES else s
                                           for k, s in e.signals.items()})


def _two_link_z(seeds):
    """(estimate - truth) / stderr of every Table 8.1 parameter (and Im2) per run, by name."""
    from flexid.identify.regression.templates import template

    z = []
    for rec, truth in _two_link_records(seeds):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FlexidWarning)  # the stiction rule's share of rows
            r = run_job(template("two-link", rec), rec)
        z.append({n: (v - truth[n]) / s for n, v, s in zip(r.names, r.values, r.stderr) if n in truth})
    return z


def _coverage_table(z):
    names = list(z[0])
    Z = np.array([[d[n] for n in names] for d in z])
    return float(np.mean(np.abs(Z) < 1.96)), {n: float(np.mean(np.abs(Z[:, j]) < 1.96)) for j, n in enumerate(names)}


@pytest.mark.slow
def test_two_link_intervals_cover_the_truth_in_90_to_99_pct_of_100_runs():
    """issue 18.2 on the built-in two-link template: 100 runs x 10 parameters = 1000 intervals.

    Measured (seeds 0-99, ~10 min on a loaded 2-core machine): 77.8 % overall (71.0 %
    before the stage-covariance changes of docs/methods.md); per parameter Im1 93, Cm1 91,
    Fm1 90, Im2 89, Cm2 76, Fm2 77, Kj1 67, A1 67, A2 83, Ac 45 % (before: 92, 63, 70,
    87, 65, 63, 67, 71, 84, 48 %). Ratio of the estimates' spread to the mean standard
    error: 1.00-1.25 except Cm2 2.00, Fm2 1.79, A2 1.34; the mean error of Kj1 is -1.34
    of its spread (-0.38 %), A1 -1.26, Ac -1.84, A2 -0.75: a bias, which no covariance
    covers. Kj1 alone (spring stage, the true Im1, Cm1, Fm1 given; 3 records each): -0.2 to
    -0.65 %, the same with 30 times finer encoder steps, 100 times finer LVDT steps, 60 RK4
    steps per sample, no prefilter or a wider stiction margin; near zero without motor 1's
    Coulomb friction. With Karnopp sticking, softer feedback and 60 N m: -0.7 % even
    without Coulomb friction, -0.1 to -0.2 % at 400 Hz (measured once, not tests). The
    cause (docs/methods.md, stage covariance, item 5): the friction term ``Fm1 sgn`` is not
    consistent with the smoother's band-limited acceleration near motor 1's reversals and
    stuck intervals (-0.32 % on the stage's rows); the spring and torque columns are
    (+0.005 %). Most reversals fall between two samples outside the dead zone; with the
    template's ``reversal_margin = 3`` (spring and link stages) 86.3 %: Im1 93, Cm1 91, Fm1
    90, Im2 89, Cm2 76, Fm2 77, Kj1 88, A1 87, A2 87, Ac 85 %; mean error / spread Kj1
    -0.66, A1 -0.74, A2 -0.65, Ac -0.89; spread / mean standard error Cm2, Fm2 2.04, the
    others 1.04-1.40 (85.0 % with the rule on the spring stage only: Kj1 88, A1 89, A2 90,
    Ac 67 %). Seventh session: the short stages' Bartlett window at most half the
    experiment and divided by its fixed-b expectation (the motor-2 run-downs had the iid
    formula), and central differences on the run-downs: 89.1 %: Im1 93, Cm1 93, Fm1 93,
    Im2 89, Cm2 84, Fm2 90, Kj1 91, A1 86, A2 89, Ac 83 %; spread / mean standard error
    1.00-1.31 (Cm2 1.31, Fm2 1.26, Im2 1.24); mean error / spread Kj1 -0.65, A1 -0.76, A2
    -0.73, Ac -1.00. With the spring stage's prefilter at 20 Hz (the template at 100 Hz;
    Kj1's bias came from the 10 Hz filter spreading the friction column's mismatch at the
    reversals past the margin): **91.3 %**: Im1 93, Cm1 93, Fm1 93, Im2 89, Cm2 84, Fm2
    90, Kj1 92, A1 94, A2 92, Ac 93 %; mean error / spread Kj1 +0.17, A1 +0.04, A2 -0.19,
    Ac -0.44; spread / mean standard error 0.99-1.31 (Cm2 1.31, Fm2 1.26, Im2 1.24: the
    run-down friction and motor 2's inertia stay a little under-covered). No longer an
    xfail."""
    cover, per = _coverage_table(_two_link_z(range(100)))
    assert 0.90 <= cover <= 0.99, (f"coverage {100 * cover:.1f} %; per parameter "
                                   + ", ".join(f"{n} {100 * c:.0f} %" for n, c in per.items()))


def test_reversal_margin_drops_and_reports_the_rows_around_velocity_reversals():
    # the motor model above under a 2 Hz sine torque well above Fc: it reverses twice a
    # period without sticking long; rows within 2 samples of a reversal go, counted apart
    from flexid.errors import ConfigError
    from flexid.identify.regression.stages import build_regressor

    with pytest.raises(ConfigError, match="reversal_margin must be an integer >= 0"):
        Processing(reversal_margin=-1)
    rng = np.random.default_rng(3)
    t = np.arange(800) / FS
    u = 2.0 * np.sin(2 * np.pi * 2.0 * t)
    e = _experiment("sine", _simulate(u, 0.5, 0.2, 0.3), u, rng)
    rows = {}
    for m in (None, 2):
        r = build_regressor(e, MODEL, ("motor",), ("J", "B", "Fc"),
                            processing=Processing(derivative="kalman", stiction_margin=0, reversal_margin=m))
        rows[m] = r.rows[0]
        assert sum(r.rows[0][k] for k in ("trim", "decimate", "stiction", "reversal", "kept")) == 800
    assert rows[None]["reversal"] == 0
    # 32 reversals in 8 s, at most 6 rows each (the pair and 2 either side); the ones with a
    # sample inside the dead zone are the stiction rule's (measured: 30 rows)
    assert 10 <= rows[2]["reversal"] <= 32 * 6
    assert rows[2]["kept"] == rows[None]["kept"] - rows[2]["reversal"]
