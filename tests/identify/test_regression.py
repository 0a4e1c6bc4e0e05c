"""Staged regressor identification (issue 5): columns, estimators, identifiability, stages, accuracy.

Accuracy is checked against /truth of simulated recordings (the pipeline itself reads only
/nominal). Stated bounds:

* noise-free motor stand, 100 Hz, Gear eq. 8.4 + 10 Hz prefilter: inertia within 3 %,
  friction within 10 % (the derivative estimator and the ZOH/stick-slip transitions limit
  it; this is why the embedded dataset also has 400 Hz records);
* noise-free, 400 Hz, central differences + 10 Hz prefilter: within 0.3 %.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from flexid.data import Recording, read
from flexid.errors import ConfigError, IdentificationError, NotFoundError
from flexid.identify.regression import (Equation, RegressionPlan, Param, Processing, RegressorModel, Selection, StageConfig,
                                        analyse, get_model, identifiability, load_job, parse_job,
                                        register_model, run_job, run_stage, solve)
from flexid.identify.regression.templates import template
from flexid.plants import get_plant
from flexid.simulate import simulate_experiment
from flexid.simulate.datasets import _two_link_stand, dataset_path

TWO_LINK = {"Im1": 1.936, "Cm1": 1.4, "Fm1": 5.28, "Kj1": 1223.0, "A1": 6.42, "A2": 0.853, "Ac": 1.05,
            "Cm2": 0.4, "Fm2": 1.37}


def _stand_rec(fs, *, noise=True, seed=3):
    st = get_plant("motor-stand", **_two_link_stand(1))
    kw = {} if noise else {"noise": {}, "quantize": False}
    es = [simulate_experiment(st, "random", seed=seed, duration=20, fs=fs, name="r", **kw),
          simulate_experiment(st, "rundown", seed=seed + 1, fs=fs, velocity=3.0, name="d1", **kw),
          simulate_experiment(st, "rundown", seed=seed + 2, fs=fs, velocity=-2.0, name="d2", **kw)]
    return Recording(es, setup="motor-stand")


def _stand_fit(rec, pr):
    r = run_stage(StageConfig("s", ("8.5",), ("I", "C", "F"), Selection(names=("r",)), processing=pr), rec,
                  model="motor-stand")
    r2 = run_stage(StageConfig("s2", ("8.5",), ("C", "F"), Selection(names=("d1", "d2")), known=("I",), processing=pr),
                   rec, model="motor-stand", known={"I": (r.value("I"), float(r.stderr[0]))})
    return r.value("I"), r2.value("C"), r2.value("F")


# ---------------------------------------------------------------- columns / user models
def _user_motor(s):
    return {"J": s.a("theta"), "B": s.v("theta"), "Fc": s.sgn("theta")}, s.u("torque")


USER = register_model(RegressorModel(
    name="test-user-motor", params=(Param("J", "kg*m^2"), Param("B", "N*m*s/rad"), Param("Fc", "N*m")),
    equations=(Equation("motor", ("J", "B", "Fc"), ("theta", "torque"), _user_motor),)))


def test_user_model_same_mechanism_noise_free_400hz():
    rec = _stand_rec(400.0, noise=False)
    pr = Processing(derivative="central")
    r = run_stage(StageConfig("u", ("motor",), ("J", "B", "Fc"), Selection(names=("r",)), processing=pr), rec,
                  model="test-user-motor")
    np.testing.assert_allclose(r.values, [1.936, 1.4, 5.28], rtol=5e-3)
    assert get_model("test-user-motor") is USER


def test_builtin_columns_match_the_plant_equations():
    # eq. 8.1-8.3 columns with the truth reproduce the plant's smooth forces exactly
    p = get_plant("two-link-flexible-joint")
    m = get_model("two-link-flexible-joint")
    rng = np.random.default_rng(0)
    q, qd, qdd = rng.normal(size=(3, 3, 50))
    from flexid.regressors import Kinematics

    x = {"theta_m1": q[0], "theta_l1": q[1], "theta_l2": q[2], "q_j1": q[1] - q[0],
         "torque1": np.zeros(50), "torque2": np.zeros(50)}
    kin = Kinematics(x, {"theta_m1": qd[0], "theta_l1": qd[1], "theta_l2": qd[2]},
                     {"theta_m1": qdd[0], "theta_l1": qdd[1], "theta_l2": qdd[2]}, 0.0, {}, "x")
    tr = dict(TWO_LINK)
    lhs = {}
    for e in ("8.1", "8.2", "8.3"):
        cols, _ = m.equation(e).build(kin)
        lhs[e] = sum(tr[k] * c for k, c in cols.items())
    want = np.array([p.mass_matrix(q[:, i]) @ qdd[:, i] + p.smooth_forces(q[:, i], qd[:, i])
                     + p.coulomb() * np.sign(qd[:, i]) for i in range(50)]).T
    np.testing.assert_allclose(lhs["8.1"], want[0], rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(lhs["8.3"], want[1], rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(lhs["8.2"], want[2], rtol=1e-10, atol=1e-9)


# ---------------------------------------------------------------- noise-free bound
def test_noise_free_error_is_the_derivative_estimators():
    I100, C100, F100 = _stand_fit(_stand_rec(100.0, noise=False), Processing(derivative="gear5"))
    assert abs(I100 / 1.936 - 1) < 0.03
    assert abs(C100 / 1.4 - 1) < 0.10 and abs(F100 / 5.28 - 1) < 0.10
    I4, C4, F4 = _stand_fit(_stand_rec(400.0, noise=False), Processing(derivative="central"))
    np.testing.assert_allclose([I4, C4, F4], [1.936, 1.4, 5.28], rtol=3e-3)


# ---------------------------------------------------------------- estimators
def _lin(n=400, seed=0):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, 3)) * [1.0, 100.0, 0.01]
    th = np.array([2.0, -0.03, 500.0])
    return A, th, A @ th + 0.01 * rng.normal(size=n)


@pytest.mark.parametrize("method", ["ols", "wls", "tls", "huber", "constrained"])
def test_estimators_recover_linear_truth(method):
    A, th, b = _lin()
    s = solve(A, b, ["a", "b", "c"], method=method, groups=np.arange(len(b)) % 2)
    np.testing.assert_allclose(s.theta, th, rtol=2e-3)
    assert s.stderr.shape == (3,) and np.all(s.stderr > 0)


def test_constrained_respects_bounds_and_huber_resists_outliers():
    A, th, b = _lin()
    s = solve(A, b, ["a", "b", "c"], method="constrained", lower={"b": 0.0})
    assert s.theta[1] >= -1e-9 and "b" in s.active_bounds
    b2 = b.copy()
    b2[::20] += 50.0
    e_ols = np.abs(solve(A, b2, "abc", method="ols").theta - th)
    e_hub = np.abs(solve(A, b2, "abc", method="huber").theta - th)
    assert np.all(e_hub < e_ols)


def test_rank_deficient_names_parameters_and_combination():
    A, th, b = _lin()
    A = np.column_stack([A, 0.5 * A[:, 0]])
    rep = analyse(A, ["Im1", "Cm1", "Kj1", "A2"])
    assert rep.rank == 3 and set(rep.unidentifiable) == {"Im1", "A2"}
    with pytest.raises(IdentificationError, match=r"rank deficient \(rank 3 of 4.*A2.*Im1|Im1.*A2"):
        solve(A, b, ["Im1", "Cm1", "Kj1", "A2"])
    with pytest.raises(IdentificationError, match=r"identifies only (Im1 \+ 0\.5\*A2|A2 \+ 2\*Im1)"):
        solve(A, b, ["Im1", "Cm1", "Kj1", "A2"])


def test_single_pose_leaves_Ac_unidentifiable_from_8_3():
    # eq. 8.3 alone at one pose held still in theta_l2: A1, Ac columns (nearly) collinear
    rec = read(dataset_path("two_link"))
    rep = identifiability(rec, model="two-link-flexible-joint", equations=["8.3"], params=["A1", "A2", "Ac"],
                          experiments=["noise_pose0"])
    rep3 = identifiability(rec, model="two-link-flexible-joint", equations=["8.3"], params=["A1", "A2", "Ac"],
                           experiments=["noise_pose0", "noise_pose1", "noise_pose2"])
    assert rep.condition_number > 10 * rep3.condition_number


# ---------------------------------------------------------------- stages and jobs: accuracy
@pytest.fixture(scope="module")
def two_link_result():
    return run_job(template("two-link-flexible-joint"))


def test_two_link_template_recovers_table_8_1_within_2pct(two_link_result):
    res = two_link_result
    for n, v in TWO_LINK.items():
        assert res[n] == pytest.approx(v, rel=0.02), n
    assert res["Im2"] == pytest.approx(0.25, rel=0.02)  # the motor-2 stand's (assumed) inertia
    d = res.to_dict()
    assert d["method"] == "regress" and len(d["stages"]) == 6
    nom = {r[0]: r for r in d["tables"]["nominal"]["rows"]}
    assert nom["Kj1"][5] == 1150.0 and nom["A1"][5] == 7.17  # the analytical column, from /nominal
    assert "repeats" in d["tables"]
    links = res.stage("links")
    assert links.diagnostics["known"]["Kj1"]["stderr"] > 0  # the earlier stage's uncertainty is carried
    t = res.tables["stages"]  # the default: the highest rate, central differences there
    i, j = t.columns.index("sample_rates_hz"), t.columns.index("derivative")
    assert {(r[i], r[j]) for r in t.rows} == {("400", "central")}


@pytest.mark.slow
def test_two_link_template_at_the_thesis_100hz_within_1p5pct():
    """Issue 18: the embedded dataset's 100 Hz records (the thesis' rate) with the template's
    Kalman-smoother derivatives give every Table 8.1 parameter within 1.5 % of the simulator's
    truth, and every stage says it ran at 100 Hz with its derivative (kalman; central on the
    run-downs, whose stop the smoother spreads: templates.py). (Until issue 18 the
    100 Hz records were excited at 5 % of the torque limits and simulated with the default
    RK4 substeps: Im1 +4.8 %, Ac -2.4 %; a slow test here pinned Ac > 2 % off with eq. 8.4,
    which on the rebuilt records is +0.1 %.) 7 s."""
    rec = read(dataset_path("two_link"))
    res = run_job(template("two-link", rec, fs=100.0), rec)
    for n, v in TWO_LINK.items():
        assert res[n] == pytest.approx(v, rel=0.015), n
    for st in res.stages:
        want = "central" if st.name.endswith("_rundown") else "kalman"
        assert st.diagnostics["sample_rates_hz"] == [100.0] and st.diagnostics["derivative"] == want, st.name
    assert "(100 Hz, derivative kalman)" in res.summary().text
    assert "(100 Hz, derivative central)" in res.summary().text
    t = res.tables["stages"]
    i, j = t.columns.index("sample_rates_hz"), t.columns.index("derivative")
    assert {(r[i], r[j]) for r in t.rows} == {("100", "kalman"), ("100", "central")}


@pytest.fixture(scope="module")
def two_link_rec():
    return read(dataset_path("two_link"))


def test_two_link_100hz_motor_1_stand_within_1p5pct(two_link_rec):
    # the fast part of the test above: the motor-1 stand (random, then run-downs with Im1 known)
    rec = two_link_rec
    j = template("two-link", rec, fs=100.0)
    res = run_job(dataclasses.replace(j, stages=j.stages[:2]), rec)
    for n in ("Im1", "Cm1", "Fm1"):
        assert res[n] == pytest.approx(TWO_LINK[n], rel=0.015), n


def test_template_at_a_given_rate_names_only_its_experiments(two_link_rec):
    rec = two_link_rec
    j100 = template("two-link", rec, fs=100.0)
    names = {n for st in j100.stages for n in st.experiments.names}
    assert len(names) == 9 and all(rec.experiments[n].sample_rate == 100.0 for n in names)
    # the smoother, except on the run-downs (their stop's acceleration step: templates.py)
    assert {st.name: st.processing.derivative for st in j100.stages} == {
        "stand1": "kalman", "stand1_rundown": "central", "stand2": "kalman", "stand2_rundown": "central",
        "spring": "kalman", "links": "kalman"}
    j400 = template("two-link", rec)  # default: the highest rate
    assert all(n.endswith("_400") for st in j400.stages for n in st.experiments.names)
    assert {st.processing.derivative for st in j400.stages} == {"central"}
    jf = template("two-link", rec, fs=400.0, derivative="filtered")
    assert {(st.processing.derivative, st.processing.derivative_cutoff_hz) for st in jf.stages} == {("filtered", 80.0)}
    assert jf.stages[0].processing.prefilter_cutoff_hz == j400.stages[0].processing.prefilter_cutoff_hz
    with pytest.raises(NotFoundError, match=r"template 'two-link-flexible-joint': .*two_link.h5 has no experiment "
                                            r"sampled at fs = 250 Hz \(has: 100, 400 Hz\)"):
        template("two-link", rec, fs=250.0)
    with pytest.raises(ConfigError, match=r"fs must be a sample rate > 0 \[Hz\], got -100"):
        template("two-link", rec, fs=-100)
    with pytest.raises(ConfigError, match=r"derivative must be one of gear5, central, filtered, kalman, got 'gear4'"):
        template("two-link", rec, derivative="gear4")


def test_staged_beats_one_step_on_the_same_data(two_link_result):
    rec = read(dataset_path("two_link"))
    names = tuple(f"noise_pose{i}_400" for i in range(3))
    one = run_stage(StageConfig("all", ("8.1", "8.2", "8.3"), tuple(TWO_LINK), Selection(names=names),
                                estimator="wls", processing=Processing(derivative="central", prefilter_cutoff_hz=20.0)),
                    rec, model="two-link-flexible-joint")
    err_one = max(abs(one.value(n) / v - 1) for n, v in TWO_LINK.items())
    err_staged = max(abs(two_link_result[n] / v - 1) for n, v in TWO_LINK.items())
    # staged: < 1 %. One step: Cm1 was 4.9 % off with the fixed 0.01 rad/s dead zone, 0.6 %
    # (worst: Cm2 1.4 %) with the dead zone that scales with the data (issue 15 item 3)
    assert err_staged < 0.01 and err_one > err_staged


def test_kuka_rigid_parameters_within_2pct():
    p = get_plant("kuka-ir161")
    exps = []
    for i, pose in enumerate([[math.pi / 4, -math.pi / 4], [math.pi / 3, -math.pi / 3], [math.pi / 2, -math.pi / 2]]):
        for ax in ("torque2", "torque3"):
            exps.append(simulate_experiment(p, "random", seed=20 + len(exps), duration=8.0, pose=pose, excited=[ax],
                                            name=f"pose{i}_{ax}"))
    rec = Recording(exps, setup=p.name, nominal=p.nominal())
    job = template("kuka-ir161", rec)
    res = run_job(job, rec)
    truth = p.truth()
    for n in ("A2", "Ac", "Iz3", "Im2", "Im3", "m3gx3c", "m3gl2_m2gx2c"):  # Table 9.3
        assert res[n] == pytest.approx(truth[n][0], rel=0.02), n
    assert "nominal" in res.tables


# ---------------------------------------------------------------- bad input
_GOOD = """
[job]
model = "two-link-flexible-joint"

[[stage]]
name = "spring"
equations = ["8.1"]
unknowns = ["Kj1"]
known = ["Im1", "Cm1", "Fm1"]
experiments = ["noise_pose0"]
"""


def test_known_parameter_without_earlier_stage_is_a_config_error():
    import tomllib

    job = parse_job(tomllib.loads(_GOOD))
    with pytest.raises(ConfigError, match=r"parameter 'Im1' is listed as known but no earlier stage estimates it"):
        job.check()


def test_unparsable_toml_gives_line_and_column(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('[job]\nmodel = "two-link-flexible-joint"\nname = = 3\n')
    with pytest.raises(ConfigError, match=r"line 3, column"):
        load_job(p)


def test_unknown_experiment_and_signal_list_what_exists():
    rec = read(dataset_path("two_link"))
    st = StageConfig("s", ("8.1",), ("Kj1",), Selection(names=("nope",)), fixed={"Im1": 1.9, "Cm1": 1.4, "Fm1": 5.3})
    with pytest.raises(NotFoundError, match=r"no experiment 'nope'.*has: .*noise_pose0"):
        run_stage(st, rec, model="two-link-flexible-joint")
    st2 = StageConfig("s", ("8.2",), ("A2", "Ac", "Cm2", "Fm2"), Selection(names=("stand1_random",)))
    with pytest.raises(NotFoundError, match=r"has no signal 'theta_l1' \(derived from theta_m1, q_j1; missing q_j1\) \(has: torque1, theta_m1\)"):
        run_stage(st2, rec, model="two-link-flexible-joint")
    st3 = StageConfig("s", ("8.1",), ("Kj1",), Selection(kind="sine"), fixed={"Im1": 1.9, "Cm1": 1.4, "Fm1": 5.3})
    with pytest.raises(NotFoundError, match=r"no experiment matches kind=sine"):
        run_stage(st3, rec, model="two-link-flexible-joint")


def test_uncovered_parameter_and_unknown_keys_are_config_errors():
    job = RegressionPlan("two-link-flexible-joint", (StageConfig("s", ("8.2",), ("A2", "Ac"), Selection(names=("x",))),))
    with pytest.raises(ConfigError, match=r"equation '8.2' has parameter\(s\) Cm2, Fm2 that are neither"):
        job.check()
    import tomllib

    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['unknwons'\]"):
        parse_job(tomllib.loads(_GOOD.replace("unknowns", "unknwons")))


def test_result_roundtrip(tmp_path, two_link_result):
    from flexid.results import Result

    out = tmp_path / "r.h5"
    two_link_result.save(out)
    back = Result.load(out)
    assert back.method == "regress" and [s.name for s in back.stages] == [s.name for s in two_link_result.stages]
    np.testing.assert_allclose(back.values, two_link_result.values)
    assert back.tables["nominal"].columns == two_link_result.tables["nominal"].columns


def test_toml_roundtrip_of_a_template():
    import tomllib

    job = template("two-link")
    back = parse_job(tomllib.loads(job.to_toml()))
    assert back.stages == job.stages


def _dup(s):
    return {"I": s.a("theta"), "Ib": 2.0 * s.a("theta"), "C": s.v("theta")}, s.u("torque")


register_model(RegressorModel(
    name="test-dup", params=(Param("I", "kg*m^2"), Param("Ib", "kg*m^2"), Param("C", "N*m*s/rad")),
    equations=(Equation("m", ("I", "Ib", "C"), ("theta", "torque"), _dup),)))


def test_rank_deficient_stage_never_returns_garbage():
    rec = _stand_rec(100.0, noise=False)
    st = StageConfig("dup", ("m",), ("I", "Ib", "C"), Selection(names=("r",)), processing=Processing(stiction="keep"))
    with pytest.raises(IdentificationError, match=r"stage 'dup'.*rank 2 of 3.*I, Ib are not identifiable separately"
                                                   r".*identifies only (I \+ 2\*Ib|Ib \+ 0\.5\*I)"):
        run_stage(st, rec, model="test-dup")


def test_constrained_stage_with_nominal_bounds_from_toml(tmp_path):
    rec = read(dataset_path("two_link"))
    text = """
[job]
model = "two-link-flexible-joint"
[defaults]
processing = {derivative = "central"}
[[stage]]
name = "links"
equations = ["8.2", "8.3"]
unknowns = ["A1", "A2", "Ac"]
fixed = {Kj1 = 1223.0, Cm2 = 0.4, Fm2 = 1.37}
experiments = {names = ["noise_pose0_400", "noise_pose1_400", "noise_pose2_400"]}
estimator = "constrained"
nominal_bounds_pct = 5.0
"""
    p = tmp_path / "j.toml"
    # [defaults] takes processing keys directly
    p.write_text(text.replace('processing = {derivative = "central"}', 'derivative = "central"\nprefilter = {order = 2, cutoff_hz = 20.0}'))
    res = run_job(load_job(p), rec)
    # A1's nominal is 7.17 (Table 8.1 analytical): the truth 6.42 is outside +-5 %, so A1 sits at the bound
    assert res["A1"] == pytest.approx(7.17 * 0.95, rel=1e-6)
    assert any("at a bound: A1" in w for w in res.warnings)


def test_scara_template_friction_first_then_inertia():
    """Farah 2.4.2 on the embedded SCARA data: friction from the low-speed axis motions, then the
    inertial base parameters. The 10 s noise record excites the coupling MXL poorly.

    The dry friction is asserted at 5 %: the friction stage neglects the inertial terms in the
    PI-loop transitions between velocity plateaus, which biases Fs1 by about +4 % on 3 s
    plateaus (the dedicated friction map, `fit_friction_map`, gets 0.4 % on the same data).
    """
    p = get_plant("scara-s600").params
    res = run_job(template("scara"))
    assert [s.name for s in res.stages] == ["friction1", "friction2", "inertia"]
    for n, v, tol in (("Fs1", p.Fs1, 0.05), ("Fv1", p.Fv1, 0.02), ("Fs2", p.Fs2, 0.05), ("Fv2", p.Fv2, 0.05),
                      ("ZZ1", p.m1 * p.Lc1**2 + p.I1 + p.m2 * p.L1**2, 0.03), ("ZZ2", p.m2 * p.Lc2**2 + p.I2, 0.03)):
        assert res[n] == pytest.approx(v, rel=tol), n


# deadzone pinned to 0.01 rad/s (the default before it scaled with the data): on this
# noise-free record the stiction rule keeps ~7 % of the rows and the friction estimates
# swing by +-3 % between dead zones 0.009 and 0.012 rad/s; this test is about the
# derivative options, not the dead zone.
@pytest.mark.parametrize("pr", [Processing(derivative="central", deadzone=0.01),
                                Processing(derivative="gear5", deadzone=0.01),
                                Processing(derivative="filtered", derivative_cutoff_hz=40.0, deadzone=0.01),
                                Processing(derivative="central", decimate=2, deadzone=0.01),
                                Processing(derivative="central", filter_on="signals", deadzone=0.01)],
                         ids=["central", "gear5", "filtered", "decimate2", "filter-signals"])
def test_processing_options_on_a_noise_free_stand(pr):
    """Every derivative estimator / option recovers the stand at 400 Hz; prefiltering the signals
    instead of the columns breaks the sgn() column (the filtered sign is not the sign of the
    filtered velocity), which shows as a large friction error."""
    I, C, F = _stand_fit(_stand_rec(400.0, noise=False), pr)
    assert I == pytest.approx(1.936, rel=0.02)
    if pr.filter_on == "columns":
        assert C == pytest.approx(1.4, rel=0.05) and F == pytest.approx(5.28, rel=0.02)
