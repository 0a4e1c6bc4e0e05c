"""Import text tables and MATLAB files into a recording (``flexid import``).

A *column map* says which column (or MATLAB variable, or column of a MATLAB matrix)
becomes which signal, with units, a scale factor (e.g. encoder counts to rad), an offset,
a role and a quantity. The sample rate is given, or taken from a time column, which must
be uniform.

Text files are parsed by :func:`pandas.read_csv` (quoting, trailing separators such as
the Silverbox header ``"V1","V2",``, ``#`` comment lines, comma, tab or whitespace
separators). Header names are read from a header line (``u,y``) or from the last ``#``
comment line before the data (``#t n u v $\\theta$ a``); LaTeX and other punctuation are
stripped so ``$\\theta$`` is addressed as ``theta``.

MATLAB files are read by :func:`scipy.io.loadmat` (v4, v5, v7) or, for v7.3 (HDF5-based),
by h5py; v7.3 stores arrays transposed (column-major), which the reader undoes, so
``data[:,2]`` is the third column of the matrix MATLAB shows as ``data`` in both. Real
scalar variables (catalogue values such as ``J``) are kept as experiment attributes
``mat.NAME``.
"""

from __future__ import annotations

import ast
import math
import os
import re
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from flexid.data.model import KINDS, NAME_RE, ROLES, SAMPLE_RATE_RANGE, Experiment, Recording, Signal
from flexid.errors import DataFormatError, FlexidWarning, NotFoundError, OptionError

__all__ = ["ColumnMap", "parse_column_map", "parse_rows", "read_table", "read_mat", "import_files", "import_text",
           "experiment_name_from_path"]


@dataclass(frozen=True)
class ColumnMap:
    """How one text column (or MATLAB variable or matrix column) becomes a signal.

    Attributes
    ----------
    column : str
        Column name from the header, a 0-based index written as a string, a MATLAB
        variable ``VAR`` (a vector) or a column or row of a MATLAB matrix, ``VAR[:,k]`` /
        ``VAR[k,:]`` (0-based ``k``).
    signal : str
        Signal name in the recording.
    units : str
        Units of the signal after scaling.
    scale : float
        Multiplier applied to the column (e.g. ``2*pi/4096`` for counts to rad).
    offset : float
        Added after scaling, in ``units``.
    role : str or None
        ``"input"`` or ``"output"``.
    quantity : str or None
        What the signal measures (``"angle"``, ``"torque"``, ...).
    """

    column: str
    signal: str
    units: str = "1"
    scale: float = 1.0
    offset: float = 0.0
    role: str | None = None
    quantity: str | None = None


_SAFE_EXPR = re.compile(r"^[0-9eE+\-*/(). pi]+$")
_MAX_EXPR = 200  # characters of a scale or offset expression


def _eval_arith(node: ast.AST, text: str, what: str) -> float:
    """Evaluate numbers, pi, + - * / and parentheses; every value a finite float."""
    def bad(why: str) -> OptionError:
        return OptionError(f"import: {what} {text!r}: {why}")

    if isinstance(node, ast.Expression):
        return _eval_arith(node.body, text, what)
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
        try:
            v = float(node.value)
        except OverflowError:
            v = math.inf
    elif isinstance(node, ast.Name) and node.id == "pi":
        v = math.pi
    elif isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.UAdd, ast.USub)):
        v = _eval_arith(node.operand, text, what)
        v = -v if isinstance(node.op, ast.USub) else v
    elif isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
        raise bad("exponents (**) are not allowed; write the number, e.g. 2*pi/4096 or 1e-3")
    elif isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub, ast.Mult, ast.Div)):
        a, b = _eval_arith(node.left, text, what), _eval_arith(node.right, text, what)
        if isinstance(node.op, ast.Div) and b == 0:
            raise bad("division by zero")
        with np.errstate(all="ignore"):
            v = float({ast.Add: np.add, ast.Sub: np.subtract, ast.Mult: np.multiply,
                       ast.Div: np.divide}[type(node.op)](a, b))
    else:
        raise bad("only numbers, pi, + - * / and parentheses are allowed")
    if not math.isfinite(v):
        raise bad(f"leaves the float range (|value| > {np.finfo(float).max:.3g}); must be finite")
    return v


def _number(text: str, what: str) -> float:
    """A float from text such as ``2*pi/4096`` (numbers, pi, + - * / and parentheses only).

    Parsed into a syntax tree and evaluated node by node (no ``eval``): exponents are
    refused and every intermediate value must stay within float range.
    """
    t = text.strip()
    if not t or not _SAFE_EXPR.match(t):
        raise OptionError(f"import: {what} must be a number or an arithmetic expression of numbers and pi, got {text!r}")
    if len(t) > _MAX_EXPR:
        raise OptionError(f"import: {what} expression is {len(t)} characters long (at most {_MAX_EXPR})")
    try:
        tree = ast.parse(t, mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError):
        raise OptionError(f"import: {what} {text!r} is not a valid expression") from None
    return _eval_arith(tree, text, what)



_MAP_SYNTAX = "COLUMN=SIGNAL[:UNITS[:SCALE[:OFFSET]]][:role=input|output][:quantity=NAME]"
#: a column or a row of a MATLAB matrix: ``data[:,2]``, ``data[0,:]`` (0-based)
_MAT_COL = re.compile(r"^\s*([A-Za-z][A-Za-z0-9_]*)\s*\[\s*:\s*,\s*(-?\d+)\s*\]\s*$")
_MAT_ROW = re.compile(r"^\s*([A-Za-z][A-Za-z0-9_]*)\s*\[\s*(-?\d+)\s*,\s*:\s*\]\s*$")


def _split_fields(spec: str) -> list[str]:
    """``spec`` split at the ``:`` outside brackets (``theta=data[:,2]:rad`` -> 2 fields)."""
    out, depth, cur = [], 0, []
    for ch in spec:
        if ch == "[":
            depth += 1
        elif ch == "]":
            depth = max(0, depth - 1)
        if ch == ":" and depth == 0:
            out.append("".join(cur))
            cur = []
        else:
            cur.append(ch)
    out.append("".join(cur))
    return out


def parse_column_map(spec: str) -> ColumnMap:
    """Parse a ``--map`` value into a :class:`ColumnMap`.

    The syntax is ``COLUMN=SIGNAL[:UNITS[:SCALE[:OFFSET]]]`` followed by optional named
    fields ``role=input|output`` and ``quantity=NAME`` (and ``units=``, ``scale=``,
    ``offset=`` by name), e.g. ``theta=theta_m:rad:2*pi/4096:role=output:quantity=angle``.
    ``COLUMN`` alone (no ``=``) keeps the column name as the signal name. A MATLAB matrix
    column may be written on either side: ``data[:,2]=theta:rad`` or ``theta=data[:,2]:rad``
    (the side with the brackets is the source).

    Parameters
    ----------
    spec : str
        The option's value.

    Returns
    -------
    ColumnMap

    Raises
    ------
    OptionError
        Empty column, invalid signal name, a bad number, an unknown named field or role.
    """
    fields = _split_fields(spec)
    head, rest = fields[0], fields[1:]
    if "=" in head:
        left, right = (x.strip() for x in head.split("=", 1))
        col, signal = (right, left) if "[" in right and "[" not in left else (left, right)
    else:
        col = signal = head.strip()
        if _MAT_COL.match(col) or _MAT_ROW.match(col):
            raise OptionError(f"import: --map {spec!r}: name the signal of a matrix column ({col}=SIGNAL[:UNITS])")
    if not col:
        raise OptionError(f"import: --map {spec!r}: column is empty (expected {_MAP_SYNTAX})")
    if not NAME_RE.match(signal):
        raise OptionError(f"import: --map {spec!r}: signal name {signal!r} must match [A-Za-z0-9_.-]+")
    positional = [f for f in rest if "=" not in f]
    named = [f for f in rest if "=" in f]
    if len(positional) > 3:
        raise OptionError(f"import: --map {spec!r}: too many ':' fields (expected {_MAP_SYNTAX})")
    got: dict[str, str] = dict(zip(("units", "scale", "offset"), positional))
    for f in named:
        k, v = (x.strip() for x in f.split("=", 1))
        if k not in ("units", "scale", "offset", "role", "quantity"):
            raise OptionError(f"import: --map {spec!r}: unknown field {k!r} (known: units, scale, offset, role, "
                              "quantity)")
        if k in got:
            raise OptionError(f"import: --map {spec!r}: field {k!r} given twice")
        got[k] = v
    units = got.get("units", "").strip() or "1"
    scale = _number(got["scale"], f"--map {spec!r} scale") if "scale" in got else 1.0
    offset = _number(got["offset"], f"--map {spec!r} offset") if "offset" in got else 0.0
    role = got.get("role") or None
    if role is not None and role not in ROLES:
        raise OptionError(f"import: --map {spec!r}: role must be one of {', '.join(ROLES)}; got {role!r}")
    quantity = got.get("quantity") or None
    if quantity is not None and not NAME_RE.match(quantity):
        raise OptionError(f"import: --map {spec!r}: quantity {quantity!r} must match [A-Za-z0-9_.-]+")
    return ColumnMap(col, signal, units, scale, offset, role, quantity)


def parse_rows(text: str) -> tuple[int, int | None]:
    """``"100:2000"`` -> ``(100, 2000)``; ``"100:"`` -> ``(100, None)`` (0-based data rows, stop exclusive)."""
    parts = text.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        a = int(parts[0]) if parts[0].strip() else 0
        b = int(parts[1]) if parts[1].strip() else None
    except ValueError:
        raise OptionError(f"import: --rows must be START:STOP (0-based data rows, STOP exclusive, either may be "
                          f"empty), got {text!r}") from None
    if a < 0 or (b is not None and b <= a):
        raise OptionError(f"import: --rows {text!r}: need 0 <= START < STOP")
    return a, b


def _clean_name(name: str) -> str:
    n = re.sub(r"\\([A-Za-z]+)", r"\1", name)  # \theta -> theta
    n = re.sub(r"[^A-Za-z0-9_.-]", "", n)
    return n


def _head(p: Path) -> tuple[list[str] | None, int, str]:
    """(last ``#`` comment line's names, index of the first data line, that line), read line by line."""
    comment_header: list[str] | None = None
    try:
        with open(p, encoding="utf-8", newline=None) as fh:
            for i, line in enumerate(fh):
                s = line.strip()
                if not s:
                    continue
                if s.startswith("#"):
                    comment_header = s.lstrip("#").strip().split()
                    continue
                return comment_header, i, s
    except UnicodeDecodeError:
        raise DataFormatError(f"{p}: not a text file (not UTF-8); MATLAB files must end in .mat") from None
    raise DataFormatError(f"{p}: holds no data rows")


def _has_hash(p: Path) -> bool:
    """Whether the file holds a ``#`` anywhere (a comment scan costs read_csv about a quarter of its time)."""
    import mmap

    with open(p, "rb") as fh:
        if os.fstat(fh.fileno()).st_size == 0:
            return False
        with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as m:
            return m.find(b"#") >= 0


def read_table(path: str | os.PathLike, *, delimiter: str | None = None,
               names: Sequence[str] | None = None) -> tuple[list[str], np.ndarray]:
    """Read a numeric text table with :func:`pandas.read_csv`.

    Parameters
    ----------
    path : path-like
        CSV or whitespace/tab separated text. ``#`` lines are comments; the last one
        before the data is taken as the header if it has one name per column. Quoted
        names and a trailing separator on every line (an empty last column) are accepted.
    delimiter : str or None
        ``","``, ``"tab"``, ``"whitespace"`` (or any single character) or None to detect
        from the first data line.
    names : sequence of str, optional
        Column names, overriding any header.

    Returns
    -------
    names : list of str
    data : ndarray, shape (N, n_columns)

    Raises
    ------
    DataFormatError
        Not UTF-8 text, no data, ragged rows, or an empty or non-numeric cell (the message
        names the column and the data row).
    """
    import pandas as pd

    from flexid.data.io import check_input, register_read

    p = check_input(path, "table (CSV/text)")
    register_read(p, "table (CSV/text)")
    comment_header, body_start, first = _head(p)
    if delimiter is None:
        delim = "," if "," in first else ("\t" if "\t" in first else "whitespace")
    else:
        delim = {"tab": "\t", "\\t": "\t", "comma": ",", ",": ","}.get(delimiter, delimiter)
    if delim != "whitespace" and len(delim) != 1:
        raise OptionError(f"import: --delimiter must be ',', 'tab', 'whitespace' or one character, got {delimiter!r}")
    tokens = first.split() if delim == "whitespace" else first.split(delim)
    header: list[str] | None = None
    try:
        [float(t) for t in tokens if t.strip()]
    except ValueError:
        header = [t.strip().strip('"').strip("'") for t in tokens]
        body_start += 1
    try:
        df = pd.read_csv(p, sep=r"\s+" if delim == "whitespace" else delim, header=None, skiprows=body_start,
                         comment="#" if _has_hash(p) else None, skip_blank_lines=True, engine="c", encoding="utf-8")
    except pd.errors.EmptyDataError:
        raise DataFormatError(f"{p}: holds no data rows") from None
    except (ValueError, UnicodeDecodeError) as e:  # ParserError is a ValueError: ragged rows
        raise DataFormatError(f"{p}: cannot parse numeric data ({' '.join(str(e).split())})") from None
    if header is not None and len(header) > df.shape[1]:
        raise DataFormatError(f"{p}: {len(header)} header names ({', '.join(header)}) for {df.shape[1]} data columns")
    # a trailing separator on every line gives an empty, unnamed last column
    while df.shape[1] > 1 and df.iloc[:, -1].isna().all() and (header is None or len(header) < df.shape[1]
                                                               or not header[df.shape[1] - 1]):
        df = df.iloc[:, :-1]
        if header is not None and len(header) > df.shape[1]:
            header = header[:df.shape[1]]
    ncol = df.shape[1]
    if names is not None:
        cols = list(names)
    elif header is not None:
        cols = header
    elif comment_header is not None and len(comment_header) == ncol:
        cols = comment_header
    else:
        cols = [str(i) for i in range(ncol)]
    if len(cols) != ncol:
        raise DataFormatError(f"{p}: {len(cols)} column names ({', '.join(cols)}) for {ncol} data columns")
    cols = [_clean_name(c) or str(i) for i, c in enumerate(cols)]
    for j, dt in enumerate(df.dtypes):
        if dt.kind not in "fiub":
            df[j] = pd.to_numeric(df[j], errors="coerce")
    data = df.to_numpy(dtype=float)
    bad = np.isnan(data)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise DataFormatError(f"{p}: column '{cols[c]}' data row {r} (0-based) is empty or not a number "
                              f"({int(bad.sum())} such cells)")
    return cols, data


def read_mat(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """The numeric variables of a MATLAB ``.mat`` file (v4/v5/v7 or v7.3).

    Parameters
    ----------
    path : path-like
        The file. v7.3 files (HDF5) are read with h5py and their arrays transposed back
        to MATLAB's row x column order; others with :func:`scipy.io.loadmat`.

    Returns
    -------
    dict of str to ndarray
        Each real numeric or logical variable as a float64 array of at least 2 dimensions
        (MATLAB's shape); strings, cells, structs and complex arrays are left out.

    Raises
    ------
    DataFormatError
        The file is not a MAT-file.
    """
    import h5py

    from flexid.data.io import check_input, open_h5, register_read

    p = check_input(path, "MATLAB .mat file")
    out: dict[str, np.ndarray] = {}
    if h5py.is_hdf5(p):
        with open_h5(p, "a MATLAB v7.3 file") as f:
            for k, ds in f.items():
                if not isinstance(ds, h5py.Dataset) or k.startswith("#"):
                    continue
                cls = ds.attrs.get("MATLAB_class", b"")
                cls = cls.decode() if isinstance(cls, bytes) else str(cls)
                if cls in ("char", "cell", "struct") or ds.dtype.kind not in "fiub" or ds.attrs.get("MATLAB_empty", 0):
                    continue
                a = np.asarray(ds[()], dtype=float)
                out[k] = np.atleast_2d(a.T)  # column-major on disk: MATLAB's (rows, cols) is h5py's (cols, rows)
        return out
    import scipy.io

    register_read(p, "a MATLAB .mat file")
    try:
        d = scipy.io.loadmat(str(p), squeeze_me=False, struct_as_record=True)
    except (ValueError, TypeError, OSError, NotImplementedError) as e:  # scipy's MatReadError is a ValueError
        msg = " ".join(str(e).split()) or e.__class__.__name__
        raise DataFormatError(f"{p}: not a MATLAB .mat file scipy can read ({msg})") from None
    for k, v in d.items():
        if k.startswith("__") or not isinstance(v, np.ndarray) or v.dtype.kind not in "fiub":
            continue
        out[k] = np.atleast_2d(v.astype(float))
    return out


class _Table:
    """One input file's columns: a text table or the variables of a .mat file."""

    def __init__(self, path: str | os.PathLike, *, delimiter: str | None, names: Sequence[str] | None) -> None:
        self.file = str(path)
        self.scalars: dict[str, float] = {}
        self.is_mat = Path(path).suffix.lower() == ".mat"
        if self.is_mat:
            if delimiter is not None or names is not None:
                raise OptionError(f"import: {self.file}: --delimiter and --columns apply to text files, not .mat")
            self.vars = read_mat(path)
            if not self.vars:
                raise DataFormatError(f"{self.file}: holds no numeric variable")
            for k, v in self.vars.items():
                if v.size == 1 and math.isfinite(float(v.flat[0])):
                    self.scalars[k] = float(v.flat[0])
            self.cols: list[str] = [f"{k} ({'x'.join(map(str, v.shape))})" for k, v in self.vars.items()]
        else:
            self.cols, self.data = read_table(path, delimiter=delimiter, names=names)

    def has(self, key: str) -> bool:
        try:
            self.get(key)
        except NotFoundError:
            return False
        return True

    def get(self, key: str) -> np.ndarray:
        """The 1-D samples of ``key``; :class:`NotFoundError` listing what exists."""
        if self.is_mat:
            return self._get_mat(key)
        if key in self.cols:
            return self.data[:, self.cols.index(key)]
        clean = _clean_name(key)
        if clean in self.cols:
            return self.data[:, self.cols.index(clean)]
        if key.isdigit() and int(key) < self.data.shape[1]:
            return self.data[:, int(key)]
        raise NotFoundError(f"{self.file}: no column '{key}' (has: {', '.join(self.cols)}; or use a 0-based index)")

    def _get_mat(self, key: str) -> np.ndarray:
        m = _MAT_COL.match(key) or _MAT_ROW.match(key)
        var = m.group(1) if m else key.strip()
        if var not in self.vars:
            raise NotFoundError(f"{self.file}: no numeric variable '{var}' (has: {', '.join(self.cols)})")
        a = self.vars[var]
        if a.ndim != 2:
            raise DataFormatError(f"{self.file}: variable '{var}' has {a.ndim} dimensions; only vectors and "
                                  "matrices can be imported")
        if m is None:
            if min(a.shape) != 1:
                raise OptionError(f"import: {self.file}: variable '{var}' is a {a.shape[0]}x{a.shape[1]} matrix; "
                                  f"choose a column with {var}[:,k] (0-based k)")
            return a.ravel()
        k, along = int(m.group(2)), (1 if m.re is _MAT_COL else 0)
        n = a.shape[along]
        if not -n <= k < n:
            what = "columns" if along == 1 else "rows"
            raise OptionError(f"import: {self.file}: '{key}': variable '{var}' has {n} {what} (0-based index "
                              f"0..{n - 1}), got {k}")
        return a[:, k] if along == 1 else a[k, :]


def experiment_name_from_path(path: str | os.PathLike) -> str:
    """A valid experiment name from a file name (``swept1-0-10hz.txt`` -> ``swept1-0-10hz``)."""
    n = re.sub(r"[^A-Za-z0-9_.-]", "_", Path(path).stem)
    return n or "experiment"


def _rate_from_time(t: np.ndarray, file: str, time_column: str, rel_tol: float) -> float:
    if len(t) < 2:
        raise DataFormatError(f"{file}: time column '{time_column}' needs at least 2 samples")
    d = np.diff(t)
    step = float(np.median(d))
    if not step > 0:
        raise DataFormatError(f"{file}: time column '{time_column}' must increase, median step is {step}")
    dev = np.abs(d - step)
    if dev.max() > rel_tol * step:
        k = int(np.argmax(dev))
        raise DataFormatError(f"{file}: time column '{time_column}' is not uniform: step {d[k]:.6g} s at data row "
                              f"{k + 1} (0-based) against the median {step:.6g} s (tolerance {rel_tol:.0e} relative)")
    return float(f"{1.0 / step:.10g}")  # text times are rounded: 1/0.002 -> 500, not 499.99999999999955


def import_files(paths: Sequence[str | os.PathLike], *, columns: Sequence[ColumnMap], kind: str | None = None,
                 sample_rate: float | None = None, time_column: str | None = None,
                 experiment_names: Sequence[str] | None = None, delimiter: str | None = None,
                 names: Sequence[str] | None = None, setup: str | None = None,
                 description: str | None = None, source: str = "recorded", rows: tuple[int, int | None] | None = None,
                 inputs: Sequence[str] | None = None, rel_tol: float = 1e-3) -> Recording:
    """Turn text and MATLAB files into one recording, one experiment per file.

    Parameters
    ----------
    paths : sequence of path-like
        Input files (never modified): text tables, or ``.mat`` files (v5 or v7.3).
    columns : sequence of ColumnMap
        Which columns or variables become signals; at least one. A column found in
        some files only becomes a signal of those files' experiments; a column found in
        none is an error.
    kind : str, optional
        Experiment kind (docs/data-format.md). Not given: ``"random"`` with a
        :class:`~flexid.errors.FlexidWarning` (flexid cannot tell a step or sine record
        from a broadband one).
    sample_rate : float, optional
        [Hz]. Exactly one of ``sample_rate`` and ``time_column`` (except for ``static``).
    time_column : str, optional
        Column (or ``VAR[:,k]``) of sample times [s]; must be uniform within ``rel_tol``
        of its median step.
    experiment_names : sequence of str, optional
        One per file; default from the file names.
    delimiter, names : optional
        Text files only: see :func:`read_table`.
    rows : (int, int or None), optional
        Data rows ``start:stop`` (0-based, stop exclusive, None: to the end) kept from
        every file, before the sample rate is taken from the time column.
    inputs : sequence of str, optional
        Signals whose role is ``"input"``; the other mapped signals without a role get
        ``"output"``.

    Returns
    -------
    Recording
        Validated; write it with :func:`flexid.data.write`.

    Raises
    ------
    OptionError, NotFoundError, DataFormatError
        A bad option, a column found in no file, an unreadable or non-uniform file.
    """
    if not paths:
        raise OptionError("import: no input file given")
    if not columns:
        raise OptionError("import: no column map given (use --map COLUMN=SIGNAL[:UNITS[:SCALE]])")
    guessed_kind = kind is None  # warned about once the files have imported
    kind = "random" if kind is None else kind
    if kind not in KINDS:
        raise OptionError(f"import: --kind must be one of {', '.join(KINDS)}; got {kind!r}")
    if sample_rate is not None and time_column is not None:
        raise OptionError("import: give either --sample-rate or --time-column, not both")
    if sample_rate is None and time_column is None and kind != "static":
        raise OptionError("import: the sample rate is unknown; give --sample-rate HZ or --time-column NAME")
    if sample_rate is not None and not (math.isfinite(sample_rate) and sample_rate > 0):
        raise OptionError(f"import: --sample-rate must be > 0 Hz, got {sample_rate}")
    lo, hi = SAMPLE_RATE_RANGE
    if sample_rate is not None and not lo <= sample_rate <= hi:
        raise OptionError(f"import: --sample-rate must be between {lo:g} and {hi:g} Hz, got {sample_rate:g}")
    seen = [c.signal for c in columns]
    dup = sorted({s for s in seen if seen.count(s) > 1})
    if dup:
        raise OptionError(f"import: signal name(s) {dup} mapped twice")
    if inputs:
        unknown = sorted(set(inputs) - set(seen))
        if unknown:
            raise OptionError(f"import: --inputs names signal(s) {unknown} that no --map creates (maps: {', '.join(seen)})")
        columns = [replace(c, role=c.role or ("input" if c.signal in inputs else "output")) for c in columns]
    if experiment_names is not None and len(experiment_names) != len(paths):
        raise OptionError(f"import: {len(experiment_names)} experiment names for {len(paths)} files")
    tables = [_Table(p, delimiter=delimiter, names=names) for p in paths]
    present = {c.signal: [t.has(c.column) for t in tables] for c in columns}
    for c in columns:
        if not any(present[c.signal]):
            tables[0].get(c.column)  # raises, listing what the first file has
    exps: dict[str, Experiment] = {}
    for i, (path, tab) in enumerate(zip(paths, tables)):
        file = str(path)
        used = [c for c in columns if present[c.signal][i]]
        if not used:
            raise NotFoundError(f"{file}: holds none of the mapped columns ({', '.join(c.column for c in columns)}; "
                                f"has: {', '.join(tab.cols)})")
        cut = _row_range(rows, [len(tab.get(c.column)) for c in used], file)
        fs = sample_rate
        if time_column is not None:
            fs = _rate_from_time(tab.get(time_column)[cut], file, time_column, rel_tol)
        sigs = {}
        for c in used:
            v = tab.get(c.column)[cut] * c.scale + c.offset
            sigs[c.signal] = Signal(c.signal, v, c.units, quantity=c.quantity, role=c.role)
        lengths = {c.signal: len(s) for c, s in zip(used, sigs.values())}
        if len(set(lengths.values())) > 1:
            raise DataFormatError(f"{file}: mapped columns have different lengths ({lengths})")
        name = experiment_names[i] if experiment_names is not None else experiment_name_from_path(path)
        if name in exps:
            raise OptionError(f"import: two files give experiment name '{name}'; pass --name for each")
        attrs: dict[str, Any] = {f"mat.{k}": v for k, v in tab.scalars.items()}
        note = f"imported from {Path(path).name}" + ("" if rows is None else f", data rows {cut.start}:{cut.stop}")
        exps[name] = Experiment(name, kind, sigs, fs, notes=note, attrs=attrs)
    rec = Recording(exps, source, setup, description)
    rec.validate()
    if guessed_kind:
        warnings.warn("import: no --kind given; the experiments are stored as kind 'random' (broadband excitation); "
                      "give --kind step, sine, rundown, ... (docs/data-format.md) for other tests", FlexidWarning,
                      stacklevel=2)
    return rec


def _row_range(rows: tuple[int, int | None] | None, lengths: Sequence[int], file: str) -> slice:
    n = min(lengths)
    if rows is None:
        return slice(0, n)
    a, b = rows
    b = n if b is None else b
    if not 0 <= a < b <= n:
        raise OptionError(f"import: --rows {a}:{rows[1] if rows[1] is not None else ''} is outside {file}'s "
                          f"{n} data rows (need 0 <= START < STOP <= {n})")
    return slice(a, b)


def import_text(paths: Sequence[str | os.PathLike], **options: Any) -> Recording:
    """The same as :func:`import_files` (kept for scripts written when only text was read)."""
    return import_files(paths, **options)


