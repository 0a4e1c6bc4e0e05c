"""Identification pipelines: each ``fit_<thing>`` returns a result object.

The names below are loaded on first use (PEP 562), so ``from flexid.identify.arx import
fit_arx`` or ``flexid.identify.fit_arx`` imports the ARX pipeline and nothing else: a
command pays only for the pipeline it runs.
"""

from __future__ import annotations

import importlib
from typing import Any

#: public name -> (module, attribute)
_EXPORTS: dict[str, tuple[str, str]] = {}


def _export(module: str, *names: str, **renamed: str) -> None:
    for n in names:
        _EXPORTS[n] = (module, n)
    for public, attr in renamed.items():
        _EXPORTS[public] = (module, attr)


# linear models: ARX least squares / IV / TLS (thesis 3.3.1, 6.3.2)
_export("flexid.identify.arx", "ArxResult", "ArxOrderResult", "build_arx_regressor", "detect_saturation", "fit_arx",
        "select_arx_order", "series_submodels")
# frequency responses: stepped sine (thesis 6.3.1) and its transfer-function fit
_export("flexid.identify.stepped_sine", "FrfResult", "SteppedSineResult", "compare_model_frf", "fit_frf",
        "fit_stepped_sine", "measure_frf")
_export("flexid.identify.broadband", "BROADBAND_METHODS", "frf_method_for", "measure_broadband_frf")
# records larger than memory, read from the file in chunks
_export("flexid.identify.streaming", "fit_arx_stream")
# friction, spring constants and geometry (thesis ch. 9, Farah 2.3)
_export("flexid.identify.friction", "detect_rundown", "fit_breakaway", "fit_friction_map", "fit_rundown",
        "stribeck_torque")
_export("flexid.identify.geometry", "CircleMeasurements", "fit_circles", "simulate_circle_measurements")
_export("flexid.identify.springs", "SpringFrequency", "compare_springs", "fit_modal_springs", "fit_noise_springs",
        "fit_quasi_static_springs", "fit_spring_frequencies", "fit_static_springs", "frequency_from_result",
        "kuka_load_torques", "predict_frequencies", "table_9_4_measurements")
# multivariable state space: subspace, prediction-error refinement, modal parameters
_export("flexid.identify.subspace", "SubspaceResult", "fit_subspace", "mac", "predict_kstep", "refine_pem")
# nonlinear robot models by staged regressor estimation (thesis ch. 8)
_export("flexid.identify.regression", "IdentifiabilityReport", "Job", "Processing", "RegressionPlan", "RegressionResult",
        "RegressorModel", "Selection", "StageConfig", "StageResult", "build_regressor", "identifiability",
        "load_job", "regress", "run_job", "run_stage")
_export("flexid.identify.regression.templates", regression_template="template")

#: deprecated names, still importable (with a DeprecationWarning) but not in __all__
_DEPRECATED = {"Job"}

__all__ = [n for n in _EXPORTS if n not in _DEPRECATED]


def __getattr__(name: str) -> Any:
    try:
        module, attr = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'flexid.identify' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
