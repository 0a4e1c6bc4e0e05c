"""Value selectors: which number of a result a published (seed) value is compared with.

=============================  ==============================================================
``pole.freq_hz``               natural frequency [Hz] of the underdamped pole nearest to the
                               published value (or to ``near_hz``)
``pole.damping``               damping of the underdamped pole nearest to ``near_hz``
``zero.freq_hz``, ``zero.damping``  the same for zeros
``param.<name>``               a parameter estimate (``stderr.<name>``: its standard error)
``fit.<key>``, ``diag.<key>``  a fit or diagnostics entry
``num[<i>]``, ``den[<i>]``     a model coefficient (scipy order)
``table.<table>.<row>[.<col>]``  the cell of a table: the row whose first cell is ``<row>``,
                               column ``<col>`` (default ``value``)
``stage.<stage>.<selector>``   a selector applied to a stage of a staged result
=============================  ==============================================================
"""

from __future__ import annotations

import re
from typing import Any

from flexid.errors import NotFoundError, OptionError

__all__ = ["select_value", "check_selector", "SelectedValue"]

_RE = re.compile(r"^(?:stage\.[A-Za-z0-9_\-]+\.)*(?:(pole|zero)\.(freq_hz|damping)|(param|stderr)\.\S+|(fit|diag)\.\S+|"
                 r"(num|den)\[\d+\]|table\.[^.]+\.[^.]+(?:\..+)?)$")


class SelectedValue(float):
    """A float that also carries its standard error (or None)."""

    stderr: float | None

    def __new__(cls, v: float | None, stderr: float | None = None):
        o = super().__new__(cls, float("nan") if v is None else v)  # None: the quantity does not exist (never settled)
        o.stderr = stderr
        return o


def check_selector(sel: str) -> str | None:
    """None if ``sel`` is a valid selector, else a message listing the forms."""
    if _RE.match(sel):
        return None
    return (f"not a value selector: {sel!r} (use pole.freq_hz, pole.damping, zero.freq_hz, zero.damping, "
            f"param.<name>, stderr.<name>, fit.<key>, diag.<key>, num[i], den[i], table.<table>.<row>[.<column>], "
            f"stage.<name>.<selector>)")


def _STAGE_DONE(sel: str) -> bool:  # noqa: N802 - "stage.<name>.<rest>" always has a rest
    return sel.count(".") < 2


def select_value(result: Any, sel: str, *, near: float | None = None) -> SelectedValue:
    """The number ``sel`` names in ``result`` (see the module docstring)."""
    err = check_selector(sel)
    if err:
        raise OptionError(err)
    while sel.startswith("stage.") and not _STAGE_DONE(sel):
        _, st, sel = sel.split(".", 2)
        result = result.stage(st)
    head, _, rest = sel.partition(".")
    if head in ("pole", "zero"):
        modes = [m for m in (result.poles if head == "pole" else result.zeros) if m.damping < 1 and m.freq_hz > 0]
        if not modes:
            raise NotFoundError(f"result '{result.name}': no underdamped {head}s")
        m = min(modes, key=lambda m: abs(m.freq_hz - near)) if near is not None else modes[0]
        if rest == "freq_hz":
            return SelectedValue(m.freq_hz, m.freq_hz_stderr)
        return SelectedValue(m.damping, m.damping_stderr)
    if head in ("param", "stderr"):
        e = result.param(rest)
        if head == "param":
            return SelectedValue(e.value, e.stderr)
        if e.stderr is None:
            raise NotFoundError(f"result '{result.name}': parameter '{rest}' has no standard error")
        return SelectedValue(e.stderr)
    if head in ("fit", "diag"):
        d = result.fit if head == "fit" else result.diagnostics
        if rest not in d:
            raise NotFoundError(f"result '{result.name}': no {head} entry '{rest}' (has: {', '.join(d)})")
        return SelectedValue(None if d[rest] is None else float(d[rest]))
    m = re.match(r"^(num|den)\[(\d+)\]$", sel)
    if m:
        if result.model is None or not hasattr(result.model, "num"):
            raise NotFoundError(f"result '{result.name}': holds no transfer function")
        arr = result.model.num if m.group(1) == "num" else result.model.den
        i = int(m.group(2))
        if i >= len(arr):
            raise NotFoundError(f"result '{result.name}': {m.group(1)} has {len(arr)} coefficients, no index {i}")
        return SelectedValue(float(arr[i]))
    parts = sel.split(".")
    tname, row = parts[1], parts[2]
    col = parts[3] if len(parts) > 3 else "value"
    if tname not in result.tables:
        raise NotFoundError(f"result '{result.name}': no table '{tname}' (has: {', '.join(result.tables)})")
    t = result.tables[tname]
    if col not in t.columns:
        raise NotFoundError(f"result '{result.name}': table '{tname}' has no column '{col}' (has: {', '.join(t.columns)})")
    ci = t.columns.index(col)
    se_i = t.columns.index("stderr") if "stderr" in t.columns else None
    for r in t.rows:
        if str(r[0]) == row:
            se = None if se_i is None or col != "value" or r[se_i] is None else float(r[se_i])
            return SelectedValue(float(r[ci]), se)
    raise NotFoundError(f"result '{result.name}': table '{tname}' has no row '{row}'")
