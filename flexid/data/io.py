"""Reading, writing and validating flexid HDF5 files (docs/data-format.md).

* :func:`read` opens the file read-only, checks every rule once and returns a
  :class:`~flexid.data.model.Recording`; errors name the file, the experiment, the
  signal or attribute, the rule and the value seen.
* :func:`write` writes to a temporary file in the target folder and renames it into
  place, so a failure never leaves a partial file.
* :func:`atomic_h5` is the same mechanism for other writers (results, controllers).

Inputs are never modified. Inside a :func:`read_scope` (the CLI opens one per command,
a batch one per task) every file opened for reading is recorded: :func:`open_h5` (with
the targets of HDF5 external links and the sources of virtual datasets),
:func:`read_text` and :func:`read_bytes`. :func:`atomic_path` / :func:`atomic_h5`
refuse a target that resolves (after symlinks, or as a hard link) to a recorded read
with an :class:`~flexid.errors.OutputError`. Every reader first calls
:func:`check_input`: regular files only (a named pipe would block the open forever).
"""

from __future__ import annotations

import contextlib
import contextvars
import hashlib
import json
import os
import stat
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import h5py
import numpy as np

from flexid.data.model import (FORMAT_VERSION, Experiment, Parameter, Recording, Segments, Signal,
                               deferred_validation)
from flexid.errors import ConfigError, DataFormatError, FlexidError, NotFoundError, OutputError

__all__ = ["read", "write", "validate_file", "atomic_h5", "atomic_path", "file_sha256", "read_attr", "open_h5",
           "check_input", "read_text", "read_bytes", "read_toml", "parse_toml", "read_scope", "ReadLog", "register_read", "guard_output",
           "linked_files", "declare_output"]


# ----------------------------------------------------------------------------- input check
_KINDS = ((stat.S_ISFIFO, "a named pipe (FIFO)"), (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"))


def check_input(path: str | os.PathLike, what: str = "file") -> Path:
    """The one input check of every reader: ``path`` exists and is a regular file (symlinks followed).

    Returns the path. Raises :class:`~flexid.errors.NotFoundError` (missing) or
    :class:`~flexid.errors.DataFormatError` (a folder, named pipe, socket or device: an
    open of a pipe would block forever).
    """
    p = str(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise NotFoundError(f"{p}: no such file") from None
    except NotADirectoryError:
        raise NotFoundError(f"{p}: no such file (a parent is not a folder)") from None
    if stat.S_ISREG(st.st_mode):
        return Path(p)
    if stat.S_ISDIR(st.st_mode):
        raise DataFormatError(f"{p}: is a folder; expected a {what} (a regular file)")
    seen = next((name for test, name in _KINDS if test(st.st_mode)), "not a regular file")
    raise DataFormatError(f"{p}: is {seen}; expected a {what} (flexid reads regular files only)")


# ----------------------------------------------------------------------------- read log
def _resolve(path: str | os.PathLike) -> Path:
    return Path(os.path.realpath(os.path.abspath(os.fspath(path))))


def _inode(path: Path) -> tuple[int, int] | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_dev, st.st_ino)


@dataclass
class ReadLog:
    """The files one command (or one batch task) has read, and the files it has written.

    ``reads`` maps resolved paths to how they were read ("a recording", "--plant-params
    JSON"...); a file this command wrote itself is not an input when read back.
    """

    reads: dict[Path, str] = field(default_factory=dict)
    inodes: dict[tuple[int, int], Path] = field(default_factory=dict)
    written: set[Path] = field(default_factory=set)
    planned: dict[Path, str] = field(default_factory=dict)

    def add(self, path: str | os.PathLike, what: str) -> None:
        r = _resolve(path)
        if r in self.written:
            return
        for q, given in self.planned.items():
            if r == q or (r.exists() and q.exists() and os.path.samefile(r, q)):
                raise OutputError(f"{given}: is an input of this command (read as {what}); "
                                  "inputs are never modified")
        self.reads.setdefault(r, what)
        ino = _inode(r)
        if ino is not None:
            self.inodes.setdefault(ino, r)

    def find(self, path: str | os.PathLike) -> tuple[Path, str] | None:
        """``(read path, how it was read)`` if ``path`` is (resolves to, or is a hard link of) a read."""
        r = _resolve(path)
        if r in self.reads:
            return r, self.reads[r]
        ino = _inode(r)
        if ino is not None and ino in self.inodes:
            q = self.inodes[ino]
            return q, self.reads[q]
        return None

    def merge(self, other: "ReadLog") -> None:
        for p, w in other.planned.items():
            self.planned.setdefault(p, w)
        for p, w in other.reads.items():
            self.reads.setdefault(p, w)
        for k, v in other.inodes.items():
            self.inodes.setdefault(k, v)
        self.written |= other.written


_READS: contextvars.ContextVar[ReadLog | None] = contextvars.ContextVar("flexid_reads", default=None)


@contextlib.contextmanager
def read_scope(*, fresh: bool = False) -> Iterator[ReadLog]:
    """Record every file read inside the block (see the module docstring).

    A scope inside a scope is the same scope unless ``fresh`` (a batch task): a fresh
    scope starts empty and is merged into the enclosing one on exit.
    """
    parent = _READS.get()
    if parent is not None and not fresh:
        yield parent
        return
    log = ReadLog()
    token = _READS.set(log)
    try:
        yield log
    finally:
        _READS.reset(token)
        if parent is not None:
            parent.merge(log)


def register_read(path: str | os.PathLike, what: str = "an input") -> None:
    """Record ``path`` as read by the current scope (no-op outside a scope)."""
    log = _READS.get()
    if log is not None:
        log.add(path, what)


def guard_output(path: str | os.PathLike) -> None:
    """Refuse to write ``path`` when it resolves to a file the current scope has read."""
    log = _READS.get()
    if log is None:
        return
    hit = log.find(path)
    if hit is not None:
        q, what = hit
        same = "" if os.path.abspath(path) == str(q) else f" (= {q})"
        raise OutputError(f"{path}: is an input of this command{same} (read as {what}); inputs are never modified")


def declare_output(path: str | os.PathLike) -> None:
    """Announce that the current scope will write ``path``: refused now if it was read, and
    any later read of it (before it is written) is refused, so a command fails before it computes."""
    log = _READS.get()
    if log is None:
        return
    guard_output(path)
    log.planned.setdefault(_resolve(path), str(path))


def _note_written(path: str | os.PathLike) -> None:
    log = _READS.get()
    if log is not None:
        log.written.add(_resolve(path))


def read_text(path: str | os.PathLike, what: str = "text file", *, encoding: str = "utf-8") -> str:
    """The text of a file, after :func:`check_input`; recorded as read."""
    p = check_input(path, what)
    register_read(p, what)
    return p.read_text(encoding=encoding)


def parse_toml(text: str, file: str) -> dict:
    """The table of TOML ``text`` read from ``file``; one-line :class:`ConfigError` naming it.

    Nesting deep enough to exhaust the parser's recursion (``a = [[[[...]]]]``) is refused
    like a syntax error."""
    import tomllib

    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{file}: not valid TOML: {e}") from None
    except RecursionError:
        raise ConfigError(f"{file}: not valid TOML: arrays or tables nested too deeply") from None


def read_toml(path: str | os.PathLike, what: str) -> tuple[str, dict]:
    """The text and the table of a TOML file (batch and regression job files).

    Regular files only, recorded as read (:func:`read_bytes`); text that is not UTF-8 and
    bad TOML are one-line :class:`~flexid.errors.ConfigError` naming the file.
    """
    p = Path(path)
    try:
        raw = read_bytes(p, f"a {what}")
    except NotFoundError:
        raise ConfigError(f"{p}: no such {what}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(f"{p}: {what} is not UTF-8 text (byte {e.object[e.start]:#04x} at offset {e.start})") from None
    return text, parse_toml(text, str(p))


def read_bytes(path: str | os.PathLike, what: str = "file") -> bytes:
    """The bytes of a file, after :func:`check_input`; recorded as read."""
    p = check_input(path, what)
    register_read(p, what)
    return p.read_bytes()


def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 hex digest of a file's bytes (regular files only, see :func:`check_input`)."""
    check_input(path)
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _umask() -> int:
    """The process umask (read by setting it and putting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    On any exception the temporary file is removed and ``path`` is left untouched. The
    file gets the mode a plain ``open()`` would give it (0666 less the umask), not the
    0600 of the temporary file.

    Raises
    ------
    DataFormatError
        ``path`` is empty or a folder, or its folder does not exist.
    OutputError
        ``path`` is a file the current :func:`read_scope` has read; or writing failed
        (disk full, permission denied, read-only file system): the message names
        ``path``, not the temporary file.
    """
    if not str(path).strip():
        raise DataFormatError(f"output path {str(path)!r}: is empty; give a file name")
    path = Path(path)
    guard_output(path)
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
        os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, path)
    except BaseException as e:
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        reading = isinstance(e, FileNotFoundError) and e.filename not in (None, str(tmp_path), str(path))
        if isinstance(e, OSError) and not isinstance(e, FlexidError) and not reading:
            # disk full, permission denied, read-only target: name the target, not the temporary
            raise OutputError(f"{path}: cannot be written ({_os_reason(e)}); nothing was written") from None
        raise
    _note_written(path)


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


# ----------------------------------------------------------------------------- HDF5 links
def _source_path(name: str, parent: str) -> Path:
    """Where HDF5 finds a relative external file: beside the file holding the link, else the cwd."""
    if os.path.isabs(name):
        return Path(name)
    beside = Path(os.path.dirname(os.path.abspath(parent))) / name
    return beside if beside.exists() else Path(os.path.abspath(name))


def _links_of(f: h5py.File, where: str) -> list[tuple[Path, str]]:
    """Files that ``f`` reads through external links and virtual datasets (one level)."""
    out: list[tuple[Path, str]] = []
    groups: list[h5py.Group] = [f]
    dsets: list[h5py.Dataset] = []

    def visit(_name: str, obj: Any) -> None:
        (groups if isinstance(obj, h5py.Group) else dsets).append(obj)

    f.visititems(visit)  # hard links only; external links are found below, group by group
    for g in groups:
        for key in g:
            link = g.get(key, getlink=True)
            if isinstance(link, h5py.ExternalLink):
                try:
                    target = g[key].file.filename  # the file HDF5 actually opened
                    out.append((Path(target), f"an external link of {where} ({g.name.rstrip('/')}/{key})"))
                except (KeyError, OSError):
                    out.append((_source_path(link.filename, where),
                                f"an external link of {where} ({g.name.rstrip('/')}/{key})"))
                obj = g.get(key)
                if isinstance(obj, h5py.Dataset):
                    dsets.append(obj)
    for d in dsets:
        if getattr(d, "is_virtual", False):
            for vs in d.virtual_sources():
                if vs.file_name != ".":
                    out.append((_source_path(vs.file_name, d.file.filename),
                                f"a virtual dataset source of {where} ({d.name})"))
    return out


def linked_files(path: str | os.PathLike) -> list[Path]:
    """Every other file reading ``path`` reads: external-link targets and virtual-dataset sources, recursively."""
    seen: dict[Path, str] = {}
    _collect_links(str(path), seen)
    return list(seen)


def _collect_links(p: str, seen: dict[Path, str]) -> None:
    try:
        with h5py.File(p, "r") as f:
            found = _links_of(f, p)
    except OSError:
        return
    for q, what in found:
        r = _resolve(q)
        if r not in seen and r != _resolve(p):
            seen[r] = what
            if r.is_file():
                _collect_links(str(r), seen)


def open_h5(path: str | os.PathLike, what: str = "an HDF5 file") -> h5py.File:
    """Open an HDF5 file read-only, with the one-line errors of every flexid reader.

    The file, and every file it reaches through external links or virtual datasets, is
    recorded as read (:func:`read_scope`).

    Raises
    ------
    NotFoundError
        The file does not exist.
    DataFormatError
        The file is not a regular file (a named pipe, a folder) or not HDF5 (the message
        names the file and h5py's reason).
    """
    p = str(path)
    check_input(p, "HDF5 file")
    register_read(p, what)
    try:
        f = h5py.File(p, "r")
    except OSError as e:
        text = str(e).splitlines()[0] if str(e) else e.__class__.__name__
        if "lock" in text.lower():
            raise DataFormatError(f"{p}: is locked by another process (open for writing?); close it and retry "
                                  f"({text})") from None
        if isinstance(e, PermissionError):
            raise DataFormatError(f"{p}: cannot be read (permission denied)") from None
        raise DataFormatError(f"{p}: not an HDF5 file ({e.__class__.__name__}: {text})") from None
    if _READS.get() is not None:
        try:
            for q, how in _links_of(f, p):
                register_read(q, how)
                if q.is_file():
                    for r in linked_files(q):
                        register_read(r, f"a file linked from {q}")
        except BaseException:
            f.close()
            raise
    return f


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


#: samples per HDF5 chunk of a signal written by :func:`write` (512 KiB of float64; signals of
#: more than 4096 samples are chunked, shuffled and gzip-compressed)
SIGNAL_CHUNK = 1 << 16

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


def _read_experiment(g: h5py.Group, name: str, file: str, samples: bool | None = True) -> Experiment:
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
        if samples is None:  # metadata only: the caller reads (and checks) the samples itself, in chunks
            values = np.broadcast_to(np.float64(0.0), item.shape)
        elif samples or item.shape[0] < 2:
            values = item[()].astype(np.float64)
        else:
            values = _check_chunks(item, f"{w}: signal '{key}'")
        signals[key] = Signal(key, values, str(units), read_attr(item, "quantity"),
                              None if axis is None else int(axis), _opt_float(res, f"{w}: signal '{key}'", "resolution"),
                              read_attr(item, "role"))
    extra = read_attrs(g, _KNOWN_EXP_ATTRS)
    try:
        return Experiment(name, str(kind), signals, sr, read_attr(g, "pose"), read_attr(g, "clamped"),
                          read_attr(g, "excited"), read_attr(g, "notes"), segments, extra)
    except DataFormatError as e:
        raise DataFormatError(f"{file}: {e}") from None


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
    with open_h5(p, "a recording") as f:
        ver = read_attr(f, "flexid_format")
        if ver is None:
            raise DataFormatError(f"{p}: root attribute 'flexid_format' is missing (expected {FORMAT_VERSION}); "
                                  "not a flexid recording")
        if isinstance(ver, bool) or not isinstance(ver, (int, np.integer)):
            raise DataFormatError(f"{p}: root attribute 'flexid_format' must be an integer, got {ver!r}")
        ver_i = int(ver)
        if ver_i != FORMAT_VERSION:
            raise DataFormatError(f"{p}: flexid_format {ver_i} is not supported (this flexid reads {FORMAT_VERSION})")
        if read_attr(f, "content") == "result":
            raise DataFormatError(f"{p}: is a result file (content = 'result'), not a recording")
        source = read_attr(f, "source")
        if source is None:
            raise DataFormatError(f"{p}: root attribute 'source' is required ('synthetic' or 'recorded')")
        if "experiments" not in f or not isinstance(f["experiments"], h5py.Group):
            raise DataFormatError(f"{p}: group /experiments is missing")
        bad = [name for name, g in f["experiments"].items() if not isinstance(g, h5py.Group)]
        if bad:
            raise DataFormatError(f"{p}: /experiments/{bad[0]} must be a group (one per experiment)")
        # objects validate themselves when built; the reader defers that and validates the
        # recording once below, so every message names the file
        with deferred_validation():
            exps = {name: _read_experiment(g, name, p, samples) for name, g in f["experiments"].items()}
            rec = Recording(exps, str(source), read_attr(f, "setup"), read_attr(f, "description"),
                            _read_params(f, "nominal", p), _read_params(f, "truth", p), p, None)
    if validate:
        rec.validate()
    sha = file_sha256(p)
    object.__setattr__(rec, "sha256", sha)
    for e in rec.experiments.values():  # provenance of every result computed from them
        object.__setattr__(e, "_source", (p, sha))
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


def signal_storage(n: int) -> dict[str, Any]:
    """The ``h5py.create_dataset`` layout of a signal of ``n`` samples written by :func:`write`.

    More than 4096 samples: chunks of :data:`SIGNAL_CHUNK` samples (the whole signal when
    shorter), byte shuffle and gzip, so that a long record is read in chunks
    (:mod:`flexid.identify.streaming`) and takes less disk; shorter ones contiguous.
    """
    big = n > 4096
    return {"chunks": (min(n, SIGNAL_CHUNK),) if big else None, "compression": "gzip" if big else None,
            "shuffle": big}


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
        The path written. Signals of more than 4096 samples are chunked and
        compressed (:func:`signal_storage`).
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
                ds = g.create_dataset(s.name, data=np.asarray(s.values, np.float64), **signal_storage(len(s)))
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
