"""Identification pipelines: each ``fit_<thing>`` returns a result object."""

from flexid.identify.arx import ArxResult, build_arx_regressor, detect_saturation, fit_arx, series_submodels

__all__ = ["ArxResult", "build_arx_regressor", "detect_saturation", "fit_arx", "series_submodels"]

# stepped sine (issue 4)
from flexid.identify.stepped_sine import (FrfResult, SteppedSineResult, compare_model_frf, fit_frf,  # noqa: E402
                                          fit_stepped_sine, measure_frf)

__all__ += ["FrfResult", "SteppedSineResult", "compare_model_frf", "fit_frf", "fit_stepped_sine", "measure_frf"]

# friction, springs, geometry (issue 6)
from flexid.identify.friction import (detect_rundown, fit_breakaway, fit_friction_map, fit_rundown,  # noqa: E402
                                      stribeck_torque)
from flexid.identify.geometry import CircleMeasurements, fit_circles, simulate_circle_measurements  # noqa: E402
from flexid.identify.springs import (SpringFrequency, compare_springs, fit_modal_springs,  # noqa: E402
                                     fit_noise_springs, fit_quasi_static_springs, fit_spring_frequencies,
                                     fit_static_springs, frequency_from_result, kuka_load_torques,
                                     predict_frequencies, table_9_4_measurements)

__all__ += ["detect_rundown", "fit_breakaway", "fit_friction_map", "fit_rundown", "stribeck_torque",
            "CircleMeasurements", "fit_circles", "simulate_circle_measurements",
            "SpringFrequency", "compare_springs", "fit_modal_springs", "fit_noise_springs", "fit_quasi_static_springs",
            "fit_spring_frequencies", "fit_static_springs", "frequency_from_result", "kuka_load_torques",
            "predict_frequencies", "table_9_4_measurements"]

# staged regressor identification (issue 5)
from flexid.identify.regression import (IdentifiabilityReport, Job, Processing, RegressionResult,  # noqa: E402
                                        RegressorModel, Selection, StageConfig, StageResult, build_regressor,
                                        identifiability, load_job, regress, run_job, run_stage)
from flexid.identify.regression.templates import template as regression_template  # noqa: E402

__all__ += ["IdentifiabilityReport", "Job", "Processing", "RegressionResult", "RegressorModel", "Selection",
            "StageConfig", "StageResult", "build_regressor", "identifiability", "load_job", "regress", "run_job",
            "run_stage", "regression_template"]
