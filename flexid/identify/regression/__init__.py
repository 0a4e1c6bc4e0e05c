"""Regressor-based identification of nonlinear robot models, split into stages (issue 5).

* :mod:`flexid.regressors` - equations linear in the parameters as named columns
  (:class:`RegressorModel`, :class:`Equation`, :class:`Param`, :func:`register_model`),
  re-exported here; the built-in plants' models register when :mod:`flexid.plants` is
  imported, which this package does;
* :mod:`.estimators` - OLS (QR), WLS, TLS, box-constrained (lsq_linear), Huber;
* :mod:`.physical` - physically consistent link inertias (pseudo-inertia LMIs, cvxpy);
* :mod:`.identifiability` - rank, base parameters, identifiable combinations;
* :mod:`.stages` - typed :class:`StageConfig` / :class:`StageResult` / :class:`RegressionPlan`
  (formerly ``Job``, still importable with a DeprecationWarning), TOML plan files whose
  errors name the line, :func:`run_job`;
* :mod:`.templates` - the seeds' procedures as jobs (two-link, KUKA, SCARA).
"""

import flexid.plants  # noqa: F401  (registers the built-in regressor models)
from flexid.regressors import (Equation, Kinematics, Param, RegressorModel, get_model,
                                                model_names, register_model)
from flexid.identify.regression.estimators import ESTIMATORS, Solution, solve
from flexid.identify.regression.identifiability import IdentifiabilityReport, analyse
from flexid.identify.regression.stages import (Processing, RegressionPlan, RegressionResult, Regressor, Selection,
                                               StageConfig, StageResult, build_regressor, identifiability, load_job,
                                               parse_job, regress, run_job, run_stage, validate_parameters,
                                               velocity_deadzone)

__all__ = ["Equation", "Kinematics", "Param", "RegressorModel", "get_model", "model_names", "register_model",
           "ESTIMATORS", "Solution", "solve", "IdentifiabilityReport", "analyse",
           "Processing", "RegressionPlan", "RegressionResult", "Regressor", "Selection", "StageConfig", "StageResult",
           "build_regressor", "identifiability", "load_job", "parse_job", "regress", "run_job", "run_stage",
           "validate_parameters", "velocity_deadzone"]


def __getattr__(name: str):
    if name == "Job":  # the old name of RegressionPlan (the batch job files have their own Job)
        import warnings

        warnings.warn("flexid.identify.regression.Job is deprecated; use RegressionPlan", DeprecationWarning,
                      stacklevel=2)
        return RegressionPlan
    raise AttributeError(f"module 'flexid.identify.regression' has no attribute {name!r}")
