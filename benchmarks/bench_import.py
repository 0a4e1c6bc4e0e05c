"""Text import speed (issue 16.3): :func:`flexid.data.read_table` (pandas.read_csv) against
the reader it replaced, in the same run.

The file: 500 000 rows of ``t,u,y,a`` (a CSV with a header line, as a data logger writes
it, 9 significant digits). The baseline is the previous reader's parsing path (the whole
file read as text, split into lines, comment lines dropped, the body parsed by
``numpy.loadtxt``), kept here as :func:`old_reader`. Both return the same array (checked).
CPU time (``time.process_time``), best of 3.

Run: ``.venv/bin/python benchmarks/bench_import.py``.
"""

from __future__ import annotations

import io
import tempfile
import time
from pathlib import Path

import numpy as np

from flexid.data import read_table

from _timing import best

N = 500_000


def old_reader(path: Path) -> np.ndarray:
    """The parsing path of flexid.data.read_table before pandas (header line, '#' comments, commas)."""
    lines = path.read_text(encoding="utf-8").splitlines()
    body = "\n".join(ln for ln in lines[1:] if ln.strip() and not ln.lstrip().startswith("#"))
    return np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2, dtype=float)


def make(path: Path, n: int = N, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 1000.0
    data = np.column_stack([t, rng.standard_normal(n), rng.standard_normal(n).cumsum() * 1e-3,
                            np.round(rng.standard_normal(n) * 100)])
    np.savetxt(path, data, delimiter=",", fmt="%.9g", header="t,u,y,a", comments="")
    return data


def main() -> str:
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "big.csv"
        make(path)
        mb = path.stat().st_size / 1e6
        read_table(path)  # warm up (imports pandas)
        t_new, (cols, new) = best(lambda: read_table(path), 3, clock=time.process_time)
        t_old, old = best(lambda: old_reader(path), 3, clock=time.process_time)
    assert cols == ["t", "u", "y", "a"] and np.array_equal(new, old)
    lines = [
        "## Text import (benchmarks/bench_import.py)",
        "",
        f"{N} rows x 4 columns of CSV ({mb:.1f} MB), CPU time, best of 3, same run; both readers return the same array.",
        "",
        "| reader | CPU [s] |",
        "|---|---:|",
        f"| previous reader (read_text + splitlines + numpy.loadtxt) | {t_old:.3f} |",
        f"| flexid.data.read_table (pandas.read_csv, C engine) | {t_new:.3f} |",
        "",
        f"speed-up previous / new = **{t_old / t_new:.1f}x** (the issue expected about 7x)",
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    print(main())
