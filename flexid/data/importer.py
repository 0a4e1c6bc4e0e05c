"""Import CSV or whitespace-separated text into a recording (``flexid import``).

A *column map* says which column becomes which signal, with units and a scale factor
(e.g. encoder counts to rad). The sample rate is given, or taken from a time column,
which must be uniform. Header names are read from a header line (``u,y``) or from the
last ``#`` comment line before the data (``#t n u v $\\theta$ a``); LaTeX and other
punctuation are stripped so ``$\\theta$`` is addressed as ``theta``.
"""

from __future__ import annotations

import io
import ast
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from flexid.data.model import KINDS, NAME_RE, SAMPLE_RATE_RANGE, Experiment, Recording, Signal
from flexid.errors import DataFormatError, NotFoundError, OptionError

__all__ = ["ColumnMap", "parse_column_map", "read_table", "import_text", "experiment_name_from_path"]


@dataclass(frozen=True)
class ColumnMap:
    """How one text column becomes a signal.

    Attributes
    ----------
    column : str
        Column name from the header, or a 0-based index written as a string.
    signal : str
        Signal name in the recording.
    units : str
        Units of the signal after scaling.
    scale : float
        Multiplier applied to the column (e.g. ``2*pi/4096`` for counts to rad).
    offset : float
        Added after scaling.
    role : str or None
        ``"input"`` or ``"output"``.
    """

    column: str
    signal: str
    units: str = "1"
    scale: float = 1.0
    offset: float = 0.0
    role: str | None = None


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


def parse_column_map(spec: str) -> ColumnMap:
    """Parse ``COLUMN=SIGNAL[:UNITS[:SCALE[:OFFSET]]]``, e.g. ``theta=theta_m:rad:2*pi/4096``.

    ``COLUMN`` alone (no ``=``) keeps the column name as the signal name.
    """
    if "=" in spec:
        col, rest = spec.split("=", 1)
    else:
        col, rest = spec, spec
    parts = rest.split(":")
    signal = parts[0].strip()
    if not col.strip():
        raise OptionError(f"import: --map {spec!r}: column is empty (expected COLUMN=SIGNAL[:UNITS[:SCALE]])")
    if not NAME_RE.match(signal):
        raise OptionError(f"import: --map {spec!r}: signal name {signal!r} must match [A-Za-z0-9_.-]+")
    units = parts[1].strip() if len(parts) > 1 and parts[1].strip() else "1"
    scale = _number(parts[2], f"--map {spec!r} scale") if len(parts) > 2 else 1.0
    offset = _number(parts[3], f"--map {spec!r} offset") if len(parts) > 3 else 0.0
    if len(parts) > 4:
        raise OptionError(f"import: --map {spec!r}: too many ':' fields (expected COLUMN=SIGNAL[:UNITS[:SCALE[:OFFSET]]])")
    return ColumnMap(col.strip(), signal, units, scale, offset)


def _clean_name(name: str) -> str:
    n = re.sub(r"\\([A-Za-z]+)", r"\1", name)  # \theta -> theta
    n = re.sub(r"[^A-Za-z0-9_.-]", "", n)
    return n


def read_table(path: str | os.PathLike, *, delimiter: str | None = None,
               names: Sequence[str] | None = None) -> tuple[list[str], np.ndarray]:
    """Read a numeric text table.

    Parameters
    ----------
    path : path-like
        CSV or whitespace/tab separated text. ``#`` lines are comments; the last one
        before the data is taken as the header if it has one name per column.
    delimiter : str or None
        ``","``, ``"\\t"``, ``"whitespace"`` or None to detect.
    names : sequence of str, optional
        Column names, overriding any header.

    Returns
    -------
    names : list of str
    data : ndarray, shape (N, n_columns)
    """
    from flexid.data.io import read_text

    p = Path(path)
    try:
        text = read_text(p, "table (CSV/text)")
    except UnicodeDecodeError:
        raise DataFormatError(f"{p}: not a text file") from None
    lines = text.splitlines()
    comment_header: list[str] | None = None
    body_start = 0
    for i, line in enumerate(lines):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            comment_header = s.lstrip("#").strip().split()
            continue
        body_start = i
        break
    else:
        raise DataFormatError(f"{p}: holds no data rows")
    first = lines[body_start].strip()
    if delimiter is None:
        delim = "," if "," in first else (r"\t" if "\t" in first else "whitespace")
    else:
        delim = {"tab": "\t", "\\t": "\t", "comma": ","}.get(delimiter, delimiter)
    sep = None if delim == "whitespace" else ("\t" if delim in (r"\t", "\t") else delim)
    tokens = first.split(sep) if sep else first.split()
    header: list[str] | None = None
    try:
        [float(t) for t in tokens]
    except ValueError:
        header = [t.strip().strip('"') for t in tokens]
        body_start += 1
    body = "\n".join(ln for ln in lines[body_start:] if ln.strip() and not ln.lstrip().startswith("#"))
    try:
        data = np.loadtxt(io.StringIO(body), delimiter=sep, ndmin=2, dtype=float)
    except ValueError as e:
        raise DataFormatError(f"{p}: cannot parse numeric data ({str(e).splitlines()[0]})") from None
    ncol = data.shape[1]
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
    return cols, data


def _column(cols: list[str], data: np.ndarray, key: str, file: str) -> np.ndarray:
    if key in cols:
        return data[:, cols.index(key)]
    clean = _clean_name(key)
    if clean in cols:
        return data[:, cols.index(clean)]
    if key.isdigit() and int(key) < data.shape[1]:
        return data[:, int(key)]
    raise NotFoundError(f"{file}: no column '{key}' (has: {', '.join(cols)}; or use a 0-based index)")


def experiment_name_from_path(path: str | os.PathLike) -> str:
    """A valid experiment name from a file name (``swept1-0-10hz.txt`` -> ``swept1-0-10hz``)."""
    n = re.sub(r"[^A-Za-z0-9_.-]", "_", Path(path).stem)
    return n or "experiment"


def import_text(paths: Sequence[str | os.PathLike], *, columns: Sequence[ColumnMap], kind: str = "random",
                sample_rate: float | None = None, time_column: str | None = None,
                experiment_names: Sequence[str] | None = None, delimiter: str | None = None,
                names: Sequence[str] | None = None, setup: str | None = None,
                description: str | None = None, source: str = "recorded",
                rel_tol: float = 1e-3) -> Recording:
    """Turn text files into one recording, one experiment per file.

    Parameters
    ----------
    paths : sequence of path-like
        Input files (never modified).
    columns : sequence of ColumnMap
        Which columns become signals; at least one.
    kind : str
        Experiment kind (docs/data-format.md).
    sample_rate : float, optional
        [Hz]. Exactly one of ``sample_rate`` and ``time_column`` (except for ``static``).
    time_column : str, optional
        Column of sample times [s]; must be uniform within ``rel_tol`` of its median step.
    experiment_names : sequence of str, optional
        One per file; default from the file names.

    Returns
    -------
    Recording
        Validated; write it with :func:`flexid.data.write`.
    """
    if not paths:
        raise OptionError("import: no input file given")
    if not columns:
        raise OptionError("import: no column map given (use --map COLUMN=SIGNAL[:UNITS[:SCALE]])")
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
    if experiment_names is not None and len(experiment_names) != len(paths):
        raise OptionError(f"import: {len(experiment_names)} experiment names for {len(paths)} files")
    exps: dict[str, Experiment] = {}
    for i, path in enumerate(paths):
        file = str(path)
        cols, data = read_table(path, delimiter=delimiter, names=names)
        fs = sample_rate
        if time_column is not None:
            t = _column(cols, data, time_column, file)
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
            fs = float(f"{1.0 / step:.10g}")  # text times are rounded: 1/0.002 -> 500, not 499.99999999999955
        sigs = {}
        for c in columns:
            v = _column(cols, data, c.column, file) * c.scale + c.offset
            sigs[c.signal] = Signal(c.signal, v, c.units, role=c.role)
        name = experiment_names[i] if experiment_names is not None else experiment_name_from_path(path)
        if name in exps:
            raise OptionError(f"import: two files give experiment name '{name}'; pass --name for each")
        exps[name] = Experiment(name, kind, sigs, fs, notes=f"imported from {Path(path).name}")
    rec = Recording(exps, source, setup, description)
    rec.validate()
    return rec
