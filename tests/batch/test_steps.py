"""The step registry: built-in steps, how a new pipeline plugs in, option references."""

from __future__ import annotations

import numpy as np
import pytest

from flexid.batch import STEPS, known_steps, load_job, register_step, run_job
from flexid.batch.steps import StepInput, check_options, run_step
from flexid.errors import ConfigError
from flexid.results import Result, load_result

from .helpers import make_job


def test_builtin_steps_call_the_library_functions():
    from flexid.identify.arx import fit_arx
    from flexid.identify.stepped_sine import fit_stepped_sine, measure_frf

    assert STEPS["arx"].func is fit_arx and STEPS["stepped_sine"].func is fit_stepped_sine
    assert STEPS["frf"].func is measure_frf
    assert {"arx", "frf", "stepped_sine", "frf.fit", "arx.series", "compare"} <= set(known_steps())
    assert check_options("arx", {"input": "u", "output": "y", "na": 2, "nb": 1}) is None
    assert check_options("arx", {"input": "u", "output": "y", "na": 2})[1].startswith("step 'arx' needs option(s) nb")
    with pytest.raises(ConfigError, match="unknown step 'nope'"):
        STEPS["nope"]


def _my_fit(experiments, *, signal: str, scale: float = 1.0) -> Result:
    x = np.concatenate([e[signal] for e in experiments])
    return Result(method="my.mean", names=("mean",), values=[scale * x.mean()], units=("rad",))


def test_register_a_new_pipeline_and_nominal_reference(tmp_path):
    register_step("my.mean", _my_fit)
    try:
        text = ('name = "x"\ninputs = ["data/*.h5"]\noutput = "out"\n\n[[steps]]\nname = "m"\nrun = "my.mean"\n'
                'experiments = ["noise_1"]\n[steps.options]\nsignal = "theta"\nscale = "nominal:k"\n')
        job = load_job(make_job(tmp_path, 1, text=text))
        s = run_job(job, workers=0)
        assert s.n_failed == 1 and "has no /nominal/k" in s.records[0].error
        job = load_job(make_job(tmp_path, 0, text=text.replace('"nominal:k"', "2.0")))
        s = run_job(job, workers=0)
        r = load_result(s.records[0].result_file)
        assert r.method == "my.mean" and r.inputs[0].experiment == "noise_1" and r.inputs[0].sha256
        with pytest.raises(ConfigError, match=r"steps\[0\]\.options\.scale: must be of type float"):
            load_job(make_job(tmp_path, 0, text=text.replace('"nominal:k"', '"truth:k"')))
    finally:
        dict.pop(STEPS, "my.mean")


def test_run_step_directly(tmp_path):
    p = make_job(tmp_path, 1).parent / "data" / "rec000.h5"
    r = run_step("arx", StepInput(str(p), ("noise_1",)), {"input": "torque", "output": "theta", "na": 2, "nb": 1})
    assert r.method == "arx" and r.inputs[0].path == str(p)


def test_a_lazy_step_whose_module_fails_to_import_raises(monkeypatch):
    """Issue 14: `try/except ImportError: pass` hid broken imports and dropped whole step families."""
    from flexid.batch import steps

    monkeypatch.setitem(steps._LAZY, "broken.step", ("flexid.no_such_module", "fit", "experiments", ()))
    with pytest.raises(ModuleNotFoundError, match="flexid.no_such_module"):
        steps.STEPS["broken.step"]


def test_validate_compare_reference_ratios():
    from flexid.batch.steps import validate_compare_step
    from flexid.errors import ConfigError
    from flexid.results import Result

    a = Result(method="validate.closed_loop", fit={"steady_state_error_m": 1e-3, "max_error_m": 4e-3, "stable": True})
    b = Result(method="validate.closed_loop", fit={"steady_state_error_m": 8e-3, "max_error_m": 5e-3, "stable": True})
    r = validate_compare_step([a, b], labels=["eq_8_11", "none"], reference="eq_8_11")
    assert r["none/eq_8_11:steady_state_error_m"] == pytest.approx(8.0, rel=1e-12)
    assert r["none/eq_8_11:max_error_m"] == pytest.approx(1.25, rel=1e-12)
    assert not any("stable" in n for n in r.names)  # booleans are not ratios
    with pytest.raises(ConfigError, match=r"validate.compare: reference 'x' is not one of the labels \(eq_8_11, none\)"):
        validate_compare_step([a, b], labels=["eq_8_11", "none"], reference="x")


@pytest.mark.parametrize("opts, key, seen", [
    ({"fixed_den": "1,-2,1"}, "fixed_den", "'1,-2,1'"),        # Sequence[float] | None
    ({"fixed_den": [1, "x"]}, "fixed_den", "[1, 'x']"),
    ({"prefilter": [2, 10.0, 3]}, "prefilter", "[2, 10.0, 3]"),  # Prefilter | tuple[int, float] | None
    ({"prefilter": [2.5, 10.0]}, "prefilter", "[2.5, 10.0]"),
    ({"validate_on": 3}, "validate_on", "3"),
    ({"iv_tol": "small"}, "iv_tol", "'small'"),
    ({"diagnostics": 1}, "diagnostics", "1"),
])
def test_option_types_are_checked_against_the_resolved_annotation(opts, key, seen):
    """Issue 14: batch compared annotation *names* as strings, so anything but a bare int,
    float, bool or str passed unchecked and failed (or was misread) inside the task."""
    base = {"input": "u", "output": "y", "na": 2, "nb": 1}
    res = check_options("arx", {**base, **opts})
    assert res is not None and res[0] == key and res[1].startswith("must be of type") and res[1].endswith(seen)


def test_well_typed_job_values_pass_the_resolved_check():
    base = {"input": "u", "output": "y", "na": 2, "nb": 1}
    for opts in ({"prefilter": [2, 10]}, {"prefilter": [2, 10.0]}, {"fixed_den": [1.0, float("nan"), 1]},
                 {"validate_on": ["a", "b"]}, {"validate_on": None}, {"iv_tol": 1}, {"solver": "iv"}):
        assert check_options("arx", {**base, **opts}) is None, opts
