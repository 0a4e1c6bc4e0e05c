"""Exception tree of flexid.

Every error raised by the library is a :class:`FlexidError` and also the builtin
exception a caller would expect (``ValueError``, ``KeyError``, ...), so that
``except ValueError`` keeps working. Messages name the file, experiment, signal or
option, the rule that was broken and the value seen.
"""

from __future__ import annotations

import numbers
from typing import Any, Callable, Iterable, Mapping

__all__ = [
    "FlexidError",
    "DataFormatError",
    "ValidationError",
    "NotFoundError",
    "OptionError",
    "ConfigError",
    "IdentificationError",
    "SimulationError",
    "OutputError",
    "FlexidWarning",
    "check_int",
    "keyword_options",
    "refuse_unknown_options",
    "did_you_mean",
    "RENAMED_OPTIONS",
    "renamed_option",
]


class FlexidError(Exception):
    """Base class of every error flexid raises on purpose."""


class DataFormatError(FlexidError, ValueError):
    """A file does not follow the flexid HDF5 contract (docs/data-format.md)."""


class ValidationError(DataFormatError):
    """An in-memory object breaks a rule of the data contract."""


class NotFoundError(FlexidError, KeyError):
    """A named experiment, signal, parameter or plant does not exist."""

    def __str__(self) -> str:  # KeyError would repr() the message
        return str(self.args[0]) if self.args else ""


class OptionError(FlexidError, ValueError):
    """An option has a value outside its allowed range or type."""


class ConfigError(FlexidError, ValueError):
    """A job or stage configuration is inconsistent."""


class IdentificationError(FlexidError, ValueError):
    """An estimator cannot produce a trustworthy answer from the data given."""


class SimulationError(FlexidError, RuntimeError):
    """A simulation could not be carried out (diverged, bad input signal...)."""


class OutputError(FlexidError, OSError):
    """An output cannot be written: it would replace a file the command reads, or a folder
    another job owns, or the write failed (disk full, permission denied, read-only folder...)."""

    def __str__(self) -> str:  # OSError would format "[Errno n] ..." from its args
        return str(self.args[0]) if self.args else ""


class FlexidWarning(UserWarning):
    """Warnings flexid emits when a result can still be produced but is doubtful."""


# ---------------------------------------------------------------------- the option checks every pipeline shares
def keyword_options(fn: Callable[..., Any]) -> list[str]:
    """The keyword-only parameter names of ``fn``, in signature order (its options)."""
    import inspect

    return [p.name for p in inspect.signature(fn).parameters.values() if p.kind is p.KEYWORD_ONLY]


#: Options renamed because one name meant two concepts: old name -> new name. A refused
#: option found here is answered with its new name wherever the new name is an option
#: (``level`` stays the confidence level of intervals, ``conf_int(level=)``; the level of the
#: residual whiteness and independence tests is ``residual_test_level``, the name of its
#: diagnostic).
RENAMED_OPTIONS: dict[str, str] = {"level": "residual_test_level"}


def renamed_option(name: str, valid: Iterable[str]) -> str | None:
    """The new name of the renamed option ``name`` (:data:`RENAMED_OPTIONS`) if it is among
    ``valid``, else ``None``."""
    new = RENAMED_OPTIONS.get(name)
    return new if new is not None and new in set(valid) else None


def did_you_mean(unknown: Iterable[str], valid: Iterable[str]) -> str:
    """``"; did you mean 'input'?"`` for an unknown option close to a valid one (a renamed
    option, :func:`renamed_option`, or a misspelled one, :func:`difflib.get_close_matches` at
    0.8), else ``""``; with several, ``"; did you mean 'input' for 'inputs', 'output' for
    'outputs'?"``."""
    import difflib

    valid = list(valid)
    pairs = [(k, m[0]) for k in unknown
             for m in [[renamed_option(k, valid)] if renamed_option(k, valid)
                       else difflib.get_close_matches(k, valid, n=1, cutoff=0.8)] if m]
    if not pairs:
        return ""
    if len(pairs) == 1:
        return f"; did you mean {pairs[0][1]!r}?"
    return "; did you mean " + ", ".join(f"{v!r} for {k!r}" for k, v in pairs) + "?"


def refuse_unknown_options(who: str, unknown: Mapping[str, Any], options: Iterable[str] | Callable[..., Any] = ()
                           ) -> None:
    """Raise the one-line :class:`OptionError` for options a function does not take.

    Parameters
    ----------
    who : str
        Prefix of the message (the function or command).
    unknown : mapping
        The leftover ``**kwargs``; nothing happens when it is empty.
    options : iterable of str or callable
        The valid option names, listed in the message; a function stands for its
        keyword-only parameters (:func:`keyword_options`).

    Raises
    ------
    OptionError
        ``"{who}: unknown option(s) a, b (options: x, y, ...)"``, followed by
        ``"; did you mean 'x'?"`` when one is close to a valid option (:func:`did_you_mean`).
    """
    if not unknown:
        return
    valid = keyword_options(options) if callable(options) else list(options)
    tail = f" (options: {', '.join(valid)})" if valid else ""
    raise OptionError(f"{who}: unknown option(s) {', '.join(sorted(unknown))}{tail}"
                      f"{did_you_mean(sorted(unknown), valid)}")


def check_int(who: str, name: str, value: object, minimum: int = 0, *, allow_none: bool = False) -> int | None:
    """``value`` as an int if it is an integer (not a bool) >= ``minimum``.

    Raises
    ------
    OptionError
        ``"{who}: {name} must be an integer >= {minimum}, got {value!r}"`` (``or None``
        appended when ``allow_none``).
    """
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise OptionError(f"{who}: {name} must be an integer >= {minimum}{' or None' if allow_none else ''}, "
                          f"got {value!r}")
    return int(value)
