"""Identification pipelines: each ``fit_<thing>`` returns a result object."""

from flexid.identify.arx import ArxResult, build_arx_regressor, detect_saturation, fit_arx, series_submodels

__all__ = ["ArxResult", "build_arx_regressor", "detect_saturation", "fit_arx", "series_submodels"]

# stepped sine (issue 4)
from flexid.identify.stepped_sine import (FrfResult, SteppedSineResult, compare_model_frf, fit_frf,  # noqa: E402
                                          fit_stepped_sine, measure_frf)

__all__ += ["FrfResult", "SteppedSineResult", "compare_model_frf", "fit_frf", "fit_stepped_sine", "measure_frf"]
