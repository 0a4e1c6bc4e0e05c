"""Regressor-based identification of nonlinear robot models, split into stages (issue 5).

* :mod:`.columns` - equations linear in the parameters as named columns
  (:class:`RegressorModel`, :class:`Equation`, :class:`Param`, :func:`register_model`);
* :mod:`.estimators` - OLS (QR), WLS, TLS, constrained (cvxpy), Huber;
* :mod:`.identifiability` - rank, base parameters, identifiable combinations;
* :mod:`.stages` - typed :class:`StageConfig` / :class:`StageResult` / :class:`Job`,
  TOML job files, :func:`run_job`;
* :mod:`.templates` - the seeds' procedures as jobs (two-link, KUKA, SCARA).
"""

from flexid.identify.regression.columns import (Equation, Kinematics, Param, RegressorModel, get_model,
                                                model_names, register_model)
from flexid.identify.regression.estimators import ESTIMATORS, Solution, solve
from flexid.identify.regression.identifiability import IdentifiabilityReport, analyse
from flexid.identify.regression.stages import (Job, Processing, RegressionResult, Regressor, Selection, StageConfig,
                                               StageResult, build_regressor, identifiability, load_job, parse_job,
                                               regress, run_job, run_stage)

__all__ = ["Equation", "Kinematics", "Param", "RegressorModel", "get_model", "model_names", "register_model",
           "ESTIMATORS", "Solution", "solve", "IdentifiabilityReport", "analyse",
           "Job", "Processing", "RegressionResult", "Regressor", "Selection", "StageConfig", "StageResult",
           "build_regressor", "identifiability", "load_job", "parse_job", "regress", "run_job", "run_stage"]
