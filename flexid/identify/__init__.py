"""Identification pipelines: each ``fit_<thing>`` returns a result object."""

from flexid.identify.arx import ArxResult, build_arx_regressor, detect_saturation, fit_arx, series_submodels

__all__ = ["ArxResult", "build_arx_regressor", "detect_saturation", "fit_arx", "series_submodels"]
