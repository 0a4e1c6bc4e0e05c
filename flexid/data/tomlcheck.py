"""Line numbers of the keys of a TOML file, and the checker whose errors name them.

``tomllib`` gives the parsed structure without positions; :func:`locate_key` finds the
line where a key path (``("steps", 1, "options", "na")``: strings for keys, integers for
the index in an array of tables) is set, and :class:`TomlChecker` raises the one-line
:class:`~flexid.errors.ConfigError` ``"file:line: key: message"``. The batch job files
(:mod:`flexid.batch.job`) and the regression plans (:mod:`flexid.identify.regression`)
both check with it.
"""

from __future__ import annotations

import re
from typing import Any, Mapping, Sequence

from flexid.errors import ConfigError

__all__ = ["locate_key", "TomlChecker"]


def _key_lines(text: str) -> dict[tuple, int]:
    """Map key paths (str parts, int indices of arrays of tables) to 1-based line numbers."""
    out: dict[tuple, int] = {}
    counts: dict[tuple, int] = {}
    header: tuple = ()
    key_re = re.compile(r"""^\s*((?:[A-Za-z0-9_\-]+|"[^"]*"|'[^']*')(?:\s*\.\s*(?:[A-Za-z0-9_\-]+|"[^"]*"|'[^']*'))*)\s*=""")

    def parts(s: str) -> list[str]:
        return [p.strip().strip("\"'") for p in re.findall(r"""[A-Za-z0-9_\-]+|"[^"]*"|'[^']*'""", s)]

    def resolve(raw: list[str]) -> tuple:
        # insert the current index of every array of tables on the way
        path: list = []
        for p in raw:
            path.append(p)
            k = tuple(path)
            if k in counts:
                path.append(counts[k])
        return tuple(path)

    in_multiline = None
    for no, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if in_multiline:
            if in_multiline in s:
                in_multiline = None
            continue
        if not s or s.startswith("#"):
            continue
        m = re.match(r"^\[\[\s*(.+?)\s*\]\]", s)
        if m:
            raw = parts(m.group(1))
            parent = resolve(raw[:-1]) + (raw[-1],)
            counts[parent] = counts.get(parent, -1) + 1
            header = parent + (counts[parent],)
            out.setdefault(header, no)
            out.setdefault(parent, no)
            continue
        m = re.match(r"^\[\s*(.+?)\s*\]", s)
        if m:
            header = resolve(parts(m.group(1)))
            out.setdefault(header, no)
            continue
        m = key_re.match(line)
        if m:
            path = header + tuple(parts(m.group(1)))
            out.setdefault(path, no)
            rest = line[m.end():]
            for q in ('"""', "'''"):
                if rest.count(q) == 1:
                    in_multiline = q
    return out


def locate_key(text: str, path: Sequence[Any]) -> int | None:
    """Line (1-based) where the key ``path`` (e.g. ``("steps", 1, "options", "na")``) is set.

    Falls back to the nearest enclosing key that has a line (inline tables, arrays).
    """
    lines = _key_lines(text)
    p = tuple(path)
    while p:
        if p in lines:
            return lines[p]
        p = p[:-1]
    return None


def _fmt_path(path: Sequence[Any]) -> str:
    s = ""
    for p in path:
        s += f"[{p}]" if isinstance(p, int) else (f".{p}" if s else str(p))
    return s


class TomlChecker:
    """Checks of a parsed TOML file whose errors name the file, the line and the key.

    ``fail(("steps", 1, "options", "na"), "must be ...")`` raises
    :class:`~flexid.errors.ConfigError` ``"job.toml:12: steps[1].options.na: must be ..."``;
    :meth:`where` gives the ``"job.toml:12"`` prefix alone. Used by the batch job files and
    the regression plans, so both name the line of a bad key the same way.

    Parameters
    ----------
    file : str
        File name for the messages.
    text : str
        The file's text (the lines are looked up in it).
    """

    def __init__(self, file: str, text: str):
        self.file, self.text = file, text

    def where(self, path: Sequence[Any]) -> str:
        """``"file:line"`` of the key ``path`` (or of its nearest enclosing key), ``"file"`` when none."""
        line = locate_key(self.text, path)
        return f"{self.file}:{line}" if line else self.file

    def fail(self, path: Sequence[Any], msg: str) -> None:
        """Raise ConfigError ``"file:line: key.path: msg"``."""
        where = self.where(path)
        key = _fmt_path(path)
        raise ConfigError(f"{where}: {key}: {msg}" if key else f"{where}: {msg}")

    def typed(self, d: Mapping, key: str, path: tuple, typ: type | tuple, what: str, *, required: bool = False,
              default: Any = None) -> Any:
        """``d[key]`` if it is of type ``typ`` (bools are not numbers), else :meth:`fail`."""
        if key not in d:
            if required:
                self.fail(path, f"missing key '{key}' ({what})")
            return default
        v = d[key]
        ok = isinstance(v, typ) and not (typ in (int, float, (int, float)) and isinstance(v, bool))
        if not ok:
            self.fail(path + (key,), f"must be {what}, got {v!r}")
        return v

    def str_list(self, d: Mapping, key: str, path: tuple, what: str, *, required: bool = False) -> list[str]:
        """``d[key]`` as a list of strings (a single string is a list of one), else :meth:`fail`."""
        if key not in d:
            if required:
                self.fail(path, f"missing key '{key}' ({what})")
            return []
        v = d[key]
        if isinstance(v, str):
            v = [v]
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            self.fail(path + (key,), f"must be {what} (a list of strings), got {v!r}")
        return list(v)

    def known(self, d: Mapping, allowed: set[str], path: tuple, what: str) -> None:
        """:meth:`fail` on the first key of ``d`` not in ``allowed``, listing the allowed ones."""
        for k in d:
            if k not in allowed:
                self.fail(path + (k,), f"unknown key in {what} (allowed: {', '.join(sorted(allowed))})")
