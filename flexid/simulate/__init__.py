"""Simulation of plants with sensor models and experiment generators -> Recording."""

from flexid.simulate.integrate import Trajectory, choose_substeps, integrate

__all__ = ["Trajectory", "choose_substeps", "integrate"]
from flexid.simulate.experiments import EXPERIMENT_KINDS, simulate, simulate_experiment  # noqa: E402

__all__ += ["EXPERIMENT_KINDS", "simulate", "simulate_experiment"]
