"""Typed, validated objects of the recording contract (docs/data-format.md).

``Recording`` (one file) -> ``Experiment`` (one test) -> ``Signal`` (one channel).
Objects are immutable and validated when constructed (the file reader builds them with
validation deferred, then validates the recording once with the file's name in every
message), so a pipeline that receives one can trust it: equal lengths, finite values, units on every signal, a positive sample
rate, segments in range and not overlapping.
"""

from __future__ import annotations

import contextlib
import math
import re
from contextvars import ContextVar
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Iterator, Mapping, Sequence

import numpy as np

from flexid.errors import NotFoundError, ValidationError

__all__ = [
    "FORMAT_VERSION",
    "KINDS",
    "SOURCES",
    "Signal",
    "Segments",
    "Experiment",
    "Recording",
    "Parameter",
    "resolve_experiments",
    "RATE_RTOL",
    "same_rate",
    "common_sample_rate",
]

#: the version of the HDF5 contract this code reads and writes
FORMAT_VERSION = 1
#: experiment kinds of the contract
KINDS = ("random", "stepped_sine", "sine", "rundown", "breakaway", "static", "quasi_static",
         "constant_velocity", "trajectory", "step", "free", "multisine")
SOURCES = ("synthetic", "recorded")
ROLES = ("input", "output")
NAME_RE = re.compile(r"^[A-Za-z0-9_.-]+$")
#: sample rates [Hz] outside this range are refused: beyond it dt, durations, frequency
#: grids and their squares leave float range (1e300 Hz -> dt**2 underflows to 0)
SAMPLE_RATE_RANGE = (1e-6, 1e9)
#: shortest stepped-sine segment [samples]: the sine fit has three unknowns
MIN_SEGMENT_SAMPLES = 4


def _where(file: str | None, exp: str | None = None, sig: str | None = None) -> str:
    parts = []
    if file:
        parts.append(f"{file}")
    if exp:
        parts.append(f"experiment '{exp}'")
    if sig:
        parts.append(f"signal '{sig}'")
    return ": ".join(parts) if parts else "recording"


def _is_placeholder(a: Any) -> bool:
    """A read-only constant view (``np.broadcast_to``) standing for samples not loaded."""
    return isinstance(a, np.ndarray) and a.ndim == 1 and a.dtype == np.float64 and a.strides == (0,) \
        and not a.flags.writeable and a.size > 1


#: True while the file reader builds objects: it validates the whole recording once afterwards,
#: with the file's name in every message (:func:`deferred_validation`)
_DEFERRED: ContextVar[bool] = ContextVar("flexid_deferred_validation", default=False)


@contextlib.contextmanager
def deferred_validation() -> Iterator[None]:
    """Private fast path of the file reader: objects built in the block are not validated
    on construction; the caller must call :meth:`Recording.validate` (which names the file)."""
    token = _DEFERRED.set(True)
    try:
        yield
    finally:
        _DEFERRED.reset(token)


def _readonly(a: np.ndarray) -> np.ndarray:
    if _is_placeholder(a):  # header-only reads (flexid.data.read(..., samples=False)) keep the view
        return a
    a = np.array(a, dtype=np.float64, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Parameter:
    """A named scalar with units (``/nominal`` and ``/truth`` entries).

    Attributes
    ----------
    value : float
        Value in ``units``.
    units : str
        SI units string.
    """

    value: float
    units: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "value", float(self.value))


@dataclass(frozen=True, eq=False)
class Signal:
    """One equally sampled channel.

    Attributes
    ----------
    name : str
        Signal name, ``[A-Za-z0-9_.-]+``.
    values : ndarray, shape (N,)
        float64 samples (a read-only copy is kept).
    units : str
        SI units string, required ("rad", "N*m", "1", "counts", ...).
    quantity, role : str or None
        Optional descriptors ("angle", "torque"...; "input" or "output").
    axis : int or None
        1-based axis number.
    resolution : float or None
        Quantisation step in ``units``.
    """

    name: str
    values: np.ndarray
    units: str
    quantity: str | None = None
    axis: int | None = None
    resolution: float | None = None
    role: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "values", _readonly(np.asarray(self.values)))
        if not _DEFERRED.get():
            self.validate()

    def __len__(self) -> int:
        return int(self.values.shape[0])

    def __repr__(self) -> str:
        return f"<Signal {self.name!r} [{self.units}]: {len(self)} samples" + (f", role {self.role}" if self.role else "") + ">"

    def validate(self, *, file: str | None = None, experiment: str | None = None) -> None:
        """Raise :class:`ValidationError` if the signal breaks a rule of the contract."""
        w = _where(file, experiment, self.name)
        if not isinstance(self.name, str) or not NAME_RE.match(self.name):
            raise ValidationError(f"{_where(file, experiment)}: signal name {self.name!r} must match [A-Za-z0-9_.-]+")
        if self.values.ndim != 1:
            raise ValidationError(f"{w}: must be 1-D, got shape {self.values.shape}")
        if not isinstance(self.units, str) or not self.units.strip():
            raise ValidationError(f"{w}: attribute 'units' is required (an SI string such as 'rad'), got {self.units!r}")
        bad = ~np.isfinite(self.values[:1] if _is_placeholder(self.values) else self.values)
        if bad.any():
            i = int(np.argmax(bad))
            raise ValidationError(f"{w}: values must be finite, got {self.values[i]} at sample {i} "
                                  f"({int(bad.sum())} non-finite samples)")
        if self.role is not None and self.role not in ROLES:
            raise ValidationError(f"{w}: attribute 'role' must be one of {ROLES}, got {self.role!r}")
        if self.axis is not None and (int(self.axis) != self.axis or self.axis < 1):
            raise ValidationError(f"{w}: attribute 'axis' must be a 1-based integer, got {self.axis!r}")
        if self.resolution is not None and not (math.isfinite(self.resolution) and self.resolution > 0):
            raise ValidationError(f"{w}: attribute 'resolution' must be > 0, got {self.resolution!r}")

    def with_values(self, values: np.ndarray) -> "Signal":
        """A copy with other samples (same units and descriptors)."""
        return Signal(self.name, values, self.units, self.quantity, self.axis, self.resolution, self.role)


@dataclass(frozen=True, eq=False)
class Segments:
    """The segments table of a ``stepped_sine`` experiment: one row per frequency.

    Attributes
    ----------
    frequency : ndarray, shape (K,)
        Excitation frequency of each segment [Hz].
    start, stop : ndarray of int, shape (K,)
        Sample indices; ``stop`` is exclusive. Transients are inside each segment.
    settle_periods : int or None
        Periods to discard at the start of each segment (None: the estimator chooses).
    """

    frequency: np.ndarray
    start: np.ndarray
    stop: np.ndarray
    settle_periods: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "frequency", _readonly(np.asarray(self.frequency, float).ravel()))
        for k in ("start", "stop"):
            a = np.asarray(getattr(self, k))
            if a.size and not np.all(np.isfinite(a.astype(float))):
                raise ValidationError(f"segments: '{k}' must be finite sample indices")
            if a.size and np.any(a.astype(float) != np.round(a.astype(float))):
                raise ValidationError(f"segments: '{k}' must hold integer sample indices, got {a[:5].tolist()}")
            ai = np.array(a, dtype=np.int64).ravel()
            ai.setflags(write=False)
            object.__setattr__(self, k, ai)

    def __len__(self) -> int:
        return int(self.frequency.shape[0])

    def validate(self, n_samples: int, *, file: str | None = None, experiment: str | None = None,
                 sample_rate: float | None = None) -> None:
        """Check equal lengths, indices in range, order and no overlap.

        With ``sample_rate`` [Hz] also: every frequency below Nyquist; every segment at
        least :data:`MIN_SEGMENT_SAMPLES` long."""
        w = _where(file, experiment) + ": segments"
        k = len(self.frequency)
        if not (len(self.start) == len(self.stop) == k):
            raise ValidationError(f"{w}: frequency, start and stop must have equal lengths, got "
                                  f"{k}, {len(self.start)}, {len(self.stop)}")
        if k == 0:
            raise ValidationError(f"{w}: table is empty (need one row per excitation frequency)")
        f = self.frequency
        if np.any(~np.isfinite(f)) or np.any(f <= 0):
            i = int(np.argmax(~np.isfinite(f) | (f <= 0)))
            raise ValidationError(f"{w}: frequency must be finite and > 0 Hz, got {f[i]} in row {i}")
        for i in range(k):
            s, e = int(self.start[i]), int(self.stop[i])
            if s < 0 or e > n_samples or s >= e:
                raise ValidationError(f"{w}: row {i} [start={s}, stop={e}) must satisfy 0 <= start < stop <= "
                                      f"{n_samples} (the number of samples)")
        if sample_rate is not None:
            for i in range(k):
                if not f[i] < sample_rate / 2:
                    raise ValidationError(f"{w}: row {i} frequency {f[i]:g} Hz must be below the Nyquist frequency "
                                          f"{sample_rate / 2:g} Hz (sample_rate {sample_rate:g} Hz)")
                n_i = int(self.stop[i]) - int(self.start[i])
                if n_i < MIN_SEGMENT_SAMPLES:
                    raise ValidationError(f"{w}: row {i} is {n_i} samples long; a segment needs at least "
                                          f"{MIN_SEGMENT_SAMPLES} samples to fit a sine (cos, sin, offset)")
        order = np.argsort(self.start, kind="stable")
        for a, b in zip(order[:-1], order[1:]):
            if self.start[b] < self.stop[a]:
                raise ValidationError(f"{w}: rows {a} [{self.start[a]}, {self.stop[a]}) and {b} "
                                      f"[{self.start[b]}, {self.stop[b]}) overlap")
        if self.settle_periods is not None and (int(self.settle_periods) != self.settle_periods
                                                or self.settle_periods < 0):
            raise ValidationError(f"{w}: attribute settle_periods must be an integer >= 0, got {self.settle_periods!r}")

    def to_pandas(self):
        """A DataFrame with columns ``frequency_hz``, ``start``, ``stop``."""
        import pandas as pd

        return pd.DataFrame({"frequency_hz": self.frequency, "start": self.start, "stop": self.stop})


def _tuple_or_none(v: Any, typ: type) -> tuple | None:
    if v is None:
        return None
    if isinstance(v, (str, bytes)) or np.isscalar(v):
        v = [v]
    return tuple(typ(x.decode() if isinstance(x, bytes) else x) for x in v)


@dataclass(frozen=True, eq=False)
class Experiment:
    """One experiment: equal-length signals plus kind, sample rate and metadata.

    Attributes
    ----------
    name : str
        ``[A-Za-z0-9_.-]+``.
    kind : str
        One of :data:`KINDS`.
    signals : mapping of str to Signal
        In file order.
    sample_rate : float or None
        [Hz]; required for every kind but ``"static"``.
    pose : tuple of float or None
        Link angles [rad] where the robot was held.
    clamped : tuple of str or None
        Axes or coordinates held by brakes.
    excited : tuple of str or None
        Input signals that were driven.
    notes : str or None
    segments : Segments or None
        Only for ``stepped_sine``.
    attrs : mapping
        Further attributes (e.g. ``frequency`` [Hz] of a ``sine`` experiment).

    Notes
    -----
    An experiment read from a file knows where it came from: :func:`flexid.data.read`
    sets the private ``_source`` to ``(path, sha256)`` of the file (the recording's hash,
    computed once per file). It is no field: not compared, not copied by ``slice`` or
    ``from_arrays``; :func:`flexid.results.provenance` turns it into a result's ``inputs``.
    """

    #: ``(path, sha256)`` of the file the reader took this experiment from; None in memory
    _source = None

    name: str
    kind: str
    signals: Mapping[str, Signal]
    sample_rate: float | None = None
    pose: tuple[float, ...] | None = None
    clamped: tuple[str, ...] | None = None
    excited: tuple[str, ...] | None = None
    notes: str | None = None
    segments: Segments | None = None
    attrs: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        sigs = self.signals
        if not isinstance(sigs, Mapping):
            sigs = {s.name: s for s in sigs}
        object.__setattr__(self, "signals", MappingProxyType(dict(sigs)))
        object.__setattr__(self, "attrs", MappingProxyType(dict(self.attrs)))
        if self.sample_rate is not None:
            object.__setattr__(self, "sample_rate", float(self.sample_rate))
        try:
            object.__setattr__(self, "pose", _tuple_or_none(self.pose, float))
        except (TypeError, ValueError):
            raise ValidationError(f"experiment '{self.name}': attribute 'pose' must be joint angles in rad "
                                  f"(numbers), got {self.pose!r}") from None
        object.__setattr__(self, "clamped", _tuple_or_none(self.clamped, str))
        object.__setattr__(self, "excited", _tuple_or_none(self.excited, str))
        if not _DEFERRED.get():
            self.validate(signals=False)  # each Signal validated itself when it was built

    # -------------------------------------------------------------- access
    def signal(self, name: str) -> Signal:
        """The signal called ``name``; the error lists the signals that exist."""
        try:
            return self.signals[name]
        except KeyError:
            raise NotFoundError(f"experiment '{self.name}' has no signal '{name}' "
                                f"(has: {', '.join(self.signals) or 'none'})") from None

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signal(name).values

    def __contains__(self, name: object) -> bool:
        return name in self.signals

    @property
    def n_samples(self) -> int:
        """Number of samples (rows for ``static``)."""
        return len(next(iter(self.signals.values()))) if self.signals else 0

    @property
    def dt(self) -> float:
        """Sample time [s]."""
        if not self.sample_rate:
            raise ValidationError(f"experiment '{self.name}' (kind {self.kind}) has no sample_rate")
        return 1.0 / self.sample_rate

    @property
    def time(self) -> np.ndarray:
        """Sample times [s], shape (N,), starting at 0."""
        return np.arange(self.n_samples) * self.dt

    @property
    def duration(self) -> float:
        """Duration [s] (N / sample_rate)."""
        return self.n_samples * self.dt

    def to_pandas(self):
        """A DataFrame, one column per signal; index ``time_s`` (``row`` for static).

        Units are in ``df.attrs["units"]`` (``{signal: units}``).
        """
        import pandas as pd

        data = {k: np.asarray(s.values) for k, s in self.signals.items()}
        if self.sample_rate:
            index = pd.Index(self.time, name="time_s")
        else:
            index = pd.RangeIndex(self.n_samples, name="row")
        df = pd.DataFrame(data, index=index)
        df.attrs["units"] = {k: s.units for k, s in self.signals.items()}
        df.attrs["experiment"] = self.name
        df.attrs["kind"] = self.kind
        return df

    @classmethod
    def from_arrays(cls, signals: Mapping[str, Any], *, units: Mapping[str, str], sample_rate: float | None,
                    name: str = "data", kind: str = "random", roles: Mapping[str, str] | None = None,
                    **attrs: Any) -> "Experiment":
        """An experiment from numpy arrays (one per signal), validated like a read file.

        Parameters
        ----------
        signals : mapping of str to array_like, each shape (N,)
            Samples of each signal, in file order.
        units : mapping of str to str
            Units of every signal ("rad", "N*m", "m/s", "1"...); each signal needs one.
        sample_rate : float or None
            [Hz]; None only for kind ``"static"``.
        name, kind : str
            Experiment name and kind (one of :data:`KINDS`).
        roles : mapping of str to {"input", "output"}, optional
            Role of the signals that have one.
        **attrs
            Further experiment attributes (``frequency`` [Hz] for a ``sine``...).

        Raises
        ------
        ValidationError
            A signal without units, a role for a signal that is not given, unequal
            lengths, non-finite samples, a bad kind or sample rate.
        """
        roles = dict(roles or {})
        for what, keys in (("units", units), ("roles", roles)):
            extra = [k for k in keys if k not in signals]
            if extra:
                raise ValidationError(f"experiment '{name}': {what} given for signal(s) {extra} that are not among "
                                      f"the arrays ({', '.join(signals) or 'none'})")
        missing = [k for k in signals if not units.get(k)]
        if missing:
            raise ValidationError(f"experiment '{name}': no units for signal(s) {missing} (units={{name: 'rad', ...}} "
                                  f"is required for every signal)")
        sigs = {k: Signal(k, np.asarray(v, dtype=float).ravel() if np.ndim(v) != 1 else np.asarray(v, dtype=float),
                          units[k], role=roles.get(k))
                for k, v in signals.items()}
        return cls(name, kind, sigs, sample_rate, attrs=attrs)

    @classmethod
    def from_pandas(cls, df: Any, *, units: Mapping[str, str] | None = None, sample_rate: float | None = None,
                    name: str | None = None, kind: str | None = None, roles: Mapping[str, str] | None = None,
                    **attrs: Any) -> "Experiment":
        """An experiment from a pandas DataFrame (one column per signal).

        The inverse of :meth:`to_pandas`: without ``units``, ``name``, ``kind`` the
        frame's ``attrs`` (``units``, ``experiment``, ``kind``) are used, and without
        ``sample_rate`` it is read from an equally spaced index named ``time_s`` [s].

        Parameters
        ----------
        df : pandas.DataFrame
            Numeric columns, one per signal; the index is the time [s] or a row number.
        units, sample_rate, name, kind, roles, **attrs
            As :meth:`from_arrays` (``kind`` default ``"random"``).

        Raises
        ------
        ValidationError
            A non-numeric column, no sample rate for a dynamic kind, an unequally spaced
            time index, or what :meth:`from_arrays` refuses.
        """
        meta = dict(getattr(df, "attrs", {}) or {})
        name = name or str(meta.get("experiment", "data"))
        kind = kind or str(meta.get("kind", "random"))
        units = dict(units if units is not None else meta.get("units", {}))
        cols = {str(c): df[c] for c in df.columns}
        bad = [c for c, v in cols.items() if v.dtype.kind not in "fiub"]
        if bad:
            raise ValidationError(f"experiment '{name}': column(s) {bad} are not numeric (dtype "
                                  f"{cols[bad[0]].dtype}); drop them or convert them first")
        if sample_rate is None and kind != "static":
            idx = np.asarray(df.index, dtype=float) if df.index.dtype.kind in "fi" else None
            if idx is None or df.index.name not in ("time_s", "t", "time") or idx.size < 2:
                raise ValidationError(f"experiment '{name}': sample_rate= [Hz] is required (the index is not a "
                                      f"time column named time_s)")
            steps = np.diff(idx)
            dt = float(np.median(steps))
            if not dt > 0 or np.max(np.abs(steps - dt)) > 1e-6 * dt + 1e-12:
                raise ValidationError(f"experiment '{name}': the time index is not equally spaced "
                                      f"(steps from {steps.min():.6g} to {steps.max():.6g} s)")
            sample_rate = (idx.size - 1) / float(idx[-1] - idx[0])
        return cls.from_arrays({c: v.to_numpy(dtype=float) for c, v in cols.items()}, units=units,
                               sample_rate=sample_rate, name=name, kind=kind, roles=roles, **attrs)

    # -------------------------------------------------------------- notebooks
    def __repr__(self) -> str:
        rate = f", {self.sample_rate:g} Hz" if self.sample_rate else ""
        sigs = ", ".join(f"{k} [{s.units}]" for k, s in list(self.signals.items())[:8])
        more = f", +{len(self.signals) - 8}" if len(self.signals) > 8 else ""
        return f"<Experiment {self.name!r} ({self.kind}, {self.n_samples} samples{rate}): {sigs}{more}>"

    def _repr_html_(self) -> str:
        import html

        rows = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(s.units)}</td><td>{html.escape(s.role or '')}</td>"
                       f"<td>{float(np.min(s.values)):.6g}</td><td>{float(np.max(s.values)):.6g}</td></tr>"
                       for k, s in self.signals.items())
        rate = f", {self.sample_rate:g} Hz" if self.sample_rate else ""
        return (f"<b>experiment {html.escape(self.name)}</b> ({html.escape(self.kind)}, {self.n_samples} samples{rate})"
                f"<table><thead><tr><th>signal</th><th>units</th><th>role</th><th>min</th><th>max</th></tr></thead>"
                f"<tbody>{rows}</tbody></table>")

    def slice(self, start: int, stop: int, *, name: str | None = None) -> "Experiment":
        """Samples ``start:stop`` as a new experiment (segments table dropped)."""
        sigs = {k: s.with_values(s.values[start:stop]) for k, s in self.signals.items()}
        return Experiment(name or self.name, self.kind, sigs, self.sample_rate, self.pose, self.clamped,
                          self.excited, self.notes, None, self.attrs)

    # -------------------------------------------------------------- rules
    def validate(self, *, file: str | None = None, signals: bool = True) -> None:
        """Raise :class:`ValidationError` naming the rule broken and the value seen.

        ``signals=False`` skips the per-signal rules (names, units, finite samples).
        """
        w = _where(file, self.name)
        if not isinstance(self.name, str) or not NAME_RE.match(self.name):
            raise ValidationError(f"{_where(file)}: experiment name {self.name!r} must match [A-Za-z0-9_.-]+")
        if self.kind not in KINDS:
            raise ValidationError(f"{w}: attribute 'kind' must be one of {', '.join(KINDS)}; got {self.kind!r}")
        if self.kind != "static":
            if self.sample_rate is None:
                raise ValidationError(f"{w}: attribute 'sample_rate' [Hz] is required for kind '{self.kind}'")
        if self.sample_rate is not None and not (math.isfinite(self.sample_rate) and self.sample_rate > 0):
            raise ValidationError(f"{w}: attribute 'sample_rate' must be a finite number > 0 Hz, got {self.sample_rate}")
        lo, hi = SAMPLE_RATE_RANGE
        if self.sample_rate is not None and not lo <= self.sample_rate <= hi:
            raise ValidationError(f"{w}: attribute 'sample_rate' must be between {lo:g} and {hi:g} Hz, "
                                  f"got {self.sample_rate:g}")
        if not self.signals:
            raise ValidationError(f"{w}: holds no signal")
        lengths = {k: len(s) for k, s in self.signals.items()}
        for k, s in self.signals.items():
            if k != s.name:
                raise ValidationError(f"{w}: signal stored as '{k}' is named '{s.name}'")
            if signals:
                s.validate(file=file, experiment=self.name)
        if len(set(lengths.values())) > 1:
            first = next(iter(lengths))
            other = next(k for k in lengths if lengths[k] != lengths[first])
            raise ValidationError(f"{w}: all signals must have the same length; '{first}' has {lengths[first]} "
                                  f"samples, '{other}' has {lengths[other]}")
        if self.n_samples == 0:
            raise ValidationError(f"{w}: signals are empty (0 samples)")
        if self.pose is not None and not all(math.isfinite(p) for p in self.pose):
            raise ValidationError(f"{w}: attribute 'pose' must hold finite angles in rad, got {list(self.pose)}")
        if self.excited is not None:
            miss = [e for e in self.excited if e not in self.signals]
            if miss:
                raise ValidationError(f"{w}: attribute 'excited' names signal(s) {miss} that the experiment does not hold "
                                      f"(has: {', '.join(self.signals)})")
        if self.kind == "stepped_sine":
            if self.segments is None:
                raise ValidationError(f"{w}: kind 'stepped_sine' needs a segments/ table (frequency, start, stop)")
            self.segments.validate(self.n_samples, file=file, experiment=self.name, sample_rate=self.sample_rate)
        elif self.segments is not None:
            raise ValidationError(f"{w}: a segments/ table is only allowed for kind 'stepped_sine', not '{self.kind}'")
        if self.kind == "sine":
            f = self.attrs.get("frequency")
            try:
                ok = f is not None and math.isfinite(float(f)) and float(f) > 0
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise ValidationError(f"{w}: kind 'sine' needs attribute 'frequency' > 0 Hz, got {f!r}")


@dataclass(frozen=True, eq=False)
class Recording:
    """One recording session on one setup: experiments plus nominal and true parameters.

    Attributes
    ----------
    experiments : mapping of str to Experiment
    source : str
        ``"synthetic"`` or ``"recorded"``.
    setup : str or None
        Setup name, e.g. ``"two-link-flexible-joint"``.
    description : str or None
    nominal, truth : mapping of str to Parameter
        ``/nominal`` (analytical / data-sheet values) and ``/truth`` (synthetic only; no
        pipeline may read it).
    path : str or None
        The file this recording was read from.
    sha256 : str or None
        Hash of that file (provenance of results).
    """

    experiments: Mapping[str, Experiment]
    source: str = "synthetic"
    setup: str | None = None
    description: str | None = None
    nominal: Mapping[str, Parameter] = field(default_factory=dict)
    truth: Mapping[str, Parameter] = field(default_factory=dict)
    path: str | None = None
    sha256: str | None = None

    def __post_init__(self) -> None:
        exps = self.experiments
        if not isinstance(exps, Mapping):
            exps = {e.name: e for e in exps}
        object.__setattr__(self, "experiments", MappingProxyType(dict(exps)))
        for k in ("nominal", "truth"):
            d = {n: (p if isinstance(p, Parameter) else Parameter(*p)) for n, p in dict(getattr(self, k)).items()}
            object.__setattr__(self, k, MappingProxyType(d))
        if not _DEFERRED.get():
            self.validate(experiments=False)  # each Experiment validated itself when it was built

    def __repr__(self) -> str:
        where = f" from {self.path}" if self.path else ""
        exps = ", ".join(f"{e.name} ({e.kind})" for e in list(self.experiments.values())[:8])
        more = f", +{len(self.experiments) - 8}" if len(self.experiments) > 8 else ""
        return f"<Recording{where} ({self.source}, setup {self.setup!r}): {len(self.experiments)} experiments: {exps}{more}>"

    def _repr_html_(self) -> str:
        import html

        rows = "".join(f"<tr><th>{html.escape(e.name)}</th><td>{html.escape(e.kind)}</td><td>{e.n_samples}</td>"
                       f"<td>{'' if e.sample_rate is None else f'{e.sample_rate:g}'}</td>"
                       f"<td>{html.escape(', '.join(e.signals))}</td></tr>" for e in self.experiments.values())
        head = html.escape(f"recording {self.path or ''} ({self.source}, setup {self.setup})")
        return (f"<b>{head}</b><table><thead><tr><th>experiment</th><th>kind</th><th>samples</th>"
                f"<th>sample_rate [Hz]</th><th>signals</th></tr></thead><tbody>{rows}</tbody></table>")

    def experiment(self, name: str) -> Experiment:
        """The experiment called ``name``; the error lists those that exist."""
        try:
            return self.experiments[name]
        except KeyError:
            where = f"{self.path}: " if self.path else ""
            raise NotFoundError(f"{where}no experiment '{name}' (has: {', '.join(self.experiments) or 'none'})") from None

    def __getitem__(self, name: str) -> Experiment:
        return self.experiment(name)

    def __iter__(self) -> Iterator[Experiment]:
        return iter(self.experiments.values())

    def __len__(self) -> int:
        return len(self.experiments)

    def select(self, *, kind: str | Sequence[str] | None = None, **attrs: Any) -> list[Experiment]:
        """Experiments of a kind (or kinds) whose attributes equal the given values."""
        kinds = (kind,) if isinstance(kind, str) else (tuple(kind) if kind is not None else None)
        out = []
        for e in self:
            if kinds is not None and e.kind not in kinds:
                continue
            ok = True
            for k, v in attrs.items():
                have = getattr(e, k) if hasattr(e, k) else e.attrs.get(k)
                if isinstance(have, np.ndarray):
                    have = have.tolist()
                if isinstance(have, tuple):
                    have = list(have)
                if isinstance(v, tuple):
                    v = list(v)
                if have != v:
                    ok = False
                    break
            if ok:
                out.append(e)
        return out

    def with_experiments(self, experiments: Sequence[Experiment] | Mapping[str, Experiment]) -> "Recording":
        """A copy holding other experiments (same setup, nominal, truth)."""
        return Recording(experiments, self.source, self.setup, self.description, self.nominal, self.truth)

    def validate(self, *, experiments: bool = True) -> None:
        """Check every rule of the contract; raise :class:`ValidationError` at the first broken one.

        ``experiments=False`` checks the recording's own rules and the experiments' names only.
        """
        w = _where(self.path)
        if self.source not in SOURCES:
            raise ValidationError(f"{w}: root attribute 'source' must be one of {SOURCES}, got {self.source!r}")
        if self.truth and self.source != "synthetic":
            raise ValidationError(f"{w}: /truth is only allowed in synthetic recordings (source is {self.source!r})")
        for k, e in self.experiments.items():
            if k != e.name:
                raise ValidationError(f"{w}: experiment stored as '{k}' is named '{e.name}'")
            if experiments:
                e.validate(file=self.path)
        for grp in ("nominal", "truth"):
            for n, p in getattr(self, grp).items():
                if not NAME_RE.match(n):
                    raise ValidationError(f"{w}: /{grp}/{n}: parameter name must match [A-Za-z0-9_.-]+")
                if not math.isfinite(p.value):
                    raise ValidationError(f"{w}: /{grp}/{n}: value must be finite, got {p.value}")
                if not p.units:
                    raise ValidationError(f"{w}: /{grp}/{n}: attribute 'units' is required")


def resolve_experiments(experiments: Any, recording: "Recording | None" = None, *, who: str,
                        whole_recording: bool = False) -> list[Experiment]:
    """The experiments a pipeline is given: Experiment objects, names in ``recording``, or a Recording.

    Parameters
    ----------
    experiments : Experiment, str, sequence of them, Recording or None
        None gives an empty list.
    recording : Recording, optional
        Resolves names.
    who : str
        Prefix of the error messages (``"fit_arx: validate_on"``).
    whole_recording : bool
        A Recording stands for all its experiments; otherwise it must hold exactly one.

    Raises
    ------
    OptionError
        A name without ``recording``, an object that is neither, or a Recording of several
        experiments where one is expected.
    NotFoundError
        A name the recording does not hold.
    """
    from flexid.errors import OptionError

    if experiments is None:
        return []
    if isinstance(experiments, Recording):
        if not whole_recording and len(experiments) != 1:
            raise OptionError(f"{who}: the recording holds {len(experiments)} experiments "
                              f"({', '.join(experiments.experiments)}); name the ones to use")
        return list(experiments)
    if isinstance(experiments, (Experiment, str)):
        experiments = [experiments]
    out = []
    for e in experiments:
        if isinstance(e, str):
            if recording is None:
                raise OptionError(f"{who}: experiment name {e!r} given without recording=")
            out.append(recording.experiment(e))
        elif isinstance(e, Experiment):
            out.append(e)
        else:
            raise OptionError(f"{who}: expected an Experiment or a name, got {type(e).__name__}")
    return out



#: relative tolerance of "the same sample rate", for two rates or a rate and a model's 1/dt
RATE_RTOL = 1e-9


def same_rate(a: float, b: float) -> bool:
    """Whether two sample rates [Hz] are the same within :data:`RATE_RTOL` (relative to ``b``)."""
    return abs(float(a) - float(b)) <= RATE_RTOL * abs(float(b))


def common_sample_rate(experiments: Sequence[Experiment], *, who: str, error: type[Exception] | None = None) -> float:
    """The one sample rate [Hz] of ``experiments``, refused when one has none or they differ.

    Parameters
    ----------
    experiments : sequence of Experiment
        Non-empty; the first one's rate is the reference.
    who : str
        Prefix of the error messages (``"arx"``).
    error : exception type, optional
        What to raise (default :class:`flexid.errors.OptionError`).

    Raises
    ------
    OptionError (or ``error``)
        ``"{who}: experiment 'e' has no sample_rate"`` (a static experiment) or
        ``"{who}: experiments must share one sample rate; 'a' has 100 Hz, 'b' has 200 Hz"``
        (beyond :data:`RATE_RTOL`).
    """
    from flexid.errors import OptionError

    err = error or OptionError
    first = experiments[0]
    for e in experiments:
        if not e.sample_rate:
            raise err(f"{who}: experiment '{e.name}' has no sample_rate")
        if not same_rate(e.sample_rate, first.sample_rate):
            raise err(f"{who}: experiments must share one sample rate; '{first.name}' has {first.sample_rate:g} Hz, "
                      f"'{e.name}' has {e.sample_rate:g} Hz")
    return float(first.sample_rate)
