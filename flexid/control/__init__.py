"""Controller design from identified models (pole placement, LQR, feedforward, friction compensation...)."""

# friction compensation (thesis eq. 8.11-8.12)
from flexid.control.friction_compensation import CoulombCompensation, coulomb_compensation  # noqa: E402

__all__ = ["CoulombCompensation", "coulomb_compensation"]

# design from identified models: registry, state feedback, decoupling, tasks
from flexid.control.controller import Controller, DesignError  # noqa: E402
from flexid.control.registry import DesignMethod, design_method, methods  # noqa: E402
from flexid.control.linear import CascadeModel, StateFeedbackOptions, design_state_feedback, fit_tip_relation  # noqa: E402
from flexid.control.tasks import Task, get_task, one_link_task, two_link_line_task  # noqa: E402
from flexid.control.decoupling import TWO_LINK_PARAMS, DecouplingOptions, design_decoupling, params_from_result  # noqa: E402
from flexid.control.design import design, load_model  # noqa: E402

__all__ += ["DesignMethod", "design_method", "methods", "Controller", "DesignError", "CascadeModel", "design_state_feedback", "fit_tip_relation",
            "Task", "get_task", "one_link_task", "two_link_line_task", "TWO_LINK_PARAMS", "design_decoupling",
            "params_from_result", "design", "load_model", "StateFeedbackOptions", "DecouplingOptions"]
