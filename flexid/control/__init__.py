"""Controller design from identified models (pole placement, LQR, feedforward, friction compensation...)."""

# friction compensation (issue 6)
from flexid.control.friction_compensation import CoulombCompensation, coulomb_compensation  # noqa: E402

__all__ = ["CoulombCompensation", "coulomb_compensation"]

# design from identified models (issue 7)
from flexid.control.controller import METHODS, Controller, DesignError  # noqa: E402
from flexid.control.linear import CascadeModel, design_state_feedback, fit_tip_relation  # noqa: E402
from flexid.control.tasks import Task, get_task, one_link_task, two_link_line_task  # noqa: E402

__all__ += ["METHODS", "Controller", "DesignError", "CascadeModel", "design_state_feedback", "fit_tip_relation",
            "Task", "get_task", "one_link_task", "two_link_line_task"]
