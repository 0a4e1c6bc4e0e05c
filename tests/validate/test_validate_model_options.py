"""validate_model's options type (ValidateModelOptions): the rules of its values, and the batch
step ``validate.model`` on a record from a generator written here (an output-error system, noise
on the measured input and output, offsets on both, the output quantised) against the fit the
generator's own system gives."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from flexid.batch.steps import StepInput, check_options, run_step
from flexid.data import Experiment, Recording, Signal, write
from flexid.errors import ConfigError, OptionError
from flexid.lti import TransferFunction
from flexid.validate import validate_model

DEN = [1.0, -1.5, 0.7]
NUM = [0.0, 0.2, 0.1]
FS = 100.0


@pytest.mark.parametrize("kw,msg", [
    ({"max_lag": 0}, r"max_lag must be an integer >= 1, got 0"),
    ({"residual_test_level": 1.5}, r"residual_test_level must be in \(0, 1\), got 1.5"),
    ({"detrend": "mean"}, r"detrend must be one of none, constant, linear, got 'mean'"),
    ({"predict": 0}, r"predict must be an integer >= 1, got 0"),
    ({"lags": 5}, r"unknown option\(s\) lags \(options: input, output, recording, max_lag, residual_test_level, "
                  r"detrend, predict\)"),
])
def test_bad_option_values_are_refused_by_name(kw, msg):
    with pytest.raises(OptionError, match=rf"^validate_model: {msg}$"):
        validate_model(None, None, **kw)


def _record(path, n=4000, seed=0):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    um = u + 0.01 * rng.standard_normal(n) + 0.3                   # input sensor: noise and offset
    y = signal.lfilter(NUM, DEN, u) + 0.02 * rng.standard_normal(n) - 0.5
    ym = np.round(y / 1e-4) * 1e-4                                 # encoder quantisation
    write(Recording([Experiment("run", "random", [Signal("torque", um, "N*m"), Signal("theta", ym, "rad")], FS)],
                    source="recorded"), path)
    return um, ym


def test_the_batch_step_validates_the_model_it_uses_on_one_experiment(tmp_path):
    um, ym = _record(tmp_path / "r.h5")
    tf = TransferFunction(np.array(NUM), np.array(DEN), 1 / FS, "torque", "theta")
    assert check_options("validate.model", {"detrend": "constant", "max_lag": 10, "residual_test_level": 0.95}) is None
    res = run_step("validate.model", StepInput(str(tmp_path / "r.h5"), ("run",), {"model": tf}),
                   {"detrend": "constant", "max_lag": 10, "residual_test_level": 0.95})
    assert (res.settings["max_lag"], res.settings["residual_test_level"], res.settings["detrend"]) == \
        (10, 0.95, "constant")
    assert res.diagnostics["residual_test_level"] == 0.95
    # the generator's system on the de-meaned measured input; the initial transient is gone after 200 samples
    ud, yd = um - um.mean(), ym - ym.mean()
    e = (yd - signal.lfilter(NUM, DEN, ud))[200:]
    expected = 100 * (1 - np.linalg.norm(e) / np.linalg.norm(yd[200:] - yd[200:].mean()))
    assert res.fit["simulation_fit_pct"] == pytest.approx(expected, abs=0.3)
    with pytest.raises(ConfigError, match=r"^step 'validate.model': runs on one experiment of the file, got 2 "
                                          r"\(run, run\)$"):
        run_step("validate.model", StepInput(str(tmp_path / "r.h5"), ("run", "run"), {"model": tf}), {})
    with pytest.raises(ConfigError, match=r"^step 'validate.model': needs 'uses.model'"):
        run_step("validate.model", StepInput(str(tmp_path / "r.h5"), ("run",), {}), {})


def test_signal_names_are_refused_for_a_multivariable_model():
    """``input``/``output`` pick a transfer function's signals; a transfer matrix has its own."""
    from flexid.lti import TransferMatrix
    from flexid.results import Result

    row = tuple(TransferFunction(np.array(NUM), np.array(DEN), 1 / FS, u, "theta") for u in ("u1", "u2"))
    res = Result(method="arx", model=TransferMatrix((row,)), name="mimo")
    with pytest.raises(OptionError, match=r"^validate-model: input='u1' selects the signals of a transfer function; "
                                          r"'mimo' is a multivariable model with its own \(inputs u1, u2; outputs "
                                          r"theta\)$"):
        validate_model(res, None, input="u1")
