"""One entry point for every design method, from a model file or a result object (CLI ``flexid design``)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

from flexid.control.controller import Controller
from flexid.control.registry import check_design_options, design_method
from flexid.errors import OptionError
from flexid.lti import TransferFunction
from flexid.results import InputRef, NoDiagnostics, Result, input_ref, list_results

__all__ = ["design", "load_model", "DesignResult"]


@dataclass(frozen=True, eq=False, repr=False)
class DesignResult(Result):
    """A designed controller as a result (method ``"design"``, the batch step ``design``):
    parameters the state-feedback gains ``K1..Kn`` (none for other controllers),
    ``fit["max_design_pole_modulus"]``, ``settings["controller"]``; no diagnostics
    (:class:`~flexid.results.NoDiagnostics`)."""

    diagnostics_type = NoDiagnostics


def load_model(path: str | os.PathLike) -> Result:
    """Load the model result of a file: the only result, or the series of ``H1`` + ``H2``."""
    from flexid.identify.arx import ArxResult, series_submodels

    names = list_results(path)
    if len(names) == 1:
        # the class registered for the stored method (its diagnostics type); ARX accessors for a
        # transfer function of a method without a class of its own
        r = Result.load(path)
        return ArxResult.load(path) if type(r) is Result and isinstance(r.model, TransferFunction) else r
    if {"H1", "H2"} <= set(names):
        return series_submodels(ArxResult.load(path, "H1"), ArxResult.load(path, "H2"))
    raise OptionError(f"{path}: holds {len(names)} results ({', '.join(names)}); a model file must hold one model "
                      f"result, or the two ARX submodels named H1 and H2")


def design(model: Result | str | os.PathLike, *, method: str, h2: Result | str | os.PathLike | None = None,
           **options: Any) -> Controller:
    """Design a controller by a registered ``method`` (:func:`flexid.control.registry.methods`).

    Parameters
    ----------
    model : Result or path
        ``pole-placement``/``lqr``: a series ARX result (H1 + H2) or H1 with ``h2``;
        ``decoupling``/``rigid-decoupling``: a result naming the plant parameters.
    h2 : Result or path, optional
        H2 (strain -> theta_m) for the one-link design.
    **options
        The method's design options (:attr:`DesignMethod.options`; unknown ones are
        refused with the list), e.g. those of
        :func:`flexid.control.linear.design_state_feedback` or
        :func:`flexid.control.decoupling.design_decoupling`.
    """
    m = design_method(method)
    src: InputRef | None = None
    if isinstance(model, (str, os.PathLike)):
        src = input_ref(str(model))
        model = load_model(model)
    if isinstance(h2, (str, os.PathLike)):
        from flexid.identify.arx import ArxResult

        h2 = ArxResult.load(h2)
    if h2 is not None and not m.takes_h2:
        raise OptionError(f"design: method '{method}' takes one parameter result, not an H2 model")
    check_design_options(method, options, values=False)  # the values: by the method's options type
    if src is not None:
        options.setdefault("source", src)
    return m.design(model, h2, **options)
