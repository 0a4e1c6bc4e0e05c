"""One entry point for every design method, from a model file or a result object (CLI ``flexid design``)."""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from flexid.control.controller import METHODS, Controller, DesignError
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
        if method in ("mbc", "rigid-ct", "ff-pd"):
            if h2 is not None:
                raise OptionError(f"design: method '{method}' takes one parameter result, not an H2 model")
            return design_scara_controller(model, law=method, **options)
        if h2 is not None:
            raise OptionError(f"design: method '{method}' takes one parameter result, not an H2 model")
        from flexid.control.decoupling import design_decoupling

        return design_decoupling(model, rigid=(method == "rigid-decoupling"), **options)
    except TypeError as e:
        if "unexpected keyword" in str(e):
            raise OptionError(f"design: {e} (method '{method}')") from None
        raise




def design_scara_controller(model: Result, *, law: str, t_r: float, fs: float = 1000.0,
                            source: InputRef | None = None) -> Controller:
    """A Farah et al. SCARA law (``mbc``, ``rigid-ct``, ``ff-pd``) as a :class:`Controller` file.

    Parameters
    ----------
    model : Result
        A SCARA parameter result (e.g. the modal fit with k1, k2, c1, c2, or a regression
        of Farah eq. 2); what it lacks comes from the plant's named defaults, recorded in
        ``settings["model_sources"]``.
    law : {"mbc", "rigid-ct", "ff-pd"}
    t_r : float
        Response time at 5 % [s] for the gain rules eq. 9 / 10 (the shortest one at which
        the closed loop still settles is searched by ``flexid scara compare``,
        :func:`flexid.validate.scara.search_t_r`).
    fs : float
        Control rate [Hz].

    Raises
    ------
    DesignError
        The result names no SCARA parameter, or the gains make the sampled loop unstable.
    """
    from flexid.control.scara import SCARA_MODEL_PARAMS, design_scara, scara_model

    names = set(getattr(model, "names", ()))
    if not names & set(SCARA_MODEL_PARAMS):
        raise DesignError(f"design: method '{law}' needs a SCARA (scara-s600) parameter result naming some of "
                          f"{', '.join(SCARA_MODEL_PARAMS)}; got a '{getattr(model, 'method', '?')}' result with "
                          f"{', '.join(sorted(names)) or 'no parameters'}")
    if t_r is None or not float(t_r) > 0:
        raise OptionError(f"design: method '{law}' needs t_r > 0 s (the 5 % response time of eq. 9), got {t_r}")
    m = scara_model(model)
    try:
        ctrl = design_scara(law, float(t_r), m, fs=fs)
    except OptionError as e:
        raise DesignError(str(e)) from None
    g = ctrl.gains
    arrays = {"kp": np.asarray(g.kp_vec, float), "kd": np.asarray(g.kd_vec, float), "wd": np.array([g.wd])}
    filled = m.from_defaults
    warn = (f"parameters {', '.join(filled)} taken from the plant defaults",) if filled else ()
    return Controller(method=law, plant="scara-s600", dt=1.0 / fs, arrays=arrays,
                      settings={"t_r": float(t_r), "fs": float(fs), "model_sources": dict(m.sources),
                                "spectral_radius": float(ctrl.spectral_radius), "gain_rule": g.rule},
                      params={k: float(getattr(m.params, k)) for k in SCARA_MODEL_PARAMS},
                      source=source, warnings=warn)
