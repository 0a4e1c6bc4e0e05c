"""One entry point for every design method, from a model file or a result object (CLI ``flexid design``)."""

from __future__ import annotations

import os
from typing import Any

from flexid.control.controller import METHODS, Controller
from flexid.errors import OptionError
from flexid.results import InputRef, Result, input_ref, list_results

__all__ = ["design", "load_model"]


def load_model(path: str | os.PathLike) -> Result:
    """Load the model result of a file: the only result, or the series of ``H1`` + ``H2``."""
    from flexid.identify.arx import ArxResult, series_submodels

    names = list_results(path)
    if len(names) == 1:
        return ArxResult.load(path) if Result.load(path).model is not None else Result.load(path)
    if {"H1", "H2"} <= set(names):
        return series_submodels(ArxResult.load(path, "H1"), ArxResult.load(path, "H2"))
    raise OptionError(f"{path}: holds {len(names)} results ({', '.join(names)}); a model file must hold one model "
                      f"result, or the two ARX submodels named H1 and H2")


def design(model: Result | str | os.PathLike, *, method: str, h2: Result | str | os.PathLike | None = None,
           **options: Any) -> Controller:
    """Design a controller by ``method`` (one of :data:`flexid.control.controller.METHODS`).

    Parameters
    ----------
    model : Result or path
        ``pole-placement``/``lqr``: a series ARX result (H1 + H2) or H1 with ``h2``;
        ``decoupling``/``rigid-decoupling``: a result naming the plant parameters.
    h2 : Result or path, optional
        H2 (strain -> theta_m) for the one-link design.
    **options
        Passed to :func:`flexid.control.linear.design_state_feedback` or
        :func:`flexid.control.decoupling.design_decoupling` (unknown ones are rejected).
    """
    if method not in METHODS:
        raise OptionError(f"design: method must be one of {', '.join(METHODS)}, got {method!r}")
    src: InputRef | None = None
    if isinstance(model, (str, os.PathLike)):
        src = input_ref(str(model))
        model = load_model(model)
    if isinstance(h2, (str, os.PathLike)):
        from flexid.identify.arx import ArxResult

        h2 = ArxResult.load(h2)
    if src is not None:
        options.setdefault("source", src)
    try:
        if method in ("pole-placement", "lqr"):
            from flexid.control.linear import design_state_feedback

            return design_state_feedback(model, h2, method=method, **options)
        if h2 is not None:
            raise OptionError(f"design: method '{method}' takes one parameter result, not an H2 model")
        from flexid.control.decoupling import design_decoupling

        return design_decoupling(model, rigid=(method == "rigid-decoupling"), **options)
    except TypeError as e:
        if "unexpected keyword" in str(e):
            raise OptionError(f"design: {e} (method '{method}')") from None
        raise


