"""Validation of controllers and models: closed-loop simulation, metrics, model checks on data."""

from flexid.validate.closed_loop import (ValidationResult, closed_loop_poles, comparison_table, measure_outputs,
                                         simulate_closed_loop)

from flexid.validate.model import validate_model

__all__ = ["validate_model", "ValidationResult", "simulate_closed_loop", "closed_loop_poles", "comparison_table", "measure_outputs"]
