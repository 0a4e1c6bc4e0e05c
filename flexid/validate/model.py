"""Model validation on recorded data: simulate the identified model with the recorded input.

:func:`validate_model` runs the model's difference equation (``scipy.signal.lfilter``
with the ascending ``z^-1`` coefficients) on the recorded input, compares the simulated
with the recorded output and tests the residuals: the simulation fit
``100 (1 - ||y - y_sim|| / ||y - mean y||)`` [%] with the initial state estimated from
the record and the one-step-ahead fit, both scored over the samples ``k0 .. N-1`` an ARX
fit uses (:func:`flexid.signals.metrics.model_fit`, the one convention of every caller:
``flexid arx --validate-on E`` reports the same figures), after the offset or trend the
model was fitted with is removed from the record (``detrend``) and, for a model fitted
after a prefilter, on the record filtered the same way with the filter's start transient
skipped (as ``fit_arx`` scores its ``validate_on`` records), and the
whiteness (autocorrelation) and independence (cross-correlation with the input) of the
one-step residuals at the 99 % level over ``max_lag`` lags (the tests of ``fit_arx``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexid.data.model import same_rate
from flexid.errors import DataFormatError, NotFoundError, OptionError
from flexid.identify.options import finite_real, option, takes_options
from flexid.lti import StateSpace, TransferFunction, TransferMatrix
from flexid.results import ResidualDiagnostics, Result, diagnostic, provenance
from flexid.signals.filters import butterworth
from flexid.signals.metrics import fit_percent, model_fit, residual_tests
from flexid.signals.preprocess import DETREND_KINDS, detrend as detrend_signal

__all__ = ["validate_model", "ValidateModelOptions", "ModelValidationResult", "ModelValidationDiagnostics"]


@dataclass(frozen=True)
class ValidateModelOptions:
    """The options of :func:`validate_model`: its signature and the ``validate.model`` batch
    step derive from them; ``flexid validate-model`` is checked against them."""

    max_lag: int = option(25, "Lags of the residual correlation tests [samples].", units="samples", integer=True,
                          minimum=1)
    residual_test_level: float = option(0.99, "Confidence level of the residual whiteness and independence tests "
                                                "[1].",
                                        units="1", rule="in (0, 1)", check=lambda v: finite_real(v) and 0 < v < 1)
    detrend: str | None = option(None, "none | constant | linear: removed from the record's input and output "
                                       "(default: what the model was fitted with).",
                                 rule="one of " + ", ".join(DETREND_KINDS), check=lambda v: v in DETREND_KINDS)
    predict: int | None = option(None, "k-step prediction horizon through the Kalman filter (state-space models) "
                                       "[samples].", units="samples", integer=True, minimum=1)


@dataclass(frozen=True, repr=False)
class ModelValidationDiagnostics(ResidualDiagnostics):
    """The diagnostics of :func:`validate_model`: the residual tests of ``fit_arx`` under the
    same keys (:class:`~flexid.results.ResidualDiagnostics`) for one output; for several
    outputs (a transfer matrix, a state-space model) each output's under ``key[output]``."""

    per_output: dict = diagnostic("{output: its residual tests}, stored as key[output].",
                                  per_output=ResidualDiagnostics)


@dataclass(frozen=True, eq=False, repr=False)
class ModelValidationResult(Result):
    """Result of :func:`validate_model` (method ``"validate.model"``)."""

    diagnostics_type = ModelValidationDiagnostics
    options_type = ValidateModelOptions


def _model_detrend(model, detrend: str | None) -> str:
    """``detrend`` as given (checked by :class:`ValidateModelOptions`), else the one the model was
    fitted with (its settings), ``"none"`` for a bare transfer function."""
    if detrend is not None:
        return detrend
    if not isinstance(model, Result):
        return "none"
    d = str(model.settings.get("detrend", "none"))
    if d not in DETREND_KINDS:
        raise DataFormatError(f"validate_model: result '{model.name}': settings detrend must be one of "
                              f"{', '.join(DETREND_KINDS)}, got {d!r}")
    return d


@takes_options(ValidateModelOptions)
def validate_model(model: Result | TransferFunction, experiment, *, input: str | None = None,
                   output: str | None = None, recording=None, options: ValidateModelOptions) -> ModelValidationResult:
    """Simulate ``model`` with the recorded input of ``experiment`` and compare with the output.

    The options are the fields of :class:`ValidateModelOptions` (keyword arguments; the
    parameters below).

    Parameters
    ----------
    model : Result or TransferFunction
        A discrete transfer-function model (ARX, stepped-sine, series); a result holding a
        state space (subspace) or a transfer matrix (multivariable ARX: per output the
        fits and residual tests of its MISO model, keys ``<name>[<output>]``).
    experiment : Experiment
    input, output : str, optional
        Signal names; default the model's ``input``/``output`` names.
    max_lag : int
        Largest lag of the residual tests [samples].
    residual_test_level : float
        Confidence level of the residual tests (:func:`flexid.signals.metrics.residual_tests`;
        the diagnostic ``residual_test_level``; formerly ``level``, which is refused).
    detrend : {"none", "constant", "linear"}, optional
        Offset or line removed from the record's input and output before the comparison
        (:func:`flexid.signals.preprocess.detrend`, the record's own mean or line, as
        ``fit_arx`` does on its ``validate_on`` records). Default: the ``detrend`` the
        model was fitted with (its ``settings``), ``"none"`` for a bare transfer function.
    recording : Recording, optional
        Provenance (file, SHA-256) of ``experiment``.
    predict : int, optional
        k-step-ahead prediction horizon [samples] for a state-space result (``flexid ss``):
        the prediction runs through the model's Kalman filter (filterpy,
        :func:`flexid.identify.subspace.simulate_predict`) and is reported beside the
        simulation fit, per output. Default 1 for state-space models; transfer functions
        report their one-step fit.

    Returns
    -------
    ModelValidationResult
        ``method = "validate.model"``; ``fit``: ``simulation_fit_pct``, ``one_step_fit_pct``,
        ``residual_rms``; ``diagnostics``: a :class:`ModelValidationDiagnostics`, the residual tests
        under the names ``fit_arx`` uses (Ljung-Box p, correlation maxima, lags outside the band at
        ``residual_test_level``; one set per output, ``key[output]``, for a multivariable model);
        ``arrays``: ``y``
        (detrended), ``y_sim``, ``residual`` (one-step, samples ``k0 .. N-1``); ``settings["trends"]``: what was
        removed (offset at the first sample, slope per sample, unit) per signal.
    """
    max_lag, detrend, predict = options.max_lag, options.detrend, options.predict
    residual_test_level = options.residual_test_level
    tf = model.model if isinstance(model, Result) else model
    if isinstance(model, Result) and isinstance(tf, (StateSpace, TransferMatrix)) and (input or output):
        given = ", ".join(f"{k}={v!r}" for k, v in (("input", input), ("output", output)) if v)
        raise OptionError(f"validate_model: {given} selects the signals of a transfer function; '{model.name}' is a "
                          f"multivariable model with its own (inputs {', '.join(tf.inputs)}; outputs "
                          f"{', '.join(tf.outputs)})")
    if isinstance(model, Result) and isinstance(tf, StateSpace):
        return _validate_state_space(model, experiment, predict=1 if predict is None else predict, max_lag=max_lag,
                                     residual_test_level=residual_test_level, recording=recording)
    if isinstance(model, Result) and isinstance(tf, TransferMatrix):
        if predict not in (None, 1):
            raise OptionError(f"validate_model: predict={predict} needs a state-space model with a noise model "
                              f"(flexid ss); '{model.name}' is a multivariable ARX model")
        return _validate_transfer_matrix(model, experiment, detrend=detrend, max_lag=max_lag,
                                         residual_test_level=residual_test_level, recording=recording)
    if predict not in (None, 1):
        raise OptionError(f"validate_model: predict={predict} needs a state-space model with a noise model "
                          f"(flexid ss); '{getattr(model, 'name', type(model).__name__)}' is a transfer function")
    if not isinstance(tf, TransferFunction) or tf.dt is None:
        name = model.name if isinstance(model, Result) else type(model).__name__
        raise OptionError(f"validate_model: '{name}' holds no discrete transfer function (a parameter result "
                          f"is validated by simulating the plant, not here)")
    u_name = input or tf.input
    y_name = output or tf.output
    _check_record(experiment, (u_name, y_name), tf.dt)
    detrend = _model_detrend(model, detrend)
    su, sy = experiment.signals[u_name], experiment.signals[y_name]
    u, tu = detrend_signal(np.asarray(su.values, float), detrend,
                           who=f"validate_model: experiment '{experiment.name}' input '{u_name}'")
    y, ty = detrend_signal(np.asarray(sy.values, float), detrend,
                           who=f"validate_model: experiment '{experiment.name}' output '{y_name}'")
    trends = {} if detrend == "none" else {experiment.name: {u_name: {**tu.to_dict(), "units": su.units},
                                                             y_name: {**ty.to_dict(), "units": sy.units}}}
    # a model fitted after a prefilter is scored on the prefiltered record, its start transient
    # skipped, as fit_arx scores its validate_on records: one convention, one number
    # (fit_arx results only: a series model with includes_prefilter holds the filter in its own TF)
    pf_set = model.settings.get("prefilter") if isinstance(model, Result) and model.method == "arx" else None
    k0 = max(tf.num.size, tf.den.size) - 1
    if pf_set:
        pf = butterworth(int(pf_set["order"]), float(pf_set["cutoff_hz"]), 1.0 / tf.dt)
        u, y = pf.apply(u), pf.apply(y)
        k0 += min(min(pf.edge_samples(tol=1e-6), 10**9), y.size // 4)
    # one-step and simulation fit on the rows an ARX fit scores (flexid.signals.metrics.model_fit)
    mf = model_fit(tf.num, tf.den, u, y, k0=k0, keep_simulation=True)
    r = mf.one_step_residual
    fit = {"simulation_fit_pct": mf.simulation_pct, "one_step_fit_pct": mf.one_step_pct,
           "residual_rms": float(np.sqrt(np.mean(r * r)))}
    # the residual tests of fit_arx, under the same names and at the same level
    diag = ModelValidationDiagnostics(**residual_tests([r], [u[mf.k0:]], max_lag,
                                                       residual_test_level=residual_test_level).diagnostics())
    inputs = list(model.inputs) if isinstance(model, Result) else []
    inputs += provenance(experiment, recording)
    return ModelValidationResult(
        method="validate.model",
        settings={"input": u_name, "output": y_name, "max_lag": max_lag, "residual_test_level": residual_test_level,
                  "experiment": experiment.name, "detrend": detrend, "trends": trends, "prefilter": pf_set or None,
                  "first_scored_sample": int(k0)},
        inputs=tuple(dict.fromkeys(inputs)), fit=fit, diagnostics=diag, arrays={"y": y, "y_sim": mf.y_sim, "residual": r},
        name="validate_model")


def _check_record(experiment, names, dt: float) -> None:
    """The record holds every signal the model names and is sampled at the model's rate."""
    for nm in names:
        if nm not in experiment.signals:
            raise NotFoundError(f"validate_model: experiment '{experiment.name}' has no signal '{nm}' "
                                f"(has: {', '.join(experiment.signals)})")
    if experiment.sample_rate and not same_rate(experiment.sample_rate, 1.0 / dt):
        raise OptionError(f"validate_model: experiment '{experiment.name}' is sampled at {experiment.sample_rate:g} "
                          f"Hz, the model at {1.0 / dt:g} Hz")


def _validate_transfer_matrix(model: Result, experiment, *, detrend: str | None, max_lag: int,
                              residual_test_level: float, recording) -> Result:
    """One-step and simulation fits of a multivariable ARX result, per output (each row of the
    transfer matrix is a MISO model ``A_o y_o = sum_i B_oi u_i``), on the fit_arx conventions:
    the result's detrending and prefilter, the rows ``k0 .. N-1``, the residual tests against
    every input."""
    m = model.model
    _check_record(experiment, m.inputs + m.outputs, m.dt)
    detrend = _model_detrend(model, detrend)
    pf_set = model.settings.get("prefilter") if model.method == "arx" else None
    pf = butterworth(int(pf_set["order"]), float(pf_set["cutoff_hz"]), 1.0 / m.dt) if pf_set else None
    sig: dict[str, np.ndarray] = {}
    trends: dict[str, dict] = {}
    for nm in m.inputs + m.outputs:
        s_ = experiment.signals[nm]
        x, t = detrend_signal(np.asarray(s_.values, float), detrend, who=f"validate_model: experiment "
                              f"'{experiment.name}' signal '{nm}'")
        trends[nm] = {**t.to_dict(), "units": s_.units}
        sig[nm] = pf.apply(x) if pf is not None else x
    U = np.column_stack([sig[nm] for nm in m.inputs])
    fit, per, arrays = {}, {}, {}
    for o, row in enumerate(m.tfs):
        y_name = m.outputs[o]
        y = sig[y_name]
        k0 = max(max(t.num.size for t in row), row[0].den.size) - 1
        if pf is not None:
            k0 += min(min(pf.edge_samples(tol=1e-6), 10**9), y.size // 4)
        mf = model_fit([t.num for t in row], row[0].den, U, y, k0=k0, keep_simulation=True)
        r = mf.one_step_residual
        fit[f"simulation_fit_pct[{y_name}]"] = mf.simulation_pct
        fit[f"one_step_fit_pct[{y_name}]"] = mf.one_step_pct
        fit[f"residual_rms[{y_name}]"] = float(np.sqrt(np.mean(r * r)))
        tests = [residual_tests([r], [U[mf.k0:, i]], max_lag, residual_test_level=residual_test_level)
                 for i in range(U.shape[1])]
        per[y_name] = ResidualDiagnostics(**{**tests[0].diagnostics(),
                                             "residual_input_xcorr_p": min(t.input_xcorr_p for t in tests),
                                             "residuals_independent": all(t.independent for t in tests)})
        arrays[f"y_sim[{y_name}]"] = mf.y_sim
        arrays[f"residual[{y_name}]"] = r
    inputs = list(model.inputs) + list(provenance(experiment, recording))
    return ModelValidationResult(
        method="validate.model",
        settings={"input": list(m.inputs), "output": list(m.outputs), "max_lag": max_lag,
                  "residual_test_level": residual_test_level, "experiment": experiment.name, "detrend": detrend,
                  "trends": {} if detrend == "none" else {experiment.name: trends}, "prefilter": pf_set or None},
        inputs=tuple(dict.fromkeys(inputs)), fit=fit, diagnostics=ModelValidationDiagnostics(per_output=per), arrays=arrays,
        name="validate_model")


def _validate_state_space(model: Result, experiment, *, predict: int, max_lag: int, residual_test_level: float,
                          recording) -> Result:
    """Simulation and k-step prediction fits of a state-space result, per output."""
    from flexid.identify.subspace import simulate_predict

    pr = simulate_predict(model, experiment, predict=predict)
    m = model.model
    fit, per = {}, {}
    for o, name in enumerate(m.outputs):
        fit[f"simulation_fit_pct[{name}]"] = fit_percent(pr.y[:, o], pr.y_sim[:, o])
        fit[f"predict{predict}_fit_pct[{name}]"] = fit_percent(pr.y[:, o], pr.y_pred[:, o])
        r = pr.y[:, o] - pr.y_pred[:, o]
        per[name] = ResidualDiagnostics(**residual_tests(
            [r], [np.asarray(experiment.signals[m.inputs[0]].values, float)], max_lag,
            residual_test_level=residual_test_level).diagnostics())
    inputs = list(model.inputs) + list(provenance(experiment, recording))
    return ModelValidationResult(
        method="validate.model",
        settings={"input": list(m.inputs), "output": list(m.outputs), "predict": predict, "max_lag": max_lag,
                  "residual_test_level": residual_test_level, "experiment": experiment.name},
        inputs=tuple(dict.fromkeys(inputs)), fit=fit, diagnostics=ModelValidationDiagnostics(per_output=per),
        arrays={"y": pr.y, "y_sim": pr.y_sim, "y_pred": pr.y_pred}, name="validate_model")
