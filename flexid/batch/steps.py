"""The step registry: step names of job files -> the library functions the CLI calls.

Every step is a :class:`StepKind`: the library function (its signature is used to check
a job's options up front), whether it runs on experiments of the input recording or on
results of earlier steps, and a small adapter that calls it.

Adding a pipeline (e.g. when ``flexid.identify.regression`` lands)::

    from flexid.batch.steps import register_step

    register_step("regress", fit_regression, data="experiments")             # fit(experiments, *, recording=..., **options)
    register_step("design", design_controller, data="results", uses=("model",))  # fit(model=<Result>, **options)

The default adapters are:

``data="experiments"``
    ``func([recording.experiment(n) for n in experiments], **options)`` or, when the
    function takes ``recording=``, ``func(experiment_names, recording=recording, **options)``.
    Provenance (input file, SHA-256, experiment) is filled in when the result has none.
``data="results"``
    ``func(**{arg: result_of_step for arg, step in uses.items()}, **options)``.

Pass ``call=`` for anything else. Lazily registered steps (``_LAZY``) are imported only
when a job names them; a module that fails to import raises (it is never silently dropped).
"""

from __future__ import annotations

import importlib
import inspect
import math
import numbers
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from flexid.errors import ConfigError, FlexidWarning, did_you_mean
from flexid.identify.options import refused_options

__all__ = ["StepKind", "StepInput", "STEPS", "register_step", "check_options", "run_step", "known_steps"]


@dataclass
class StepInput:
    """What a step runs on: the input file, its recording (read lazily), experiment names and earlier results."""

    path: str
    experiments: tuple[str, ...] = ()
    results: Mapping[str, Any] = field(default_factory=dict)
    _recording: Any = None

    @property
    def recording(self):
        if self._recording is None:
            from flexid.data import read

            self._recording = read(self.path)
        return self._recording


@dataclass(frozen=True)
class StepKind:
    """A registered step: name, library function, data it runs on, result arguments, adapter."""

    name: str
    func: Callable[..., Any]
    data: str = "experiments"
    uses: tuple[str, ...] = ()
    call: Callable[[StepInput, dict], Any] | None = None
    convert: Mapping[str, Callable[[Any], Any]] = field(default_factory=dict)
    doc: str = ""
    #: a further check of the options (after the signature's): ``(key, message)`` or None
    check: Callable[[Mapping[str, Any]], tuple[str | None, str] | None] | None = None

    def signature_params(self) -> dict[str, inspect.Parameter]:
        sig = inspect.signature(self.func)
        ps = list(sig.parameters.values())
        skip = {"recording", *self.uses}
        out = {}
        for i, p in enumerate(ps):
            if p.kind in (p.VAR_KEYWORD, p.VAR_POSITIONAL):
                continue
            if self.data in ("experiments", "recording") and i == 0:
                continue  # the data argument
            if self.data == "results" and self.uses == ("*",) and i == 0:
                continue
            if p.name in skip:
                continue
            out[p.name] = p
        return out


class _Registry(dict):
    """``STEPS``: a dict of the registered steps that imports lazy ones on first access."""

    def _load(self, name: str) -> bool:
        spec = _LAZY.get(name)
        if spec is None:
            return False
        mod, fn, data, uses = spec
        # a lazy step's module exists: if it does not import, that is a bug to see, not a step to hide
        f = getattr(importlib.import_module(mod), fn)
        register_step(name, f, data=data, uses=uses)
        return True

    def __contains__(self, name: object) -> bool:
        return dict.__contains__(self, name) or (isinstance(name, str) and self._load(name))

    def __getitem__(self, name: str) -> StepKind:
        if not dict.__contains__(self, name) and not self._load(name):
            raise ConfigError(f"batch: unknown step {name!r} (known: {', '.join(known_steps())})")
        return dict.__getitem__(self, name)


STEPS: _Registry = _Registry()

#: what a step runs on: experiments of the input; results of earlier steps (``uses``, all
#: required; ``uses=("*",)``: any number, passed as one list); the whole input recording;
#: nothing (designs and validations from parameters; ``uses`` optional)
DATA_KINDS = ("experiments", "results", "recording", "none")

#: steps of pipelines that may or may not be installed yet: name -> (module, function, data, uses)
_LAZY: dict[str, tuple[str, str, str, tuple[str, ...]]] = {}


def register_step(name: str, func: Callable[..., Any], *, data: str = "experiments", uses: Sequence[str] = (),
                  call: Callable[[StepInput, dict], Any] | None = None,
                  convert: Mapping[str, Callable[[Any], Any]] | None = None, doc: str = "",
                  check: Callable[[Mapping[str, Any]], tuple[str | None, str] | None] | None = None) -> StepKind:
    """Register (or replace) a step kind; see the module docstring. ``check(options)``: a further
    check of a job's options, ``(key, message)`` for a bad one (e.g. the design options of the
    method a design step names)."""
    if data not in DATA_KINDS:
        raise ConfigError(f"register_step: data must be one of {', '.join(DATA_KINDS)}, got {data!r}")
    k = StepKind(name, func, data, tuple(uses), call, dict(convert or {}), doc or (inspect.getdoc(func) or "").split("\n")[0],
                 check)
    dict.__setitem__(STEPS, name, k)
    return k


def register_lazy(name: str, module: str, function: str, *, data: str = "experiments", uses: Sequence[str] = ()) -> None:
    """Register a step whose module is imported only when a job uses it."""
    _LAZY[name] = (module, function, data, tuple(uses))


def known_steps() -> list[str]:
    """Names of the steps a job can run now (built-in, registered, and lazy ones that import)."""
    names = set(dict.keys(STEPS))
    for n in _LAZY:
        if n in STEPS:
            names.add(n)
    return sorted(names)


# ----------------------------------------------------------------------------- option checks
def _conforms(tp: Any, v: Any) -> bool:
    """Whether a job-file value ``v`` (TOML: bool, int, float, str, list, table) can be an
    argument of the resolved type ``tp``: unions, ``Literal``, tuples (fixed or ``...``),
    sequences, mappings and the scalar types are checked; a class is checked by
    ``isinstance`` (a job file reaches an Experiment or a Result only by reference); other
    typing constructs (callables, type variables) are left to the function."""
    import types
    import typing

    if tp is Any or tp is inspect.Parameter.empty:
        return True
    if tp is type(None):
        return v is None
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin is typing.Union or origin is types.UnionType:
        return any(_conforms(a, v) for a in args)
    if origin is typing.Literal:
        return v in args
    if tp is bool:
        return isinstance(v, bool)
    if tp is int:
        return isinstance(v, numbers.Integral) and not isinstance(v, bool)
    if tp is float:
        return isinstance(v, numbers.Real) and not isinstance(v, bool)
    if tp is str:
        return isinstance(v, str)
    import collections.abc as cabc

    if origin is tuple:
        if not isinstance(v, (list, tuple)):
            return False
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_conforms(args[0], x) for x in v)
        return not args or (len(v) == len(args) and all(_conforms(a, x) for a, x in zip(args, v)))
    if origin in (list, cabc.Sequence, cabc.Collection, cabc.Iterable):
        if isinstance(v, str) or not isinstance(v, (list, tuple)):
            return False
        return not args or all(_conforms(args[0], x) for x in v)
    if origin in (dict, cabc.Mapping):
        return isinstance(v, dict)
    if origin is None and isinstance(tp, type):
        return isinstance(v, tp)  # a class a job file cannot spell (Experiment, Prefilter): only a reference
    return True


def _resolved_hints(func: Callable[..., Any], params: Mapping[str, inspect.Parameter]) -> dict[str, Any]:
    """The step options' annotations as types. Under ``from __future__ import annotations``
    they are strings, evaluated in the function's module (a signature derived from an options
    type, :func:`flexid.identify.options.takes_options`, carries the type's field annotations,
    written in the same module). An annotation that
    does not resolve (a name imported only for type checking) counts as Any."""
    glb = getattr(inspect.unwrap(func), "__globals__", {})
    out: dict[str, Any] = {}
    for name, p in params.items():
        ann = p.annotation
        if isinstance(ann, str):
            try:
                ann = eval(ann, dict(glb))  # noqa: S307 - the library's own source annotations
            except Exception:
                ann = Any
        out[name] = ann
    return out


def _converted(kind: "StepKind", key: str, v: Any) -> Any:
    """``v`` as the step's converter for ``key`` hands it to the function (a list of a TOML
    array to a tuple, "nan" to a float, ...); a value the converter cannot take stays as it
    is, and the type check refuses it."""
    if key not in kind.convert or (isinstance(v, str) and v.startswith(("nominal:", "truth:", "result:"))):
        return v
    try:
        return kind.convert[key](v)
    except Exception:
        return v


def _type_ok(ann: Any, v: Any) -> bool:
    if isinstance(v, str) and v.startswith(("nominal:", "truth:", "result:")):
        return not v.startswith("truth:")  # pipelines may read /nominal and earlier results, never /truth
    return _conforms(ann, v)


#: keyword options a job file may not set: permissions the person running the job gives
PERMISSION_OPTIONS = frozenset({"allow_model_code"})


def _options_type(fn: Callable[..., Any]) -> type | None:
    """The options type of the library function behind a step (``takes_options``), if it has one."""
    while fn is not None and not hasattr(fn, "options_type"):
        fn = getattr(fn, "__wrapped__", None)
    return getattr(fn, "options_type", None)


def check_options(run: str, options: Mapping[str, Any]) -> tuple[str | None, str] | None:
    """``None`` if ``options`` suit step ``run``, else ``(key or None, message)``."""
    kind = STEPS[run]
    params = kind.signature_params()
    hints = _resolved_hints(kind.func, params)
    for k, v in options.items():
        if k in PERMISSION_OPTIONS:
            return k, ("is a permission, given only on the command line (flexid batch --allow-model-code) or to "
                       "run_job(allow_model_code=True), never by a job file")
        why = refused_options(_options_type(kind.func), f"step {run!r}", [k]) if k not in params else None
        if why is not None:   # an option of the sibling pipeline this one cannot honour, with the reason
            return k, why
        if k not in params:
            return k, (f"step {run!r} has no option {k!r} (options of {kind.func.__module__}.{kind.func.__name__}: "
                       f"{', '.join(params)}){did_you_mean([k], params)}")
        if not _type_ok(hints.get(k, Any), _converted(kind, k, v)):
            return k, f"must be of type {params[k].annotation}, got {v!r}"
    missing = [n for n, p in params.items() if p.default is inspect.Parameter.empty and n not in options]
    if missing:
        return None, f"step {run!r} needs option(s) {', '.join(missing)}"
    return kind.check(options) if kind.check is not None else None


# ----------------------------------------------------------------------------- running
def _tuple(v: Any) -> Any:
    return tuple(v) if isinstance(v, list) else v


def _nan_list(v: Any) -> Any:
    return None if v is None else [float("nan") if (isinstance(x, str) and x.lower() == "nan") else x for x in v]


def _resolve_ref(data: StepInput, key: str, v: Any) -> Any:
    """``"nominal:<name>"`` -> the value of ``/nominal/<name>`` of the input recording;
    ``"result:<use>:<param>"`` -> parameter ``<param>`` of the result the step uses as ``<use>``
    (e.g. the inertia a run-down needs, from the regression that identified it)."""
    if isinstance(v, str) and v.startswith("result:"):
        from flexid.errors import ConfigError

        parts = v.split(":")
        if len(parts) != 3:
            raise ConfigError(f"option {key} = {v!r}: expected 'result:<use>:<parameter>'")
        _, use, prm = parts
        if use not in data.results:
            raise ConfigError(f"option {key} = {v!r}: the step uses no result '{use}' "
                              f"(uses: {', '.join(data.results) or 'none'})")
        return float(data.results[use][prm])
    if isinstance(v, str) and v.startswith("nominal:"):
        from flexid.errors import NotFoundError

        n = v.split(":", 1)[1]
        nom = data.recording.nominal
        if n not in nom:
            raise NotFoundError(f"option {key} = {v!r}: {data.path} has no /nominal/{n} (has: {', '.join(nom) or 'none'})")
        return float(nom[n].value)
    return v


def run_step(run: str, data: StepInput, options: Mapping[str, Any]) -> Any:
    """Run step ``run`` on ``data`` with ``options``; returns the library's result object."""
    from flexid.results import input_ref, provenance

    kind = STEPS[run]
    opts = {k: _resolve_ref(data, k, v) for k, v in options.items()}
    opts = {k: (kind.convert[k](v) if k in kind.convert else v) for k, v in opts.items()}
    with warnings.catch_warnings():
        # a pipeline's warnings are part of its result (``warnings``), not console noise
        warnings.simplefilter("ignore", FlexidWarning)
        if kind.call is not None:
            res = kind.call(data, opts)
        elif kind.data == "experiments":
            names = list(data.experiments)
            rec = data.recording
            if "recording" in inspect.signature(kind.func).parameters:
                res = kind.func(names, recording=rec, **opts)
            else:
                res = kind.func([rec.experiment(n) for n in names], **opts)
        elif kind.data == "recording":
            res = kind.func(data.recording, **opts)
        elif kind.uses == ("*",):
            res = kind.func(list(data.results.values()), **opts)
        else:
            res = kind.func(**{a: data.results[a] for a in kind.uses if a in data.results}, **opts)
    if hasattr(res, "inputs") and not res.inputs:
        # Pipelines fill ``inputs`` themselves (flexid.results.provenance). This covers those
        # that do not yet (the tip relation) with the same function, and steps on options
        # only, which have no data:
        # the job's input file is their provenance.
        if kind.data == "recording":
            ins = provenance(data.recording)
        elif kind.data == "experiments":
            ins = provenance(list(data.experiments), data.recording)
        else:
            ins = provenance(list(data.results.values()))
            if not ins and data.path:
                ins = (input_ref(data.path),)
        res = res.replace(inputs=ins)
    return res


# ----------------------------------------------------------------------------- built-in steps
def _register_builtin() -> None:
    from flexid.identify.arx import fit_arx, select_arx_order, series_submodels
    from flexid.identify.broadband import measure_broadband_frf
    from flexid.identify.stepped_sine import compare_model_frf, fit_frf, fit_stepped_sine, measure_frf

    register_step("arx", fit_arx, convert={"prefilter": _tuple, "fixed_den": _nan_list, "fixed_num": _nan_list})
    register_step("arx.orders", select_arx_order, convert={"prefilter": _tuple})
    register_step("frf", measure_frf)
    register_step("broadband_frf", measure_broadband_frf, convert={"band": _tuple})
    register_step("stepped_sine", fit_stepped_sine, convert={"band": _tuple})
    register_step("frf.fit", fit_frf, data="results", uses=("frf",), convert={"band": _tuple})
    register_step("arx.series", series_submodels, data="results", uses=("h1", "h2"), convert={"prefilter": _tuple})
    register_step("compare", compare_model_frf, data="results", uses=("model", "frf"), convert={"band": _tuple})


_register_builtin()


def _signature_only(fn: Callable[..., Any], params: Sequence[inspect.Parameter]) -> Callable[..., Any]:
    """What the option check of a step whose adapter (``call=``) calls ``fn`` sees: ``fn``'s name,
    module, doc and annotations (``__wrapped__``), with the parameters ``params``."""
    def options(*args: Any, **kw: Any) -> Any:
        raise NotImplementedError

    options.__signature__ = inspect.Signature(list(params))  # type: ignore[attr-defined]
    options.__name__, options.__module__, options.__doc__ = fn.__name__, fn.__module__, fn.__doc__
    options.__wrapped__ = fn  # type: ignore[attr-defined]
    return options


def _one_experiment(name: str, data: StepInput) -> str:
    if len(data.experiments) != 1:
        raise ConfigError(f"step {name!r}: runs on one experiment of the file, got {len(data.experiments)} "
                          f"({', '.join(data.experiments) or 'none'})")
    return data.experiments[0]


def _file_step(name: str, fn: Callable[..., Any]) -> None:
    """Register step ``name`` running ``fn(input path, experiment, **options)``: a streamed pipeline
    (:mod:`flexid.identify.streaming`) that reads the input file in chunks, never the whole recording."""
    ps = list(inspect.signature(fn).parameters.values())

    def call(data: StepInput, opts: dict) -> Any:
        return fn(data.path, _one_experiment(name, data), **opts)

    # the signature the option check sees: fn's, without experiment
    register_step(name, _signature_only(fn, [ps[0], *ps[2:]]), call=call, convert={"band": _tuple})


def _register_validate_model() -> None:
    """Step ``validate.model`` (``flexid validate-model``): the model result it uses (``uses.model``)
    simulated on one experiment of the input."""
    from flexid.validate.model import validate_model

    ps = {p.name: p for p in inspect.signature(validate_model).parameters.values()}

    def call(data: StepInput, opts: dict) -> Any:
        e = _one_experiment("validate.model", data)
        if "model" not in data.results:
            raise ConfigError("step 'validate.model': needs 'uses.model', the step whose model it validates")
        rec = data.recording
        return validate_model(data.results["model"], rec.experiment(e), recording=rec, **opts)

    # the check sees (experiment, model, *, options): the data argument first, the result it uses next
    order = [ps["experiment"], ps["model"], *(p for n, p in ps.items() if n not in ("experiment", "model"))]
    register_step("validate.model", _signature_only(validate_model, order), data="experiments", uses=("model",),
                  call=call)


_register_validate_model()


def _register_streaming() -> None:
    from flexid.identify import streaming

    _file_step("arx.stream", streaming.fit_arx_stream)
    _file_step("frf.stream", streaming.measure_frf_stream)
    _file_step("broadband_frf.stream", streaming.measure_broadband_frf_stream)


_register_streaming()

# ----------------------------------------------------------------------------- adapters
# Thin wrappers where the library function's call shape differs from the step's; each
# calls exactly the function the CLI command calls.
def regress_step(recording: Any, *, template: str | None = None, job: str | None = None,
                 allow_model_code: bool = False, validate_on: Any = None, fs: float | None = None,
                 derivative: str | None = None) -> Any:
    """Staged regression (``flexid regress``): a built-in ``template`` bound to the input, or a ``job`` file.

    ``fs`` [Hz]: with ``template``, the experiments sampled at that rate (``flexid regress
    --template ... --fs``; default the highest rate); ``derivative``: every stage's derivative
    estimator (``--derivative``; default the template's for the rate).
    ``allow_model_code``: the job may name a model module outside flexid (its code runs);
    ``flexid batch --allow-model-code`` sets it for every regress step. ``validate_on``:
    held-out experiment name(s), as ``flexid regress --validate-on``."""
    from flexid.identify.regression import load_job, run_job
    from flexid.identify.regression.templates import template as make_template, template_names

    if (template is None) == (job is None):
        raise ConfigError(f"regress: give exactly one of the options 'template' ({', '.join(template_names())}) "
                          f"or 'job'")
    if template is None and (fs is not None or derivative is not None):
        raise ConfigError(f"regress: options 'fs' ({fs!r}) and 'derivative' ({derivative!r}) go with 'template'; "
                          f"a job file names its experiments and processing itself")
    j = make_template(template, recording, fs=fs, derivative=derivative) if template is not None else load_job(job)
    return run_job(j, recording, allow_model_code=allow_model_code, validate_on=validate_on)


def scara_compare_step(*, params: Any = None, workers: int = 1, fs: float = 1000.0, link: str = "measured",
                       t_motion: float | None = None, laws: list | None = None,
                       plant_params: dict | None = None) -> Any:
    """Farah Table 4 (``flexid scara compare``): MBC vs rigid CT vs FF+PD on the Table 3 task.

    ``workers`` is the library's own process count; 1 by default inside a batch, whose
    pool is the parallel layer. ``plant_params`` (e.g. ``{Jm1 = 0.2, Jm2 = 0.2}``) change
    the simulated robot AND the controllers' model (an assumed value such as the rotor
    inertia is an assumption of both); ``params`` still overrides the model."""
    from flexid.control.scara import scara_model
    from flexid.validate.scara import LAWS, compare

    plant = None
    if plant_params:
        import dataclasses

        plant = _plant("scara-s600", plant_params)
        base = scara_model(params)
        over = {k: v for k, v in dataclasses.asdict(plant.params).items() if k in plant_params}
        params = {**{k: getattr(base.params, k) for k in base.sources if not base.sources[k].startswith("default")},
                  **over}
    return compare(params, plant=plant, workers=workers, fs=fs, link=link, t_motion=t_motion,
                   laws=tuple(laws) if laws else LAWS)


def scara_sensitivity_step(*, parameter: str, steps: int, params: Any = None, t_r: float | None = None,
                           workers: int = 1) -> Any:
    """Farah Table 5 (``flexid scara sensitivity``): MBC with model errors on one parameter."""
    from flexid.validate.scara import sensitivity

    return sensitivity(parameter, steps, params, t_r0=t_r, workers=workers)


def spring_quasi_static_step(experiments: Any, *, recording: Any, known: dict | None = None, options: Any) -> Any:
    """``flexid spring quasi-static``: r, Im, Cm, Fm from the setup's plant parameters, then
    ``/nominal``, then ``known`` overrides. ``options``: a
    :class:`~flexid.identify.springs.QuasiStaticSpringOptions` (the step is registered with
    its fields as keyword options)."""
    import dataclasses

    from flexid.identify.springs import fit_quasi_static_springs
    from flexid.plants import get_plant

    kn: dict = {}
    if recording.setup:
        p = get_plant(recording.setup).params
        kn = {f.name: float(getattr(p, f.name)) for f in dataclasses.fields(p)
              if isinstance(getattr(p, f.name), (int, float))}
    kn.update({k: v.value for k, v in recording.nominal.items()})
    kn.update(known or {})
    exps = [recording.experiment(e) if isinstance(e, str) else e for e in experiments]
    return fit_quasi_static_springs(exps, known=kn, **{f.name: getattr(options, f.name)
                                                       for f in dataclasses.fields(options)})


def spring_frequencies_step(*, plant: str, table_9_4: bool = True, params: list | None = None,
                            source: str = "generic", pose: list | None = None) -> Any:
    """``flexid spring stepped-sine --table-9-4``: springs matching the measured resonances."""
    from flexid.identify.springs import fit_spring_frequencies, table_9_4_measurements
    from flexid.plants import get_plant

    if not table_9_4:
        raise ConfigError("spring.frequencies: only the thesis' Table 9.4 measurements are wired (table_9_4 = true)")
    return fit_spring_frequencies(get_plant(plant), table_9_4_measurements(), params=tuple(params or ("Kj2", "Kj3")),
                                  source=source, pose=pose)


def spring_modal_step(*, plant: str = "scara-s600", farah: bool = True) -> Any:
    """``flexid spring modal --farah``: stiffness from Farah Table 1's natural frequencies (Table 2's K as reference)."""
    from flexid.identify.springs import farah_table_1, fit_modal_springs
    from flexid.plants import get_plant

    if not farah:
        raise ConfigError("spring.modal: only Farah's Table 1 is wired (farah = true)")
    p = get_plant(plant)
    freqs, zeta = farah_table_1()
    return fit_modal_springs(freqs, mass_matrix=p.link_mass_matrix, stderr_hz=None, zeta=zeta,
                             reference_k=[p.params.k1, p.params.k2])


def spring_modal_data_step(experiments: list, *, plant: str = "scara-s600", output: str | list | None = None,
                           n_modes: int = 2) -> Any:
    """``flexid spring modal --data``: Farah eq. 4 on modal tests (free responses at several poses)."""
    from flexid.identify.springs import fit_modal_springs_from_data
    from flexid.plants import get_plant

    p = get_plant(plant)
    return fit_modal_springs_from_data(experiments, output=output or ["q1", "q2"],
                                       mass_matrix=p.link_mass_matrix, n_modes=n_modes)


def spring_compare_step(results: list, *, labels: list | None = None, level: float = 0.95,
                        table_9_5: bool = False) -> Any:
    """``flexid spring compare``: cross-method table (like Table 9.5), optionally with the thesis' columns."""
    from flexid.identify.springs import compare_springs

    ref = None
    if table_9_5:
        from flexid.plants.kuka_ir161 import TABLE_9_5

        ref = {f"thesis {k}": v for k, v in TABLE_9_5.items() if "Kj2" in v}
    return compare_springs(results, labels=labels or None, level=level, reference=ref)


def tip_relation_step(experiments: list, *, strain: str = "strain", theta: str = "theta_m",
                      tip: str = "y_tip") -> Any:
    """The static tip relation ``y_tip = a_p1 strain + a_p2 theta_m`` (thesis eq. 6.6) as a result,
    fitted by :func:`flexid.control.linear.fit_tip_relation` on the first experiment."""
    from flexid.control.linear import TipRelationResult, fit_tip_relation

    a1, a2 = fit_tip_relation(experiments[0], strain=strain, theta=theta, tip=tip)
    return TipRelationResult(method="tip_relation", names=("a_p1", "a_p2"), values=[a1, a2], units=("m", "m/rad"),
                             settings={"strain": strain, "theta": theta, "tip": tip})


def _gain_params(ctrl: Any) -> tuple[tuple[str, ...], list[float]]:
    """``K1..Kn`` of a state-feedback controller (a 1-D gain array ``K``), else nothing."""
    K = ctrl.arrays.get("K") if hasattr(ctrl, "arrays") else None
    if K is None or np.ndim(K) != 1:
        return (), []
    return tuple(f"K{i + 1}" for i in range(len(K))), [float(v) for v in K]


def _plant(plant: str, plant_params: dict | None) -> Any:
    from flexid.plants import get_plant

    return get_plant(plant, **{k: (int(v) if k == "n_modes" else float(v)) for k, v in (plant_params or {}).items()})


def _check_design_options(options: Mapping[str, Any]) -> tuple[str | None, str] | None:
    """The ``method`` of a design step is a registered one, and its ``design_options`` are that
    method's options with values its options type accepts (:func:`flexid.control.registry.check_design_options`)."""
    from flexid.control.registry import check_design_options
    from flexid.errors import OptionError

    try:
        check_design_options(options["method"], dict(options.get("design_options") or {}))
    except OptionError as e:
        return ("method" if "method must be one of" in str(e) else "design_options"), str(e)
    return None


def design_step(*, model: Any, method: str, h2: Any = None, tip: Any = None, design_options: dict | None = None) -> Any:
    """``flexid design``: the controller designed from ``model``, as a result whose parameters are the
    state-feedback gains ``K1..Kn`` (in the model's input units per state unit) and whose
    ``settings["controller"]`` holds the method, settings and design pole moduli."""
    from flexid.control.design import DesignResult, design

    opts = dict(design_options or {})
    if tip is not None:
        opts.setdefault("tip", (tip["a_p1"], tip["a_p2"]))
    ctrl = design(model, method=method, h2=h2, **opts)
    names, values = _gain_params(ctrl)
    poles = np.asarray(ctrl.design_poles) if ctrl.design_poles is not None else np.zeros(0)
    return DesignResult(method="design", names=names, values=values, units=("input/state",) * len(names),
                        fit={"max_design_pole_modulus": float(np.max(np.abs(poles))) if poles.size else None},
                        settings={"controller": {"method": ctrl.method, "plant": ctrl.plant, "dt": ctrl.dt,
                                                 "settings": dict(ctrl.settings)}},
                        inputs=tuple(getattr(model, "inputs", ())), warnings=tuple(ctrl.warnings))


def stability_limit_step(*, model: Any, plant: str, task: str, h2: Any = None, tip: Any = None,
                         plant_params: dict | None = None, f_lo: float = 2.0, f_hi: float = 15.0,
                         tol_hz: float = 0.05, design_options: dict | None = None) -> Any:
    """The dominant-pole frequency at which the one-link loop on ``plant`` turns unstable
    (:func:`flexid.validate.stability.dominant_pole_limit`, thesis 6.4.2's 8 Hz)."""
    from flexid.validate.stability import dominant_pole_limit

    opts = dict(design_options or {})
    if tip is not None:
        opts.setdefault("tip", (tip["a_p1"], tip["a_p2"]))
    return dominant_pole_limit(model, _plant(plant, plant_params), task, h2=h2, f_lo=f_lo, f_hi=f_hi, tol_hz=tol_hz,
                               design_options=opts)


def design_validate_step(*, model: Any, method: str, plant: str, task: str, h2: Any = None, tip: Any = None,
                         quantise: bool = True, design_options: dict | None = None,
                         plant_params: dict | None = None) -> Any:
    """``flexid design`` then ``flexid validate``: the controller designed from ``model`` and simulated
    in closed loop on ``plant`` doing ``task``. Returns the validation result; the controller's
    method, gains and settings are kept in ``settings["controller"]`` (the batch stores results,
    and a controller file is what ``flexid design -o`` writes); a state-feedback gain vector
    also as parameters ``K1..Kn``. ``plant_params``: parameters of the simulated plant to
    change, by name (``flexid validate --plant-params``), e.g. ``{n_modes = 2}``."""
    from flexid.control.design import design
    from flexid.validate import simulate_closed_loop

    opts = dict(design_options or {})
    if tip is not None:  # a tip-relation result (step "tip_relation"): track the tip, eq. 6.6
        opts.setdefault("tip", (tip["a_p1"], tip["a_p2"]))
    ctrl = design(model, method=method, h2=h2, **opts)
    res = simulate_closed_loop(ctrl, _plant(plant, plant_params), task, quantise=quantise)
    cinfo = {"method": ctrl.method, "plant": ctrl.plant, "dt": ctrl.dt, "settings": dict(ctrl.settings),
             "params": dict(ctrl.params)}
    names, values = _gain_params(ctrl)
    extra = {"names": names, "values": values, "units": ("input/state",) * len(names)} if names else {}
    return res.replace(settings={**res.settings, "controller": cinfo}, warnings=tuple(res.warnings) + tuple(ctrl.warnings),
                       **extra)


def validate_compare_step(results: list, *, labels: list | None = None, reference: str | None = None) -> Any:
    """The controller comparison table (:func:`flexid.validate.comparison_table`) as a result.

    With ``reference`` (one of ``labels``), every other result's fit metrics divided by the
    reference's become parameters ``<label>/<reference>:<metric>`` [1] (a seed's "reduced
    by a factor 8" is such a ratio).
    """
    from flexid.validate import comparison_table
    from flexid.validate.closed_loop import ComparisonResult

    t = comparison_table(results)
    if labels:
        if len(labels) != len(t.columns) - 1:
            raise ConfigError(f"validate.compare: {len(labels)} labels for {len(t.columns) - 1} results")
        from flexid.results import Table

        t = Table((t.columns[0], *labels), t.rows)
    names_, values_ = [], []
    if reference is not None:
        labs = list(t.columns[1:])
        if reference not in labs:
            raise ConfigError(f"validate.compare: reference {reference!r} is not one of the labels ({', '.join(labs)})")
        ref = results[labs.index(reference)]
        for lab, r in zip(labs, results):
            if lab == reference:
                continue
            for k, v in r.fit.items():
                rv = ref.fit.get(k)
                if isinstance(v, (int, float)) and isinstance(rv, (int, float)) and rv not in (0, None) \
                        and not isinstance(v, bool) and math.isfinite(v) and math.isfinite(rv):
                    names_.append(f"{lab}/{reference}:{k}")
                    values_.append(float(v) / float(rv))
    ins = tuple(dict.fromkeys(i for r in results for i in r.inputs))
    return ComparisonResult(method="validate.compare", tables={"comparison": t}, inputs=ins, names=tuple(names_),
                            values=values_, units=("1",) * len(names_),
                            settings={"compared": [r.settings.get("controller", {}).get("method", r.name)
                                                   for r in results], "reference": reference})


def _register_adapters() -> None:
    from flexid.identify import springs

    register_step("regress", regress_step, data="recording")
    register_step("scara.compare", scara_compare_step, data="none", uses=("params",))
    from flexid.identify.geometry import simulated_circles

    register_step("geometry.circles", simulated_circles, data="none")
    register_step("scara.sensitivity", scara_sensitivity_step, data="none", uses=("params",))
    design_uses = ("model", "h2", "tip")
    register_step("design.validate", design_validate_step, data="results", uses=design_uses,
                  check=_check_design_options)
    register_step("design", design_step, data="results", uses=design_uses, check=_check_design_options)
    register_step("design.stability_limit", stability_limit_step, data="results", uses=design_uses,
                  check=lambda o: _check_design_options({"method": "pole-placement", **o}))
    from flexid.control.linear import published_one_link_model

    register_step("one_link.published_model", published_one_link_model, data="none")
    register_step("tip_relation", tip_relation_step, data="experiments")
    register_step("validate.compare", validate_compare_step, data="results", uses=("*",))
    register_step("spring.static", springs.fit_static_springs,
                  call=lambda d, o: springs.fit_static_springs(d.recording.experiment(d.experiments[0]), **o))
    from flexid.identify.options import takes_options

    register_step("spring.quasi_static", takes_options(springs.QuasiStaticSpringOptions)(spring_quasi_static_step))
    register_step("spring.noise", springs.fit_noise_springs, data="recording")
    register_step("spring.frequencies", spring_frequencies_step, data="none")
    register_step("spring.modal", spring_modal_step, data="none")
    register_step("spring.modal_data", spring_modal_data_step, data="experiments")
    register_step("spring.compare", spring_compare_step, data="results", uses=("*",))


_register_adapters()

# steps whose module is imported when a job first names one (an import error is raised, not hidden)
for _name, _mod, _fn, _data, _uses in (
    ("friction.rundown", "flexid.identify.friction", "fit_rundown", "experiments", ()),
    ("friction.map", "flexid.identify.friction", "fit_friction_map", "experiments", ()),
    ("friction.breakaway", "flexid.identify.friction", "fit_breakaway", "experiments", ()),
    ("ss", "flexid.identify.subspace", "fit_subspace", "experiments", ()),
):
    register_lazy(_name, _mod, _fn, data=_data, uses=_uses)
