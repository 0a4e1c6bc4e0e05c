"""Staged regression on data flexid did not make (issue 15, items 3, 6, 7, 9c).

The generator below is written here, not flexid's simulator: a one-axis prismatic drive
in METRES, ``m x'' + c x' + Fc sgn(x') + f0 = force``, integrated exactly between samples
(the force is a zero-order hold; the axis sticks while ``|force - f0| <= Fc``), with the
effects of a real rig: force measured with noise, position quantised to 1 um, motion in
both directions, records that do not start at rest, speeds of a few cm/s.
"""

from __future__ import annotations

import json
import math
import textwrap
import warnings

import numpy as np
import pytest

from flexid.data import Experiment, Recording, Signal, write
from flexid.errors import ConfigError, FlexidWarning, NotFoundError
from flexid.identify.regression import (RegressionPlan, Processing, Selection, StageConfig, build_regressor, get_model,
                                        load_job, run_job, run_stage, validate_parameters)

TRUE = {"m": 25.0, "c": 300.0, "Fc": 12.0, "f0": 3.0}   # kg, N*s/m, N, N
FS = 1000.0
Q = 1e-6           # encoder resolution [m]
FORCE_NOISE = 0.3  # [N], about 1 % of the force's RMS

MODEL_PY = '''
import numpy as np
from flexid.regressors import Equation, Param, RegressorModel


def _axis(s):
    return {"m": s.a("x"), "c": s.v("x"), "Fc": s.sgn("x"), "f0": np.ones(s.n)}, s.u("force")


MODEL = RegressorModel(
    name="test-linear-axis",
    params=(Param("m", "kg"), Param("c", "N*s/m"), Param("Fc", "N"), Param("f0", "N", None)),
    equations=(Equation("axis", ("m", "c", "Fc", "f0"), ("x", "force"), _axis,
                        "m x'' + c x' + Fc sgn(x') + f0 = force", units="N"),))
'''


def _advance(x, v, vinf, tau, dt):
    e = math.exp(-dt / tau)
    return x + vinf * dt + (v - vinf) * tau * (1 - e), vinf + (v - vinf) * e


def _drive(seed, *, duration=12.0, name="r", scale=1.0, units="m", role="input", force_name="force"):
    """Samples of the drive; ``scale`` = 1000 with units "mm" records the same motion in mm."""
    rng = np.random.default_rng(seed)
    n = int(duration * FS)
    t = np.arange(n) / FS
    freqs = np.array([0.15, 0.4, 0.9, 1.7, 2.9, 4.3, 6.1, 8.2])
    ph = rng.uniform(0, 2 * np.pi, freqs.size)
    u = 3.0 + (120.0 / freqs.size) * np.sin(2 * np.pi * freqs[:, None] * t + ph[:, None]).sum(axis=0)
    m, c, F, f0 = TRUE["m"], TRUE["c"], TRUE["Fc"], TRUE["f0"]
    tau = m / c
    x, v = 0.1, 0.04   # not at rest
    X = np.empty(n)
    for k in range(n):
        X[k] = x
        rest = 1.0 / FS
        while rest > 0:
            if v == 0.0:
                if abs(u[k] - f0) <= F:
                    break  # sticks for the rest of the sample
                s = math.copysign(1.0, u[k] - f0)
            else:
                s = math.copysign(1.0, v)
            vinf = (u[k] - f0 - F * s) / c
            if s * vinf < 0:  # decelerating: time to reach v = 0
                t0 = tau * math.log((v - vinf) / (-vinf))
                if t0 < rest:
                    x, _ = _advance(x, v, vinf, tau, t0)
                    v, rest = 0.0, rest - t0
                    continue
            x, v = _advance(x, v, vinf, tau, rest)
            rest = 0.0
    xq = np.round(X * scale / (Q * scale)) * (Q * scale)
    fm = u + rng.normal(0.0, FORCE_NOISE, n)
    sigs = {"x": Signal("x", xq, units, resolution=Q * scale, role="output"),
            force_name: Signal(force_name, fm, "N", role=role)}
    return Experiment(name, "random", sigs, sample_rate=FS)


@pytest.fixture(scope="module")
def drive():
    return Recording([_drive(1, name="r"), _drive(2, name="v", duration=6.0)], setup="linear-axis")


@pytest.fixture()
def model_file(tmp_path):
    (tmp_path / "models").mkdir()
    p = tmp_path / "models" / "axis.py"
    p.write_text(MODEL_PY)
    return p


def _job(tmp_path, data, model="../models/axis.py:MODEL", extra=""):
    (tmp_path / "jobs").mkdir(exist_ok=True)
    p = tmp_path / "jobs" / "axis.toml"
    p.write_text(textwrap.dedent(f"""\
        [job]
        model = "{model}"
        data = "{data}"

        [[stage]]
        name = "axis"
        unknowns = ["m", "c", "Fc", "f0"]
        experiments = ["r"]
        {extra}"""))
    return p


def _run(job, recording=None, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlexidWarning)
        return run_job(job, recording, allow_model_code=True, **kw)


# ---------------------------------------------------------------- done-when of issue 15
def test_metre_drive_job_naming_only_model_data_unknowns_experiments_within_1pct(drive, model_file, tmp_path):
    """Before: `No module named '/.../axis'`, then `lists no equations`; with the model on the
    path and the equation named: m +0.6 %, c -1.9 %, Fc +3.7 %, f0 -1.4 % (the force, named
    `force` with role input, was not ZOH-aligned). After: all within 0.2 %."""
    write(drive, tmp_path / "axis.h5")
    res = _run(load_job(_job(tmp_path, "../axis.h5")))
    for n, v in TRUE.items():
        assert res[n] == pytest.approx(v, rel=0.01), n
    # the equations default to those that have the unknowns; the settings say which
    assert res.settings["stages"][0]["equations"] == ["axis"]


# ---------------------------------------------------------------- item 3: unit-aware defaults
def test_default_deadzone_scales_with_the_units(model_file):
    """The same motion recorded in m and in mm: the automatic dead zone is 1000 times larger in
    mm, the same rows are used, and every parameter with length in its units scales by 1000.
    Before: the fixed 0.01 dead zone kept 1682 rows in m and 4362 in mm, and the estimates
    differed by up to 2 %."""
    model = get_model(f"{model_file}:MODEL", allow_code=True)
    out = {}
    for units, scale in (("m", 1.0), ("mm", 1000.0)):
        rec = Recording([_drive(1, scale=scale, units=units)])
        st = StageConfig("s", (), ("m", "c", "Fc", "f0"), Selection(names=("r",)))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FlexidWarning)
            out[units] = run_stage(st, rec, model=model)
    a, b = out["m"], out["mm"]
    assert b.rows[0]["deadzone"]["x"] == pytest.approx(1000 * a.rows[0]["deadzone"]["x"], rel=1e-9)
    assert a.rows_removed["stiction"] == b.rows_removed["stiction"]
    # m [kg] = N*s^2/m: in mm it is m/1000; c likewise; Fc, f0 in N are unchanged
    np.testing.assert_allclose(b.values * [1000, 1000, 1, 1], a.values, rtol=1e-6)


def test_every_rule_reports_rows_removed_and_a_large_removal_warns(drive, model_file):
    model = get_model(f"{model_file}:MODEL", allow_code=True)
    st = StageConfig("s", ("axis",), ("m", "c", "Fc", "f0"), Selection(names=("r",)),
                     processing=Processing(deadzone=0.02))
    with pytest.warns(FlexidWarning, match=r"stage 's': the stiction rule dropped \d+ of \d+ rows \(\d+\.\d %\)"):
        r = run_stage(st, drive, model=model)
    x = r.rows_removed
    assert x["samples"] == 12000
    assert x["trim"] + x["decimate"] + x["stiction"] + x["kept"] == x["samples"] and x["kept"] == r.n_samples
    # independent count of the samples the rule sees: |v| <= 0.02 m/s, by np.gradient of the truth-free record
    v = np.gradient(drive.experiments["r"].signals["x"].values, 1 / FS)
    assert x["stiction"] >= np.sum(np.abs(v[x["trim"] // 2:-x["trim"] // 2]) <= 0.02) * 0.9
    d = r.to_result().diagnostics
    assert d["deadzone"] == {"r": {"x": 0.02}} and d["rows_removed"]["stiction"] == x["stiction"]
    assert any("stiction rule dropped" in w for w in r.warnings)


def test_summary_shows_rows_removed_deadzone_and_both_condition_numbers(drive, model_file):
    res = _run(RegressionPlan(model=f"{model_file}:MODEL", stages=(
        StageConfig("s", (), ("m", "c", "Fc", "f0"), Selection(names=("r",))),)), drive)
    text = res.summary().text
    assert "(unscaled)" in text and "(column-scaled)" in text
    assert "stiction -" in text and "|v(x)| <=" in text
    assert "rows" in res.tables and res.tables["rows"].rows[0][3] == 12000


def test_zoh_acts_on_the_signals_whose_role_is_input(model_file):
    """A force named `force` with role input is aligned like a `torque*` signal. Before: only
    `torque*` names (or a quantity attribute flexid import cannot set) were."""
    model = get_model(f"{model_file}:MODEL", allow_code=True)
    pr = Processing(prefilter_order=None, prefilter_cutoff_hz=None, stiction="keep", deadzone=0.0, trim=20)
    e = _drive(1)
    reg = build_regressor(e, model, ["axis"], ["m", "c", "Fc", "f0"], processing=pr)
    u = e.signals["force"].values
    np.testing.assert_allclose(reg.b, (0.5 * (u[1:] + u[:-1]))[19:-20], rtol=0, atol=1e-12)
    e_out = _drive(1, role="output")  # a signal marked as a measured output is used as recorded
    reg2 = build_regressor(e_out, model, ["axis"], ["m", "c", "Fc", "f0"], processing=pr)
    np.testing.assert_allclose(reg2.b, u[20:-20], rtol=0, atol=1e-12)


# ---------------------------------------------------------------- item 9c: condition numbers
def test_condition_number_unscaled_and_column_scaled(drive, model_file):
    """Before: `condition_number` was the column-scaled one (3.7), labelled as if it were the
    usual unscaled one (28.7)."""
    model = get_model(f"{model_file}:MODEL", allow_code=True)
    st = StageConfig("s", ("axis",), ("m", "c", "Fc", "f0"), Selection(names=("r",)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlexidWarning)
        r = run_stage(st, drive, model=model)
        A = build_regressor(drive.experiments["r"], model, ["axis"], list(st.unknowns)).A
    assert r.condition_number == pytest.approx(np.linalg.cond(A), rel=1e-6)
    assert r.condition_number_scaled == pytest.approx(np.linalg.cond(A / np.linalg.norm(A, axis=0)), rel=1e-6)
    d = r.to_result().diagnostics
    assert d["condition_number"] > 3 * d["condition_number_scaled"]


# ---------------------------------------------------------------- item 6: held-out validation
def test_validate_on_scores_the_parameters_on_a_held_out_record(drive, model_file):
    job = RegressionPlan(model=f"{model_file}:MODEL", stages=(
        StageConfig("s", (), ("m", "c", "Fc", "f0"), Selection(names=("r",))),))
    res = _run(job, drive, validate_on="v")
    err = res.fit["validation_error_pct"]
    assert res.fit["validation_error_pct:v"] == err and "validation_error_pct:v:axis" in res.fit
    # independent reference: the error of the true parameters on the same rows is the noise floor
    # (the filtered force noise, and the derivative estimator's error); the estimate's error
    # must be that floor within 0.05 points
    model = get_model(f"{model_file}:MODEL", allow_code=True)
    reg = build_regressor(drive.experiments["v"], model, ["axis"], ["m", "c", "Fc", "f0"])
    r_true = reg.b - reg.A @ np.array([TRUE[k] for k in ("m", "c", "Fc", "f0")])
    floor = 100 * np.linalg.norm(r_true) / np.linalg.norm(reg.b)
    assert abs(err - floor) < 0.05 and err < 1.0
    wrong = validate_parameters(job, drive, {**TRUE, "m": 1.2 * TRUE["m"]}, ["v"], model=model)
    assert wrong.fit["validation_error_pct"] > 3 * floor
    assert "validation" in res.tables and "held-out v axis:measured" in res.arrays
    assert "validation_error_pct" in res.summary().text
    assert res.settings["validate_on"] == ["v"]


def test_validate_on_an_unknown_experiment_is_one_line(drive, model_file):
    job = RegressionPlan(model=f"{model_file}:MODEL", stages=(
        StageConfig("s", (), ("m", "c", "Fc", "f0"), Selection(names=("r",))),))
    with pytest.raises(NotFoundError, match=r"validate_on: no experiment 'nope' in .* \(has: r, v\)"):
        _run(job, drive, validate_on=["nope"])


def test_cli_regress_validate_on(drive, model_file, tmp_path):
    from typer.testing import CliRunner

    from cli.main import app

    write(drive, tmp_path / "axis.h5")
    job = _job(tmp_path, "../axis.h5")
    r = CliRunner().invoke(app, ["regress", str(job), "--allow-model-code", "--validate-on", "v", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout[r.stdout.index("{"):])
    assert d["fit"]["validation_error_pct"] < 5
    r = CliRunner().invoke(app, ["regress", str(job), "--allow-model-code", "--validate-on", "nope"])
    assert r.exit_code == 2 and "no experiment 'nope'" in r.output and "Traceback" not in r.output


# ---------------------------------------------------------------- item 7: model files
def test_model_file_relative_to_the_job_file(drive, model_file, tmp_path):
    """Before: `No module named '../models/axis'`."""
    write(drive, tmp_path / "axis.h5")
    job = load_job(_job(tmp_path, "../axis.h5"))
    m = job.check(allow_model_code=True)
    assert m.name == "test-linear-axis"
    # the default attribute is MODEL
    assert get_model(str(model_file), allow_code=True) is m


def test_model_file_errors_are_one_line(drive, model_file, tmp_path):
    job = load_job(_job(tmp_path, "../axis.h5", model="../models/axis2.py:MODEL"))
    with pytest.raises(NotFoundError, match=r"axis.toml: model = '../models/axis2.py:MODEL': no file .*axis2.py "
                                            r"\(a relative path is relative to the job file\)"):
        job.check(allow_model_code=True)
    job = load_job(_job(tmp_path, "../axis.h5", model="../models/axis.py:NOPE"))
    with pytest.raises(NotFoundError, match=r"model file .*axis.py has no RegressorModel 'NOPE' \(has: MODEL\)"):
        job.check(allow_model_code=True)
    with pytest.raises(ConfigError, match=r"would run the code of .*axis.py.*--allow-model-code"):
        job.check()
    (tmp_path / "models" / "bad.py").write_text("raise RuntimeError('boom')\n")
    with pytest.raises(ConfigError, match=r"model file .*bad.py failed to import: RuntimeError: boom"):
        get_model(str(tmp_path / "models" / "bad.py"), allow_code=True)


def test_cli_model_file_missing_exits_2(tmp_path):
    from typer.testing import CliRunner

    from cli.main import app

    job = _job(tmp_path, "../axis.h5", model="missing.py:MODEL")
    r = CliRunner().invoke(app, ["regress", str(job), "--allow-model-code"])
    assert r.exit_code == 2 and "no file" in r.output and "Traceback" not in r.output


def test_validate_on_is_one_option_on_library_cli_and_batch_step():
    import inspect

    from typer.main import get_command

    from cli.main import app
    from flexid.batch.steps import STEPS, check_options

    lib = [p.name for p in inspect.signature(run_job).parameters.values() if p.kind is p.KEYWORD_ONLY]
    assert "validate_on" in lib
    cmd = get_command(app).commands["regress"]
    on_cli = {o for p in cmd.params if p.param_type_name == "option" for o in p.opts}
    assert {"--" + o.replace("_", "-") for o in lib} <= on_cli
    assert set(lib) <= set(STEPS["regress"].signature_params())
    assert check_options("regress", {"job": "j.toml", "validate_on": ["v"]}) is None


def test_every_stage_states_its_sample_rate_and_derivative(drive, model_file):
    # issue 18.4: the result, its summary and the report say the rate the derivatives were taken at
    from flexid.report import render_report

    res = _run(RegressionPlan(model=f"{model_file}:MODEL", stages=(
        StageConfig("s", (), ("m", "c", "Fc", "f0"), Selection(names=("r",))),)), drive)
    st = res.stages[0]
    fs = drive.experiments["r"].sample_rate
    assert st.diagnostics["sample_rates_hz"] == [fs] and st.diagnostics["derivative"] == "gear5"
    assert f"stage s ({fs:g} Hz, derivative gear5):" in res.summary().text
    assert f"({fs:g} Hz, derivative gear5)" in render_report([res])


# ---------------------------------------------------------------- issue 20.3: Farah 2.4.2's torque error statistics
def test_residual_mean_and_std_on_the_estimation_and_the_held_out_record(drive, model_file):
    job = RegressionPlan(model=f"{model_file}:MODEL", stages=(
        StageConfig("s", (), ("m", "c", "Fc", "f0"), Selection(names=("r",))),))
    res = _run(job, drive, validate_on="v")
    model = get_model(f"{model_file}:MODEL", allow_code=True)
    truth = np.array([TRUE[k] for k in ("m", "c", "Fc", "f0")])
    for exp, pre in (("r", "residual_{}:s:axis"), ("v", "validation_residual_{}:v:axis")):
        reg = build_regressor(drive.experiments[exp], model, ["axis"], ["m", "c", "Fc", "f0"])
        r_true = reg.b - reg.A @ truth          # the noise floor of these rows, from the true parameters
        assert res.fit[pre.format("std")] == pytest.approx(np.std(r_true, ddof=1), rel=0.05)
        assert abs(res.fit[pre.format("mean")] - np.mean(r_true)) < 0.1 * np.std(r_true)
        # near-Gaussian residual: mean |r| = sqrt(2/pi) std
        assert res.fit[pre.format("mean_abs")] == pytest.approx(math.sqrt(2 / math.pi) * res.fit[pre.format("std")],
                                                                rel=0.1)
