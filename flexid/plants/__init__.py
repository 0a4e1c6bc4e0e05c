"""Simulated plants, one module per setup of the seeds (see :mod:`flexid.plants.base`).

Every module of this package is imported here, and each plant module registers its
plant (``@register``) with what it declares about itself (:class:`PlantEntry`): its
aliases, embedded datasets, friction parameters and regressor module, which is
imported next. A new plant is one new module here (plus its regressor module and its
dataset spec); no list elsewhere names the plants.
"""

import importlib as _importlib
import pkgutil as _pkgutil

from flexid.plants.base import (Equilibrium, Plant, PlantEntry, SignalSpec, get_plant, param_table, plant_entries,
                                plant_entry, plant_names, register, resolve_plant_name)

__all__ = ["Equilibrium", "Plant", "PlantEntry", "SignalSpec", "get_plant", "param_table", "plant_entries",
           "plant_entry", "plant_names", "register", "resolve_plant_name"]

for _m in sorted(m.name for m in _pkgutil.iter_modules(__path__) if not m.ispkg):
    _importlib.import_module(f"{__name__}.{_m}")

# the plants' regressor models (flexid.regressors) register with their plants
for _e in plant_entries():
    if _e.regressor_module:
        _importlib.import_module(_e.regressor_module)
