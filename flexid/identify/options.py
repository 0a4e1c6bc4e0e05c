"""Options types: one frozen dataclass per pipeline, the single source of its options.

A pipeline's options are the fields of a frozen dataclass made with :func:`option`
(default, one-line help, units, choices, the rule a value must satisfy). From it

* the library signature is derived (:func:`takes_options`: the options become keyword-only
  parameters with their defaults, so ``inspect.signature`` - and with it the batch step's
  checks, :meth:`flexid.batch.steps.StepKind.signature_params` - lists them),
* the values are checked once, when the options object is built (one-line
  :class:`~flexid.errors.OptionError` naming the option, the rule and the value), and an
  unknown option is refused with the list of the valid ones,
* the command line's options are checked against it field by field (same name,
  ``--stop-counts`` for ``stop_counts``, or ``--no-refine`` for a boolean on by default
  declared ``negated``, :func:`cli_spelling`; same default and help;
  ``tests/meta/test_option_surface.py``). They are written out in the command rather
  than generated from the type, because building the command tree at start-up must not
  import ``flexid.identify`` (tests/meta/test_startup_imports.py).

Example::

    @dataclass(frozen=True)
    class RundownOptions:
        stop_counts: float = option(2.0, "Rest detection threshold [encoder counts].", units="counts",
                                    rule="> 0 encoder counts", check=lambda v: v > 0)

    @takes_options(RundownOptions)
    def fit_rundown(experiments, *, inertia, options: RundownOptions): ...
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import math
import numbers
from typing import Any, Callable, Sequence

from flexid import results as _results
from flexid.errors import OptionError, refuse_unknown_options

__all__ = ["option", "option_fields", "cli_spelling", "build_options", "refused_options", "takes_options",
           "option_settings", "finite_positive", "finite_real"]


def option(default: Any, help: str, *, units: str | None = None, choices: Sequence[Any] | None = None,
           rule: str | None = None, check: Callable[[Any], bool] | None = None, integer: bool = False,
           minimum: int | None = None, short: str | None = None, negated: str | None = None) -> Any:
    """A field of an options type.

    Parameters
    ----------
    default : object
        The default value (None: "derived from the data", say how in ``help``; ``...``:
        required, no default).
    help : str
        One line, with units in brackets; the CLI shows it.
    units : str, optional
        SI units of the value.
    choices : sequence, optional
        The allowed values.
    rule, check : str and callable, optional
        ``check(value)`` is False for a bad value; the message says ``must be {rule}``.
        None passes when it is the default (it means "the default rule"); otherwise it is
        refused.
    integer, minimum : bool and int, optional
        The value must be an integer (not a bool) >= ``minimum``.
    short : str, optional
        A one-letter command-line alias (``"-m"``) besides ``--name-with-dashes``.
    negated : str, optional
        For a boolean that is on by default: the command line spells it only as the switch
        ``--no-name-with-dashes`` (parameter ``no_<name>``, default False), and this is
        that switch's help (:func:`cli_spelling`).
    """
    if negated is not None and default is not True:
        raise TypeError(f"option: negated= is for a boolean option on by default, got default {default!r}")
    meta = {"help": help, "units": units, "choices": tuple(choices) if choices is not None else None,
            "rule": rule, "check": check, "integer": integer, "minimum": minimum, "short": short,
            "negated": negated}
    if default is ...:
        return dataclasses.field(metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def cli_spelling(f: dataclasses.Field) -> tuple[str, str, Any, str]:
    """How the command line spells the option ``f``: parameter name, flag, default and help.

    ``("stop_counts", "--stop-counts", 2.0, help)`` for most options (default ``...`` for
    a required one); for a ``negated`` boolean ``("no_refine", "--no-refine", False, <the
    switch's help>)``.
    """
    m = f.metadata
    if m.get("negated") is not None:
        name = "no_" + f.name
        return name, "--" + name.replace("_", "-"), False, m["negated"]
    default = ... if f.default is dataclasses.MISSING else f.default
    return f.name, "--" + f.name.replace("_", "-"), default, m["help"]


def option_fields(cls: type) -> list[dataclasses.Field]:
    """The fields of an options type, in declaration order."""
    return list(dataclasses.fields(cls))


def option_settings(opts: Any, **used: Any) -> dict[str, Any]:
    """Every option of the options object ``opts`` under its own name, for a result's ``settings``.

    ``used``: options whose value the pipeline derived (a None default resolved from the
    data, a normalised value); they replace the given value, so the settings show what
    was applied. Only names of fields are accepted (anything else is not an option: add
    it to the settings under its own name next to these).
    """
    names = [f.name for f in option_fields(type(opts))]
    bad = [k for k in used if k not in names]
    if bad:
        raise TypeError(f"option_settings: {', '.join(bad)} are not options of {type(opts).__name__}")
    return {n: used[n] if n in used else getattr(opts, n) for n in names}


def finite_real(v: Any) -> bool:
    """True for a finite real number (not a bool)."""
    return isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)


def finite_positive(v: Any) -> bool:
    """True for a finite real number > 0 (not a bool)."""
    return isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v) and v > 0


def _check(who: str, f: dataclasses.Field, v: Any) -> None:
    m = f.metadata
    if v is None:
        if f.default is None:
            return  # None: the default rule
        rule = (m.get("rule") or (" or ".join(repr(c) for c in m["choices"]) if m.get("choices") else None)
                or (f"an integer >= {m.get('minimum') or 0}" if m.get("integer") else None))
        if rule:
            raise OptionError(f"{who}: {f.name} must be {rule}, got None")
        raise OptionError(f"{who}: {f.name} must not be None"
                          f"{'' if f.default is dataclasses.MISSING else f' (default {f.default!r})'}")
    if m.get("choices") is not None and v not in m["choices"]:
        opts = " or ".join(repr(c) for c in m["choices"])
        raise OptionError(f"{who}: {f.name} must be {opts}, got {v!r}")
    if m.get("integer"):
        lo = m.get("minimum") or 0
        if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < lo:
            raise OptionError(f"{who}: {f.name} must be an integer >= {lo}, got {v!r}")
    if m.get("check") is not None and not m["check"](v):
        raise OptionError(f"{who}: {f.name} must be {m.get('rule') or 'valid'}, got {v!r}")


def refused_options(cls: type, who: str, names: Sequence[str]) -> str | None:
    """The one-line reason why ``names`` are refused by the options type ``cls``, or None.

    An options type may declare ``REFUSED``, a mapping of option names it does not take
    (the options of a sibling pipeline it cannot honour, e.g. what a streamed fit cannot do
    on chunks) to the reason, a clause that follows the name (``"needs the whole record"``);
    such a name is refused with its reason instead of as an unknown option, by the library
    (:func:`build_options`) and by a batch step's check: ``"{who}: {name} {reason}"``,
    names with the same reason listed together, several reasons joined by ``"; "``.
    """
    refused = getattr(cls, "REFUSED", None) or {}
    bad = [k for k in names if k in refused]
    if not bad:
        return None
    groups: dict[str, list[str]] = {}
    for k in bad:   # names refused for the same reason share it
        groups.setdefault(refused[k], []).append(k)
    return f"{who}: " + "; ".join(f"{', '.join(ks)} {why}" for why, ks in groups.items())


def build_options(cls: type, who: str, values: dict[str, Any], also: Sequence[str] = ()) -> Any:
    """An options object from keyword values, every value checked.

    Parameters
    ----------
    cls : type
        The options dataclass.
    who : str
        Prefix of the messages (the function).
    values : dict
        The keyword options given.
    also : sequence of str
        Other valid keywords of the function, listed when one is unknown.

    Raises
    ------
    OptionError
        An unknown option (with the valid ones), one the type refuses with a reason
        (:func:`refused_options`), a required one missing, a value that
        breaks its field's rule, or values that do not go together (the type's
        ``check_together(who)``, if it has one).
    """
    fields = option_fields(cls)
    names = [f.name for f in fields]
    why = refused_options(cls, who, [k for k in values if k not in names])
    if why is not None:
        raise OptionError(why)
    refuse_unknown_options(who, {k: v for k, v in values.items() if k not in names}, list(also) + names)
    missing = [f.name for f in fields if f.default is dataclasses.MISSING and f.name not in values]
    if missing:
        raise OptionError(f"{who}: option(s) {', '.join(missing)} required")
    for f in fields:
        if f.name in values:
            _check(who, f, values[f.name])
    opts = cls(**values)
    if hasattr(opts, "check_together"):
        opts.check_together(who)
    return opts


def takes_options(cls: type) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator: the function's keyword options are the fields of ``cls``.

    The decorated function is declared with a keyword-only parameter ``options`` (the
    options object) after its own parameters; the public signature replaces it by the
    fields of ``cls`` as keyword-only parameters with their defaults, so callers (and the
    batch step's checks, and the meta tests) see ``fit(experiments, *, inertia, method=...,
    stop_counts=2.0, ...)``. Unknown keywords are refused with the valid ones listed.
    """
    def deco(fn: Callable[..., Any]) -> Callable[..., Any]:
        sig = inspect.signature(fn)
        own = [p for p in sig.parameters.values() if p.name != "options"]
        own_kw = [p.name for p in own if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)]
        extra = [inspect.Parameter(f.name, inspect.Parameter.KEYWORD_ONLY, annotation=f.type,
                                   default=inspect.Parameter.empty if f.default is dataclasses.MISSING else f.default)
                 for f in option_fields(cls)]

        @functools.wraps(fn)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            mine = {k: kwargs.pop(k) for k in list(kwargs) if k in own_kw}
            opts = build_options(cls, fn.__name__, kwargs,
                                 also=[p.name for p in own if p.kind is p.KEYWORD_ONLY])
            return fn(*args, options=opts, **mine)

        wrapper.__signature__ = sig.replace(parameters=own + extra)  # type: ignore[attr-defined]
        wrapper.options_type = cls  # type: ignore[attr-defined]
        return wrapper

    return deco


_results._OPTIONS_BUILDER[0] = build_options   # Result.options() rebuilds a result's options with it
