"""Reading, writing and validating flexid HDF5 files (docs/data-format.md).

* :func:`read` opens the file read-only, checks every rule once and returns a
  :class:`~flexid.data.model.Recording`; errors name the file, the experiment, the
  signal or attribute, the rule and the value seen.
* :func:`write` writes to a temporary file in the target folder and renames it into
  place, so a failure never leaves a partial file.
* :func:`atomic_h5` is the same mechanism for other writers (results, controllers).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Iterator

import h5py
import numpy as np

from flexid.data.model import (FORMAT_VERSION, Experiment, Parameter, Recording, Segments, Signal)
from flexid.errors import DataFormatError, FlexidError, NotFoundError, OutputError

__all__ = ["read", "write", "validate_file", "atomic_h5", "atomic_path", "file_sha256", "read_attr", "open_h5"]


def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 hex digest of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    On any exception the temporary file is removed and ``path`` is left untouched.

    Raises
    ------
    DataFormatError
        ``path`` is empty or a folder, or its folder does not exist.
    OutputError
        Writing failed (disk full, permission denied, read-only file system); the
        message names ``path``, not the temporary file.
    """
    if not str(path).strip():
        raise DataFormatError(f"output path {str(path)!r}: is empty; give a file name")
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.exists():
        raise DataFormatError(f"{path}: output folder '{folder}' does not exist")
    if path.is_dir():
        raise DataFormatError(f"{path}: is a folder; give a file name to write")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=folder)
    except OSError as e:
        raise OutputError(f"{path}: cannot be written ({e.strerror or e})") from None
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    except BaseException as e:
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        reading = isinstance(e, FileNotFoundError) and e.filename not in (None, str(tmp_path), str(path))
        if isinstance(e, OSError) and not isinstance(e, FlexidError) and not reading:
            # disk full, permission denied, read-only target: name the target, not the temporary
            raise OutputError(f"{path}: cannot be written ({_os_reason(e)}); nothing was written") from None
        raise


def _os_reason(e: OSError) -> str:
    if e.strerror:
        return e.strerror
    text = str(e).splitlines()[0] if str(e) else e.__class__.__name__
    return text


@contextlib.contextmanager
def atomic_h5(path: str | os.PathLike) -> Iterator[h5py.File]:
    """An ``h5py.File`` opened for writing on a temporary file, renamed onto ``path`` on success."""
    with atomic_path(path, ".h5.tmp") as tmp:
        with h5py.File(tmp, "w") as f:
            yield f


def _decode(v: Any) -> Any:
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.ndarray):
        if v.dtype.kind in "SO":
            return [x.decode() if isinstance(x, bytes) else x for x in v.tolist()]
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    return v


def _where_attr(obj: h5py.HLObject, key: str) -> str:
    try:
        file = obj.file.filename
    except Exception:  # pragma: no cover - a closed object
        file = "<hdf5>"
    return f"{file}: {obj.name}: attribute '{key}'"


def _check_text(v: Any, obj: h5py.HLObject, key: str) -> Any:
    """Strings of an attribute must be valid UTF-8 (h5py keeps bad bytes as surrogates)."""
    items = v if isinstance(v, list) else [v]
    for x in items:
        if isinstance(x, str):
            try:
                x.encode("utf-8")
            except UnicodeEncodeError:
                raise DataFormatError(f"{_where_attr(obj, key)}: is not valid UTF-8 text, got "
                                      f"{x.encode('utf-8', 'surrogateescape')[:40]!r}") from None
    return v


def read_attr(obj: h5py.HLObject, key: str, default: Any = None) -> Any:
    """An attribute as a plain Python value (str, float, int, list), or ``default``.

    Raises
    ------
    DataFormatError
        A text attribute is not valid UTF-8 (the message names the file, object and key).
    """
    if key not in obj.attrs:
        return default
    try:
        v = _decode(obj.attrs[key])
    except UnicodeDecodeError as e:
        raise DataFormatError(f"{_where_attr(obj, key)}: is not valid UTF-8 text, got {e.object[:40]!r}") from None
    return _check_text(v, obj, key)


def read_attrs(obj: h5py.HLObject, skip: set[str] | frozenset[str] = frozenset()) -> dict[str, Any]:
    """Every attribute of ``obj`` (but ``skip``) as plain values, checked like :func:`read_attr`."""
    return {k: read_attr(obj, k) for k in obj.attrs.keys() if k not in skip}


def _opt_float(v: Any, where: str, key: str) -> float | None:
    if v is None:
        return None
    try:
        return float(v)
    except (TypeError, ValueError):
        raise DataFormatError(f"{where}: attribute '{key}' must be a number, got {v!r}") from None


def _read_params(f: h5py.File, group: str, file: str) -> dict[str, Parameter]:
    out: dict[str, Parameter] = {}
    if group not in f:
        return out
    g = f[group]
    for name, ds in g.items():
        if not isinstance(ds, h5py.Dataset) or ds.shape not in ((), (1,)):
            raise DataFormatError(f"{file}: /{group}/{name} must be a scalar dataset")
        units = read_attr(ds, "units")
        if not units:
            raise DataFormatError(f"{file}: /{group}/{name}: attribute 'units' is required")
        out[name] = Parameter(float(np.asarray(ds[()]).ravel()[0]), str(units))
    return out


_KNOWN_EXP_ATTRS = {"kind", "sample_rate", "pose", "clamped", "excited", "notes"}


#: samples per chunk when values are checked without being kept (``read(..., samples=False)``)
_CHUNK = 1 << 18


def _check_chunks(item: h5py.Dataset, where: str) -> np.ndarray:
    """Check a signal's samples are finite chunk by chunk; return a zero-memory placeholder."""
    n = item.shape[0]
    for a in range(0, n, _CHUNK):
        v = np.asarray(item[a:a + _CHUNK], dtype=np.float64)
        bad = ~np.isfinite(v)
        if bad.any():
            i = int(np.argmax(bad))
            raise DataFormatError(f"{where}: values must be finite, got {v[i]} at sample {a + i}")
    return np.broadcast_to(np.float64(0.0), (n,))


def _read_experiment(g: h5py.Group, name: str, file: str, samples: bool = True) -> Experiment:
    w = f"{file}: experiment '{name}'"
    kind = read_attr(g, "kind")
    if kind is None:
        raise DataFormatError(f"{w}: attribute 'kind' is required")
    sr = _opt_float(read_attr(g, "sample_rate"), w, "sample_rate")
    signals: dict[str, Signal] = {}
    segments = None
    for key, item in g.items():
        if key == "segments":
            if not isinstance(item, h5py.Group):
                raise DataFormatError(f"{w}: 'segments' must be a group with datasets frequency, start, stop")
            miss = [k for k in ("frequency", "start", "stop") if k not in item]
            if miss:
                raise DataFormatError(f"{w}: segments/ lacks dataset(s) {', '.join(miss)} "
                                      f"(has: {', '.join(item) or 'none'})")
            sp = read_attr(item, "settle_periods", read_attr(g, "settle_periods"))
            try:
                segments = Segments(item["frequency"][()], item["start"][()], item["stop"][()],
                                    None if sp is None else int(sp))
            except (ValueError, TypeError, OverflowError) as e:
                msg = str(e).removeprefix("segments: ")
                raise DataFormatError(f"{w}: segments: {msg}") from None
            continue
        if not isinstance(item, h5py.Dataset):
            raise DataFormatError(f"{w}: '{key}' is a group; signals must be 1-D datasets")
        if item.ndim != 1:
            raise DataFormatError(f"{w}: signal '{key}': must be a 1-D dataset, got shape {item.shape}")
        if item.dtype.kind not in "fiu":
            raise DataFormatError(f"{w}: signal '{key}': must be numeric (float64), got dtype {item.dtype}")
        units = read_attr(item, "units")
        if units is None:
            raise DataFormatError(f"{w}: signal '{key}': attribute 'units' is required")
        axis = read_attr(item, "axis")
        res = read_attr(item, "resolution")
        values = item[()].astype(np.float64) if samples or item.shape[0] < 2 else \
            _check_chunks(item, f"{w}: signal '{key}'")
        signals[key] = Signal(key, values, str(units), read_attr(item, "quantity"),
                              None if axis is None else int(axis), _opt_float(res, f"{w}: signal '{key}'", "resolution"),
                              read_attr(item, "role"))
    extra = read_attrs(g, _KNOWN_EXP_ATTRS)
    return Experiment(name, str(kind), signals, sr, read_attr(g, "pose"), read_attr(g, "clamped"),
                      read_attr(g, "excited"), read_attr(g, "notes"), segments, extra)


def open_h5(path: str | os.PathLike) -> h5py.File:
    """Open an HDF5 file read-only, with the one-line errors of every flexid reader.

    Raises
    ------
    NotFoundError
        The file does not exist.
    DataFormatError
        The file exists but is not HDF5 (the message names the file and h5py's reason).
    """
    p = str(path)
    if not os.path.exists(p):
        raise NotFoundError(f"{p}: no such file")
    if os.path.isdir(p):
        raise DataFormatError(f"{p}: is a folder, not an HDF5 file")
    try:
        return h5py.File(p, "r")
    except OSError as e:
        text = str(e).splitlines()[0] if str(e) else e.__class__.__name__
        if "lock" in text.lower():
            raise DataFormatError(f"{p}: is locked by another process (open for writing?); close it and retry "
                                  f"({text})") from None
        if isinstance(e, PermissionError):
            raise DataFormatError(f"{p}: cannot be read (permission denied)") from None
        raise DataFormatError(f"{p}: not an HDF5 file ({e.__class__.__name__}: {text})") from None


def read(path: str | os.PathLike, *, validate: bool = True, samples: bool = True) -> Recording:
    """Read a recording, opened read-only, validated once.

    Parameters
    ----------
    path : str or path-like
        A flexid HDF5 recording (``flexid_format = 1``).
    validate : bool
        Check every rule of the contract (default). Only tooling that reports all
        problems itself should switch this off.
    samples : bool
        Keep the samples (default). False reads attributes and shapes only and checks
        the samples chunk by chunk without keeping them (``flexid inspect`` of a large
        file); every signal then holds a constant placeholder, NOT for pipelines.

    Returns
    -------
    Recording

    Raises
    ------
    DataFormatError
        The file is missing, not HDF5, a result file, of another format version, or
        breaks a rule; the message names the file, the place and the value seen.
    """
    p = str(path)
    with open_h5(p) as f:
        ver = read_attr(f, "flexid_format")
        if ver is None:
            raise DataFormatError(f"{p}: root attribute 'flexid_format' is missing (expected {FORMAT_VERSION}); "
                                  "not a flexid recording")
        try:
            ver_i = int(ver)
        except (TypeError, ValueError):
            raise DataFormatError(f"{p}: root attribute 'flexid_format' must be an integer, got {ver!r}") from None
        if ver_i != FORMAT_VERSION:
            raise DataFormatError(f"{p}: flexid_format {ver_i} is not supported (this flexid reads {FORMAT_VERSION})")
        if read_attr(f, "content") == "result":
            raise DataFormatError(f"{p}: is a result file (content = 'result'), not a recording")
        source = read_attr(f, "source")
        if source is None:
            raise DataFormatError(f"{p}: root attribute 'source' is required ('synthetic' or 'recorded')")
        if "experiments" not in f or not isinstance(f["experiments"], h5py.Group):
            raise DataFormatError(f"{p}: group /experiments is missing")
        exps = {name: _read_experiment(g, name, p, samples) for name, g in f["experiments"].items()
                if isinstance(g, h5py.Group)}
        bad = [name for name, g in f["experiments"].items() if not isinstance(g, h5py.Group)]
        if bad:
            raise DataFormatError(f"{p}: /experiments/{bad[0]} must be a group (one per experiment)")
        rec = Recording(exps, str(source), read_attr(f, "setup"), read_attr(f, "description"),
                        _read_params(f, "nominal", p), _read_params(f, "truth", p), p, None)
    if validate:
        rec.validate()
    object.__setattr__(rec, "sha256", file_sha256(p))
    return rec


def validate_file(path: str | os.PathLike) -> Recording:
    """Read and validate; the same as :func:`read` (kept for readability in scripts)."""
    return read(path, validate=True)


def _write_params(f: h5py.File, group: str, params: Any) -> None:
    if not params:
        return
    g = f.create_group(group)
    for n, prm in params.items():
        ds = g.create_dataset(n, data=float(prm.value))
        ds.attrs["units"] = prm.units


def write(recording: Recording, path: str | os.PathLike, *, overwrite: bool = True) -> Path:
    """Validate ``recording`` and write it atomically to ``path``.

    Parameters
    ----------
    recording : Recording
    path : str or path-like
        Destination ``.h5``; written to a temporary file first, then renamed.
    overwrite : bool
        Replace an existing file (default). With False an existing file raises.

    Returns
    -------
    Path
        The path written.
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise DataFormatError(f"{path}: exists (refusing to overwrite)")
    if recording.path and os.path.exists(recording.path) and path.exists() and os.path.samefile(recording.path, path):
        raise DataFormatError(f"{path}: is the file this recording was read from; inputs are never modified")
    recording.validate()
    with atomic_h5(path) as f:
        f.attrs["flexid_format"] = FORMAT_VERSION
        f.attrs["source"] = recording.source
        if recording.setup:
            f.attrs["setup"] = recording.setup
        if recording.description:
            f.attrs["description"] = recording.description
        root = f.create_group("experiments", track_order=True)
        for e in recording:
            g = root.create_group(e.name, track_order=True)
            g.attrs["kind"] = e.kind
            if e.sample_rate is not None:
                g.attrs["sample_rate"] = float(e.sample_rate)
            if e.pose is not None:
                g.attrs["pose"] = np.asarray(e.pose, float)
            if e.clamped is not None:
                g.attrs["clamped"] = list(e.clamped)
            if e.excited is not None:
                g.attrs["excited"] = list(e.excited)
            if e.notes:
                g.attrs["notes"] = e.notes
            for k, v in e.attrs.items():
                g.attrs[k] = json.dumps(v) if isinstance(v, dict) else v
            for s in e.signals.values():
                ds = g.create_dataset(s.name, data=np.asarray(s.values, np.float64),
                                      compression="gzip" if len(s) > 4096 else None, shuffle=len(s) > 4096)
                ds.attrs["units"] = s.units
                for key in ("quantity", "axis", "resolution", "role"):
                    v = getattr(s, key)
                    if v is not None:
                        ds.attrs[key] = v
            if e.segments is not None:
                sg = g.create_group("segments")
                sg.create_dataset("frequency", data=e.segments.frequency)
                sg.create_dataset("start", data=e.segments.start)
                sg.create_dataset("stop", data=e.segments.stop)
                if e.segments.settle_periods is not None:
                    sg.attrs["settle_periods"] = int(e.segments.settle_periods)
        _write_params(f, "nominal", recording.nominal)
        _write_params(f, "truth", recording.truth)
    return path
