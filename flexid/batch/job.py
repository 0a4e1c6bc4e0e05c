"""Batch job files (TOML): schema, validation with line numbers, task expansion.

A job file lists its inputs, the steps to run on every input and where outputs go::

    name = "one_link_arx"                    # [A-Za-z0-9_.-]+
    description = "ARX models of the one-link beam"
    inputs = ["dataset:one_link_beam", "data/*.h5"]   # globs, relative to this file
    output = "_build/one_link_arx"           # folder, relative to this file

    [[steps]]
    name = "H1"                              # unique; the result file is <input>/<name>.h5
    run = "arx"                              # a step of flexid.batch.steps.STEPS
    experiments = ["noise_1"]                # steps on experiments
    [steps.options]                          # keyword options of the library function
    input = "torque"
    output = "strain"
    na = 2
    nb = 0

    [[steps]]
    name = "H3"
    run = "arx.series"
    uses = {h1 = "H1", h2 = "H2"}            # steps on results: argument -> earlier step

    [report]                                 # optional: one HTML report of all results
    file = "report.html"                     # relative to output
    title = "..."
    [[report.published]]                     # seed numbers shown beside flexid's
    quantity = "resonance"
    published = 4.89
    units = "Hz"
    source = "thesis eq. 6.3"
    step = "H1"
    value = "pole.freq_hz"                   # see flexid.report.select_value
    tol_pct = 5.0
    kind = "recovery"                        # or "reproduction" (required, counted apart)
    why = "the simulated beam was built with the thesis' 4.89 Hz"   # one line (required)

Steps run on the ``experiments`` of each input, on the results of earlier steps
(``uses``), on the whole input recording (e.g. ``regress``) or on nothing but their
options (designs and validations such as ``scara.compare``); ``flexid.batch.steps``
lists which is which. An option value ``"nominal:<name>"`` is replaced by the input's
``/nominal/<name>`` (never ``/truth``).

A job may instead hold ``include = ["a.toml", "b.toml"]`` (a job of jobs, e.g.
``reports/all.toml``); every included job is validated before anything runs. Everything is checked by :func:`load_job` before any work
starts; errors are :class:`~flexid.errors.ConfigError` naming the file, the line and
the key (``job.toml:12: steps[1].options.na: ...``).
"""

from __future__ import annotations

import glob
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from flexid.data.io import parse_toml, read_toml
from flexid.data.tomlcheck import TomlChecker as _Checker, locate_key
from flexid.errors import ConfigError

__all__ = ["Job", "Step", "ReportSpec", "Published", "load_job", "parse_job", "locate_key", "expand_inputs"]

_NAME = re.compile(r"^[A-Za-z0-9_.\-]+$")
_TOP_KEYS = {"name", "description", "inputs", "output", "steps", "report", "include", "workers"}
_STEP_KEYS = {"name", "run", "experiments", "uses", "options", "description"}
_REPORT_KEYS = {"file", "title", "description", "published", "conclusion"}
_PUB_KEYS = {"quantity", "published", "units", "source", "step", "value", "tol_pct", "near_hz", "note", "bound", "kind",
             "why"}
#: what a published row tests (issue 20): getting back a number the simulator was built from,
#: or a seed result from its own published data or stated conditions
PUB_KINDS = ("recovery", "reproduction")


# ----------------------------------------------------------------------------- objects
@dataclass(frozen=True)
class Step:
    """One step of a job: a registered step kind run with options."""

    name: str
    run: str
    options: Mapping[str, Any] = field(default_factory=dict)
    experiments: tuple[str, ...] = ()
    uses: Mapping[str, str] = field(default_factory=dict)
    description: str = ""

    def spec(self) -> dict[str, Any]:
        """What identifies the step's settings (part of the cache key)."""
        return {"run": self.run, "options": _plain(dict(self.options)), "experiments": list(self.experiments),
                "uses": dict(self.uses)}


@dataclass(frozen=True)
class Published:
    """One published (seed) number to show beside flexid's."""

    quantity: str
    published: float
    units: str = ""
    source: str = ""
    step: str = ""
    value: str = ""
    tol_pct: float | None = None
    near_hz: float | None = None
    note: str = ""
    bound: str = ""  # "upper": flexid agrees when at or below the published value; "lower": at or above
    #: "recovery": the simulator was built from this published number and the row shows the
    #: pipeline gets it back; "reproduction": a published result from the seed's own data, or a
    #: published claim tested under the seed's stated conditions
    kind: str = ""
    why: str = ""  # one line: why the row is the kind it is


@dataclass(frozen=True)
class ReportSpec:
    file: str = "report.html"
    title: str = ""
    description: str = ""
    conclusion: str = ""
    published: tuple[Published, ...] = ()


@dataclass(frozen=True)
class Job:
    """A validated job file (see the module docstring)."""

    name: str
    path: Path | None
    description: str = ""
    inputs: tuple[str, ...] = ()
    output: Path = Path("_build")
    steps: tuple[Step, ...] = ()
    report: ReportSpec | None = None
    include: tuple[Path, ...] = ()
    workers: int | None = None
    text: str = ""
    root: Path = Path(".")

    @property
    def base(self) -> Path:
        """Folder that relative paths of the job are resolved against."""
        return self.root

    def step(self, name: str) -> Step:
        for s in self.steps:
            if s.name == name:
                return s
        raise ConfigError(f"job '{self.name}': no step '{name}' (has: {', '.join(s.name for s in self.steps)})")


def _plain(v: Any) -> Any:
    if isinstance(v, float) and math.isnan(v):
        return "nan"
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v


#: deepest chain of ``include`` files (a job of jobs of jobs...)
MAX_INCLUDE_DEPTH = 16


def load_job(path: str | os.PathLike, *, _chain: tuple[Path, ...] = ()) -> Job:
    """Read and validate a job file; raises :class:`ConfigError` naming the line and key."""
    p = Path(path)
    text, _ = read_toml(p, "job file")
    return parse_job(text, path=p, _chain=_chain)


def parse_job(text: str, *, path: str | os.PathLike | None = None, base: str | os.PathLike | None = None,
              _chain: tuple[Path, ...] = ()) -> Job:
    """Validate the TOML ``text`` of a job; ``path`` names the file in errors and anchors relative paths."""
    from flexid.batch.steps import STEPS, check_options

    file = str(path) if path is not None else "<job>"
    c = _Checker(file, text)
    d = parse_toml(text, file)
    c.known(d, _TOP_KEYS, (), "the job")
    p = Path(path).resolve() if path is not None else None
    root = p.parent if p is not None else Path(base or ".").resolve()
    name = c.typed(d, "name", (), str, "the job name", default=(p.stem if p is not None else "job"))
    if not _NAME.match(name):
        c.fail(("name",), f"must match [A-Za-z0-9_.-]+, got {name!r}")
    description = c.typed(d, "description", (), str, "a string", default="")
    workers = c.typed(d, "workers", (), int, "an integer >= 0")
    if workers is not None and workers < 0:
        c.fail(("workers",), f"must be an integer >= 0, got {workers}")
    include = c.str_list(d, "include", (), "job files to run")
    if include:
        for k in ("steps", "inputs"):
            if k in d:
                c.fail((k,), "a job with 'include' runs other job files and has no inputs or steps of its own")
        incs = []
        chain = (*_chain, p) if p is not None else _chain
        if len(chain) > MAX_INCLUDE_DEPTH:
            c.fail(("include",), f"jobs include jobs {len(chain)} levels deep (at most {MAX_INCLUDE_DEPTH}): "
                                 f"{' -> '.join(x.name for x in chain)}")
        for i, f in enumerate(include):
            q = (root / f).resolve()
            if not q.exists():
                c.fail(("include",), f"entry {i}: no such job file {str(q)!r}")
            if q in chain:
                c.fail(("include",), f"entry {i}: {str(q)!r} includes itself "
                                     f"({' -> '.join(x.name for x in (*chain, q))})")
            load_job(q, _chain=chain)  # every included job is validated up front too (its errors name its own lines)
            incs.append(q)
        return Job(name=name, path=p, description=description, include=tuple(incs), workers=workers, text=text, root=root)

    inputs = c.str_list(d, "inputs", (), "input files or globs (or dataset:<name>)", required=True)
    if not inputs:
        c.fail(("inputs",), "is empty; list at least one file, glob or dataset:<name>")
    output = c.typed(d, "output", (), str, "an output folder", default=f"_build/{name}")
    steps_raw = d.get("steps")
    if steps_raw is None:
        c.fail((), "missing key 'steps' (at least one [[steps]] table)")
    if not isinstance(steps_raw, list) or not steps_raw or not all(isinstance(s, dict) for s in steps_raw):
        c.fail(("steps",), "must be one or more [[steps]] tables")
    steps: list[Step] = []
    seen: set[str] = set()
    for i, s in enumerate(steps_raw):
        sp = ("steps", i)
        c.known(s, _STEP_KEYS, sp, "a step")
        sname = c.typed(s, "name", sp, str, "the step name", required=True)
        if not _NAME.match(sname):
            c.fail(sp + ("name",), f"must match [A-Za-z0-9_.-]+, got {sname!r}")
        if sname in seen:
            c.fail(sp + ("name",), f"step name {sname!r} is used twice")
        run = c.typed(s, "run", sp, str, "a step kind", required=True)
        if run not in STEPS:
            c.fail(sp + ("run",), f"unknown step {run!r} (known: {', '.join(sorted(STEPS))})")
        kind = STEPS[run]
        opts = c.typed(s, "options", sp, dict, "a table of options", default={})
        exps = c.str_list(s, "experiments", sp, "experiment names")
        uses = c.typed(s, "uses", sp, dict, "a table argument = step name", default={})
        if kind.data == "experiments":
            if not exps:
                c.fail(sp, f"missing key 'experiments' (step {run!r} runs on experiments of the input)")
            # an experiment step may still use earlier results in its options ("result:<use>:<param>")
            for arg, ref in uses.items():
                if not isinstance(ref, str) or ref not in seen:
                    c.fail(sp + ("uses", arg), f"must name an earlier step (have: {', '.join(sorted(seen)) or 'none'}), got {ref!r}")
        elif kind.data == "recording":
            if exps or uses:
                c.fail(sp + (("experiments",) if exps else ("uses",)),
                       f"step {run!r} runs on the whole input recording; it takes no 'experiments' or 'uses'")
        else:
            if exps:
                c.fail(sp + ("experiments",), f"step {run!r} runs on results of earlier steps ('uses'), not on experiments")
            if kind.data == "results" and kind.uses != ("*",):
                import inspect as _inspect

                try:
                    sig = _inspect.signature(kind.func).parameters
                except (TypeError, ValueError):  # pragma: no cover - builtins
                    sig = {}
                for arg in kind.uses:
                    optional = arg in sig and sig[arg].default is not _inspect.Parameter.empty
                    if arg not in uses and not optional:
                        c.fail(sp, f"missing 'uses.{arg}' (step {run!r} needs: {', '.join(kind.uses)})")
            if kind.data == "results" and kind.uses == ("*",) and not uses:
                c.fail(sp, f"missing 'uses' (step {run!r} takes the results of one or more earlier steps)")
            for arg, ref in uses.items():
                if arg not in kind.uses and kind.uses != ("*",):
                    c.fail(sp + ("uses", arg), f"step {run!r} takes no result {arg!r} (takes: {', '.join(kind.uses) or 'none'})")
                if not isinstance(ref, str) or ref not in seen:
                    c.fail(sp + ("uses", arg), f"must name an earlier step (have: {', '.join(sorted(seen)) or 'none'}), got {ref!r}")
        problem = check_options(run, opts)
        if problem is not None:
            key, msg = problem
            c.fail(sp + ("options",) + ((key,) if key else ()), msg)
        seen.add(sname)
        steps.append(Step(sname, run, dict(opts), tuple(exps), dict(uses), c.typed(s, "description", sp, str, "a string", default="")))

    report = None
    if "report" in d:
        r = c.typed(d, "report", (), dict, "a [report] table")
        c.known(r, _REPORT_KEYS, ("report",), "[report]")
        pubs = []
        praw = r.get("published", [])
        if not isinstance(praw, list) or not all(isinstance(x, dict) for x in praw):
            c.fail(("report", "published"), "must be [[report.published]] tables")
        for j, x in enumerate(praw):
            pp = ("report", "published", j)
            c.known(x, _PUB_KEYS, pp, "[[report.published]]")
            q = c.typed(x, "quantity", pp, str, "a string", required=True)
            v = c.typed(x, "published", pp, (int, float), "a number", required=True)
            st = c.typed(x, "step", pp, str, "a step name", default="")
            if st and st not in seen:
                c.fail(pp + ("step",), f"no step {st!r} in this job (have: {', '.join(sorted(seen))})")
            sel = c.typed(x, "value", pp, str, "a value selector", default="")
            if sel:
                from flexid.report.select import check_selector

                err = check_selector(sel)
                if err:
                    c.fail(pp + ("value",), err)
            if bool(st) != bool(sel):
                c.fail(pp, "give both 'step' and 'value' (which flexid number to compare), or neither")
            tol = c.typed(x, "tol_pct", pp, (int, float), "a number [%]")
            near = c.typed(x, "near_hz", pp, (int, float), "a frequency [Hz]")
            bound = c.typed(x, "bound", pp, str, "'upper' or 'lower'", default="")
            if bound not in ("", "upper", "lower"):
                c.fail(pp + ("bound",), f"must be 'upper' or 'lower', got {bound!r}")
            kind = c.typed(x, "kind", pp, str, "'recovery' or 'reproduction'", required=True)
            if kind not in PUB_KINDS:
                c.fail(pp + ("kind",), f"must be 'recovery' (the simulator was built from this number) or "
                                       f"'reproduction' (the seed's own data or stated conditions), got {kind!r}")
            why = c.typed(x, "why", pp, str, "one line saying why the row is a " + kind, required=True)
            if not why.strip():
                c.fail(pp + ("why",), f"must say in one line why the row is a {kind}")
            pubs.append(Published(q, float(v), c.typed(x, "units", pp, str, "a string", default=""),
                                  c.typed(x, "source", pp, str, "a string", default=""), st, sel,
                                  None if tol is None else float(tol), None if near is None else float(near),
                                  c.typed(x, "note", pp, str, "a string", default=""), bound, kind, why.strip()))
        report = ReportSpec(c.typed(r, "file", ("report",), str, "a file name", default="report.html"),
                            c.typed(r, "title", ("report",), str, "a string", default=name),
                            c.typed(r, "description", ("report",), str, "a string", default=description),
                            c.typed(r, "conclusion", ("report",), str, "a string", default=""), tuple(pubs))
    job = Job(name=name, path=p, description=description, inputs=tuple(inputs), output=(root / output),
              steps=tuple(steps), report=report, workers=workers, text=text, root=root)
    # inputs must match something (checked up front, the error names the line)
    for i, pat in enumerate(inputs):
        if not _expand_one(pat, root, job.output):
            lit = Path(pat if os.path.isabs(pat) else root / pat)
            if not glob.has_magic(pat) and not pat.startswith("dataset:") and os.path.exists(lit):
                if _inside(lit.resolve(), job.output):
                    c.fail(("inputs",), f"entry {i} ({pat!r}) is inside the job's output folder "
                                        f"{str(job.output)!r}; results are never inputs")
                from flexid.data.io import check_input

                try:
                    check_input(lit, "recording")
                except Exception as e:  # noqa: BLE001 - a folder, a named pipe...: its one-line reason
                    c.fail(("inputs",), f"entry {i}: {e}")
            c.fail(("inputs",), f"entry {i} ({pat!r}) matches no file"
                                f"{' outside the output folder' if _any_match(pat, root) else ''}")
    return job


def _inside(p: Path, folder: Path | None) -> bool:
    if folder is None:
        return False
    f = Path(os.path.realpath(folder))
    return p == f or f in p.parents


def _any_match(pattern: str, root: Path) -> bool:
    return bool(_expand_one(pattern, root, None))


def _expand_one(pattern: str, root: Path, exclude: Path | None = None) -> list[Path]:
    """Regular files matching ``pattern``, never inside the folder ``exclude`` (the job's output)."""
    if pattern.startswith("dataset:"):
        from flexid.simulate.datasets import DATASETS, dataset_path

        n = pattern.split(":", 1)[1]
        if n not in DATASETS:
            return []
        q = dataset_path(n)
        return [q] if q.exists() else []
    pat = pattern if os.path.isabs(pattern) else str(root / pattern)
    found = sorted(Path(x).resolve() for x in glob.glob(pat, recursive=True) if os.path.isfile(x))
    return [q for q in found if not _inside(q, exclude)]


def expand_inputs(job: Job) -> list[Path]:
    """The input files of a job, in order, without duplicates; files in the job's output folder never match."""
    seen: dict[Path, None] = {}
    for pat in job.inputs:
        for q in _expand_one(pat, job.base, job.output):
            seen.setdefault(q, None)
    return list(seen)
