"""The design methods, each registered by the module that implements it.

A design method is one :class:`DesignMethod`: its name (``flexid design --method``), the
function that designs a :class:`~flexid.control.controller.Controller` from a model
result, the runtime that runs the controller in a sampled loop, whether it takes a second
(H2) model, and whether it brings its own closed-loop simulation. The module that
implements the method calls :func:`register` at import; :func:`methods` imports every
module of :mod:`flexid.control` once, so that adding a method is adding one module (with
its tests): ``flexid design``, ``Controller.runtime``, the batch steps and the closed-loop
validation find it here, and none of them names the method.

This module imports nothing else of :mod:`flexid.control`, which breaks the import cycle
the controller, the linear laws and the decoupling laws used to have.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from flexid.errors import OptionError

__all__ = ["DesignMethod", "check_design_options", "design_method", "methods", "register"]


@dataclass(frozen=True)
class DesignMethod:
    """One design method.

    Attributes
    ----------
    name : str
        ``--method`` value, e.g. ``"lqr"``.
    design : callable
        ``design(model, h2, **options) -> Controller``; ``h2`` is None unless
        ``takes_h2``.
    runtime : callable or None
        ``runtime(controller, task, torque_limits=...)``: the stateful sampled law
        (``signals``, ``step(k, y)``, ``N``); None when ``own_closed_loop``.
    options : tuple of str
        The design options the method accepts (its keywords), for the checks of
        :func:`flexid.control.design.design`, ``flexid design`` and the batch steps.
    options_type : type or None
        The method's options type (a frozen dataclass of
        :func:`flexid.identify.options.option` fields) when it has one: the values are
        checked against its rules up front (:func:`check_design_options`).
    takes_h2 : bool
        Whether a second model (H2 of the one-link beam) is accepted.
    own_closed_loop : bool
        The method validates with a closed loop of its own (the Farah et al. SCARA laws,
        whose runtime and plant are one loop) instead of
        :func:`flexid.validate.closed_loop.simulate_closed_loop`'s generic one.
    description : str
        One line for ``--help``.
    """

    name: str
    design: Callable[..., Any]
    runtime: Callable[..., Any] | None = None
    options: tuple[str, ...] = ()
    options_type: type | None = None
    takes_h2: bool = False
    own_closed_loop: bool = False
    description: str = ""
    module: str = field(default="", compare=False)


_REGISTRY: dict[str, DesignMethod] = {}
_LOADED = False


def register(name: str, design: Callable[..., Any], *, runtime: Callable[..., Any] | None = None,
             options: type | Callable[..., Any] | tuple[str, ...] | None = None, takes_h2: bool = False,
             own_closed_loop: bool = False, description: str = "",
             only: tuple[str, ...] | None = None) -> DesignMethod:
    """Register a design method (called by the module that implements it, at import).

    Parameters
    ----------
    name : str
        The method's name; registering a name twice from different modules is refused.
    design : callable
        ``design(model, h2, **options) -> Controller``.
    runtime : callable, optional
        ``runtime(controller, task, torque_limits=...)``.
    options : options type, callable or tuple of str, optional
        The method's options type (its fields are the options), the accepted design
        options, or a function whose keyword-only parameters they are (default: those of
        ``design``).
    takes_h2, own_closed_loop, description
        See :class:`DesignMethod`.
    only : tuple of str, optional
        With an options type shared by several methods: the fields this method takes (the
        others do not apply to it and are refused).

    Returns
    -------
    DesignMethod
    """
    otype = options if isinstance(options, type) and dataclasses.is_dataclass(options) else None
    src = options if callable(options) and otype is None else (design if options is None else None)
    if otype is not None:
        opts = tuple(f.name for f in dataclasses.fields(otype) if only is None or f.name in only)
    elif src is not None:
        params = inspect.signature(src).parameters.values()
        opts = tuple(p.name for p in params if p.kind is inspect.Parameter.KEYWORD_ONLY and p.name != "source")
    else:
        opts = tuple(options)
    module = getattr(design, "__module__", "")
    old = _REGISTRY.get(name)
    if old is not None and old.module != module:
        raise OptionError(f"design method {name!r} is registered twice ({old.module} and {module})")
    m = DesignMethod(name, design, runtime, opts, otype, takes_h2, own_closed_loop, description, module)
    _REGISTRY[name] = m
    return m


def _load() -> None:
    global _LOADED
    if _LOADED:
        return
    import flexid.control as pkg

    for mod in pkgutil.iter_modules(pkg.__path__):
        if mod.name not in ("registry", "__init__"):
            importlib.import_module(f"{pkg.__name__}.{mod.name}")
    _LOADED = True


def methods() -> tuple[str, ...]:
    """Names of every registered design method, in registration order."""
    _load()
    return tuple(_REGISTRY)


def design_method(name: str) -> DesignMethod:
    """The registered method called ``name``; the error lists those that exist."""
    _load()
    try:
        return _REGISTRY[name]
    except KeyError:
        raise OptionError(f"design: method must be one of {', '.join(_REGISTRY)}, got {name!r}") from None


def check_design_options(method: str, options: dict[str, Any], *, values: bool = True) -> None:
    """Refuse design options ``method`` does not take (listing those it does) or, with ``values``,
    values that break their rule (for a method with an options type), before anything is designed.

    Raises
    ------
    OptionError
        An unknown method (with the registered ones), an unknown option, or a bad value.
    """
    m = design_method(method)
    unknown = sorted(set(options) - set(m.options) - {"source"})
    if unknown:
        raise OptionError(f"design: method '{method}' has no option(s) {', '.join(unknown)} "
                          f"(its options: {', '.join(m.options)})")
    if values and m.options_type is not None:
        from flexid.identify.options import build_options

        build_options(m.options_type, f"design: method '{method}'", {k: v for k, v in options.items() if k != "source"})
