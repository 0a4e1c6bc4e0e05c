"""The result object every pipeline returns (shape: docs/results.md).

A :class:`Result` is a frozen dataclass with named parameters, their covariance and
standard errors, ``conf_int()``, fit diagnostics, the settings it ran with, provenance
(input files with their SHA-256, flexid version, creation time), ``summary()`` (text,
HTML and a table), ``to_dict()`` (what ``--json`` prints) and ``save()``/``load()`` to
HDF5 under ``/results/<name>/``. LTI results also carry the model object.

Pipelines subclass it to add convenience accessors and to declare the type of their
diagnostics (``diagnostics_type``, a :class:`Diagnostics` dataclass stored under the same
keys as a mapping); everything that must survive ``save``/``load`` lives in the base fields
(``arrays`` for time/frequency histories, ``tables`` for report tables), and a subclass's
own typed fields are rebuilt from them when a result is read (``_from_stored``).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import functools
import html as _html
import json
import math
import os
import warnings
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, ClassVar, Mapping, Sequence

import h5py
import numpy as np

from flexid import __version__
from flexid.data.io import atomic_h5, atomic_path, file_sha256, open_h5, read_attr
from flexid.errors import DataFormatError, FlexidError, FlexidWarning, NotFoundError, OptionError, ValidationError
from flexid.lti import Mode, StateSpace, TransferFunction, TransferMatrix

__all__ = ["Estimate", "InputRef", "Table", "Result", "Summary", "load_result", "list_results", "input_ref",
           "provenance", "check_result", "result_class", "Diagnostics", "NoDiagnostics", "ResidualDiagnostics",
           "diagnostic", "ABSENT"]


@dataclass(frozen=True)
class Estimate:
    """One named estimate: value, standard error and units."""

    name: str
    value: float
    stderr: float | None
    units: str

    def to_dict(self) -> dict:
        return {"value": _num(self.value), "stderr": _num(self.stderr), "units": self.units}


@dataclass(frozen=True)
class InputRef:
    """Provenance of one input: file path, its SHA-256 and the experiment used."""

    path: str
    sha256: str | None
    experiment: str | None = None

    def to_dict(self) -> dict:
        return {"path": self.path, "sha256": self.sha256, "experiment": self.experiment}


def input_ref(recording: Any, experiment: str | None = None) -> InputRef:
    """An :class:`InputRef` for a :class:`~flexid.data.Recording` (or a path)."""
    if isinstance(recording, (str, os.PathLike)):
        p = str(recording)
        return InputRef(p, file_sha256(p) if os.path.exists(p) else None, experiment)
    return InputRef(recording.path or "<memory>", recording.sha256, experiment)


def provenance(items: Any, recording: Any = None) -> tuple[InputRef, ...]:
    """The ``inputs`` of a result computed from ``items``: the one way every pipeline fills them.

    Parameters
    ----------
    items : Experiment, Result, Recording, str, or a sequence of them
        What the pipeline was given, in order:

        - an :class:`~flexid.data.Experiment` read from a file: that file's path and
          SHA-256 (set by :func:`flexid.data.read`, hashed once per file) and the
          experiment's name; one built in memory: ``recording``'s path and hash if
          given, else ``"<memory>"`` (no hash);
        - a name (str): the experiment of that name in ``recording``;
        - a :class:`~flexid.data.Recording`: its file (or ``"<memory>"``), no experiment;
        - a :class:`Result`: its own ``inputs`` (the data it was computed from), then,
          if it was loaded by :func:`load_result`, its file with that file's SHA-256;
        - any other object with a ``_source`` path (e.g. measurements read from a JSON
          file): that file; without one, nothing.
    recording : Recording, optional
        Where names and in-memory experiments come from.

    Returns
    -------
    tuple of InputRef
        In order, each reference once.
    """
    from flexid.data.model import Experiment, Recording

    if items is None:
        items = ()
    elif isinstance(items, (str, Experiment, Recording, Result)) or not hasattr(items, "__iter__"):
        items = (items,)
    out: list[InputRef] = []
    for it in items:
        if isinstance(it, Experiment):
            if it._source is not None:
                out.append(InputRef(it._source[0], it._source[1], it.name))
            elif recording is not None:
                out.append(input_ref(recording, it.name))
            else:
                out.append(InputRef("<memory>", None, it.name))
        elif isinstance(it, str):
            out.append(input_ref(recording, it) if recording is not None else InputRef("<memory>", None, it))
        elif isinstance(it, Recording):
            out.append(input_ref(it))
        elif isinstance(it, Result):
            out.extend(it.inputs)
            if getattr(it, "_source", None) is not None:
                out.append(input_ref(it._source))
        elif getattr(it, "_source", None) is not None:
            out.append(input_ref(it._source))
    return tuple(dict.fromkeys(out))


#: columns of every measured-FRF table (``tables["frf"]`` / ``"frf:<output>"``, docs/results.md):
#: ``std`` is the standard deviation of the complex value, ``quality`` the output SNR [dB]
#: (from the harmonic fit, the noise lines or the coherence ``g2 / (1 - g2)``, always in dB),
#: ``distortion`` the harmonic-to-fundamental ratio
FRF_COLUMNS = ("freq_hz", "re", "im", "std", "quality", "distortion")


@dataclass(frozen=True)
class Table:
    """A report table: column names (with units) and rows."""

    columns: tuple[str, ...]
    rows: tuple[tuple[Any, ...], ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "columns", tuple(self.columns))
        object.__setattr__(self, "rows", tuple(tuple(r) for r in self.rows))
        for i, r in enumerate(self.rows):
            if len(r) != len(self.columns):
                raise OptionError(f"table: row {i} has {len(r)} cells for {len(self.columns)} columns")

    def to_dict(self) -> dict:
        return {"columns": list(self.columns), "rows": [[_jsonable(c) for c in r] for r in self.rows]}

    def to_pandas(self):
        import pandas as pd

        return pd.DataFrame(list(self.rows), columns=list(self.columns))

    @classmethod
    def from_dict(cls, d: Mapping) -> "Table":
        return cls(tuple(d["columns"]), tuple(tuple(r) for r in d["rows"]))


def _num(v: Any) -> Any:
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def _jsonable(v: Any) -> Any:
    if isinstance(v, (np.floating, float)):
        return _num(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, np.ndarray):
        return [_jsonable(x) for x in v.tolist()]
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, Mapping):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, complex):
        return {"re": _num(v.real), "im": _num(v.imag)}
    if dataclasses.is_dataclass(v) and hasattr(v, "to_dict"):
        return v.to_dict()
    return v


@dataclass(frozen=True)
class Summary:
    """A result summary: plain text, HTML and the parameter table.

    ``columns``/``rows`` hold the parameter table (first column the parameter name);
    :attr:`table` gives it as a pandas DataFrame, importing pandas only when asked.
    """

    text: str
    html: str
    columns: tuple[str, ...] = ()
    rows: tuple[tuple[Any, ...], ...] = ()

    @property
    def table(self) -> Any:
        """The parameter table as a pandas DataFrame indexed by ``parameter`` (None if empty)."""
        if not self.columns:
            return None
        import pandas as pd

        df = pd.DataFrame([r[1:] for r in self.rows], columns=list(self.columns[1:]))
        df.index = pd.Index([r[0] for r in self.rows], name=self.columns[0])
        return df

    def __str__(self) -> str:
        return self.text

    def __repr__(self) -> str:
        first = self.text.splitlines()[0] if self.text else ""
        return f"<Summary: {first} ({len(self.rows)} rows)>"

    def _repr_html_(self) -> str:
        return self.html


def _cell(v: Any) -> str:
    if isinstance(v, (float, np.floating)):
        return "NaN" if math.isnan(v) else f"{v:.6g}"
    return str(v)


def _text_table(columns: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """Fixed-width text table: the first column left-aligned, the others right-aligned."""
    cells = [[_cell(v) for v in r] for r in rows]
    width = [max([len(c)] + [len(r[j]) for r in cells]) for j, c in enumerate(columns)]
    head = " ".join([columns[0].ljust(width[0])] + [c.rjust(w) for c, w in zip(columns[1:], width[1:])])
    lines = [head] + [" ".join([r[0].ljust(width[0])] + [c.rjust(w) for c, w in zip(r[1:], width[1:])])
                      for r in cells]
    return "\n".join(lines)


def _html_table(columns: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    esc = _html.escape
    head = "".join(f"<th>{esc(c)}</th>" for c in columns)
    body = "".join("<tr>" + f"<th>{esc(_cell(r[0]))}</th>" + "".join(f"<td>{esc(_cell(v))}</td>" for v in r[1:])
                   + "</tr>" for r in rows)
    return f'<table class="dataframe"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'


def _model_from_dict(d: Mapping | None) -> TransferFunction | StateSpace | TransferMatrix | None:
    if d is None:
        return None
    if "matrix" in d:
        return TransferMatrix.from_dict(dict(d))
    return StateSpace.from_dict(d) if "A" in d else TransferFunction.from_dict(d)


def _mode_to_dict(m: Mode) -> dict:
    """A mode as JSON, with its root (``root_re``, ``root_im``) so that it reads back whole."""
    return dict(m.to_dict(), root_re=float(m.root.real), root_im=float(m.root.imag))


def _mode_from_dict(d: Mapping) -> Mode:
    return Mode(d["freq_hz"], d["damping"], complex(d.get("root_re", 0.0), d.get("root_im", 0.0)),
                d.get("freq_hz_stderr"), d.get("damping_stderr"))


# ----------------------------------------------------------------------------- typed diagnostics
class _Absent:
    """The value of a diagnostic a pipeline did not compute: its key is not stored (falsy)."""

    def __repr__(self) -> str:
        return "ABSENT"

    def __bool__(self) -> bool:
        return False

    def __reduce__(self) -> str:
        return "ABSENT"  # one object, also across processes (the batch pool pickles results)


#: a diagnostic that was not computed: the result holds no such key
ABSENT: Any = _Absent()


def diagnostic(help: str, *, key: str | None = None, prefix: str | None = None,
               per_output: type | None = None) -> Any:
    """A field of a :class:`Diagnostics` type; :data:`ABSENT` unless the pipeline sets it.

    Parameters
    ----------
    help : str
        What the value is, in one line, with its units in brackets.
    key : str, optional
        The stored key, when the field's name must differ from the key the files have
        always used (default: the field's name).
    prefix : str, optional
        The field is a mapping ``{name: value}`` stored as one key per entry,
        ``prefix + name`` (``"stage "``: ``"stage link"``).
    per_output : type, optional
        A :class:`Diagnostics` type: the field is a mapping ``{output: diagnostics}``
        stored as ``key[output]`` for each of that type's keys, output after output.
    """
    return field(default=ABSENT, metadata={"help": help, "key": key, "prefix": prefix, "per_output": per_output})


@dataclass(frozen=True, repr=False)
class Diagnostics(Mapping):
    """The typed diagnostics of one method: a frozen dataclass of :func:`diagnostic` fields.

    A :class:`Result` subclass names its type (``diagnostics_type``); the pipeline builds
    the object and the report, the plots and ``summary()`` read its attributes. It is also
    a read-only mapping of the stored keys of the fields that are set (``d["rank"]``,
    ``d.get``, ``d.items()``, ``"rank" in d``), in field order: what ``to_dict`` writes
    and ``save`` stores, the keys files have always held. A key the type does not declare
    is refused (:meth:`from_mapping`), when a pipeline builds the result as when a file is
    read: an unknown key is a pipeline that changed without its type, or a file of another
    program.
    """

    @classmethod
    def keys_doc(cls) -> dict[str, str]:
        """``{stored key: help}`` of every field (``"stage <name>"``, ``"<key>[<output>]"`` for
        the mapping fields)."""
        out = {}
        for f in dataclasses.fields(cls):
            m = f.metadata
            k = (m["prefix"] + "<name>" if m.get("prefix") else "<key>[<output>]" if m.get("per_output")
                 else m.get("key") or f.name)
            out[k] = m.get("help", "")
        return out

    @classmethod
    def declares(cls, key: str) -> bool:
        """Whether ``key`` is one this type stores (a field's key, ``prefix<name>``, ``key[output]``)."""
        for f in dataclasses.fields(cls):
            m = f.metadata
            if m.get("prefix"):
                if key.startswith(m["prefix"]):
                    return True
            elif m.get("per_output"):
                head, sep, _ = key.partition("[")
                if sep and key.endswith("]") and m["per_output"].declares(head):
                    return True
            elif key == (m.get("key") or f.name):
                return True
        return False

    def _entries(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            m = f.metadata
            if v is ABSENT:
                continue
            if m.get("prefix"):
                out.update((m["prefix"] + k, x) for k, x in v.items())
            elif m.get("per_output"):
                out.update((f"{k}[{o}]", x) for o, d in v.items() for k, x in d.items())
            else:
                out[m.get("key") or f.name] = v
        return out

    def __getitem__(self, key: str) -> Any:
        return self._entries()[key]

    def __iter__(self):
        return iter(self._entries())

    def __len__(self) -> int:
        return len(self._entries())

    def __repr__(self) -> str:
        shown = ", ".join(f"{f.name}={getattr(self, f.name)!r}" for f in dataclasses.fields(self)
                          if getattr(self, f.name) is not ABSENT)
        return f"{type(self).__name__}({shown})"

    def to_dict(self) -> dict[str, Any]:
        """The stored keys and values (JSON-ready through :func:`_jsonable`)."""
        return _jsonable(self._entries())

    @classmethod
    def from_mapping(cls, d: Mapping[str, Any], *, who: str) -> "Diagnostics":
        """The typed object of the stored keys ``d`` (the inverse of the mapping view).

        Raises
        ------
        ValidationError
            A key the type does not declare; the message names ``who`` (the method) and
            the valid keys.
        """
        fields = dataclasses.fields(cls)
        plain = {f.metadata.get("key") or f.name: f for f in fields
                 if not (f.metadata.get("prefix") or f.metadata.get("per_output"))}
        prefixed = [f for f in fields if f.metadata.get("prefix")]
        per = [f for f in fields if f.metadata.get("per_output")]
        values: dict[str, Any] = {}
        unknown = []
        for k, v in d.items():
            k = str(k)
            if k in plain:
                values[plain[k].name] = v
                continue
            f = next((f for f in prefixed if k.startswith(f.metadata["prefix"])), None)
            if f is not None:
                values.setdefault(f.name, {})[k[len(f.metadata["prefix"]):]] = v
                continue
            head, _, out = k[:-1].partition("[") if k.endswith("]") else (k, "", "")
            f = next((f for f in per if out and f.metadata["per_output"].declares(head)), None)
            if f is None:
                unknown.append(k)
                continue
            values.setdefault(f.name, {}).setdefault(out, {})[head] = v
        if unknown:
            raise ValidationError(f"{who}: unknown diagnostics {', '.join(repr(k) for k in unknown)} "
                                  f"(valid for {cls.__name__}: {', '.join(cls.keys_doc())})")
        for f in per:
            if f.name in values:
                sub = f.metadata["per_output"]
                values[f.name] = {o: sub.from_mapping(x, who=f"{who} [{o}]") for o, x in values[f.name].items()}
        return cls(**values)


@dataclass(frozen=True, repr=False)
class NoDiagnostics(Diagnostics):
    """The diagnostics of a method that reports none."""


@dataclass(frozen=True, repr=False)
class ResidualDiagnostics(Diagnostics):
    """The residual tests of :func:`flexid.signals.metrics.residual_tests` under the names every
    pipeline uses (``ResidualTests.diagnostics()``: ``fit_arx``, ``validate_model``)."""

    residual_whiteness_p: float = diagnostic("Ljung-Box p-value of the residual autocorrelation [1].")
    residual_ljung_box_q: float = diagnostic("Ljung-Box statistic of the residual autocorrelation [1].")
    residual_corr_bound: float = diagnostic("Band of each residual correlation at residual_test_level [1].")
    residual_test_level: float = diagnostic("Confidence level of the band and of the two tests [1].")
    residual_autocorr_max: float = diagnostic("Largest |autocorrelation| at lags 1..residual_max_lag [1].")
    residual_autocorr_outside: int = diagnostic("Lags whose autocorrelation leaves the band [count].")
    residual_input_xcorr_max: float = diagnostic("Largest |residual-input cross-correlation| [1].")
    residual_input_xcorr_outside: int = diagnostic("Lags whose cross-correlation leaves the band [count].")
    residual_input_xcorr_p: float = diagnostic("p-value of the input independence test (least over inputs) [1].")
    residual_max_lag: int = diagnostic("Largest lag of the tests [samples].")
    residuals_white: bool = diagnostic("The whiteness test does not reject at residual_test_level.")
    residuals_independent: bool = diagnostic("The independence test does not reject at residual_test_level "
                                             "(for every input).")

    def band(self) -> tuple[float, float] | None:
        """``(residual_corr_bound, residual_test_level)``: the confidence band the residual
        correlation plots shade, None when the tests were not run."""
        if self.residual_corr_bound is ABSENT or self.residual_test_level is ABSENT:
            return None
        return float(self.residual_corr_bound), float(self.residual_test_level)


def _resolve_ref(t: Any) -> Any:
    """A class, or the class named ``"module:Name"`` (imported on use)."""
    if not isinstance(t, str):
        return t
    import importlib

    mod, _, name = t.partition(":")
    return getattr(importlib.import_module(mod), name)


#: ``build_options`` of flexid.identify.options, handed over when that module is imported (the
#: options types live above this layer, docs/architecture.md); :meth:`Result.options` uses it
_OPTIONS_BUILDER: list[Any] = [None]


@dataclass(frozen=True, eq=False)
class Result:
    """Result of an identification (or design/validation) step.

    Attributes
    ----------
    method : str
        ``"arx"``, ``"stepped_sine"``, ``"frf"``, ``"regress"``, ``"friction.rundown"``...
    names : tuple of str
        Parameter names, in the seeds' symbols where one exists.
    values : ndarray, shape (p,)
        Estimates.
    units : tuple of str
        Units of each parameter.
    covariance : ndarray, shape (p, p), or None
        Covariance of ``values``.
    stderr : ndarray, shape (p,), or None
        Standard errors; default ``sqrt(diag(covariance))``.
    settings : mapping
        The options the pipeline ran with (JSON-serialisable).
    inputs : tuple of InputRef
        Provenance.
    model : TransferFunction, StateSpace, TransferMatrix or None
        LTI results only (a TransferMatrix for multivariable ARX).
    poles, zeros : tuple of Mode
    fit : mapping
        E.g. ``nrmse_simulation_pct``.
    diagnostics : Diagnostics or mapping
        E.g. ``condition_number``, ``rank``: an object of the class's ``diagnostics_type``
        (built from a mapping of its stored keys, an unknown key refused), or a read-only
        mapping for a class that declares none.
    warnings : tuple of str
    tables : mapping of str to Table
    stages : tuple of Result
        Stage pipelines: one result per stage.
    arrays : mapping of str to ndarray
        Histories a report plots (residuals, FRF, time responses). Saved to HDF5, not
        printed by ``to_dict`` unless ``arrays=True``.
    name : str
        Group name under ``/results``; default ``method``.
    """

    method: str
    names: tuple[str, ...] = ()
    values: np.ndarray = field(default_factory=lambda: np.zeros(0))
    units: tuple[str, ...] = ()
    covariance: np.ndarray | None = None
    stderr: np.ndarray | None = None
    settings: Mapping[str, Any] = field(default_factory=dict)
    inputs: tuple[InputRef, ...] = ()
    model: TransferFunction | StateSpace | TransferMatrix | None = None
    poles: tuple[Mode, ...] = ()
    zeros: tuple[Mode, ...] = ()
    fit: Mapping[str, float] = field(default_factory=dict)
    diagnostics: Mapping[str, Any] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    tables: Mapping[str, Table] = field(default_factory=dict)
    stages: tuple["Result", ...] = ()
    arrays: Mapping[str, np.ndarray] = field(default_factory=dict)
    name: str = ""
    flexid_version: str = __version__
    created: str = ""

    #: the type of ``diagnostics`` (a :class:`Diagnostics` subclass) a subclass declares, or a
    #: tuple of them when several producers share the class (the first that declares every
    #: stored key is built); None: an untyped mapping (a plain Result: a method no class is registered for)
    diagnostics_type: ClassVar[type[Diagnostics] | tuple[type[Diagnostics], ...] | None] = None
    #: the class of ``stages`` when read back (default: the class registered for each stage's method)
    stage_class: ClassVar[type["Result"] | None] = None
    #: the options type of the pipeline that made the result (:meth:`options`): a frozen options
    #: dataclass, a tuple of them when several pipelines produce the class (the one missing fewest
    #: of its fields from ``settings`` is built; on a tie the one with more fields, then the first),
    #: or ``{method: type}``; None: none.
    #: A type may be named ``"module:Name"`` (a module that imports the class's own)
    options_type: ClassVar[Any] = None

    def __post_init__(self) -> None:
        values = np.asarray(self.values, dtype=float).ravel()
        p = values.size
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "names", tuple(self.names))
        units = tuple(self.units) if self.units else tuple("1" for _ in range(p))
        object.__setattr__(self, "units", units)
        if len(self.names) != p or len(units) != p:
            raise OptionError(f"result '{self.method}': {len(self.names)} names and {len(units)} units for {p} values")
        if len(set(self.names)) != p:
            raise OptionError(f"result '{self.method}': parameter names must be unique, got {list(self.names)}")
        if self.covariance is not None:
            cov = np.asarray(self.covariance, dtype=float)
            if cov.shape != (p, p):
                raise OptionError(f"result '{self.method}': covariance shape {cov.shape} for {p} parameters")
            object.__setattr__(self, "covariance", cov)
            if self.stderr is None:
                object.__setattr__(self, "stderr", np.sqrt(np.clip(np.diag(cov), 0, None)))
        if self.stderr is not None:
            se = np.asarray(self.stderr, dtype=float).ravel()
            if se.size != p:
                raise OptionError(f"result '{self.method}': {se.size} standard errors for {p} parameters")
            object.__setattr__(self, "stderr", se)
        object.__setattr__(self, "inputs", tuple(self.inputs))
        object.__setattr__(self, "poles", tuple(self.poles))
        object.__setattr__(self, "zeros", tuple(self.zeros))
        object.__setattr__(self, "warnings", tuple(self.warnings))
        object.__setattr__(self, "stages", tuple(self.stages))
        object.__setattr__(self, "settings", MappingProxyType(dict(self.settings)))
        object.__setattr__(self, "fit", MappingProxyType(dict(self.fit)))
        object.__setattr__(self, "diagnostics", self._typed_diagnostics())
        object.__setattr__(self, "tables", MappingProxyType({k: (v if isinstance(v, Table) else Table.from_dict(v))
                                                             for k, v in dict(self.tables).items()}))
        object.__setattr__(self, "arrays", MappingProxyType({k: np.asarray(v) for k, v in dict(self.arrays).items()}))
        if not self.name:
            object.__setattr__(self, "name", self.method.replace(".", "_"))
        if not self.created:
            object.__setattr__(self, "created", _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"))

    def _typed_diagnostics(self) -> Mapping[str, Any]:
        """``diagnostics`` as the declared type: a mapping given (stored keys) is converted, a key
        the type does not declare refused (:meth:`Diagnostics.from_mapping`)."""
        typ, d = type(self).diagnostics_type, self.diagnostics
        if typ is None:
            return d if isinstance(d, Diagnostics) else MappingProxyType(dict(d))
        types = typ if isinstance(typ, tuple) else (typ,)
        if isinstance(d, types):
            return d
        if isinstance(d, Diagnostics):
            raise ValidationError(f"result '{self.method}': diagnostics must be "
                                  f"{' or '.join(t.__name__ for t in types)}, got {type(d).__name__}")
        who = f"result '{self.method}' ({type(self).__name__})"
        for t in types[:-1]:
            if all(t.declares(k) for k in d):
                return t.from_mapping(d, who=who)
        return types[-1].from_mapping(d, who=who)

    @classmethod
    def _from_stored(cls, fields: dict[str, Any]) -> "Result":
        """The result of the base fields read from a file or a dict (:meth:`from_dict`,
        :func:`load_result`); a subclass with typed fields of its own rebuilds them here."""
        return cls(**fields)

    # ------------------------------------------------------------- access
    @property
    def params(self) -> dict[str, Estimate]:
        """``{name: Estimate}`` in parameter order."""
        se = self.stderr
        return {n: Estimate(n, float(v), None if se is None else float(se[i]), u)
                for i, (n, v, u) in enumerate(zip(self.names, self.values, self.units))}

    def __getitem__(self, name: str) -> float:
        return self.param(name).value

    def param(self, name: str) -> Estimate:
        """One estimate by name; the error lists the names that exist."""
        try:
            i = self.names.index(name)
        except ValueError:
            raise NotFoundError(f"result '{self.name}': no parameter '{name}' (has: {', '.join(self.names) or 'none'})") from None
        se = None if self.stderr is None else float(self.stderr[i])
        return Estimate(name, float(self.values[i]), se, self.units[i])

    def conf_int(self, level: float = 0.95) -> np.ndarray:
        """Normal-approximation confidence intervals, shape (p, 2) (NaN without stderr)."""
        from scipy.stats import norm

        if not 0 < level < 1:
            raise OptionError(f"conf_int: level must be in (0, 1), got {level}")
        z = norm.ppf(0.5 + level / 2)
        se = self.stderr if self.stderr is not None else np.full(self.values.shape, np.nan)
        return np.column_stack([self.values - z * se, self.values + z * se])

    def options(self) -> Any:
        """The options object the result was computed with, rebuilt from ``settings``.

        Every field of the class's ``options_type`` is read from ``settings`` under its own
        name (as applied: a value the pipeline derived replaces the given one); a key missing
        from an older file takes the option's default; keys that are not fields (derived
        values, the pipeline's extras) stay in ``settings`` only. Stored lists (JSON) come
        back as tuples, a field the type lists in its ``STORED`` (field -> function) through
        that function (ARX's ``prefilter``: the stored dict as ``(order, cutoff_hz)``). The
        values are checked as a call's keywords are (:func:`flexid.identify.options.build_options`).

        Raises
        ------
        OptionError
            The method has no options type, or a stored value breaks its option's rule
            (``"result 'arx' (arx): na must be ..., got -1 (in the result settings)"``).
        """
        typ, who = type(self).options_type, f"result '{self.name}' ({self.method})"
        if isinstance(typ, Mapping):
            typ = typ.get(self.method)
        if typ is None or _OPTIONS_BUILDER[0] is None:
            raise OptionError(f"{who}: method '{self.method}' has no options type ({type(self).__name__})")
        types = [_resolve_ref(t) for t in (typ if isinstance(typ, tuple) else (typ,))]
        typ = min(types, key=lambda t: (sum(f.name not in self.settings for f in dataclasses.fields(t)),
                                        -len(dataclasses.fields(t))))  # then the larger type, then the first

        def frozen(v: Any) -> Any:
            return tuple(frozen(x) for x in v) if isinstance(v, (list, tuple)) else v

        read = getattr(typ, "STORED", None) or {}  # field -> its accepted form from the stored value
        values = {f.name: (read[f.name] if f.name in read else frozen)(self.settings[f.name])
                  for f in dataclasses.fields(typ) if f.name in self.settings}
        try:
            return _OPTIONS_BUILDER[0](typ, who, values)
        except OptionError as e:
            raise OptionError(f"{e} (in the result settings)") from None

    def stage(self, name: str) -> "Result":
        for s in self.stages:
            if s.name == name:
                return s
        raise NotFoundError(f"result '{self.name}': no stage '{name}' (has: {', '.join(s.name for s in self.stages) or 'none'})")

    # ------------------------------------------------------------- output
    def to_dict(self, *, arrays: bool = False) -> dict:
        """The JSON shape of docs/results.md."""
        d: dict[str, Any] = {
            "flexid_version": self.flexid_version,
            "method": self.method,
            "name": self.name,
            "created": self.created,
            "inputs": [i.to_dict() for i in self.inputs],
            "settings": _jsonable(dict(self.settings)),
            "params": {n: e.to_dict() for n, e in self.params.items()},
        }
        if self.covariance is not None:
            d["covariance"] = _jsonable(self.covariance)
        if self.model is not None:
            d["model"] = _jsonable(self.model.to_dict())
        if self.poles:
            d["poles"] = [_mode_to_dict(m) for m in self.poles]
        if self.zeros:
            d["zeros"] = [_mode_to_dict(m) for m in self.zeros]
        d["fit"] = _jsonable(dict(self.fit))
        d["diagnostics"] = _jsonable(dict(self.diagnostics))
        d["warnings"] = list(self.warnings)
        if self.tables:
            d["tables"] = {k: t.to_dict() for k, t in self.tables.items()}
        if self.stages:
            d["stages"] = [s.to_dict(arrays=arrays) for s in self.stages]
        if arrays and self.arrays:
            d["arrays"] = {k: _jsonable(v) for k, v in self.arrays.items()}
        return d

    def to_json(self, **kw: Any) -> str:
        """:meth:`to_dict` as indented JSON (NaN and infinity written as ``null``)."""
        return json.dumps(self.to_dict(**kw), indent=2, allow_nan=False)

    @classmethod
    def from_dict(cls, d: Mapping, *, where: str = "result") -> "Result":
        """Rebuild a result from what :meth:`to_dict` wrote (the inverse of ``to_dict``).

        Called on :class:`Result` itself, it builds the class registered for the stored
        ``method`` (an :class:`~flexid.identify.arx.ArxResult` for ``"arx"``...), so that
        its accessors (``to_control()``, ``dcgain``...) work after a round trip through
        JSON. ``arrays`` are present only if ``to_dict(arrays=True)`` wrote them.

        Parameters
        ----------
        d : mapping
            The JSON shape of docs/results.md.
        where : str
            Named in error messages (a file name, for instance).

        Raises
        ------
        DataFormatError
            A required key is missing or a field has the wrong shape.
        """
        if not isinstance(d, Mapping) or "method" not in d:
            raise DataFormatError(f"{where}: not a flexid result (a mapping with 'method' expected, got "
                                  f"{type(d).__name__}{' without method' if isinstance(d, Mapping) else ''})")
        target = result_class(str(d["method"])) if cls is Result else cls
        try:
            params = d.get("params", {})
            names = tuple(params)
            values = [np.nan if params[n].get("value") is None else params[n]["value"] for n in names]
            se = [params[n].get("stderr") for n in names]
            cov = d.get("covariance")
            cov = None if cov is None else np.array([[np.nan if v is None else v for v in row] for row in cov], float)
            return target._from_stored(dict(
                method=str(d["method"]), names=names, values=np.asarray(values, float),
                units=tuple(params[n].get("units", "1") for n in names), covariance=cov,
                stderr=None if cov is not None or all(v is None for v in se) else
                np.array([np.nan if v is None else v for v in se], float),
                settings=d.get("settings", {}), inputs=tuple(InputRef(**i) for i in d.get("inputs", ())),
                model=_model_from_dict(d.get("model")),
                poles=tuple(_mode_from_dict(m) for m in d.get("poles", ())),
                zeros=tuple(_mode_from_dict(m) for m in d.get("zeros", ())),
                fit=d.get("fit", {}), diagnostics=d.get("diagnostics", {}), warnings=tuple(d.get("warnings", ())),
                tables={k: Table.from_dict(t) for k, t in d.get("tables", {}).items()},
                stages=tuple((target.stage_class or Result).from_dict(st, where=f"{where}: stage {i}")
                             for i, st in enumerate(d.get("stages", ()))),
                arrays={k: np.asarray(v) for k, v in d.get("arrays", {}).items()},
                name=str(d.get("name", "")), flexid_version=str(d.get("flexid_version", "")),
                created=str(d.get("created", ""))))
        except FlexidError as e:
            raise DataFormatError(f"{where}: {e}") from None
        except (KeyError, TypeError, ValueError, AttributeError) as e:
            raise DataFormatError(f"{where}: malformed result ({e.__class__.__name__}: {e})") from None

    @classmethod
    def from_json(cls, text: str, *, where: str = "result") -> "Result":
        """Rebuild a result from :meth:`to_json` output (see :meth:`from_dict`)."""
        try:
            d = json.loads(text)
        except (json.JSONDecodeError, TypeError) as e:
            raise DataFormatError(f"{where}: not valid JSON ({e})") from None
        return cls.from_dict(d, where=where)

    # ------------------------------------------------------------- notebooks
    def __repr__(self) -> str:
        """One short line: class, name, method, signals, the first parameters and the fit."""
        parts = [f"{type(self).__name__} {self.name!r} (method {self.method!r})"]
        io = [str(v) if isinstance(v, str) else ",".join(map(str, v)) for v in
              (self.settings.get(k) for k in ("input", "output"))
              if isinstance(v, str) or (isinstance(v, (list, tuple)) and v and all(isinstance(x, str) for x in v))]
        if io:
            parts.append(" -> ".join(io))
        if self.names:
            shown = ", ".join(f"{n}={v:.4g}" for n, v in zip(self.names[:6], self.values[:6]))
            parts.append(f"{len(self.names)} parameters: {shown}" + (", ..." if len(self.names) > 6 else ""))
        if self.poles:
            parts.append("modes " + ", ".join(f"{m.freq_hz:.4g} Hz/{m.damping:.3g}" for m in self.poles[:3])
                         + (", ..." if len(self.poles) > 3 else ""))
        fits = [(k, v) for k, v in self.fit.items() if isinstance(v, (int, float)) and v is not None][:3]
        if fits:
            parts.append("fit " + ", ".join(f"{k}={v:.4g}" for k, v in fits))
        if self.inputs:
            i = self.inputs[0]
            parts.append(f"from {os.path.basename(i.path)}" + (f"[{i.experiment}]" if i.experiment else "")
                         + (f" +{len(self.inputs) - 1}" if len(self.inputs) > 1 else ""))
        if self.warnings:
            parts.append(f"{len(self.warnings)} note(s)")
        text = "<" + "; ".join(parts) + ">"
        return text if len(text) <= 1000 else text[:996] + "...>"

    def _repr_html_(self) -> str:
        """The summary's HTML (Jupyter shows it for a result at the end of a cell)."""
        return self.summary().html

    # ------------------------------------------------------------- interop
    def _lti(self) -> TransferFunction | StateSpace | TransferMatrix:
        if self.model is None:
            raise OptionError(f"result '{self.name}' (method {self.method!r}) holds no LTI model")
        return self.model

    def to_control(self):
        """The model as a python-control system, with input, output and system names."""
        return self._lti().to_control(name=self.name)

    def to_scipy(self):
        """The model as a :mod:`scipy.signal` LTI object (``dt`` set for discrete models)."""
        return self._lti().to_scipy()

    def how(self) -> str:
        """How the result was computed, in a few words, for a stage's line in a summary or a
        report (a regression stage: ``"400 Hz, derivative central"``); ``""`` here."""
        return ""

    def plot(self, **kw: Any) -> Any:
        """The natural matplotlib figure of this result (:func:`flexid.plot.plot_result`)."""
        from flexid.plot import plot_result

        return plot_result(self, **kw)

    def summary(self) -> Summary:
        """Parameter table with 95 % intervals, fit, diagnostics and numbered notes."""
        ci = self.conf_int()
        se = self.stderr if self.stderr is not None else np.full(self.values.shape, np.nan)
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.abs(se / self.values) * 100
        columns = ("parameter", "value", "stderr", "rel_std_pct", "ci95_low", "ci95_high", "units")
        rows = tuple((str(n), float(v), float(e), float(r), float(lo), float(hi), str(u))
                     for n, v, e, r, lo, hi, u in zip(self.names, self.values, se, rel, ci[:, 0], ci[:, 1],
                                                      self.units))
        lines = [f"flexid {self.method} result '{self.name}'"]
        for i in self.inputs:
            lines.append(f"  input: {i.path}" + (f" [{i.experiment}]" if i.experiment else ""))
        if rows:
            lines.append(_text_table(columns, rows))
        if self.poles:
            lines.append("poles:")
            lines += [_mode_line(m, "pole") for m in self.poles]
        if self.zeros:
            lines.append("zeros:")
            lines += [_mode_line(m, "zero") for m in self.zeros]
        trends = self.settings.get("trends")
        if trends:
            lines.append(f"removed before the fit (detrend {self.settings.get('detrend')}): " + "; ".join(
                f"{exp} " + ", ".join(f"{sig} {t['offset']:.6g} {t.get('units', '')}".rstrip()
                                      + (f" + {t['slope']:.4g} {t.get('units', '')}/sample" if t.get("slope") else "")
                                      for sig, t in sigs.items()) for exp, sigs in trends.items()))
        if self.fit:
            lines.append("fit: " + ", ".join(f"{k} = {_fmt(v)}" for k, v in self.fit.items()))
        if self.diagnostics:
            lines.append("diagnostics: " + ", ".join(f"{k} = {_fmt(v)}" for k, v in self.diagnostics.items()
                                                     if not isinstance(v, (dict, list, tuple))))
        for s in self.stages:
            how = f" ({s.how()})" if s.how() else ""
            lines.append(f"stage {s.name}{how}: " + ", ".join(f"{e.name} = {e.value:.6g} {e.units}"
                                                             for e in s.params.values()))
        if self.warnings:
            lines.append("notes:")
            lines += [f"  [{k + 1}] {w}" for k, w in enumerate(self.warnings)]
        text = "\n".join(lines)
        h = [f"<h3>{_html.escape(self.method)} result '{_html.escape(self.name)}'</h3>"]
        h += [f"<p>input: {_html.escape(i.path)}" + (f" [{_html.escape(i.experiment)}]" if i.experiment else "")
              + "</p>" for i in self.inputs]
        if rows:
            h.append(_html_table(columns, rows))
        for label, modes in (("poles", self.poles), ("zeros", self.zeros)):
            if modes:
                h.append(_html_table((label, "freq_hz", "damping"),
                                     [(str(k + 1), m.freq_hz, m.damping) for k, m in enumerate(modes)]))
        if self.fit:
            h.append("<p>fit: " + _html.escape(", ".join(f"{k} = {_fmt(v)}" for k, v in self.fit.items())) + "</p>")
        if self.warnings:
            h.append("<ol>" + "".join(f"<li>{_html.escape(w)}</li>" for w in self.warnings) + "</ol>")
        return Summary(text, "\n".join(h), columns, rows)

    def __str__(self) -> str:
        return self.summary().text

    def replace(self, **changes: Any) -> "Result":
        return dataclasses.replace(self, **changes)

    # ------------------------------------------------------------- export
    def mat_dict(self) -> dict[str, Any]:
        """The content :meth:`to_mat` writes, as a mapping of MATLAB variable names.

        Parameters and their uncertainty (``names``, ``values``, ``stderr``, ``units``,
        ``covariance``), and for LTI results the model: a discrete transfer function as
        ``num``/``den`` in ascending powers of z^-1 with ``Ts`` [s] (what MATLAB's
        ``tf(num, den, Ts, 'Variable', 'z^-1')`` takes), a continuous one as descending
        powers of s, a state-space model as ``A``, ``B``, ``C``, ``D``; ``input`` and
        ``output`` signal names; ``poles_hz``/``poles_damping``.
        """
        out: dict[str, Any] = {"method": self.method, "name": self.name, "flexid_version": self.flexid_version,
                               "names": np.array(self.names, dtype=object), "values": self.values,
                               "units": np.array(self.units, dtype=object)}
        if self.stderr is not None:
            out["stderr"] = self.stderr
        if self.covariance is not None:
            out["covariance"] = self.covariance
        m = self.model
        if isinstance(m, TransferFunction):
            out.update(num=np.asarray(m.num, float), den=np.asarray(m.den, float), input=m.input, output=m.output,
                       variable="z^-1" if m.dt is not None else "s")
        elif isinstance(m, StateSpace):
            out.update(A=m.A, B=m.B, C=m.C, D=m.D, input=np.array(m.inputs, dtype=object),
                       output=np.array(m.outputs, dtype=object))
        elif isinstance(m, TransferMatrix):
            # cell arrays num{o, i}, den{o, i}: MATLAB's tf(num, den, Ts, 'Variable', 'z^-1') takes them
            p_, m_ = m.shape
            num, den = np.empty((p_, m_), dtype=object), np.empty((p_, m_), dtype=object)
            for o in range(p_):
                for i in range(m_):
                    num[o, i] = np.asarray(m.tfs[o][i].num, float)
                    den[o, i] = np.asarray(m.tfs[o][i].den, float)
            out.update(num=num, den=den, input=np.array(m.inputs, dtype=object),
                       output=np.array(m.outputs, dtype=object), variable="z^-1" if m.dt is not None else "s")
        if m is not None:
            out["Ts"] = 0.0 if m.dt is None else float(m.dt)
        if self.poles:
            out["poles_hz"] = np.array([p.freq_hz for p in self.poles])
            out["poles_damping"] = np.array([p.damping for p in self.poles])
        for k, v in self.fit.items():
            if isinstance(v, (int, float)) and v is not None:
                out[f"fit_{k}"] = float(v)
        return out

    def to_mat(self, path: str | os.PathLike) -> None:
        """Write :meth:`mat_dict` to a NEW MATLAB v5 ``.mat`` file, atomically.

        In MATLAB, for a discrete transfer function::

            s = load('arx.mat'); G = tf(s.num, s.den, s.Ts, 'Variable', 'z^-1', ...
                                        'InputName', s.input, 'OutputName', s.output);
        """
        from scipy.io import savemat

        with atomic_path(path, suffix=".mat") as tmp:
            savemat(str(tmp), self.mat_dict(), oned_as="row")

    def to_csv(self, path: str | os.PathLike) -> None:
        """Write the parameter table (parameter, value, stderr, 95 % interval, units) as CSV."""
        import csv

        s = self.summary()
        with atomic_path(path, suffix=".csv") as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(s.columns)
            for r in s.rows:
                w.writerow([_cell(v) if isinstance(v, float) else v for v in r])

    # ------------------------------------------------------------- HDF5
    def _write(self, g: h5py.Group) -> None:
        g.attrs["method"] = self.method
        g.attrs["settings"] = json.dumps(_jsonable(dict(self.settings)))
        g.attrs["flexid_version"] = self.flexid_version
        g.attrs["created"] = self.created
        g.attrs["inputs"] = json.dumps([i.to_dict() for i in self.inputs])
        ds = g.create_dataset("params", data=self.values)
        ds.attrs["names"] = list(self.names)
        ds.attrs["units"] = list(self.units)
        if self.covariance is not None:
            g.create_dataset("covariance", data=self.covariance)
        if self.stderr is not None:
            g.create_dataset("stderr", data=self.stderr)
        if self.model is not None:
            mg = g.create_group("model")
            md = self.model.to_dict()
            for k in ("num", "den", "A", "B", "C", "D"):
                if k in md:
                    mg.create_dataset(k, data=np.asarray(md[k], float))
            if self.model.dt is not None:
                mg.attrs["dt"] = float(self.model.dt)
            mg.attrs["json"] = json.dumps(_jsonable(md))
        extra = {"poles": [_mode_to_dict(m) for m in self.poles],
                 "zeros": [_mode_to_dict(m) for m in self.zeros],
                 "fit": _jsonable(dict(self.fit)), "diagnostics": _jsonable(dict(self.diagnostics)),
                 "warnings": list(self.warnings), "tables": {k: t.to_dict() for k, t in self.tables.items()}}
        g.attrs["extra"] = json.dumps(extra, allow_nan=False)
        if self.arrays:
            ag = g.create_group("arrays")
            for k, v in self.arrays.items():
                ag.create_dataset(k, data=v)
        if self.stages:
            sg = g.create_group("stages")
            for i, s in enumerate(self.stages):
                sub = sg.create_group(f"{i:03d}")
                sub.attrs["name"] = s.name
                s._write(sub)

    @classmethod
    def _read(cls, g: h5py.Group, name: str) -> "Result":
        where = f"{g.file.filename}: {g.name}"
        if "params" not in g or not isinstance(g["params"], h5py.Dataset):
            raise DataFormatError(f"{where}: dataset 'params' is missing (has: {', '.join(g) or 'nothing'})")
        ds = g["params"]
        if ds.dtype.kind not in "fiu" or ds.ndim > 1:
            raise DataFormatError(f"{where}/params: must be a 1-D numeric dataset, got dtype {ds.dtype} "
                                  f"shape {ds.shape}")

        def num_ds(key: str) -> np.ndarray | None:
            if key not in g:
                return None
            d = g[key]
            if not isinstance(d, h5py.Dataset) or d.dtype.kind not in "fiu":
                raise DataFormatError(f"{where}/{key}: must be a numeric dataset, got "
                                      f"{getattr(d, 'dtype', 'a group')}")
            return d[()]

        extra = _json_attr(g, "extra", "{}", where, dict)
        model = None
        if "model" in g:
            try:
                model = _model_from_dict(_json_attr(g["model"], "json", None, f"{where}/model", dict))
            except FlexidError:
                raise
            except (KeyError, TypeError, ValueError) as e:
                raise DataFormatError(f"{where}/model: not a valid model ({e.__class__.__name__}: {e})") from None
        stages = ()
        if "stages" in g:
            stages = tuple((cls.stage_class or result_class(str(read_attr(g["stages"][k], "method", ""))))
                           ._read(g["stages"][k], read_attr(g["stages"][k], "name", k)) for k in sorted(g["stages"]))
        names = read_attr(ds, "names", [])
        units = read_attr(ds, "units", [])
        for key, v in (("names", names), ("units", units)):
            if isinstance(v, str):
                v = [v]
            if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
                raise DataFormatError(f"{where}/params: attribute '{key}' must be a list of strings, got {v!r}")
        names = [names] if isinstance(names, str) else names
        units = [units] if isinstance(units, str) else units
        try:
            inputs = tuple(InputRef(**i) for i in _json_attr(g, "inputs", "[]", where, list))
        except TypeError as e:
            raise DataFormatError(f"{where}: attribute 'inputs' is malformed ({e})") from None
        return cls._from_stored(dict(method=read_attr(g, "method"), names=tuple(names), values=ds[()],
                   units=tuple(units),
                   covariance=num_ds("covariance"),
                   stderr=num_ds("stderr"),
                   settings=_json_attr(g, "settings", "{}", where, dict),
                   inputs=inputs,
                   model=model, poles=tuple(_mode_from_dict(m) for m in extra.get("poles", [])),
                   zeros=tuple(_mode_from_dict(m) for m in extra.get("zeros", [])),
                   fit=extra.get("fit", {}), diagnostics=extra.get("diagnostics", {}),
                   warnings=tuple(extra.get("warnings", [])),
                   tables={k: Table.from_dict(t) for k, t in extra.get("tables", {}).items()},
                   stages=stages, arrays={k: v[()] for k, v in g["arrays"].items()} if "arrays" in g else {},
                   name=name, flexid_version=read_attr(g, "flexid_version", ""), created=read_attr(g, "created", "")))

    def save(self, path: str | os.PathLike, *, also: Sequence["Result"] = ()) -> None:
        """Write this result (and ``also``) to a NEW result file, atomically.

        The file has root attrs ``flexid_format = 1`` and ``content = "result"``.
        """
        results = [self, *also]
        names = [r.name for r in results]
        if len(set(names)) != len(names):
            raise OptionError(f"save: result names must be unique in one file, got {names}")
        with atomic_h5(path) as f:
            f.attrs["flexid_format"] = 1
            f.attrs["content"] = "result"
            root = f.create_group("results")
            for r in results:
                r._write(root.create_group(r.name))

    @classmethod
    def load(cls, path: str | os.PathLike, name: str | None = None) -> "Result":
        """Read one result from a result file (the only one, or the one called ``name``)."""
        return load_result(path, name, cls=None if cls is Result else cls)


def list_results(path: str | os.PathLike) -> list[str]:
    """Names of the results stored in a result file."""
    p = str(path)
    with open_h5(p, "a result file") as f:
        if read_attr(f, "content") != "result" or "results" not in f:
            raise DataFormatError(f"{p}: is not a flexid result file (root attribute content = 'result' expected)")
        return list(f["results"])


_RESULT_GROUP = "flexid.results"


def result_class(method: str) -> type[Result]:
    """The :class:`Result` subclass registered for a method (``Result`` when none is).

    Pipelines register their result classes as entry points of the group
    ``flexid.results`` in ``pyproject.toml`` (``arx = "flexid.identify.arx:ArxResult"``),
    so that this layer finds them without importing the pipelines, and a user's own
    package can register its own methods the same way. A method the installed metadata
    does not list is looked up in the source tree's ``pyproject.toml`` (a checkout, an
    editable install not reinstalled since a class was registered).

    Parameters
    ----------
    method : str
        The stored ``method`` (``"arx"``, ``"frf"``, ``"stepped_sine"``...).

    Raises
    ------
    DataFormatError
        A registered entry point does not name a Result subclass.
    """
    from importlib.metadata import EntryPoint, entry_points

    eps = list(entry_points(group=_RESULT_GROUP, name=method))
    if not eps and method in _source_entry_points():
        eps = [EntryPoint(method, _source_entry_points()[method], _RESULT_GROUP)]
    for ep in eps:
        target = ep.load()
        if not (isinstance(target, type) and issubclass(target, Result)):
            raise DataFormatError(f"entry point {_RESULT_GROUP}:{method} = {ep.value} is not a Result subclass")
        return target
    return Result


@functools.lru_cache(maxsize=1)
def _source_entry_points() -> dict[str, str]:
    """The ``flexid.results`` entry points of the source tree's ``pyproject.toml`` (a checkout
    or an editable install): a class registered there is found before the package is
    reinstalled (the installed metadata is read first; a wheel has no such file)."""
    import tomllib
    from pathlib import Path

    p = Path(__file__).resolve().parents[1] / "pyproject.toml"
    try:
        proj = tomllib.loads(p.read_text())["project"]
    except (OSError, KeyError, ValueError):
        return {}
    if proj.get("name") != "flexid":
        return {}
    return dict(proj.get("entry-points", {}).get(_RESULT_GROUP, {}))


def load_result(path: str | os.PathLike, name: str | None = None, *, cls: type[Result] | None = None,
                check: str = "raise") -> Result:
    """Load a result saved by :meth:`Result.save`, validated like a recording.

    Parameters
    ----------
    path : str or path-like
    name : str, optional
        The result to load (required when the file holds several).
    cls : type, optional
        Result subclass to build; default the class registered for the stored method
        (:func:`result_class`), so that ``load_result(p).to_control()`` works on an
        ARX result.
    check : {"raise", "warn"}
        What :func:`check_result` does with non-finite parameters or a bad covariance.

    Raises
    ------
    DataFormatError
        A missing ``params`` dataset, strings where numbers belong, names that do not
        match the values, malformed JSON attributes, non-finite numbers...; the message
        names the file and the result.
    """
    p = str(path)
    names = list_results(p)
    if name is None:
        if len(names) != 1:
            raise OptionError(f"{p}: holds {len(names)} results ({', '.join(names)}); name the one to load")
        name = names[0]
    if name not in names:
        raise NotFoundError(f"{p}: no result '{name}' (has: {', '.join(names)})")
    if check not in ("raise", "warn"):
        raise OptionError(f"load_result: check must be 'raise' or 'warn', got {check!r}")
    with open_h5(p, "a result file") as f:
        where = f"{p}: /results/{name}"
        g = f["results"][name]
        target = cls or result_class(str(read_attr(g, "method", "")))
        try:
            r = target._read(g, name)
        except FlexidError as e:
            msg = str(e)
            raise DataFormatError(msg if msg.startswith(p) else f"{where}: {msg}") from None
        except (KeyError, TypeError, ValueError, IndexError) as e:
            raise DataFormatError(f"{where}: malformed result ({e.__class__.__name__}: {e})") from None
    problems = check_result(r, where=where, action=check)
    if problems:  # "warn": the problems also become notes of the result (the report shows them)
        r = r.replace(warnings=r.warnings + tuple(problems))
    object.__setattr__(r, "_source", p)  # a pipeline given this result records the file (provenance)
    return r


def _json_attr(g: h5py.HLObject, key: str, default: str | None, where: str, typ: type) -> Any:
    text = read_attr(g, key, default)
    if text is None:
        raise DataFormatError(f"{where}: attribute '{key}' is missing")
    try:
        v = json.loads(text)
    except (TypeError, ValueError) as e:
        raise DataFormatError(f"{where}: attribute '{key}' is not valid JSON ({e})") from None
    if not isinstance(v, typ):
        raise DataFormatError(f"{where}: attribute '{key}' must be a JSON {'object' if typ is dict else 'array'}, "
                              f"got {type(v).__name__}")
    return v


def check_result(result: Result, *, where: str | None = None, action: str = "raise", rtol: float = 1e-8) -> list[str]:
    """Check the numbers of a result like a recording's: finite values, a sane covariance.

    Rules: every parameter and standard error finite (stderr >= 0); the covariance
    finite, symmetric and positive semidefinite within ``rtol`` of its largest entry,
    with a non-negative diagonal. Stages are checked too. LTI models: ``dt`` > 0 and a
    non-empty denominator.

    Parameters
    ----------
    result : Result
    where : str, optional
        Prefix of the messages (the file and group); default ``result '<name>'``.
    action : {"raise", "warn"}
        Raise :class:`DataFormatError` at the first problem, or emit one
        :class:`FlexidWarning` per problem (what the report does).

    Returns
    -------
    list of str
        The problems found (empty when the result is sound).
    """
    w = where or f"result '{result.name}'"
    problems: list[str] = []
    names = result.names
    for i, v in enumerate(result.values):
        if not math.isfinite(v):
            problems.append(f"{w}: parameter '{names[i]}' must be finite, got {v}")
    if result.stderr is not None:
        for i, v in enumerate(result.stderr):
            if math.isinf(v) or v < 0:
                problems.append(f"{w}: standard error of '{names[i]}' must be finite and >= 0, got {v}")
    cov = result.covariance
    if cov is not None and cov.size:
        d = np.diag(cov)
        bad = ~np.isfinite(cov)
        if bad.any():
            i, j = np.argwhere(bad)[0]
            problems.append(f"{w}: covariance of '{names[i]}' and '{names[j]}' must be finite, got {cov[i, j]}")
        else:
            scale = float(np.max(np.abs(cov))) or 1.0
            for i in np.flatnonzero(d < -rtol * scale):
                problems.append(f"{w}: covariance of '{names[i]}' has a negative variance {d[i]:g}")
            asym = np.abs(cov - cov.T)
            if asym.max() > rtol * scale + 1e-300:
                i, j = np.unravel_index(int(np.argmax(asym)), asym.shape)
                problems.append(f"{w}: covariance must be symmetric; ['{names[i]}', '{names[j]}'] = {cov[i, j]:g} "
                                f"but ['{names[j]}', '{names[i]}'] = {cov[j, i]:g}")
            elif not (d < -rtol * scale).any():
                ev = np.linalg.eigvalsh((cov + cov.T) / 2)
                if ev.min() < -1e-6 * max(ev.max(), 0.0) - rtol * scale:
                    problems.append(f"{w}: covariance must be positive semidefinite, smallest eigenvalue "
                                    f"{ev.min():g} (largest {ev.max():g})")
    m = result.model
    if m is not None:
        if m.dt is not None and not (isinstance(m.dt, (int, float)) and math.isfinite(m.dt) and m.dt > 0):
            problems.append(f"{w}: model sample time dt must be a finite number > 0 s, got {m.dt!r}")
        den = getattr(m, "den", None)
        if den is not None and (np.size(den) == 0 or not np.any(np.asarray(den) != 0)):
            problems.append(f"{w}: model denominator is empty (or all zero), got {np.asarray(den).tolist()}")
        for k in ("num", "den", "A", "B", "C", "D"):
            a = getattr(m, k, None)
            if a is not None and not np.all(np.isfinite(np.asarray(a, float))):
                problems.append(f"{w}: model {k} must be finite")
    for st in result.stages:
        problems += check_result(st, where=f"{w}: stage '{st.name}'", action="collect", rtol=rtol)
    if action == "raise" and problems:
        raise DataFormatError(problems[0] + (f" (and {len(problems) - 1} more problem(s))" if len(problems) > 1 else ""))
    if action == "warn":
        for msg in problems:
            warnings.warn(msg, FlexidWarning, stacklevel=2)
    return problems


def _mode_line(m: Mode, what: str) -> str:
    """One pole or zero of the summary. A discrete root on the negative real axis has no
    continuous-time equivalent (``log(z)`` puts it at the Nyquist frequency or, off the unit
    circle, above it with a meaningless damping): it is printed as the real root it is; a
    zero there is the sampling zero a zero-order hold adds."""
    r = complex(m.root)
    # a continuous real root has damping exactly 1; a discrete one on the negative axis below 1
    if r.real < 0 and abs(r.imag) <= 1e-9 * max(1.0, abs(r)) and m.damping < 1.0 - 1e-12:
        kind = "sampling zero" if what == "zero" else "negative real pole: alternates sign every sample"
        return f"  real {what} at z = {r.real:.4g}  ({kind}, no continuous-time equivalent)"
    return f"  {m.freq_hz:10.4f} Hz  damping {m.damping:8.4f}" + _pm(m)


def _pm(m: Mode) -> str:
    parts = []
    if m.freq_hz_stderr is not None:
        parts.append(f"± {m.freq_hz_stderr:.2g} Hz")
    if m.damping_stderr is not None:
        parts.append(f"± {m.damping_stderr:.2g}")
    return ("  (" + ", ".join(parts) + ")") if parts else ""


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)
