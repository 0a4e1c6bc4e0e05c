"""Simulated plants, one module per setup of the seeds (see :mod:`flexid.plants.base`)."""

from flexid.plants.base import Equilibrium, Plant, SignalSpec, get_plant, param_table, plant_names, register

__all__ = ["Equilibrium", "Plant", "SignalSpec", "get_plant", "param_table", "plant_names", "register"]

# built-in plants register themselves on import; a module that is not written yet is skipped
import importlib as _importlib

for _mod in ("motor_stand", "one_link_beam", "two_link", "kuka_ir161", "scara_s600"):
    try:
        _importlib.import_module(f"flexid.plants.{_mod}")
    except ModuleNotFoundError as _e:  # pragma: no cover - only while a module is missing
        if _e.name != f"flexid.plants.{_mod}":
            raise

# the built-in regressor models (flexid.regressors) register with their plants
import flexid.plants.regressors  # noqa: E402,F401
