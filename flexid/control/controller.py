"""The controller object every design function returns, and its HDF5 file.

A :class:`Controller` holds what a sampled control law needs at run time: gain and
estimator matrices (``arrays``), scalar settings (``settings``), the model parameters it
was designed from (``params``, for the nonlinear laws) and the provenance of the model
file (``source``: path and SHA-256). :meth:`Controller.runtime` builds the stateful
sampled law for a task (desired states precomputed), which :mod:`flexid.validate`
closes around a simulated plant.

File layout (``content = "controller"``)::

    /controller            attrs: method, plant, dt, settings (JSON), params (JSON),
                                  source (JSON), flexid_version, created, warnings (JSON)
    /controller/arrays/*   one dataset per matrix
"""

from __future__ import annotations

import datetime as _dt
import json
import os
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from flexid import __version__
from flexid.data.io import atomic_h5, open_h5, read_attr
from flexid.errors import DataFormatError, FlexidError, NotFoundError
from flexid.results import InputRef, _jsonable

__all__ = ["Controller", "DesignError"]


def __getattr__(name: str) -> Any:
    # METHODS: the registered design methods (flexid.control.registry), read when asked
    if name == "METHODS":
        from flexid.control.registry import methods

        return methods()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class DesignError(FlexidError, ValueError):
    """A controller cannot be designed: wrong model kind, poles that cannot be placed..."""


@dataclass(frozen=True, eq=False)
class Controller:
    """A designed sampled controller.

    Attributes
    ----------
    method : str
        A registered design method (:func:`flexid.control.registry.methods`).
    plant : str
        Setup name the law is written for (``"one-link-beam"``, ``"two-link-flexible-joint"``).
    dt : float
        Control sample time [s].
    arrays : mapping of str to ndarray
        Gains and estimator matrices (``K``, ``L``, ``F``, ``G``...).
    settings : mapping
        Scalar options (pole frequencies [Hz], integral gain, dead bands...), JSON-able.
    params : mapping of str to float
        Model parameters used by nonlinear laws (identified values), with
        ``settings["filled_from_defaults"]`` listing any taken from the plant defaults.
    source : InputRef or None
        The model file the design came from (path, SHA-256).
    design_poles : ndarray of complex
        Closed-loop poles of the design model (z-plane).
    warnings : tuple of str
    """

    method: str
    plant: str
    dt: float
    arrays: Mapping[str, np.ndarray] = field(default_factory=dict)
    settings: Mapping[str, Any] = field(default_factory=dict)
    params: Mapping[str, float] = field(default_factory=dict)
    source: InputRef | None = None
    design_poles: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    warnings: tuple[str, ...] = ()
    flexid_version: str = __version__
    created: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "arrays", MappingProxyType({k: np.asarray(v) for k, v in dict(self.arrays).items()}))
        object.__setattr__(self, "settings", MappingProxyType(dict(self.settings)))
        object.__setattr__(self, "params", MappingProxyType({k: float(v) for k, v in dict(self.params).items()}))
        object.__setattr__(self, "design_poles", np.asarray(self.design_poles, complex).ravel())
        object.__setattr__(self, "warnings", tuple(self.warnings))
        if not self.created:
            object.__setattr__(self, "created", _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"))

    # ------------------------------------------------------------------ run time
    def runtime(self, task: Any, *, torque_limits: np.ndarray | None = None):
        """The stateful sampled law for ``task`` (a :class:`flexid.control.tasks.Task`).

        Returns an object with ``signals`` (measured signal names), ``step(k, y) -> u``,
        ``n_samples``, and ``get_state()``/``set_state()`` (for linearising the loop).
        """
        from flexid.control.registry import design_method

        m = design_method(self.method)
        if m.runtime is None:
            raise DesignError(f"controller '{self.method}' runs in a closed loop of its own "
                              f"(flexid validate / flexid scara), not through a sampled runtime")
        return m.runtime(self, task, torque_limits=torque_limits)

    def array(self, name: str) -> np.ndarray:
        if name not in self.arrays:
            raise NotFoundError(f"controller '{self.method}': no array '{name}' (has: {', '.join(self.arrays)})")
        return self.arrays[name]

    # ------------------------------------------------------------------ output
    def to_dict(self) -> dict:
        """JSON shape: method, plant, dt, settings, params, source, gains, design pole moduli."""
        return {"flexid_version": self.flexid_version, "method": self.method, "plant": self.plant,
                "dt": self.dt, "created": self.created, "settings": _jsonable(dict(self.settings)),
                "params": _jsonable(dict(self.params)),
                "source": None if self.source is None else self.source.to_dict(),
                "arrays": {k: _jsonable(v) for k, v in self.arrays.items() if v.size <= 64 and not np.iscomplexobj(v)},
                "design_poles": [{"re": float(p.real), "im": float(p.imag), "modulus": float(abs(p))}
                                 for p in self.design_poles],
                "max_design_pole_modulus": float(np.max(np.abs(self.design_poles))) if self.design_poles.size else None,
                "warnings": list(self.warnings)}

    def summary(self):
        """A :class:`flexid.results.Summary`-like object with ``text``."""
        from flexid.results import Summary

        lines = [f"flexid controller '{self.method}' for plant '{self.plant}', dt = {self.dt:g} s"]
        if self.source is not None:
            lines.append(f"  model: {self.source.path}")
        for k, v in self.settings.items():
            if not isinstance(v, (list, dict)):
                lines.append(f"  {k} = {v}")
        if "K" in self.arrays:
            lines.append("  K = " + np.array2string(np.asarray(self.arrays["K"]), precision=4))
        if self.design_poles.size:
            lines.append(f"  largest design closed-loop pole modulus: {np.max(np.abs(self.design_poles)):.4f}")
        if self.warnings:
            lines.append("notes:")
            lines += [f"  [{i + 1}] {w}" for i, w in enumerate(self.warnings)]
        text = "\n".join(lines)
        return Summary(text, "<pre>" + text + "</pre>")

    # ------------------------------------------------------------------ HDF5
    def save(self, path: str | os.PathLike) -> None:
        """Write the controller file atomically (temporary file, then rename)."""
        with atomic_h5(path) as f:
            f.attrs["flexid_format"] = 1
            f.attrs["content"] = "controller"
            g = f.create_group("controller")
            g.attrs["method"] = self.method
            g.attrs["plant"] = self.plant
            g.attrs["dt"] = float(self.dt)
            g.attrs["settings"] = json.dumps(_jsonable(dict(self.settings)))
            g.attrs["params"] = json.dumps(dict(self.params))
            g.attrs["source"] = json.dumps(None if self.source is None else self.source.to_dict())
            g.attrs["warnings"] = json.dumps(list(self.warnings))
            g.attrs["flexid_version"] = self.flexid_version
            g.attrs["created"] = self.created
            g.create_dataset("design_poles", data=self.design_poles)
            a = g.create_group("arrays")
            for k, v in self.arrays.items():
                a.create_dataset(k, data=v)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Controller":
        """Read a controller file written by :meth:`save`."""
        p = str(path)
        with open_h5(p, "a controller file") as f:
            if read_attr(f, "content") != "controller" or "controller" not in f:
                raise DataFormatError(f"{p}: is not a flexid controller file (root attribute content = "
                                      f"'controller' expected, got {read_attr(f, 'content')!r})")
            g = f["controller"]
            src = json.loads(read_attr(g, "source", "null"))
            return cls(method=read_attr(g, "method"), plant=read_attr(g, "plant"), dt=float(read_attr(g, "dt")),
                       arrays={k: v[()] for k, v in g["arrays"].items()},
                       settings=json.loads(read_attr(g, "settings", "{}")),
                       params=json.loads(read_attr(g, "params", "{}")),
                       source=None if src is None else InputRef(**src),
                       design_poles=g["design_poles"][()] if "design_poles" in g else np.zeros(0, complex),
                       warnings=tuple(json.loads(read_attr(g, "warnings", "[]"))),
                       flexid_version=read_attr(g, "flexid_version", ""), created=read_attr(g, "created", ""))
