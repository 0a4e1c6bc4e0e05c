"""Staged regressor identification (thesis 8.3, 9.4.1; Farah 2.4.2): typed jobs, stages, results.

"Trying to identify all the parameters in one step gives unreliable identification
results" (thesis 8.3): a :class:`RegressionPlan` lists :class:`StageConfig` s. Each stage names its
experiments (:class:`Selection`), the equations of the :class:`RegressorModel`, the
unknown parameters, the parameters that come from earlier stages (``known``: moved to
the right-hand side, their covariance carried into this stage's covariance), given
values (``fixed``) and parameters whose columns are dropped (``neglect``). Every
parameter of a stage's equations must be in exactly one of those lists.

Signal processing (:class:`Processing`): zero-phase Butterworth prefilter applied alike
to every position signal and to the torques (``filter_on = "signals"``, the thesis'
"prefiltering of input and output data") or to every regressor column and the
right-hand side (``filter_on = "columns"``, parallel filtering of the assembled
equation, exact for any linear filter); derivatives by the 5th-order Gear formula
(eq. 8.4), central differences or filtered differentiation; trimming of the filter
edges; decimation; a velocity dead zone for ``sgn()``.

:func:`run_job` returns a :class:`RegressionResult` (a :class:`flexid.results.Result`,
``method = "regress"``) holding every stage with its provenance, the comparison with
``/nominal`` and the statistics over repeats as ``tables``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Mapping, Sequence

import numpy as np

from flexid.data import Experiment, Recording
from flexid.data.tomlcheck import TomlChecker
from flexid.errors import ConfigError, FlexidWarning, IdentificationError, NotFoundError, refuse_unknown_options
from flexid.regressors import Kinematics, RegressorModel, check_columns, get_model
from flexid.identify.regression.estimators import _GRAM_ROWS, ESTIMATORS, Solution, solve, solve_ols_gram
from flexid.identify.regression.identifiability import IdentifiabilityReport, analyse
from flexid.results import ABSENT, Diagnostics, InputRef, NoDiagnostics, Result, Table, diagnostic, provenance
from flexid.signals import butterworth, derivatives

__all__ = ["Selection", "Processing", "StageConfig", "RegressionPlan", "Regressor", "StageResult", "RegressionResult",
           "RegressionDiagnostics", "RegressionStageResult", "RegressionStageDiagnostics",
           "build_regressor", "zoh_align", "run_stage", "run_job", "load_job", "parse_job", "regress", "identifiability",
           "validate_parameters", "velocity_deadzone", "Influence", "RegressionValidationResult"]

_DERIV = ("gear5", "central", "filtered", "kalman")
_NON_DIFF = ("torque", "current", "force")


# ====================================================================== configs
@dataclass(frozen=True)
class Selection:
    """Which experiments a stage uses: by name, or by kind and attributes.

    ``attrs`` compares with the experiment's fields (``pose``) or its ``attrs``
    (``stand = 1``), as :meth:`flexid.data.Recording.select`.
    """

    names: tuple[str, ...] = ()
    kind: str | None = None
    attrs: Mapping[str, Any] = field(default_factory=dict)

    def resolve(self, recording: Recording, stage: str) -> list[Experiment]:
        if self.names:
            out = []
            for n in self.names:
                if n not in recording.experiments:
                    raise NotFoundError(f"regress: stage '{stage}': no experiment '{n}' in "
                                        f"{recording.path or 'the recording'} (has: {', '.join(recording.experiments)})")
                out.append(recording.experiments[n])
            return out
        exps = recording.select(kind=self.kind, **dict(self.attrs))
        if not exps:
            have = ", ".join(f"{e.name} (kind {e.kind}" + "".join(f", {k}={v}" for k, v in e.attrs.items()
                                                                  if k in self.attrs) + ")" for e in recording)
            raise NotFoundError(f"regress: stage '{stage}': no experiment matches {self.describe()} "
                                f"(has: {have or 'none'})")
        return exps

    def describe(self) -> str:
        if self.names:
            return "names " + ", ".join(self.names)
        parts = ([f"kind={self.kind}"] if self.kind else []) + [f"{k}={v}" for k, v in self.attrs.items()]
        return " ".join(parts) or "all experiments"

    def to_dict(self) -> dict:
        if self.names:
            return {"names": list(self.names)}
        d: dict[str, Any] = {"kind": self.kind} if self.kind else {}
        d.update({k: (list(v) if isinstance(v, tuple) else v) for k, v in self.attrs.items()})
        return d


@dataclass(frozen=True)
class Processing:
    """How the regressor columns are computed from the recorded signals.

    Attributes
    ----------
    prefilter_order : int or None
        Butterworth order (None: no prefilter). Thesis 8.3: 2.
    prefilter_cutoff_hz : float or None
        Cut-off [Hz]. Thesis 8.3: 10 Hz at fs = 100 Hz.
    filter_on : {"signals", "columns"}
        Filter the positions and torques before differentiation, or the assembled
        columns and right-hand side (see the module docstring).
    derivative : {"gear5", "central", "filtered", "kalman"}
        Eq. 8.4 (applied twice for the acceleration), central differences,
        Butterworth-smoothed central differences (``derivative_cutoff_hz``), or the
        Kalman (RTS) smoother of :func:`flexid.signals.kalman_derivative` (noise floor
        from each signal's ``resolution``, noise PSDs by maximum likelihood).
    derivative_cutoff_hz : float or None
        Cut-off of the ``"filtered"`` differentiator [Hz].
    decimate : int
        Keep every ``decimate``-th sample after filtering.
    trim : int or None
        Samples dropped at each end (default: the prefilter's settling length plus
        the differentiator's start-up).
    deadzone : float or None
        ``sgn(v) = 0`` for ``|v| <= deadzone`` [units of the velocity: rad/s, m/s].
        None (default, ``"auto"`` in a job file): from the data, per experiment and
        signal, 3 times the velocity's noise level, between 0.1 % and 2 % of the 99th
        percentile of ``|v|`` (:func:`velocity_deadzone`); the value used is reported in
        the stage's diagnostics (``deadzone``).
    stiction : {"drop", "keep"}
        ``"drop"`` (default): samples where a velocity whose sign enters an equation
        is inside the dead zone (the axis sticks, and the friction torque is anything
        up to the Coulomb level, not ``F sgn(v)``) are removed, with ``stiction_margin``
        samples either side; ``"keep"``: they stay, with ``sgn = 0`` (thesis eq. 8.5).
    stiction_margin : int or None
        Samples dropped either side of a stuck interval (default: ``fs / cutoff_hz``
        of the prefilter, else 3).
    reversal_margin : int or None
        With ``stiction = "drop"``: samples dropped either side of a velocity reversal
        (the sign of a velocity whose sign enters the equation differs between two
        consecutive samples, both outside the dead zone). The Coulomb friction steps by
        ``2 F`` between them, ``sgn(v)`` is wrong for part of the sample interval and the
        derivative carries the step's image over several samples, while the sign column
        does not. None (default): such rows are kept. Reported as ``reversal`` in the
        stage's row counts. Measured (docs/methods.md, stage covariance): on the two-link
        spring stage at 100 Hz (Kalman smoother) the Kj1 bias goes from -0.41 % to -0.04 %
        with 3.
    zoh_inputs : bool
        The input signals (``role = "input"`` in the recording; without a role, a
        quantity torque/current/force or a name ``torque*``) are zero-order-hold commands (``u[k]`` acts on ``[t_k, t_k+1)``,
        as the simulator and a digital controller apply them): the torque that goes
        with the accelerations at ``t_k`` is ``(u[k-1] + u[k]) / 2`` (a half-sample
        alignment), with ``derivative = "kalman"`` also divided by ``sinc^2(omega h / 2)``
        (:func:`zoh_align`). Without it the estimates are biased by several % at 100 Hz.
    """

    prefilter_order: int | None = 2
    prefilter_cutoff_hz: float | None = 10.0
    filter_on: Literal["signals", "columns"] = "columns"
    derivative: Literal["gear5", "central", "filtered", "kalman"] = "gear5"
    derivative_cutoff_hz: float | None = None
    decimate: int = 1
    trim: int | None = None
    deadzone: float | None = None
    stiction: Literal["drop", "keep"] = "drop"
    stiction_margin: int | None = None
    reversal_margin: int | None = None
    zoh_inputs: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.deadzone, str) and self.deadzone.lower() == "auto":
            object.__setattr__(self, "deadzone", None)
        if self.filter_on not in ("signals", "columns"):
            raise ConfigError(f"regress: filter_on must be 'signals' or 'columns', got {self.filter_on!r}")
        if self.derivative not in _DERIV:
            raise ConfigError(f"regress: derivative must be one of {', '.join(_DERIV)}, got {self.derivative!r}")
        if self.derivative == "filtered" and not self.derivative_cutoff_hz:
            raise ConfigError("regress: derivative = 'filtered' needs derivative_cutoff_hz [Hz]")
        if not (isinstance(self.decimate, int) and self.decimate >= 1):
            raise ConfigError(f"regress: decimate must be an integer >= 1, got {self.decimate!r}")
        if self.trim is not None and not (isinstance(self.trim, int) and self.trim >= 0):
            raise ConfigError(f"regress: trim must be an integer >= 0 samples, got {self.trim!r}")
        if self.deadzone is not None and not (isinstance(self.deadzone, (int, float)) and self.deadzone >= 0):
            raise ConfigError(f"regress: deadzone must be a velocity >= 0 (rad/s, m/s) or \"auto\", "
                              f"got {self.deadzone!r}")
        if self.stiction not in ("drop", "keep"):
            raise ConfigError(f"regress: stiction must be 'drop' or 'keep', got {self.stiction!r}")
        if self.reversal_margin is not None and not (isinstance(self.reversal_margin, int)
                                                     and not isinstance(self.reversal_margin, bool)
                                                     and self.reversal_margin >= 0):
            raise ConfigError(f"regress: reversal_margin must be an integer >= 0 samples, got {self.reversal_margin!r}")
        if (self.prefilter_order is None) != (self.prefilter_cutoff_hz is None):
            raise ConfigError("regress: prefilter needs both order and cutoff_hz (or neither)")

    def to_dict(self) -> dict:
        d: dict[str, Any] = {"filter_on": self.filter_on, "derivative": self.derivative,
                             "decimate": self.decimate, "deadzone": "auto" if self.deadzone is None else self.deadzone,
                             "stiction": self.stiction}
        if self.stiction_margin is not None:
            d["stiction_margin"] = self.stiction_margin
        if self.reversal_margin is not None:
            d["reversal_margin"] = self.reversal_margin
        d["zoh_inputs"] = self.zoh_inputs
        if self.prefilter_order is not None:
            d["prefilter"] = {"order": self.prefilter_order, "cutoff_hz": self.prefilter_cutoff_hz}
        if self.derivative_cutoff_hz is not None:
            d["derivative_cutoff_hz"] = self.derivative_cutoff_hz
        if self.trim is not None:
            d["trim"] = self.trim
        return d


@dataclass(frozen=True)
class StageConfig:
    """One identification stage (see the module docstring).

    Attributes
    ----------
    name : str
    equations : tuple of str
        Equation names of the model (``"8.2"``, ``"8.3"``); empty (default in a job file):
        every equation of the model that has one of the ``unknowns``.
    unknowns : tuple of str
        Parameters estimated here.
    known : tuple of str
        Parameters estimated by an earlier stage, moved to the right-hand side with
        their uncertainty.
    fixed : mapping of str to float
        Given values (no uncertainty), moved to the right-hand side.
    neglect : tuple of str
        Parameters whose columns are dropped in this stage (their terms assumed
        negligible in these experiments, e.g. inertia at constant low speed).
    experiments : Selection
    estimator : {"ols", "wls", "tls", "constrained", "consistent", "huber"}
        ``"consistent"``: weighted LS with the model's mass matrix ``M(q) >= 0`` on a grid
        of poses and the bounds of ``"constrained"`` (cvxpy; bounds only, by
        ``lsq_linear``, when the model declares no mass matrix); the stage result's
        ``physical`` reports the unconstrained estimate beside it.
    bounds : mapping of str to (lower, upper)
        Extra bounds for ``"constrained"`` and ``"consistent"`` (None = open).
    nominal_bounds_pct : float or None
        ``"constrained"``: bound every unknown with a ``/nominal`` value to
        ``nominal * (1 +- pct/100)``.
    repeat : bool
        Also solve each experiment alone, for statistics over repeats (poses, noise
        records).
    covariance : {"batch", "iid"}
        ``"batch"`` (default): batch-means covariance, robust to the residual
        correlation the prefilter and the model errors create (blocks of
        ``4 fs / cutoff_hz`` samples); ``"iid"``: the textbook ``s^2 (A^T A)^-1``, which
        assumes white residuals and is far too optimistic on filtered data.
    processing : Processing
    constants : mapping of str to float
        Overrides of the model constants (gear ratios...).
    """

    name: str
    equations: tuple[str, ...]
    unknowns: tuple[str, ...]
    experiments: Selection
    known: tuple[str, ...] = ()
    fixed: Mapping[str, float] = field(default_factory=dict)
    neglect: tuple[str, ...] = ()
    estimator: str = "ols"
    bounds: Mapping[str, tuple[float | None, float | None]] = field(default_factory=dict)
    nominal_bounds_pct: float | None = None
    repeat: bool = True
    covariance: Literal["batch", "iid"] = "batch"
    processing: Processing = field(default_factory=Processing)
    constants: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for k in ("equations", "unknowns", "known", "neglect"):
            object.__setattr__(self, k, tuple(getattr(self, k)))
        if self.estimator not in ESTIMATORS:
            raise ConfigError(f"regress: stage '{self.name}': estimator must be one of {', '.join(ESTIMATORS)}, "
                              f"got {self.estimator!r}")
        if not self.unknowns:
            raise ConfigError(f"regress: stage '{self.name}': lists no unknowns")
        if self.covariance not in ("batch", "iid"):
            raise ConfigError(f"regress: stage '{self.name}': covariance must be 'batch' or 'iid', "
                              f"got {self.covariance!r}")
        seen: dict[str, str] = {}
        for k in ("unknowns", "known", "neglect"):
            for p in getattr(self, k):
                if p in seen:
                    raise ConfigError(f"regress: stage '{self.name}': parameter '{p}' is both in {seen[p]} and {k}")
                seen[p] = k
        for p in self.fixed:
            if p in seen:
                raise ConfigError(f"regress: stage '{self.name}': parameter '{p}' is both in {seen[p]} and fixed")

    def equations_in(self, model: RegressorModel) -> tuple[str, ...]:
        """The stage's equations: as listed, or every equation of ``model`` with one of the unknowns."""
        if self.equations:
            return self.equations
        return tuple(e.name for e in model.equations if set(e.params) & set(self.unknowns))

    def to_dict(self) -> dict:
        d: dict[str, Any] = {"name": self.name, "equations": list(self.equations), "unknowns": list(self.unknowns)}
        if self.known:
            d["known"] = list(self.known)
        if self.fixed:
            d["fixed"] = dict(self.fixed)
        if self.neglect:
            d["neglect"] = list(self.neglect)
        d["experiments"] = self.experiments.to_dict()
        d["estimator"] = self.estimator
        if self.bounds:
            d["bounds"] = {k: list(v) for k, v in self.bounds.items()}
        if self.nominal_bounds_pct is not None:
            d["nominal_bounds_pct"] = self.nominal_bounds_pct
        d["repeat"] = self.repeat
        d["covariance"] = self.covariance
        d["processing"] = self.processing.to_dict()
        if self.constants:
            d["constants"] = dict(self.constants)
        return d


@dataclass(frozen=True)
class RegressionPlan:
    """A staged identification plan: model, stages, and optionally the data file.

    Read from a TOML file by :func:`load_job` (errors name the file, the line and the
    key, as batch job errors do) or built in code; :func:`run_job` runs it. ``Job`` is
    the deprecated name of this class.
    """

    model: str
    stages: tuple[StageConfig, ...]
    data: str | None = None
    name: str = "regress"
    source: str | None = None
    #: stage name -> ``"file:line"`` of its ``[[stage]]`` table (filled by :func:`load_job`),
    #: so that :meth:`check` names the line too
    locations: Mapping[str, str] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "stages", tuple(self.stages))
        if not self.stages:
            raise ConfigError(f"regress: job '{self.name}' has no stages")
        names = [s.name for s in self.stages]
        if len(set(names)) != len(names):
            raise ConfigError(f"regress: job '{self.name}': stage names must be unique, got {names}")

    def check(self, model: RegressorModel | None = None, *, allow_model_code: bool = False) -> RegressorModel:
        """Check the stages against the model: equations, parameters, earlier-stage knowns.

        ``allow_model_code`` lets a job name a model module outside flexid (its code runs)."""
        m = model or get_model(self.model, allow_code=allow_model_code, source=self.source)
        produced: list[str] = []
        for st in self.stages:
            loc = self.locations.get(st.name)
            where = f"regress: {loc}: stage '{st.name}'" if loc else f"regress: stage '{st.name}'"
            eqs = st.equations_in(m)
            if not eqs:
                raise ConfigError(f"{where}: no equation of model '{m.name}' has any of the unknowns "
                                  f"{', '.join(st.unknowns)} (equations: "
                                  + "; ".join(f"{q.name}: {', '.join(q.params)}" for q in m.equations) + ")")
            for e in eqs:
                if e not in [q.name for q in m.equations]:
                    raise ConfigError(f"{where}: model '{m.name}' has no equation '{e}' "
                                      f"(has: {', '.join(q.name for q in m.equations)})")
            for grp in ("unknowns", "known", "neglect"):
                for p in getattr(st, grp):
                    if p not in m.param_names:
                        raise ConfigError(f"{where}: {grp} lists '{p}', not a parameter of model '{m.name}' "
                                          f"(has: {', '.join(m.param_names)})")
            for p in st.fixed:
                if p not in m.param_names:
                    raise ConfigError(f"{where}: fixed lists '{p}', not a parameter of model '{m.name}' "
                                      f"(has: {', '.join(m.param_names)})")
            for p in st.known:
                if p not in produced:
                    raise ConfigError(f"{where}: parameter '{p}' is listed as known but no earlier stage estimates "
                                      f"it (earlier stages estimate: {', '.join(produced) or 'nothing'}); "
                                      f"use fixed = {{{p} = VALUE}} for a given value")
            covered = set(st.unknowns) | set(st.known) | set(st.fixed) | set(st.neglect)
            for e in eqs:
                eq = m.equation(e)
                miss = [p for p in eq.params if p not in covered]
                if miss:
                    raise ConfigError(f"{where}: equation '{e}' has parameter(s) {', '.join(miss)} that are neither "
                                      f"unknowns, known (earlier stage), fixed nor neglected")
            used = set().union(*(m.equation(e).params for e in eqs))
            idle = [p for p in st.unknowns if p not in used]
            if idle:
                raise ConfigError(f"{where}: unknown(s) {', '.join(idle)} appear in none of the equations "
                                  f"{', '.join(eqs)}")
            produced += [p for p in st.unknowns if p not in produced]
        return m

    def to_dict(self) -> dict:
        job: dict[str, Any] = {"name": self.name, "model": self.model}
        if self.data:
            job["data"] = self.data
        return {"job": job, "stage": [s.to_dict() for s in self.stages]}

    def to_toml(self) -> str:
        """The plan as a TOML file that :func:`load_job` reads back."""
        return _to_toml(self.to_dict())


#: deprecated name of :class:`RegressionPlan` (the batch job files have their own ``Job``)
Job = RegressionPlan


# ====================================================================== TOML
_STAGE_KEYS = {"name", "equations", "unknowns", "known", "fixed", "neglect", "experiments", "estimator", "bounds",
               "nominal_bounds_pct", "repeat", "covariance", "processing", "constants"}
_PROC_KEYS = {"prefilter", "filter_on", "derivative", "derivative_cutoff_hz", "decimate", "trim", "deadzone",
              "stiction", "stiction_margin", "reversal_margin", "zoh_inputs"}


def _processing(d: Mapping[str, Any], base: Processing, where: str) -> Processing:
    bad = sorted(set(d) - _PROC_KEYS)
    if bad:
        raise ConfigError(f"{where}: unknown processing key(s) {bad} (allowed: {', '.join(sorted(_PROC_KEYS))})")
    kw: dict[str, Any] = {}
    if "prefilter" in d:
        pf = d["prefilter"]
        if pf is False or pf == "none" or pf == {}:
            kw["prefilter_order"] = None
            kw["prefilter_cutoff_hz"] = None
        elif isinstance(pf, Mapping) and set(pf) <= {"order", "cutoff_hz"} and "cutoff_hz" in pf:
            kw["prefilter_order"] = int(pf.get("order", 2))
            kw["prefilter_cutoff_hz"] = float(pf["cutoff_hz"])
        else:
            raise ConfigError(f"{where}: prefilter must be {{order = 2, cutoff_hz = 10.0}} or false, got {pf!r}")
    for k in ("filter_on", "derivative", "derivative_cutoff_hz", "decimate", "trim", "deadzone", "stiction",
              "stiction_margin", "reversal_margin", "zoh_inputs"):
        if k in d:
            kw[k] = d[k]
    try:
        return dataclasses.replace(base, **kw)
    except ConfigError as e:
        raise ConfigError(f"{where}: {str(e).removeprefix('regress: ')}") from None


def _strs(v: Any, key: str, where: str) -> tuple[str, ...]:
    if isinstance(v, str):
        return (v,)
    if not isinstance(v, (list, tuple)) or not all(isinstance(x, str) for x in v):
        raise ConfigError(f"{where}: '{key}' must be a list of names, got {v!r}")
    return tuple(v)


def parse_job(d: Mapping[str, Any], *, source: str | None = None, text: str | None = None) -> RegressionPlan:
    """Build a :class:`RegressionPlan` from the TOML structure (``[job]``, ``[defaults]``, ``[[stage]]``).

    Parameters
    ----------
    d : mapping
        The parsed TOML.
    source : str, optional
        File name for the messages and the base of a relative ``data`` path.
    text : str, optional
        The file's text: errors then name the line of the offending key
        (``plan.toml:12: stage 2 'inertia': ...``) with the batch parser's checker
        (:class:`flexid.data.tomlcheck.TomlChecker`); :func:`load_job` passes it.

    Raises
    ------
    ConfigError
        An unknown key (with the allowed ones), a missing key, a value of the wrong type.
    """
    src = source or "<job>"
    chk = TomlChecker(src, text) if text is not None else None

    def at(*path: Any) -> str:
        return chk.where(path) if chk is not None else src

    bad = sorted(set(d) - {"job", "defaults", "stage"})
    if bad:
        raise ConfigError(f"{at(bad[0])}: unknown top-level key(s) {bad} (allowed: job, defaults, stage)")
    job = d.get("job", {})
    if "model" not in job:
        raise ConfigError(f"{at('job')}: [job] needs 'model' (e.g. model = \"two-link-flexible-joint\")")
    badj = sorted(set(job) - {"name", "model", "data"})
    if badj:
        raise ConfigError(f"{at('job', badj[0])}: unknown [job] key(s) {badj} (allowed: name, model, data)")
    dflt = d.get("defaults", {})
    base = _processing(dflt, Processing(), f"{at('defaults', *sorted(set(dflt) - _PROC_KEYS)[:1])}: [defaults]")
    stages = []
    raw = d.get("stage", [])
    if not isinstance(raw, list) or not raw:
        raise ConfigError(f"{at('stage')}: no [[stage]] tables")
    for i, s in enumerate(raw):
        label = f"stage {i + 1}" + (f" '{s['name']}'" if "name" in s else "")
        where = f"{at('stage', i)}: {label}"
        badk = sorted(set(s) - _STAGE_KEYS)
        if badk:
            raise ConfigError(f"{at('stage', i, badk[0])}: {label}: unknown key(s) {badk} "
                              f"(allowed: {', '.join(sorted(_STAGE_KEYS))})")
        if "name" not in s:
            raise ConfigError(f"{where}: needs a 'name'")
        ex = s.get("experiments")
        if ex is None:
            raise ConfigError(f"{where}: needs 'experiments' (names = [...] or kind = ... with attributes)")
        ex_where = f"{at('stage', i, 'experiments')}: {label}"
        if isinstance(ex, (list, str)):
            sel = Selection(names=_strs(ex, "experiments", ex_where))
        elif isinstance(ex, Mapping):
            ex = dict(ex)
            names = _strs(ex.pop("names"), "experiments.names", ex_where) if "names" in ex else ()
            kind = ex.pop("kind", None)
            sel = Selection(names=names, kind=kind, attrs=ex)
        else:
            raise ConfigError(f"{ex_where}: 'experiments' must be a list of names or a table, got {ex!r}")
        fixed = s.get("fixed", {})
        if not isinstance(fixed, Mapping) or not all(isinstance(v, (int, float)) for v in fixed.values()):
            raise ConfigError(f"{at('stage', i, 'fixed')}: {label}: 'fixed' must be a table of numbers, got {fixed!r}")
        bounds = {}
        for k, v in dict(s.get("bounds", {})).items():
            if not (isinstance(v, list) and len(v) == 2):
                raise ConfigError(f"{at('stage', i, 'bounds', k)}: {label}: bounds.{k} must be [lower, upper] "
                                  f"(use \"none\" for open), got {v!r}")
            bounds[k] = tuple(None if x in ("none", None) else float(x) for x in v)
        proc = s.get("processing", {})
        try:
            stages.append(StageConfig(
                name=str(s["name"]), equations=_strs(s.get("equations", []), "equations", where),
                unknowns=_strs(s.get("unknowns", []), "unknowns", where),
                known=_strs(s.get("known", []), "known", where), fixed={k: float(v) for k, v in fixed.items()},
                neglect=_strs(s.get("neglect", []), "neglect", where), experiments=sel,
                estimator=str(s.get("estimator", "ols")), bounds=bounds,
                nominal_bounds_pct=s.get("nominal_bounds_pct"), repeat=bool(s.get("repeat", True)),
                covariance=str(s.get("covariance", "batch")),
                processing=_processing(proc, base, f"{at('stage', i, 'processing')}: {label}"),
                constants={k: float(v) for k, v in dict(s.get("constants", {})).items()}))
        except ConfigError as e:
            msg = str(e).removeprefix("regress: ")
            raise ConfigError(msg if msg.startswith(src) else f"{at('stage', i)}: {msg}") from None
    data = job.get("data")
    if data and source and not os.path.isabs(data):
        data = str((Path(source).parent / data))
    locations = {st.name: at("stage", i) for i, st in enumerate(stages)} if chk is not None else {}
    return RegressionPlan(model=str(job["model"]), stages=tuple(stages), data=data,
                          name=str(job.get("name", "regress")), source=source, locations=locations)


def load_job(path: str | os.PathLike) -> RegressionPlan:
    """Read a TOML regression plan; syntax errors carry the TOML line and column, and
    every other error the line of the offending key (``plan.toml:12: ...``)."""
    from flexid.data.io import read_toml

    text, d = read_toml(path, "regression job file")
    return parse_job(d, source=str(path), text=text)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    if v is None:
        return '"none"'
    raise ConfigError(f"regress: cannot write {v!r} to TOML")


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else _toml_value(k)


def _to_toml(d: Mapping[str, Any]) -> str:
    lines = ["[job]"] + [f"{_key(k)} = {_toml_value(v)}" for k, v in d["job"].items()]
    for s in d["stage"]:
        lines += ["", "[[stage]]"] + [f"{_key(k)} = {_toml_value(v)}" for k, v in s.items()]
    return "\n".join(lines) + "\n"


# ====================================================================== regressor
@dataclass(frozen=True, eq=False)
class Regressor:
    """Stacked equations of one or more experiments.

    Attributes
    ----------
    A : ndarray, shape (n, p)
        Columns in the order of ``names``.
    b : ndarray, shape (n,)
        Right-hand side (torques and known constant terms).
    names : tuple of str
    groups : ndarray of int, shape (n,)
        Index into ``equations`` of each row.
    equations : tuple of str
    experiment_index : ndarray of int, shape (n,)
        Index into ``experiments`` of each row.
    experiments : tuple of str
    rows : tuple of dict
        One record per experiment and equation: ``samples`` recorded, rows removed by
        each rule (``trim``, ``decimate``, ``stiction``), ``kept``, the ``deadzone`` used
        per signal whose sign enters the equation and the ``stiction_margin`` [samples].
    sample : ndarray of int, shape (n,), optional
        Index of each row's sample in its experiment (rows of different equations at
        the same instant share it; the batch covariance groups rows by time with it).
    """

    A: np.ndarray
    b: np.ndarray
    names: tuple[str, ...]
    groups: np.ndarray
    equations: tuple[str, ...]
    experiment_index: np.ndarray
    experiments: tuple[str, ...]
    rows: tuple[Mapping[str, Any], ...] = ()
    sample: np.ndarray | None = None

    def take(self, mask: np.ndarray) -> "Regressor":
        return Regressor(self.A[mask], self.b[mask], self.names, self.groups[mask], self.equations,
                         self.experiment_index[mask], self.experiments, self.rows,
                         None if self.sample is None else self.sample[mask])

    @staticmethod
    def stack(parts: Sequence["Regressor"]) -> "Regressor":
        exps: list[str] = []
        idx = []
        for r in parts:
            off = len(exps)
            exps += list(r.experiments)
            idx.append(r.experiment_index + off)
        if len(parts) == 1:
            return parts[0]
        A = np.concatenate([r.A.T for r in parts], axis=1).T  # Fortran order, like build_regressor's
        return Regressor(A, np.concatenate([r.b for r in parts]),
                         parts[0].names, np.concatenate([r.groups for r in parts]), parts[0].equations,
                         np.concatenate(idx), tuple(exps), tuple(x for r in parts for x in r.rows),
                         None if any(r.sample is None for r in parts) else np.concatenate([r.sample for r in parts]))


def _is_input(sig: Any) -> bool:
    """A signal the regressor uses as is (not differentiated; ZOH-aligned): ``role = "input"``.

    Without a role (recordings of flexid's simulator), a quantity torque/current/force or a
    name ``torque*``; ``role = "output"`` is a measured motion."""
    if sig.role is not None:
        return sig.role == "input"
    return (sig.quantity or "") in _NON_DIFF or sig.name.startswith("torque")


def _signal_values(exp: Experiment, model: RegressorModel, needed: Sequence[str], stage: str
                   ) -> tuple[dict[str, np.ndarray], set[str]]:
    """Recorded and derived signals; returns values and the names that are not differentiated."""
    raw: dict[str, np.ndarray] = {}
    nodiff: set[str] = set()

    def get(nm: str) -> np.ndarray:
        if nm in raw:
            return raw[nm]
        if nm in exp.signals:
            sig = exp.signals[nm]
            raw[nm] = np.asarray(sig.values, float)
            if _is_input(sig):
                nodiff.add(nm)
            return raw[nm]
        if nm in model.derived:
            srcs, fn = model.derived[nm]
            miss = [s for s in srcs if s not in exp.signals]
            if not miss:
                raw[nm] = np.asarray(fn(*[get(s) for s in srcs]), float)
                return raw[nm]
            raise NotFoundError(f"regress: stage '{stage}': experiment '{exp.name}' has no signal "
                                f"'{nm}' (derived from {', '.join(srcs)}; missing {', '.join(miss)}) "
                                f"(has: {', '.join(exp.signals)})")
        raise NotFoundError(f"regress: stage '{stage}': experiment '{exp.name}' has no signal '{nm}' "
                            f"(has: {', '.join(exp.signals)})")

    for nm in needed:
        get(nm)
    return raw, nodiff


def build_regressor(experiment: Experiment, model: RegressorModel, equations: Sequence[str],
                    names: Sequence[str], *, processing: Processing | None = None,
                    constants: Mapping[str, float] | None = None, stage: str = "regress") -> Regressor:
    """Regressor columns of ``equations`` on one experiment (public; used by every stage).

    Parameters
    ----------
    experiment : Experiment
        Needs a sample rate and the equations' signals (``model.derived`` ones may be
        computed from others).
    model : RegressorModel
    equations : sequence of str
    names : sequence of str
        Parameters, i.e. the column order; parameters not in an equation get zeros,
        equation parameters not listed are dropped.
    processing : Processing, optional
    constants : mapping, optional
        Overrides of ``model.constants``.

    Returns
    -------
    Regressor
        Rows ordered equation by equation; filter edges trimmed, decimated.
    """
    pr = processing or Processing()
    fs = experiment.sample_rate
    if not fs:
        raise ConfigError(f"regress: stage '{stage}': experiment '{experiment.name}' has no sample rate "
                          f"(kind {experiment.kind}); regressor stages need time series")
    eqs = [model.equation(e) for e in equations]
    needed: list[str] = []
    for e in eqs:
        needed += [s for s in e.signals if s not in needed]
    raw, nodiff = _signal_values(experiment, model, needed, stage)
    n = experiment.n_samples
    filt = butterworth(pr.prefilter_order, pr.prefilter_cutoff_hz, fs) if pr.prefilter_order else None
    keys = list(raw)
    if pr.zoh_inputs:
        for k in nodiff:
            raw[k] = zoh_align(raw[k], pr.derivative)
    if filt is not None and pr.filter_on == "signals":
        X = filt.apply(np.vstack([raw[k] for k in keys]), zero_phase=True, axis=-1)
        x = {k: X[i] for i, k in enumerate(keys)}
    else:
        x = dict(raw)
    dk = [k for k in keys if k not in nodiff]
    v: dict[str, np.ndarray] = {}
    a: dict[str, np.ndarray] = {}
    sig_v: dict[str, float] = {}  # the smoother's own velocity noise level (kalman)
    if dk:
        opts = {"cutoff_hz": pr.derivative_cutoff_hz} if pr.derivative == "filtered" else {}
        if pr.derivative == "kalman":
            opts = {"resolution": [getattr(experiment.signals.get(k), "resolution", None) for k in dk]}
        D = derivatives(np.vstack([x[k] for k in dk]), fs, method=pr.derivative, **opts)
        for i, k in enumerate(dk):
            v[k], a[k] = D.velocity[i], D.acceleration[i]
            if D.velocity_variance is not None:
                sig_v[k] = math.sqrt(float(np.median(D.velocity_variance[i])))
    const = dict(model.constants)
    const.update(constants or {})
    if pr.deadzone is None:
        gain = _derivative_gain(pr, fs, filt) if v and len(sig_v) < len(v) else 0.0
        dzs = {k: velocity_deadzone(x[k], v[k], gain, sigma_v=sig_v.get(k)) for k in v}
    else:
        dzs = {k: float(pr.deadzone) for k in v}
    kin = Kinematics(x, v, a, dzs, const, experiment.name)
    names = list(names)
    p = len(names)
    # per equation: {row index: column}, row p = right-hand side; zero columns are not stored
    rows: list[dict[int, np.ndarray]] = []
    signs = []
    for e in eqs:
        kin.sign_used = []
        cols, r = e.build(kin)
        check_columns(model, e, cols, n)
        d = {j: np.asarray(cols[nm], float) for j, nm in enumerate(names) if nm in cols}
        if np.ndim(r) or float(r) != 0.0:
            d[p] = np.broadcast_to(np.asarray(r, float), (n,))
        rows.append(d)
        signs.append(list(kin.sign_used))
    if filt is not None and pr.filter_on == "columns":
        # parallel filtering: every non-zero column and the right-hand side, in one pass
        idx = [(i, j) for i, d in enumerate(rows) for j in d]
        if idx:
            Y = filt.apply(np.vstack([rows[i][j] for i, j in idx]), zero_phase=True, axis=-1)
            for k, (i, j) in enumerate(idx):
                rows[i][j] = Y[k]
    trim = pr.trim
    if trim is None:
        trim = (filt.edge_samples() if filt is not None else 0) + 12
    base = np.zeros(n, bool)
    base[trim:n - trim:pr.decimate] = True
    if not base.any():
        raise ConfigError(f"regress: stage '{stage}': experiment '{experiment.name}' has {n} samples, fewer than "
                          f"the {2 * trim} trimmed at the filter edges")
    marg = pr.stiction_margin
    if marg is None:
        marg = int(math.ceil(fs / pr.prefilter_cutoff_hz)) if filt is not None else 3
    keeps, n_rev = [], []
    for i, e in enumerate(eqs):
        keep = base
        n_rev.append(0)
        if pr.stiction == "drop" and signs[i]:
            # rows where an axis whose friction sign enters this equation sticks: the friction
            # torque there is anything up to the Coulomb level, not F sgn(v)
            stuck = np.zeros(n, bool)
            for nm in signs[i]:
                stuck |= np.abs(v[nm]) <= dzs[nm]
            if stuck.any() and marg > 0:
                stuck = np.convolve(stuck.astype(float), np.ones(2 * marg + 1), mode="same") > 0.5
            keep = base & ~stuck
            if pr.reversal_margin is not None:
                # a reversal between two samples outside the dead zone: the friction steps by 2 F
                rev = np.zeros(n, bool)
                for nm in signs[i]:
                    sv = np.where(v[nm] > dzs[nm], 1, np.where(v[nm] < -dzs[nm], -1, 0))
                    r = (sv[1:] * sv[:-1]) < 0
                    rev[1:] |= r
                    rev[:-1] |= r
                if rev.any() and pr.reversal_margin > 0:
                    rev = np.convolve(rev.astype(float), np.ones(2 * pr.reversal_margin + 1), mode="same") > 0.5
                n_rev[i] = int(np.count_nonzero(keep & rev))
                keep = keep & ~rev
        keeps.append(keep)
    counts = [int(k.sum()) for k in keeps]
    n_trim = n - len(range(trim, max(n - trim, trim)))
    n_base = int(base.sum())
    info = tuple({"experiment": experiment.name, "equation": e.name, "samples": n, "trim": n_trim,
                  "decimate": n - n_trim - n_base, "stiction": n_base - counts[i] - n_rev[i], "reversal": n_rev[i], "kept": counts[i],
                  "deadzone": {nm: dzs[nm] for nm in signs[i]}, "stiction_margin": marg,
                  "reversal_margin": pr.reversal_margin}
                 for i, e in enumerate(eqs))
    R = np.zeros((p + 1, sum(counts)))  # C order: R[:p].T is the Fortran-ordered regressor
    off = 0
    for i, d in enumerate(rows):
        sl = slice(off, off + counts[i])
        for j, col in d.items():
            R[j, sl] = col[keeps[i]]
        off += counts[i]
    A = R[:p].T
    b = R[p]
    groups = np.repeat(np.arange(len(eqs)), counts)
    sample = np.concatenate([np.flatnonzero(k) for k in keeps])
    return Regressor(A, b, tuple(names), groups, tuple(equations), np.zeros(len(b), int), (experiment.name,), info,
                     sample)


def zoh_align(u: np.ndarray, derivative: str = "central") -> np.ndarray:
    """The zero-order-hold input that goes with the accelerations a ``derivative`` estimates.

    Parameters
    ----------
    u : ndarray, shape (N,)
        Input samples, ``u[k]`` held on ``[t_k, t_k+1)`` [N*m, A, N].
    derivative : str
        The stage's derivative method (:class:`Processing`).

    Returns
    -------
    ndarray, shape (N,)
        ``(u[k-1] + u[k]) / 2`` (the first sample kept): exact for central second
        differences, since ``p[k+1] - 2 p[k] + p[k-1] = h^2 (a[k-1] + a[k]) / 2`` when the
        acceleration is held. ``"kalman"``: the smoother estimates the second derivative of
        the band-limited interpolant of the positions, whose response is the central
        difference's divided by ``sinc^2(omega h / 2)`` (``sinc x = sin x / x``); the
        averaged input is divided by the same factor (an FFT of the record with its
        least-squares line removed, the line added back: 1.034 at fs/10, 1.08 at 0.15 fs).
        Without it the input is too small by ``(omega h)^2 / 12``, which biases inertias
        by -1 to -4 % at 100 Hz on a 20 Hz excitation.
    """
    u = np.asarray(u, float)
    avg = np.concatenate([u[:1], 0.5 * (u[1:] + u[:-1])])
    if derivative != "kalman" or len(avg) < 8:
        return avg
    n = len(avg)
    k = np.arange(n) - 0.5 * (n - 1)
    slope = float(k @ avg) / float(k @ k)
    line = avg.mean() + slope * k
    x = np.pi * np.fft.rfftfreq(n)  # omega h / 2
    gain = np.ones_like(x)
    gain[1:] = (x[1:] / np.sin(x[1:])) ** 2
    return np.fft.irfft(np.fft.rfft(avg - line) * gain, n) + line


def velocity_deadzone(x: np.ndarray, v: np.ndarray, gain: float, *, sigma_v: float | None = None) -> float:
    """The default velocity dead zone of ``sgn(v)``: ``3 sigma_v``, within ``[0.1 %, 2 %]`` of ``v99``.

    Parameters
    ----------
    x : ndarray, shape (N,)
        The position the velocity is computed from [rad, m, ...].
    v : ndarray, shape (N,)
        Its velocity estimate [rad/s, m/s, ...].
    gain : float
        Noise gain of the differentiator (and prefilter) from ``x`` to ``v``: the RMS of
        ``v`` for unit white noise on ``x`` [1/s].
    sigma_v : float, optional
        The velocity's noise level when the differentiator reports it (the Kalman
        smoother: the square root of the median of its velocity variances) [units of
        ``v``]; then ``gain`` is not used.

    Returns
    -------
    float
        In the units of ``v``: ``3 sigma_v`` clipped. ``sigma_v`` as given, else ``gain sigma_x`` with the position noise level
        ``sigma_x = 1.4826 MAD(diff^3 x) / sqrt 20`` (third differences remove a motion
        that is smooth at the sample rate; they keep noise and quantisation). ``v99`` is
        the 99th percentile of ``|v|``: the floor covers noise-free records, the cap
        records whose motion is as rough as noise at the sample rate (random excitation),
        which would otherwise lose most rows.
    """
    x = np.asarray(x, float)
    v = np.asarray(v, float)
    if x.size < 8:
        return 0.0
    if sigma_v is None:
        d3 = np.diff(x, 3)
        sigma_v = gain * 1.4826 * float(np.median(np.abs(d3 - np.median(d3)))) / math.sqrt(20.0)
    v99 = float(np.percentile(np.abs(v), 99))
    return float(np.clip(3.0 * sigma_v, DEADZONE_RANGE[0] * v99, DEADZONE_RANGE[1] * v99))


#: the automatic dead zone lies within these fractions of the 99th percentile of |v|
DEADZONE_RANGE = (0.03, 0.05)


def _derivative_gain(pr: Processing, fs: float, filt: Any) -> float:
    """RMS of the velocity for unit white noise on the position (impulse response norm) [1/s]."""
    half = 64 + (filt.edge_samples() if filt is not None else 0)
    imp = np.zeros(2 * half + 1)
    imp[half] = 1.0
    if filt is not None and pr.filter_on == "signals":
        imp = filt.apply(imp, zero_phase=True, axis=-1)
    opts = {"cutoff_hz": pr.derivative_cutoff_hz} if pr.derivative == "filtered" else {}
    h = derivatives(imp[None], fs, method=pr.derivative, **opts).velocity[0]
    return float(np.sqrt(np.sum(h[16:-16] ** 2)))


# ====================================================================== results
@dataclass(frozen=True, eq=False)
class StageResult:
    """What one stage produced (typed; :meth:`to_result` gives the shared Result shape).

    Attributes
    ----------
    config : StageConfig
    names, units : tuple of str
        The stage's unknowns.
    values, stderr : ndarray, shape (p,)
    covariance : ndarray, shape (p, p)
        Includes the propagated covariance of the ``known`` parameters.
    known : mapping of str to (value, stderr)
        Values moved to the right-hand side (from earlier stages or ``fixed``).
    experiments : tuple of str
    n_samples : int
        Rows of the stacked regressor.
    condition_number : float
        Of the regressor of the unknowns as it is, ``sigma_max / sigma_min`` (the usual
        convention; depends on the units of the parameters).
    identifiability : IdentifiabilityReport
    residual_rms : mapping of str to float
        Per equation [N*m].
    fit_pct : mapping of str to float
        Per equation, ``100 (1 - ||b - A theta|| / ||b - mean b||)``.
    residual_stats : mapping of str to mapping
        Per equation, the residual ``b - A theta`` of the rows used (after filtering,
        trimming and decimation) as ``mean``, ``std`` and ``mean_abs`` [N*m], and under
        ``"*"`` the same pooled over the stage's equations (Farah 2.4.2 quotes the mean
        and standard deviation of the torque error over both motors).
    repeats : tuple of (str, ndarray)
        Estimates per experiment (when ``repeat`` and several experiments).
    warnings : tuple of str
    arrays : mapping of str to ndarray
        Measured (``<eq>:measured``) and reconstructed (``<eq>:reconstructed``)
        right-hand side of the first experiment.
    inputs : tuple of InputRef
    condition_number_scaled : float
        Of the column-scaled regressor (unit-free; the rank decision uses it).
    rows : tuple of dict
        :attr:`Regressor.rows`: per experiment and equation, the rows each rule removed
        and the dead zones used.
    rows_removed : dict
        Totals of ``rows`` with ``trim_pct`` (of the samples) and ``stiction_pct`` (of
        the rows left after trimming and decimation).
    sample_rates_hz : tuple of float
        The sample rates of the stage's experiments [Hz] (issue 18: every result says the
        rate its derivatives were taken at).
    known_sensitivity : ndarray, shape (p, len(config.known))
        ``G``: the estimate moves by ``-G d`` when the ``known`` values (from earlier
        stages) move by ``d``; :func:`run_job` carries the cross-covariances with it.
    physical : dict
        ``estimator = "consistent"``: ``unconstrained`` (the weighted estimate without
        constraints, by name), ``constraint`` (text), ``poses`` (grid size),
        ``min_eig_unconstrained`` / ``min_eig`` (smallest eigenvalue of ``M(q)`` over the
        grid [kg m^2], ``< 0``: not physically consistent) with the pose where it is,
        ``consistent_unconstrained``, ``violated_unconstrained`` (bounds the unconstrained
        estimate breaks), ``active`` (constraints active at the estimate); empty otherwise.
    influence : Influence or None
        Each row's share of the estimation error behind the batch covariance (None with
        the iid one); :func:`run_job` correlates stages on the same records through it.
    """

    config: StageConfig
    names: tuple[str, ...]
    units: tuple[str, ...]
    values: np.ndarray
    stderr: np.ndarray
    covariance: np.ndarray
    known: Mapping[str, tuple[float, float]]
    experiments: tuple[str, ...]
    n_samples: int
    condition_number: float
    identifiability: IdentifiabilityReport
    residual_rms: Mapping[str, float]
    fit_pct: Mapping[str, float]
    repeats: tuple[tuple[str, np.ndarray], ...] = ()
    warnings: tuple[str, ...] = ()
    arrays: Mapping[str, np.ndarray] = field(default_factory=dict)
    inputs: tuple[InputRef, ...] = ()
    condition_number_scaled: float = float("nan")
    rows: tuple[Mapping[str, Any], ...] = ()
    rows_removed: Mapping[str, Any] = field(default_factory=dict)
    sample_rates_hz: tuple[float, ...] = ()
    residual_stats: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    known_sensitivity: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    physical: Mapping[str, Any] = field(default_factory=dict)
    influence: Influence | None = None

    def value(self, name: str) -> float:
        return float(self.values[self.names.index(name)])

    def repeat_table(self) -> Table | None:
        if len(self.repeats) < 2:
            return None
        V = np.array([r[1] for r in self.repeats])
        rows = []
        for j, nm in enumerate(self.names):
            mu, sd = float(V[:, j].mean()), float(V[:, j].std(ddof=1))
            rows.append((self.config.name, nm, self.units[j], len(V), mu, sd,
                         abs(sd / mu) * 100 if mu else None, float(V[:, j].min()), float(V[:, j].max())))
        return Table(("stage", "parameter", "units", "n", "mean", "std", "deviation_pct", "min", "max"), rows)

    def to_result(self) -> Result:
        rel = {n: (abs(s / v) * 100 if v else None) for n, v, s in zip(self.names, self.values, self.stderr)}
        tables = {}
        rt = self.repeat_table()
        if rt is not None:
            tables["repeats"] = rt
        if self.repeats:
            tables["per_experiment"] = Table(("experiment",) + self.names,
                                             [(e,) + tuple(float(x) for x in v) for e, v in self.repeats])
        return RegressionStageResult(method="regress.stage", names=self.names, values=self.values, units=self.units,
                      covariance=self.covariance, settings=self.config.to_dict(), inputs=self.inputs,
                      fit={**{f"fit_pct:{k}": v for k, v in self.fit_pct.items()},
                           **{(f"residual_{q}" if k == "*" else f"residual_{q}:{k}"): v
                              for k, st in self.residual_stats.items() for q, v in st.items()}},
                      diagnostics=RegressionStageDiagnostics(
                          condition_number=self.condition_number, condition_number_scaled=self.condition_number_scaled,
                          rank=self.identifiability.rank, rows_removed=dict(self.rows_removed),
                          rows_removed_stiction_pct=self.rows_removed.get("stiction_pct"),
                          rows_removed_reversal_pct=self.rows_removed.get("reversal_pct"),
                          deadzone=_deadzones(self.rows), n_samples=self.n_samples,
                          experiments=list(self.experiments), sample_rates_hz=list(self.sample_rates_hz),
                          derivative=self.config.processing.derivative, residual_rms=dict(self.residual_rms),
                          rel_std_pct=rel, identifiability=self.identifiability.to_dict(),
                          known={k: {"value": v, "stderr": s} for k, (v, s) in self.known.items()},
                          physical=dict(self.physical) if self.physical else ABSENT),
                      warnings=self.warnings, tables=tables, arrays=dict(self.arrays), name=self.config.name)


def _stage_line(r: StageResult) -> str:
    """One summary line per stage: condition numbers (both, labelled) and the rows each rule removed."""
    x = r.rows_removed
    return (f"condition number {r.condition_number:.3g} (unscaled), {r.condition_number_scaled:.3g} "
            f"(column-scaled); rows kept {x.get('kept')} of {x.get('samples')} (trim -{x.get('trim')}, "
            f"decimate -{x.get('decimate')}, stiction -{x.get('stiction')} = {x.get('stiction_pct', 0.0):.1f} %, reversal -{x.get('reversal', 0)}; "
            f"{_dz_text(r.rows)})" + (f"; {_physical_text(r.physical)}" if r.physical else ""))


def _physical_text(ph: Mapping[str, Any]) -> str:
    if "min_eig" not in ph:
        return (f"{ph['constraint']}; unconstrained breaks {', '.join(ph['violated_unconstrained']) or 'none'}, "
                f"active: {', '.join(ph['active']) or 'none'}")
    return (f"{ph['constraint']}: min eig {ph['min_eig_unconstrained']:.3g} unconstrained "
            f"({'consistent' if ph['consistent_unconstrained'] else 'NOT physically consistent'}), "
            f"{ph['min_eig']:.3g} constrained, active: {', '.join(ph['active']) or 'none'}")


def _physical(sol: Solution, cfg: StageConfig, lmi: Any, lo: Mapping[str, float],
              hi: Mapping[str, float]) -> dict[str, Any]:
    """The ``physical`` entry of a ``"consistent"`` stage (see :class:`StageResult`)."""
    names = list(cfg.unknowns)
    tu = sol.theta_unconstrained if sol.theta_unconstrained is not None else sol.theta
    viol = [n for j, n in enumerate(names) if (lo.get(n) is not None and tu[j] < lo[n])
            or (hi.get(n) is not None and tu[j] > hi[n])]
    out: dict[str, Any] = {"unconstrained": {n: float(v) for n, v in zip(names, tu)},
                           "violated_unconstrained": viol, "active": list(sol.active_bounds)}
    if lmi is None:
        out["constraint"] = "bounds only (the model declares no mass matrix, or no unknown enters it): lsq_linear"
        return out
    e_u, q_u = lmi.min_eig(tu)
    e_c, q_c = lmi.min_eig(sol.theta)
    out.update(constraint=f"M(q) >= 0 at {len(lmi.poses)} poses of {', '.join(lmi.poses[0]) or 'none'} "
                          f"in [-pi, pi] rad", poses=len(lmi.poses), min_eig_unconstrained=e_u,
               min_eig_pose_unconstrained=q_u, min_eig=e_c, min_eig_pose=q_c,
               consistent_unconstrained=bool(e_u >= 0 and not viol), solver=sol.physical.solver)
    return out


def _deadzones(rows: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    for r in rows:
        out.setdefault(r["experiment"], {}).update(r["deadzone"])
    return out


@dataclass(frozen=True, repr=False)
class RegressionStageDiagnostics(Diagnostics):
    """The diagnostics of one regression stage (method ``"regress.stage"``), stored under these keys."""

    condition_number: float = diagnostic("Condition number of the stage's regressor as it is, sigma_max / "
                                         "sigma_min (depends on the parameters' units) [1].")
    condition_number_scaled: float = diagnostic("Condition number of the column-scaled regressor (the rank "
                                                "decision's) [1].")
    rank: int = diagnostic("Numerical rank of the regressor of the unknowns [1].")
    rows_removed: dict = diagnostic("Rows: samples, kept and removed by each rule (trim, decimate, stiction, "
                                    "reversal) [rows], with trim_pct, stiction_pct and reversal_pct [%].")
    rows_removed_stiction_pct: float | None = diagnostic("Share of the rows the stiction rule removed [%].")
    rows_removed_reversal_pct: float | None = diagnostic("Share of the rows the reversal margin removed [%].")
    deadzone: dict = diagnostic("{experiment: {signal: dead zone}} of the stiction rule [signal units].")
    n_samples: int = diagnostic("Rows of the stacked regressor [count].")
    experiments: list = diagnostic("The experiments the stage used.")
    sample_rates_hz: list = diagnostic("Sample rate of each experiment, the rate of its derivatives [Hz].")
    derivative: str = diagnostic("How velocities and accelerations were differentiated (processing.derivative).")
    residual_rms: dict = diagnostic("{equation: RMS residual} [equation units].")
    rel_std_pct: dict = diagnostic("{parameter: standard error / |value|} [%] (None at a zero value).")
    identifiability: dict = diagnostic("Rank, null space and unidentifiable combinations of the regressor.")
    known: dict = diagnostic("{parameter: {value, stderr}} moved to the right-hand side (earlier stages, "
                             "fixed) [parameter units].")
    physical: dict = diagnostic("The physical-consistency constraint and its outcome (estimator 'consistent').")


@dataclass(frozen=True, eq=False, repr=False)
class RegressionStageResult(Result):
    """One stage of a :class:`RegressionResult` in the shared Result shape (method
    ``"regress.stage"``, :meth:`StageResult.to_result`)."""

    diagnostics_type = RegressionStageDiagnostics

    def how(self) -> str:
        """``"400 Hz, derivative central"``: the rates and the derivative the stage used."""
        d = self.diagnostics
        if not d.sample_rates_hz:
            return ""
        return f"{', '.join(f'{float(x):g}' for x in d.sample_rates_hz)} Hz, derivative {d.derivative or '?'}"


@dataclass(frozen=True, repr=False)
class RegressionDiagnostics(Diagnostics):
    """The diagnostics of a staged regression (method ``"regress"``), stored under these keys:
    each stage's condition numbers, rows removed and dead zones by stage name, and one
    summary line per stage (``"stage <name>"``)."""

    condition_number_by_stage: dict = diagnostic("{stage: condition number of its regressor as it is} [1].",
                                                 key="condition_number")
    condition_number_scaled_by_stage: dict = diagnostic("{stage: condition number of its column-scaled "
                                                        "regressor} [1].", key="condition_number_scaled")
    rows_removed_by_stage: dict = diagnostic("{stage: rows kept and removed by each rule} (see the stages') "
                                             "[rows, %].", key="rows_removed")
    deadzone_by_stage: dict = diagnostic("{stage: {experiment: {signal: dead zone}}} [signal units].",
                                         key="deadzone")
    n_stages: int = diagnostic("Stages run [count].")
    stage_lines: dict = diagnostic("{stage: its condition numbers and rows removed, in words}.", prefix="stage ")


@dataclass(frozen=True, eq=False, repr=False)
class RegressionValidationResult(Result):
    """Result of :func:`validate_parameters` (method ``"regress.validation"``): ``fit`` the
    relative errors, the table ``validation``; no diagnostics (:class:`~flexid.results.NoDiagnostics`)."""

    diagnostics_type = NoDiagnostics


@dataclass(frozen=True, eq=False, repr=False)
class RegressionResult(Result):
    """The result of :func:`run_job`: a :class:`Result` plus the typed stage results."""

    stage_results: tuple[StageResult, ...] = ()

    diagnostics_type = RegressionDiagnostics
    stage_class = RegressionStageResult


def _bounds(cfg: StageConfig, model: RegressorModel, nominal: Mapping[str, float]
            ) -> tuple[dict[str, float], dict[str, float]]:
    lo: dict[str, float] = {}
    hi: dict[str, float] = {}
    for p in cfg.unknowns:
        lb = model.param(p).lower
        if lb is not None:
            lo[p] = lb
        if cfg.nominal_bounds_pct is not None and p in nominal:
            nv = nominal[p]
            a, b = sorted((nv * (1 - cfg.nominal_bounds_pct / 100), nv * (1 + cfg.nominal_bounds_pct / 100)))
            lo[p] = max(lo.get(p, -math.inf), a)
            hi[p] = b
        if p in cfg.bounds:
            l2, h2 = cfg.bounds[p]
            if l2 is not None:
                lo[p] = l2
            if h2 is not None:
                hi[p] = h2
    return lo, hi


@dataclass(frozen=True)
class Influence:
    """Each row's share of a stage's estimation error, for the batch-means covariance.

    ``theta_hat - theta ~ sum_t psi_t`` with ``psi_t = (A^T W A)^-1 a_t w_t^2 r_t``
    (the row's regressor ``a_t``, weight ``w_t``, residual ``r_t``). Rows are summed over
    blocks of ``block`` samples of each experiment (every equation's rows at the same
    instants together); the stage's covariance is the sum of the block sums' outer
    products, and two stages on the same records are correlated through the blocks they
    share (:func:`run_job`).

    Attributes
    ----------
    experiments : tuple of str
        Experiment names.
    experiment_index : ndarray of int, shape (n,)
        Index into ``experiments`` of each row.
    sample : ndarray of int, shape (n,)
        The row's sample in its experiment.
    psi : ndarray, shape (n, p)
        ``psi_t`` [units of the parameters].
    block : int
        Block length [samples].
    """

    experiments: tuple[str, ...]
    experiment_index: np.ndarray
    sample: np.ndarray
    psi: np.ndarray
    block: int

    def blocks(self, block: int | None = None) -> tuple[dict[tuple[str, int], int], np.ndarray]:
        """Block sums: ``({(experiment, block number): row of sums}, sums (n_blocks, p))``."""
        L = int(block or self.block)
        width = int(self.sample.max(initial=0)) // L + 2
        key = self.experiment_index.astype(np.int64) * width + self.sample // L
        u, inv = np.unique(key, return_inverse=True)
        sums = np.zeros((len(u), self.psi.shape[1]))
        np.add.at(sums, inv.ravel(), self.psi)
        index = {(self.experiments[int(k // width)], int(k % width)): i for i, k in enumerate(u)}
        return index, sums

    def bartlett(self, lags: int | None = None) -> np.ndarray:
        """``sum_|l|<L (1 - |l|/L) sum_t psi_t psi_(t+l)^T`` within each experiment
        (Newey-West, a Bartlett window of ``L = lags`` samples, default ``block``; positive
        semidefinite), divided by ``1 - b + b^2 / 3``, ``b = L / T`` (``T`` the
        experiment's span of rows): the expectation of the Bartlett sum of residuals on
        a record not much longer than the window (Kiefer and Vogelsang 2005, fixed-b); for
        the stages too short for ten blocks (run-downs)."""
        L = int(lags or self.block)
        p = self.psi.shape[1]
        S = np.zeros((p, p))
        for i in np.unique(self.experiment_index):
            m = self.experiment_index == i
            t = self.sample[m] - self.sample[m].min()
            g = np.zeros((int(t.max()) + 1, p))
            np.add.at(g, t, self.psi[m])
            Se = g.T @ g
            for lag in range(1, min(L, len(g))):
                c = g[:-lag].T @ g[lag:]
                Se += (1.0 - lag / L) * (c + c.T)
            b = min(L / len(g), 1.0)
            S += Se / (1.0 - b + b * b / 3.0)
        return S


def _influence(A: np.ndarray, r: np.ndarray, w: np.ndarray, reg: Regressor, block: int,
               inv: np.ndarray) -> Influence:
    sample = reg.sample if reg.sample is not None else np.arange(len(r))
    return Influence(tuple(reg.experiments), np.asarray(reg.experiment_index), np.asarray(sample),
                     (A * (w * w * r)[:, None]) @ inv, max(int(block), 1))


def _shared_covariance(a: Influence, b: Influence) -> np.ndarray:
    """Cross-covariance of two stages' own estimation errors from the records they share.

    ``sum_blocks (sum_t psi_a,t)(sum_t psi_b,t)^T`` over the blocks (the longer of the two
    stages' block lengths) of the experiments both use; zero when they share none.

    Parameters
    ----------
    a, b : Influence
        Of the two stages (``StageResult.influence``).

    Returns
    -------
    ndarray, shape (p_a, p_b)
    """
    out = np.zeros((a.psi.shape[1], b.psi.shape[1]))
    if not set(a.experiments) & set(b.experiments):
        return out
    L = max(a.block, b.block)
    ia, sa = a.blocks(L)
    ib, sb = b.blocks(L)
    common = [k for k in ia if k in ib]
    if common:
        out = sa[[ia[k] for k in common]].T @ sb[[ib[k] for k in common]]
    return out


def _robust(sol: Solution, A: np.ndarray, reg: Regressor, cfg: StageConfig, block: int,
            inv: np.ndarray) -> tuple[np.ndarray, Influence | None]:
    """Batch-means sandwich ``inv S inv``, ``S = sum_b g_b g_b^T``, ``g_b = sum_{t in b} a_t w_t^2 r_t``
    over blocks of ``block`` samples of each experiment, every equation's rows at those
    instants in the same block (their errors share the derivatives' noise). With fewer than
    10 blocks (run-downs) the Bartlett-window sum of :meth:`Influence.bartlett`; the iid
    formula when asked or with fewer than two blocks' rows (then no influence)."""
    if cfg.covariance == "iid" or block <= 1:
        return sol.covariance, None
    inf = _influence(A, sol.residual, sol.row_weights, reg, block, inv)
    _, sums = inf.blocks()
    if len(sums) >= 10:
        return sums.T @ sums, inf
    # the window at most half the shortest experiment's rows: a window as long as the
    # record sums the residuals that the normal equations make orthogonal to the
    # columns, and reports a fraction of the variance (issue 18.2: the motor-2
    # run-downs, 35-50 rows each, fell back to the iid formula: spread 2.3x the stderr)
    span = min(int(np.ptp(inf.sample[inf.experiment_index == i])) + 1 for i in np.unique(inf.experiment_index))
    lags = max(min(block, span // 2), 1)
    if len(sol.residual) < 2 * lags:
        return sol.covariance, None
    return inf.bartlett(lags), inf


def _solve_stage(reg: Regressor, cfg: StageConfig, model: RegressorModel, known_vals: Mapping[str, tuple[float, float]],
                 known_cov: np.ndarray, nominal: Mapping[str, float], report: IdentifiabilityReport | None = None,
                 block: int = 0, lmi: Any = None
                 ) -> tuple[Solution, np.ndarray, np.ndarray, IdentifiabilityReport | None, np.ndarray, Influence | None]:
    """Solve a stage; ``G`` (p, n_known): the estimate moves by ``-G d`` when the values moved
    to the right-hand side move by ``d`` (``cov`` includes ``G known_cov G^T``); the last item
    the rows' influence behind the batch covariance (None with the iid one)."""
    p = len(cfg.unknowns)
    A = reg.A[:, :p]
    kn = list(known_vals)
    Ak = reg.A[:, p:]
    th_k = np.array([known_vals[k][0] for k in kn])
    b = reg.b - Ak @ th_k if kn else reg.b
    if cfg.estimator == "ols" and len(b) > _GRAM_ROWS:
        # large data: one Gram of [A Ak] serves the rank check, the solve and the propagation
        H = reg.A.T @ reg.A
        atb = reg.A[:, :p].T @ b
        rep = analyse(None, cfg.unknowns, gram=H[:p, :p])
        sol, _ = solve_ols_gram(A, b, H[:p, :p], atb, cfg.unknowns, context=f"regress: stage '{cfg.name}'",
                                report=rep)
        cov, inf = _robust(sol, A, reg, cfg, block, np.linalg.inv(H[:p, :p]))
        G = np.linalg.solve(H[:p, :p], H[:p, p:]) if kn else np.zeros((p, 0))
        if kn and np.any(known_cov):
            cov = cov + G @ known_cov @ G.T
        return sol, cov, b, rep, G, inf
    lo, hi = _bounds(cfg, model, nominal)
    sol = solve(A, b, cfg.unknowns, method=cfg.estimator, groups=reg.groups, lower=lo, upper=hi, lmi=lmi,
                context=f"regress: stage '{cfg.name}'", report=report)
    Aw0 = A * sol.row_weights[:, None]
    cov, inf = _robust(sol, A, reg, cfg, block, np.linalg.inv(Aw0.T @ Aw0))
    G = np.zeros((p, 0))
    if kn:
        w = sol.row_weights
        Aw = A * w[:, None] if sol.method in ("wls", "consistent", "huber") else A
        Akw = Ak * w[:, None] if sol.method in ("wls", "consistent", "huber") else Ak
        G = np.linalg.solve(Aw.T @ Aw, Aw.T @ Akw)
    if kn and np.any(known_cov):
        cov = cov + G @ known_cov @ G.T
    return sol, cov, b, report, G, inf


def run_stage(cfg: StageConfig, recording: Recording, *, model: RegressorModel | str,
              known: Mapping[str, tuple[float, float]] | None = None, known_covariance: np.ndarray | None = None
              ) -> StageResult:
    """Run one stage on a recording.

    Parameters
    ----------
    cfg : StageConfig
    recording : Recording
    model : RegressorModel or str
    known : mapping of str to (value, stderr)
        Values of ``cfg.known`` (from earlier stages); ``cfg.fixed`` is added with
        stderr 0.
    known_covariance : ndarray, optional
        Covariance of ``cfg.known`` in that order (default diag(stderr^2)).
    """
    m = get_model(model) if isinstance(model, str) else model
    if not cfg.equations:
        cfg = dataclasses.replace(cfg, equations=cfg.equations_in(m))
    known = dict(known or {})
    miss = [k for k in cfg.known if k not in known]
    if miss:
        raise ConfigError(f"regress: stage '{cfg.name}': parameter(s) {', '.join(miss)} are listed as known but no "
                          f"earlier stage produced them")
    kvals = {k: known[k] for k in cfg.known}
    kvals.update({k: (float(v), 0.0) for k, v in cfg.fixed.items()})
    nk = len(kvals)
    kc = np.zeros((nk, nk))
    nknown = len(cfg.known)
    if known_covariance is not None:
        kc[:nknown, :nknown] = known_covariance
    else:
        kc[:nknown, :nknown] = np.diag([known[k][1] ** 2 for k in cfg.known])
    names = list(cfg.unknowns) + list(kvals)
    exps = cfg.experiments.resolve(recording, cfg.name)
    parts = [build_regressor(e, m, cfg.equations, names, processing=cfg.processing, constants=cfg.constants,
                             stage=cfg.name) for e in exps]
    reg = Regressor.stack(parts)
    removed = _rows_removed(reg.rows)
    if len(reg.b) <= len(cfg.unknowns):
        raise IdentificationError(f"regress: stage '{cfg.name}': {len(reg.b)} usable samples for {len(cfg.unknowns)} "
                                  f"unknowns after trimming and dropping the samples where an axis sticks "
                                  f"({_dz_text(reg.rows)}; {removed['stiction']} rows dropped as stuck); lower "
                                  f"deadzone or stiction_margin, or use stiction = \"keep\"")
    nominal = {k: p.value for k, p in recording.nominal.items()}
    p = len(cfg.unknowns)
    big = cfg.estimator == "ols" and len(reg.b) > _GRAM_ROWS
    ident = None if big else analyse(reg.A[:, :p], cfg.unknowns)
    fs0 = max(e.sample_rate or 0.0 for e in exps)
    pr = cfg.processing
    block = int(math.ceil(4 * fs0 / pr.prefilter_cutoff_hz / pr.decimate)) if pr.prefilter_cutoff_hz else 10
    lmi = None
    if cfg.estimator == "consistent":
        from flexid.identify.regression.physical import mass_matrix_lmis

        lmi = mass_matrix_lmis(m, cfg.unknowns, {k: v for k, (v, _) in kvals.items()}, constants=cfg.constants)
    sol, cov, b, ident, sens, inf = _solve_stage(reg, cfg, m, kvals, kc, nominal, ident, block * pr.decimate, lmi)
    fitted = b - sol.residual
    rms, fit, rstats = {}, {}, {}
    arrays: dict[str, np.ndarray] = {}
    for gi, eqn in enumerate(reg.equations):
        mk = reg.groups == gi
        r = b[mk] - fitted[mk]
        rms[eqn] = float(np.sqrt(np.mean(r**2)))
        rstats[eqn] = _residual_stats(r)
        den = float(np.linalg.norm(b[mk] - b[mk].mean()))
        fit[eqn] = float(100 * (1 - np.linalg.norm(r) / den)) if den > 0 else float("nan")
        first = mk & (reg.experiment_index == 0)
        if gi == len(reg.equations) - 1 and len(reg.equations) > 1:
            rstats["*"] = _residual_stats(b - fitted)
        arrays[f"{eqn}:measured"] = b[first]
        arrays[f"{eqn}:reconstructed"] = fitted[first]
    repeats = []
    warns = _removal_warnings(f"stage '{cfg.name}'", removed)
    for w in warns:
        warnings.warn(w, FlexidWarning, stacklevel=2)
    if cfg.repeat and len(parts) > 1:
        for i, part in enumerate(parts):
            try:
                s_i = _solve_stage(part, cfg, m, kvals, kc, nominal, None, block * pr.decimate, lmi)[0]
                repeats.append((part.experiments[0], s_i.theta))
            except IdentificationError as e:
                warns.append(f"repeat on '{part.experiments[0]}' skipped: {e}")
    phys = _physical(sol, cfg, lmi, *_bounds(cfg, m, nominal)) if sol.method == "consistent" else {}
    if sol.active_bounds:
        what = "constraint(s) active" if sol.method == "consistent" else "parameter(s) at a bound"
        warns.append(f"stage '{cfg.name}': {what}: {', '.join(sol.active_bounds)}")
    if phys.get("consistent_unconstrained") is False or phys.get("violated_unconstrained"):
        warns.append(f"stage '{cfg.name}': the unconstrained estimate is not physically consistent "
                     f"({_physical_text(phys)})")
    if sol.method in ("tls", "constrained", "consistent"):
        warns.append(f"stage '{cfg.name}': {sol.method} standard errors use the least-squares formula at the estimate")
    se = np.sqrt(np.clip(np.diag(cov), 0, None))
    units = tuple(m.param(n).units for n in cfg.unknowns)
    inputs = provenance(exps, recording)
    return StageResult(cfg, tuple(cfg.unknowns), units, sol.theta, se, cov, kvals, tuple(e.name for e in exps),
                       len(reg.b), _unscaled_condition(reg.A[:, :p]), ident, rms, fit, tuple(repeats), tuple(warns),
                       arrays, inputs, sol.condition_number, reg.rows, removed,
                       tuple(sorted({float(e.sample_rate) for e in exps if e.sample_rate})), rstats, sens[:, :nknown],
                       phys, inf)


#: a rule that removes more than this share of a stage's rows [%] warns
REMOVAL_WARN_PCT = 5.0


def _rows_removed(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Totals over experiments and equations: samples, rows removed per rule, kept, percentages."""
    tot = {k: int(sum(r.get(k, 0) for r in rows)) for k in ("samples", "trim", "decimate", "stiction", "reversal",
                                                              "kept")}
    n = max(tot["samples"], 1)
    after = max(tot["samples"] - tot["trim"] - tot["decimate"], 1)
    tot["trim_pct"] = 100.0 * tot["trim"] / n
    tot["stiction_pct"] = 100.0 * tot["stiction"] / after
    tot["reversal_pct"] = 100.0 * tot["reversal"] / after
    return tot


def _dz_text(rows: Sequence[Mapping[str, Any]]) -> str:
    dz: dict[str, list[float]] = {}
    for r in rows:
        for k, v in r["deadzone"].items():
            dz.setdefault(k, []).append(v)
    if not dz:
        return "no sign of a velocity in the equations"
    return ", ".join(f"|v({k})| <= {min(v):.3g}" + (f"..{max(v):.3g}" if max(v) > min(v) else "")
                     for k, v in dz.items())


def _removal_warnings(where: str, removed: Mapping[str, Any]) -> list[str]:
    out = []
    if removed["stiction_pct"] > REMOVAL_WARN_PCT:
        out.append(f"{where}: the stiction rule dropped {removed['stiction']} of "
                   f"{removed['samples'] - removed['trim'] - removed['decimate']} rows "
                   f"({removed['stiction_pct']:.1f} %) where a velocity is inside its dead zone (plus the margin); "
                   f"see diagnostics 'deadzone', or set deadzone / stiction_margin / stiction = \"keep\"")
    if removed.get("reversal_pct", 0.0) > REMOVAL_WARN_PCT:
        out.append(f"{where}: the reversal rule dropped {removed['reversal']} of "
                   f"{removed['samples'] - removed['trim'] - removed['decimate']} rows "
                   f"({removed['reversal_pct']:.1f} %) within reversal_margin samples of a velocity reversal; "
                   f"lower reversal_margin or leave it unset")
    if removed["trim_pct"] > REMOVAL_WARN_PCT:
        out.append(f"{where}: trimming the filter edges removed {removed['trim']} of {removed['samples']} "
                   f"samples ({removed['trim_pct']:.1f} %); the records are short for the prefilter (set trim)")
    return out


def _unscaled_condition(A: np.ndarray) -> float:
    """Condition number of the regressor as it is (no column scaling): the usual convention."""
    ev = np.linalg.eigvalsh(A.T @ A)
    return float(np.sqrt(ev[-1] / ev[0])) if ev[0] > 0 else float("inf")


def _residual_stats(r: np.ndarray) -> dict[str, float]:
    """``mean``, ``std`` (ddof 1) and ``mean_abs`` of a residual vector (nan when empty)."""
    r = np.asarray(r, float)
    if r.size == 0:
        return {"mean": float("nan"), "std": float("nan"), "mean_abs": float("nan")}
    return {"mean": float(r.mean()), "std": float(r.std(ddof=1)) if r.size > 1 else 0.0,
            "mean_abs": float(np.abs(r).mean())}


def run_job(job: RegressionPlan, recording: Recording | None = None, *, allow_model_code: bool = False,
            validate_on: Sequence[str] | str | None = None, **kwargs: Any) -> RegressionResult:
    """Run every stage in order; later stages read earlier estimates (with covariance).

    Parameters
    ----------
    job : RegressionPlan
    recording : Recording, optional
        Default: read ``job.data``.
    allow_model_code : bool
        Let the job's ``model = "package.module:ATTR"`` import a module outside flexid
        (which runs its code). Off by default: job files travel with data.
    validate_on : str or sequence of str, optional
        Experiments of the recording to score the final parameters on (held-out
        validation, :func:`validate_parameters`): the torque (force) of every equation
        reconstructed from the measured motion, against the measured one.

    Returns
    -------
    RegressionResult
        ``method = "regress"``; ``params`` are the unknowns of every stage (a later
        stage's estimate of the same name supersedes an earlier one); ``stages`` one
        Result per stage; ``tables["nominal"]`` compares with ``/nominal``;
        ``tables["repeats"]`` has the statistics over experiments (poses, noise
        records) of every stage that repeats; ``tables["stages"]`` one row per stage
        with its experiments, their ``sample_rates_hz`` and the ``derivative``. ``fit`` has the residual statistics of every
        stage (``residual_mean|std|mean_abs:<stage>:<equation>`` and pooled over the
        stage's equations ``residual_mean|std|mean_abs:<stage>``, [N*m]; Farah 2.4.2).
        With ``validate_on``: ``fit`` has
        ``validation_error_pct`` (overall), ``validation_error_pct:<exp>`` and
        ``validation_error_pct:<exp>:<equation>``, the residual statistics
        ``validation_residual_mean|std|mean_abs:<exp>[:<equation>]``; ``tables["validation"]`` and the arrays
        ``held-out <exp> <equation>:measured`` / ``:reconstructed`` (plotted by the report).

    Raises
    ------
    OptionError
        An unknown option (with the list of the valid ones).
    """
    refuse_unknown_options("run_job", kwargs, run_job)
    from flexid.data import read

    model = job.check(allow_model_code=allow_model_code)
    job = dataclasses.replace(job, stages=tuple(dataclasses.replace(st, equations=st.equations_in(model))
                                                for st in job.stages))
    if recording is None:
        if not job.data:
            raise ConfigError(f"regress: job '{job.name}' names no data file; pass a recording or set [job] data")
        recording = read(job.data)
    if model.setup and recording.setup and recording.setup != model.setup:
        raise ConfigError(f"regress: model '{model.name}' is for setup '{model.setup}', the recording "
                          f"{recording.path or ''} is of setup '{recording.setup}'")
    est: dict[str, tuple[float, float]] = {}
    results: list[StageResult] = []
    # joint covariance of every stage's estimates (one row per stage and parameter); at(name)
    # is the row of the latest estimate of a name
    joint = np.zeros((0, 0))
    L = np.zeros((0, 0))  # the joint rows as a linear map of the stages' own errors (see _joint_update)
    at: dict[str, int] = {}
    for st in job.stages:
        ik = [at[k] for k in st.known]
        kc = joint[np.ix_(ik, ik)] if st.known else None
        r = run_stage(st, recording, model=model, known=est, known_covariance=kc)
        own = np.hstack([_shared_covariance(r.influence, q.influence) if r.influence is not None
                         and q.influence is not None else np.zeros((len(r.names), len(q.names))) for q in results]
                        + [np.zeros((len(r.names), 0))])
        joint, L, cov = _joint_update(joint, L, r.covariance, r.known_sensitivity, ik, own)
        if not np.array_equal(cov, r.covariance):
            r = dataclasses.replace(r, covariance=cov, stderr=np.sqrt(np.clip(np.diag(cov), 0, None)))
        results.append(r)
        for j, nm in enumerate(r.names):
            est[nm] = (float(r.values[j]), float(r.stderr[j]))
            at[nm] = len(joint) - len(r.names) + j
    names = list(est)
    values = np.array([est[n][0] for n in names])
    ixn = [at[n] for n in names]
    covariance = joint[np.ix_(ixn, ixn)]
    stderr = np.array([est[n][1] for n in names])
    units = tuple(model.param(n).units for n in names)
    rows = []
    for n, v, s, u in zip(names, values, stderr, units):
        nom = recording.nominal.get(n)
        nv = nom.value if nom is not None else None
        dev = (v - nv) / nv * 100 if nv else None
        rows.append((n, u, float(v), float(s), abs(s / v) * 100 if v else None, nv, dev))
    tables = {"nominal": Table(("parameter", "units", "identified", "stderr", "rel_std_pct", "nominal",
                                "deviation_from_nominal_pct"), rows)}
    rep_rows = []
    for r in results:
        t = r.repeat_table()
        if t is not None:
            rep_rows += list(t.rows)
    if rep_rows:
        tables["repeats"] = Table(("stage", "parameter", "units", "n", "mean", "std", "deviation_pct", "min", "max"),
                                  rep_rows)
    tables["stages"] = Table(("stage", "equations", "unknowns", "known", "experiments", "sample_rates_hz",
                              "derivative", "n_samples", "condition_number", "condition_number_scaled", "fit_pct"),
                             [(r.config.name, ",".join(r.config.equations), ",".join(r.names),
                               ",".join(r.known), ",".join(r.experiments),
                               ",".join(f"{x:g}" for x in r.sample_rates_hz), r.config.processing.derivative,
                               r.n_samples, r.condition_number,
                               r.condition_number_scaled,
                               ", ".join(f"{k}: {v:.2f}" for k, v in r.fit_pct.items())) for r in results])
    tables["rows"] = Table(("stage", "experiment", "equation", "samples", "removed_trim", "removed_decimate",
                            "removed_stiction", "kept", "deadzone"),
                           [(r.config.name, x["experiment"], x["equation"], x["samples"], x["trim"], x["decimate"],
                             x["stiction"], x["kept"], ", ".join(f"{k}: {v:.3g}" for k, v in x["deadzone"].items()))
                            for r in results for x in r.rows])
    warns = [w for r in results for w in r.warnings]
    inputs: list[InputRef] = []
    for r in results:
        for i in r.inputs:
            if i not in inputs:
                inputs.append(i)
    fit = {f"fit_pct:{r.config.name}:{k}": v for r in results for k, v in r.fit_pct.items()}
    fit.update({(f"residual_{q}:{r.config.name}" if k == "*" else f"residual_{q}:{r.config.name}:{k}"): v
                for r in results for k, st in r.residual_stats.items() for q, v in st.items()})
    settings: dict[str, Any] = {"job": job.name, "model": model.name, "source": job.source,
                                "stages": [s.to_dict() for s in job.stages]}
    arrays: dict[str, np.ndarray] = {}
    if validate_on:
        val = validate_parameters(job, recording, {n: v for n, (v, _) in est.items()}, validate_on, model=model)
        fit.update(val.fit)
        tables["validation"] = val.tables["validation"]
        arrays.update(val.arrays)
        warns += list(val.warnings)
        settings["validate_on"] = list(val.settings["validate_on"])
        for i in val.inputs:
            if i not in inputs:
                inputs.append(i)
    return RegressionResult(
        method="regress", names=tuple(names), values=values, units=units, stderr=stderr, covariance=covariance,
        settings=settings, inputs=tuple(inputs), fit=fit, arrays=arrays,
        diagnostics=RegressionDiagnostics(
            condition_number_by_stage={r.config.name: r.condition_number for r in results},
            condition_number_scaled_by_stage={r.config.name: r.condition_number_scaled for r in results},
            rows_removed_by_stage={r.config.name: dict(r.rows_removed) for r in results},
            deadzone_by_stage={r.config.name: _deadzones(r.rows) for r in results}, n_stages=len(results),
            stage_lines={r.config.name: _stage_line(r) for r in results}),
        warnings=tuple(warns), tables=tables, stages=tuple(r.to_result() for r in results), name=job.name,
        stage_results=tuple(results))


def _joint_update(joint: np.ndarray, L: np.ndarray, cov: np.ndarray, sens: np.ndarray, known_rows: Sequence[int],
                  own: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The joint covariance with a stage's estimates appended; returns ``(joint, L, cov)``.

    To first order the stage's error is ``e = u - G e_k``: ``u`` its own (data) error,
    ``e_k`` the error of its ``known`` values (rows ``known_rows`` of the joint), ``G`` =
    ``sens``. ``L`` maps the stages' own errors to the joint rows (``e_all = L u_all``),
    ``own`` = ``cov(u, u_earlier)`` (nonzero for stages on the same records, from the
    blocks they share). Then ``X = cov(u, e_all) = own L^T``, the cross-covariance with
    every earlier row is ``X - G joint[known, :]`` and the stage's covariance is
    ``cov - X_k G^T - G X_k^T`` (``cov`` = ``cov(u) + G joint[known, known] G^T``, what
    :func:`run_stage` reports); ``X_k = X[:, known_rows]``.
    """
    n, p = len(joint), len(cov)
    kr = list(known_rows)
    X = own @ L.T if n else np.zeros((p, 0))
    if kr and np.any(X[:, kr]):
        Xk = X[:, kr]
        cov = cov - Xk @ sens.T - sens @ Xk.T
    out = np.zeros((n + p, n + p))
    out[:n, :n] = joint
    out[n:, n:] = cov
    Ln = np.zeros((n + p, n + p))
    Ln[:n, :n] = L
    Ln[n:, n:] = np.eye(p)
    if n:
        cross = X - sens @ joint[kr, :] if kr else X
        out[n:, :n] = cross
        out[:n, n:] = cross.T
        if kr:
            Ln[n:, :n] = -sens @ L[kr, :]
    return out, Ln, cov


def validate_parameters(job: RegressionPlan, recording: Recording, params: Mapping[str, float],
                        experiments: Sequence[str] | str, *, model: RegressorModel | None = None,
                        allow_model_code: bool = False) -> Result:
    """Held-out validation of regression parameters on experiments they were not fitted on.

    For every equation the job's stages use, the right-hand side (the measured torque or
    force, minus known terms of the model) is compared with the regressor of the measured
    motion times the parameters, ``tau_hat = Psi theta``, with the processing of the last
    stage that uses the equation (prefilter, derivatives, dead zone, stiction rule: the
    rows the model does not describe are left out, and counted).

    Parameters
    ----------
    job : RegressionPlan
    recording : Recording
    params : mapping of str to float
        Parameter values (e.g. ``dict(zip(result.names, result.values))``); a stage's
        ``fixed`` values fill the parameters not given, neglected ones count as 0.
    experiments : str or sequence of str
        Experiment names.
    model : RegressorModel, optional
        Default: the job's model.
    allow_model_code : bool
        As in :func:`run_job`.

    Returns
    -------
    Result
        ``method = "regress.validation"``; ``fit`` holds the relative error
        ``100 ||tau - tau_hat|| / ||tau||`` [%] per experiment and equation
        (``validation_error_pct:<exp>:<eq>``), per experiment
        (``validation_error_pct:<exp>``, all its equations pooled) and overall
        (``validation_error_pct``); ``tables["validation"]`` the same with the rows used
        and removed, RMS of the measured torque and of the error; ``arrays`` the measured
        and reconstructed torque per experiment and equation.
    """
    m = model or job.check(allow_model_code=allow_model_code)
    names = [experiments] if isinstance(experiments, str) else list(experiments)
    if not names:
        raise ConfigError("regress: validate_on names no experiment")
    for n in names:
        if n not in recording.experiments:
            raise NotFoundError(f"regress: validate_on: no experiment '{n}' in {recording.path or 'the recording'} "
                                f"(has: {', '.join(recording.experiments)})")
    eq_stage: dict[str, StageConfig] = {}
    values: dict[str, float] = {}
    used: set[str] = set()
    for st in job.stages:
        for e in st.equations_in(m):
            eq_stage[e] = st
        values.update({k: float(v) for k, v in st.fixed.items()})
        used |= {x.name for x in st.experiments.resolve(recording, st.name)}
    values.update({k: float(v) for k, v in params.items()})
    warns = []
    rows = []
    fit: dict[str, float] = {}
    arrays: dict[str, np.ndarray] = {}
    tot_r = tot_b = 0.0
    for n in names:
        exp = recording.experiments[n]
        if n in used:
            warns.append(f"validation: experiment '{n}' is one the parameters were fitted on (not held out)")
        er = eb = 0.0
        pooled: list[np.ndarray] = []
        for e, st in eq_stage.items():
            eq = m.equation(e)
            absent = [p for p in eq.params if p not in values]
            if absent:
                warns.append(f"validation '{n}': equation '{e}': parameter(s) {', '.join(absent)} have no value "
                             f"(neglected in every stage), counted as 0")
            reg = build_regressor(exp, m, [e], list(eq.params), processing=st.processing, constants=st.constants,
                                  stage=f"validation '{n}'")
            removed = _rows_removed(reg.rows)
            warns += _removal_warnings(f"validation on '{n}', equation '{e}'", removed)
            theta = np.array([values.get(p, 0.0) for p in eq.params])
            rec = reg.A @ theta
            res = reg.b - rec
            rr, bb = float(res @ res), float(reg.b @ reg.b)
            pct = 100.0 * math.sqrt(rr / bb) if bb > 0 else float("nan")
            fit[f"validation_error_pct:{n}:{e}"] = pct
            fit.update({f"validation_residual_{q}:{n}:{e}": v for q, v in _residual_stats(res).items()})
            pooled.append(res)
            arrays[f"held-out {n} {e}:measured"] = reg.b
            arrays[f"held-out {n} {e}:reconstructed"] = rec
            k = max(len(res), 1)
            rows.append((n, e, eq.units, len(res), removed["stiction"], math.sqrt(bb / k), math.sqrt(rr / k), pct))
            er, eb = er + rr, eb + bb
        fit[f"validation_error_pct:{n}"] = 100.0 * math.sqrt(er / eb) if eb > 0 else float("nan")
        if len(pooled) > 1:
            fit.update({f"validation_residual_{q}:{n}": v for q, v in _residual_stats(np.concatenate(pooled)).items()})
        tot_r, tot_b = tot_r + er, tot_b + eb
    fit["validation_error_pct"] = 100.0 * math.sqrt(tot_r / tot_b) if tot_b > 0 else float("nan")
    table = Table(("experiment", "equation", "units", "n_rows", "removed_stiction", "rms_measured", "rms_error",
                   "error_pct"), rows)
    return RegressionValidationResult(method="regress.validation", settings={"validate_on": names, "job": job.name},
                  inputs=provenance(names, recording), fit=fit, tables={"validation": table},
                  arrays=arrays, warnings=tuple(warns), name="validation")


def regress(job: RegressionPlan | str | os.PathLike, recording: Recording | str | os.PathLike | None = None, *,
            allow_model_code: bool = False, validate_on: Sequence[str] | str | None = None) -> RegressionResult:
    """Convenience: load a job (path or Job) and a recording (path or Recording), run it.

    ``allow_model_code`` and ``validate_on`` as in :func:`run_job`."""
    from flexid.data import read

    j = job if isinstance(job, RegressionPlan) else load_job(job)
    rec = recording
    if isinstance(rec, (str, os.PathLike)):
        rec = read(rec)
    return run_job(j, rec, allow_model_code=allow_model_code, validate_on=validate_on)


def identifiability(recording: Recording, *, model: RegressorModel | str, equations: Sequence[str],
                    params: Sequence[str] | None = None, experiments: Selection | Sequence[str] | None = None,
                    processing: Processing | None = None) -> IdentifiabilityReport:
    """Which of ``params`` (default: every parameter of the equations) the data identifies."""
    m = get_model(model) if isinstance(model, str) else model
    if params is None:
        params = []
        for e in equations:
            params += [p for p in m.equation(e).params if p not in params]
    if experiments is None:
        sel = Selection(names=tuple(recording.experiments))
    elif isinstance(experiments, Selection):
        sel = experiments
    else:
        sel = Selection(names=tuple(experiments))
    exps = sel.resolve(recording, "identifiability")
    reg = Regressor.stack([build_regressor(e, m, equations, params, processing=processing, stage="identifiability")
                           for e in exps])
    return analyse(reg.A, params)
