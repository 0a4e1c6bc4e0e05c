"""Exception tree of flexid.

Every error raised by the library is a :class:`FlexidError` and also the builtin
exception a caller would expect (``ValueError``, ``KeyError``, ...), so that
``except ValueError`` keeps working. Messages name the file, experiment, signal or
option, the rule that was broken and the value seen.
"""

from __future__ import annotations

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
