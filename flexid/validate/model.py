"""Model validation on recorded data: simulate the identified model with the recorded input.

:func:`validate_model` runs the model's difference equation (``scipy.signal.lfilter``
with the ascending ``z^-1`` coefficients) on the recorded input, compares the simulated
with the recorded output and tests the residuals: the simulation fit
``100 (1 - ||y - y_sim|| / ||y - mean y||)`` [%] with the initial state estimated from
the record (:mod:`flexid.signals.metrics`, the one convention of every caller), the
one-step-ahead fit, and the
whiteness (autocorrelation) and independence (cross-correlation with the input) of the
one-step residuals at the 99 % level over ``max_lag`` lags (the tests of ``fit_arx``).
"""

from __future__ import annotations

import numpy as np
from scipy import signal as ss

from flexid.errors import NotFoundError, OptionError
from flexid.lti import StateSpace, TransferFunction
from flexid.results import Result, input_ref
from flexid.signals.metrics import fit_percent, residual_tests, simulate_response

__all__ = ["validate_model"]


def validate_model(model: Result | TransferFunction, experiment, *, input: str | None = None,
                   output: str | None = None, max_lag: int = 25, level: float = 0.99, recording=None,
                   predict: int | None = None) -> Result:
    """Simulate ``model`` with the recorded input of ``experiment`` and compare with the output.

    Parameters
    ----------
    model : Result or TransferFunction
        A discrete transfer-function model (ARX, stepped-sine, series).
    experiment : Experiment
    input, output : str, optional
        Signal names; default the model's ``input``/``output`` names.
    max_lag : int
        Largest lag of the residual tests [samples].
    level : float
        Confidence level of the residual tests (:func:`flexid.signals.metrics.residual_tests`).
    predict : int, optional
        k-step-ahead prediction horizon [samples] for a state-space result (``flexid ss``):
        the prediction runs through the model's Kalman filter (filterpy,
        :func:`flexid.identify.subspace.simulate_predict`) and is reported beside the
        simulation fit, per output. Default 1 for state-space models; transfer functions
        report their one-step fit.

    Returns
    -------
    Result
        ``method = "validate.model"``; ``fit``: ``simulation_fit_pct``, ``one_step_fit_pct``,
        ``residual_rms``; ``diagnostics``: :meth:`ResidualTests.diagnostics` (the names
        ``fit_arx`` uses: Ljung-Box p, correlation maxima, lags outside the band at ``level``); ``arrays``: ``y``, ``y_sim``, ``residual``.
    """
    tf = model.model if isinstance(model, Result) else model
    if isinstance(model, Result) and isinstance(tf, StateSpace):
        return _validate_state_space(model, experiment, predict=1 if predict is None else predict, max_lag=max_lag,
                                     level=level, recording=recording)
    if predict not in (None, 1):
        raise OptionError(f"validate-model: --predict {predict} needs a state-space model with a noise model "
                          f"(flexid ss); '{getattr(model, 'name', type(model).__name__)}' is a transfer function")
    if not isinstance(tf, TransferFunction) or tf.dt is None:
        name = model.name if isinstance(model, Result) else type(model).__name__
        raise OptionError(f"validate-model: '{name}' holds no discrete transfer function (a parameter result "
                          f"is validated by simulating the plant, not here)")
    u_name = input or tf.input
    y_name = output or tf.output
    for nm in (u_name, y_name):
        if nm not in experiment.signals:
            raise NotFoundError(f"validate-model: experiment '{experiment.name}' has no signal '{nm}' "
                                f"(has: {', '.join(experiment.signals)})")
    if experiment.sample_rate and abs(1.0 / experiment.sample_rate - tf.dt) > 1e-9 * tf.dt:
        raise OptionError(f"validate-model: experiment '{experiment.name}' is sampled at {experiment.sample_rate:g} "
                          f"Hz, the model at {1.0 / tf.dt:g} Hz")
    u = np.asarray(experiment.signals[u_name].values, float)
    y = np.asarray(experiment.signals[y_name].values, float)
    num, den = tf.num, tf.den
    # the simulation from the initial state that best fits the record (flexid.signals.metrics)
    y_sim = simulate_response(num, den, u, y)
    # one-step-ahead prediction: y^(k) = -sum a_i y(k-i) + sum b_j u(k-j)
    pred = ss.lfilter(num, [1.0], u) - ss.lfilter(np.concatenate([[0.0], den[1:]]), [1.0], y)
    res = y - pred
    k0 = max(len(num), len(den))
    r = res[k0:]
    fit = {"simulation_fit_pct": fit_percent(y, y_sim), "one_step_fit_pct": fit_percent(y[k0:], pred[k0:]),
           "residual_rms": float(np.sqrt(np.mean(r * r)))}
    # the residual tests of fit_arx, under the same names and at the same level
    diag = residual_tests([r], [u[k0:]], max_lag, level=level).diagnostics()
    inputs = list(model.inputs) if isinstance(model, Result) else []
    if recording is not None:
        inputs.append(input_ref(recording, experiment.name))
    return Result(method="validate.model", settings={"input": u_name, "output": y_name, "max_lag": max_lag, "level": level,
                                                      "experiment": experiment.name},
                  inputs=tuple(inputs), fit=fit, diagnostics=diag,
                  arrays={"y": y, "y_sim": y_sim, "residual": res}, name="validate_model")


def _validate_state_space(model: Result, experiment, *, predict: int, max_lag: int, level: float,
                          recording) -> Result:
    """Simulation and k-step prediction fits of a state-space result, per output."""
    from flexid.identify.subspace import simulate_predict

    pr = simulate_predict(model, experiment, predict=predict)
    m = model.model
    fit, diag = {}, {}
    for o, name in enumerate(m.outputs):
        fit[f"simulation_fit_pct[{name}]"] = fit_percent(pr.y[:, o], pr.y_sim[:, o])
        fit[f"predict{predict}_fit_pct[{name}]"] = fit_percent(pr.y[:, o], pr.y_pred[:, o])
        r = pr.y[:, o] - pr.y_pred[:, o]
        for k, v in residual_tests([r], [np.asarray(experiment.signals[m.inputs[0]].values, float)], max_lag,
                                   level=level).diagnostics().items():
            diag[f"{k}[{name}]"] = v
    inputs = list(model.inputs)
    if recording is not None:
        inputs.append(input_ref(recording, experiment.name))
    return Result(method="validate.model", settings={"inputs": list(m.inputs), "outputs": list(m.outputs),
                                                      "predict": predict, "max_lag": max_lag, "level": level,
                                                      "experiment": experiment.name},
                  inputs=tuple(inputs), fit=fit, diagnostics=diag,
                  arrays={"y": pr.y, "y_sim": pr.y_sim, "y_pred": pr.y_pred}, name="validate_model")
