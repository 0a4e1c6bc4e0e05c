"""Running a job: inputs x steps -> tasks -> in-process, a local process pool, or Dask.

* Each task runs one step on one input by :func:`execute_task` (the same function on
  every path, so the results are identical) and writes its result to its own file
  ``<output>/<input stem>/<step>.h5``: first into ``<output>/.partial/<pid>-<ms>/`` and then renamed,
  so a killed run (even SIGKILL) leaves only complete result files. Leftovers in
  ``.partial/`` are removed at the next start.
* The result's ``settings["batch"]`` holds the task key: a SHA-256 of the input file's
  SHA-256 (and of the files it reaches through HDF5 external links or virtual
  datasets), the step settings and the keys of the results it uses; and ``reads``, the
  SHA-256 of every file the task read (:func:`flexid.data.io.read_scope`: the input,
  linked files, the results it used, option files). A rerun skips a task (status
  ``cached``) only when its result file holds the same key and every file it read is
  unchanged.
* Inputs, results and reports never overwrite one another: input globs never match the
  output folder; a ``report.file`` that is an input, a result or the job file is refused
  before anything runs; each task's result may not replace a file it read. The output
  folder records its job (``.flexid-job.json``); another job refuses it unless told to
  share it (``share=True``, or ``force``).
* A failing task never stops the others; its error goes into the summary, and the
  tasks that use its result fail with "dependency ... failed". A pool worker that dies
  fails only the task it was running (the summary says which signal or exit status);
  the pool is restarted for the rest. Workers exit when the runner dies.
* The summary (one row per task) is written as ``summary.csv``, and as
  ``summary.parquet`` when pyarrow is installed (the optional extra ``flexid[parquet]``).

BLAS threads are pinned to one per worker (``OMP_NUM_THREADS`` etc., set before numpy
loads in the worker); Dask workers are started with ``threads_per_worker=1`` and the same
environment. With ``scheduler=ADDRESS`` the workers must see the input and output paths
(a shared file system).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

from flexid.batch._worker_init import blas_env, init_worker, pin_blas_threads
from flexid.batch.job import Job, expand_inputs, load_job
from flexid.errors import ConfigError, OutputError

__all__ = ["Task", "TaskRecord", "Progress", "BatchSummary", "plan_tasks", "execute_task", "run_job"]

PARTIAL = ".partial"
#: the file in an output folder that names the job(s) writing there
OWNER = ".flexid-job.json"
#: in a staging folder: one file per busy worker (named by its pid, holding the task id)
RUNNING = ".running"


@dataclass(frozen=True)
class Task:
    """One step on one input (picklable; what a worker receives)."""

    id: str
    job: str
    input: str
    input_sha256: str
    step: str
    run: str
    options: dict
    experiments: tuple[str, ...]
    uses: dict  # argument -> (task id, result file)
    out: str
    key: str
    partial_dir: str


@dataclass
class TaskRecord:
    """What happened to one task (one row of the summary)."""

    id: str
    job: str
    input: str
    input_sha256: str
    step: str
    run: str
    status: str  # ok | cached | failed
    result_file: str | None = None
    error: str | None = None
    seconds: float = 0.0
    method: str | None = None
    metrics: dict = field(default_factory=dict)

    def row(self) -> dict[str, Any]:
        d = {"job": self.job, "input": self.input, "input_sha256": self.input_sha256, "step": self.step,
             "run": self.run, "status": self.status, "error": self.error, "result_file": self.result_file,
             "seconds": self.seconds, "method": self.method}
        d.update(self.metrics)
        return d


@dataclass(frozen=True)
class Progress:
    """Progress of a run, passed to the ``progress`` callback after every change."""

    total: int
    done: int
    failed: int
    cached: int
    running: int
    last: str | None = None
    job: str = ""

    @property
    def remaining(self) -> int:
        return self.total - self.done - self.failed - self.cached


@dataclass
class BatchSummary:
    """Outcome of :func:`run_job`: one record per task, summary files, report."""

    job: str
    records: list[TaskRecord]
    output: Path | None
    summary_csv: Path | None = None
    summary_parquet: Path | None = None
    reports: list[Path] = field(default_factory=list)
    report_errors: list[str] = field(default_factory=list)
    seconds: float = 0.0
    scheduler: str = "local"
    workers: int = 1
    children: list["BatchSummary"] = field(default_factory=list)
    index: Path | None = None
    #: seconds spent in: ``plan`` (hashing inputs, task keys, output checks), ``cache_check``,
    #: ``startup`` (pool or cluster until its workers are ready, imports included), ``runner``
    #: (the runner's own bookkeeping and progress callback for every task), ``cached_rows``
    #: (summary rows of reused results), ``summary`` (writing summary.csv/.parquet)
    timings: dict = field(default_factory=dict)

    def count(self, status: str) -> int:
        return sum(r.status == status for r in self.records)

    @property
    def n_ok(self) -> int:
        return self.count("ok")

    @property
    def n_cached(self) -> int:
        return self.count("cached")

    @property
    def n_failed(self) -> int:
        return self.count("failed")

    @property
    def exit_code(self) -> int:
        """0 when every task succeeded (or was cached) and every report was built, else 1."""
        return 1 if (self.n_failed or self.report_errors) else 0

    def to_pandas(self):
        import pandas as pd

        return pd.DataFrame([r.row() for r in self.records])

    def to_dict(self) -> dict[str, Any]:
        return {"job": self.job, "tasks": len(self.records), "ok": self.n_ok, "cached": self.n_cached,
                "failed": self.n_failed, "seconds": self.seconds, "scheduler": self.scheduler, "workers": self.workers,
                "summary_csv": None if self.summary_csv is None else str(self.summary_csv),
                "summary_parquet": None if self.summary_parquet is None else str(self.summary_parquet),
                "reports": [str(p) for p in self.reports], "report_errors": list(self.report_errors),
                "failures": [{"task": r.id, "error": r.error} for r in self.records if r.status == "failed"]}


# ----------------------------------------------------------------------------- planning
def _sha(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()


def _stems(inputs: Sequence[Path]) -> dict[Path, str]:
    names: dict[Path, str] = {}
    used: set[str] = set()
    for p in inputs:
        s = p.stem
        if s in used:
            s = f"{p.parent.name}_{p.stem}"
        k = 2
        base = s
        while s in used:
            s = f"{base}_{k}"
            k += 1
        used.add(s)
        names[p] = s
    return names


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _clean_partial(out: Path) -> None:
    """Remove what killed runs left in ``.partial/`` (staging folders of runs that are gone)."""
    root = out / PARTIAL
    if not root.is_dir():
        return
    for d in root.iterdir():
        pid = d.name.split("-", 1)[0]
        if d.is_dir() and pid.isdigit() and int(pid) != os.getpid() and _pid_alive(int(pid)):
            continue  # another run on the same output folder is still staging here
        shutil.rmtree(d, ignore_errors=True) if d.is_dir() else d.unlink(missing_ok=True)
    with contextlib.suppress(OSError):
        root.rmdir()


def plan_tasks(job: Job, *, hashes: dict[str, str] | None = None, staging: str | None = None) -> list[Task]:
    """Tasks of a job in dependency order (every task after the tasks it uses)."""
    from flexid.data import file_sha256
    from flexid.data.io import linked_files

    inputs = expand_inputs(job)
    if not inputs:
        raise ConfigError(f"job '{job.name}': the inputs match no file")
    stems = _stems(inputs)
    out = Path(job.output)
    staging = staging or str(out / PARTIAL / f"{os.getpid()}-{int(time.time() * 1e3)}")
    tasks: list[Task] = []
    for p in inputs:
        h = (hashes or {}).get(str(p)) or file_sha256(p)
        linked = {str(q): file_sha256(q) for q in linked_files(p) if q.is_file()}
        by_step: dict[str, Task] = {}
        for s in job.steps:
            uses = {a: (by_step[ref].id, by_step[ref].out) for a, ref in s.uses.items()}
            kd = {"input_sha256": h, "step": s.spec(), "uses": {a: by_step[ref].key for a, ref in s.uses.items()}}
            if linked:  # the files the input reads through external links / virtual datasets
                kd["linked_sha256"] = linked
            key = _sha(kd)
            t = Task(id=f"{stems[p]}/{s.name}", job=job.name, input=str(p), input_sha256=h, step=s.name, run=s.run,
                     options=dict(s.options), experiments=tuple(s.experiments), uses=uses,
                     out=str(out / stems[p] / f"{s.name}.h5"), key=key,
                     partial_dir=staging)
            by_step[s.name] = t
            tasks.append(t)
    return tasks


def _stored_batch(path: str) -> dict:
    """``settings["batch"]`` of a result file, or ``{}`` (missing, unreadable, other)."""
    if not os.path.isfile(path):
        return {}
    try:
        import h5py

        with h5py.File(path, "r") as f:  # not a read of the task: a stale result is replaced
            for g in f["results"].values():
                s = json.loads(g.attrs.get("settings", "{}"))
                return dict(s.get("batch") or {})
    except Exception:  # a foreign or damaged file is simply recomputed
        return {}
    return {}


def _stored_key(path: str) -> str | None:
    """The batch key stored in a result file, or None (missing, unreadable, other)."""
    return _stored_batch(path).get("key")


def _current_batch(task: Task, memo: dict[str, str | None]) -> dict | None:
    """``settings["batch"]`` of the result file of ``task`` if it has the task's key and every file it
    read is unchanged, else None."""
    b = _stored_batch(task.out)
    return b if _reads_unchanged(task, b, memo) else None


def _reads_unchanged(task: Task, b: dict, memo: dict[str, str | None]) -> bool:
    from flexid.data import file_sha256

    if b.get("key") != task.key:
        return False
    for p, h in (b.get("reads") or {}).items():
        if p not in memo:
            try:
                memo[p] = file_sha256(p) if os.path.isfile(p) else None
            except OSError:
                memo[p] = None
        if memo[p] != h:
            return False
    return True


def _owner_id(job: Job) -> str:
    return str(job.path) if job.path is not None else f"job '{job.name}' (no job file)"


def claim_output(job: Job, out: Path, *, share: bool = False) -> None:
    """Record ``job`` as the owner of ``out``; refuse a folder another job owns unless ``share``."""
    from flexid.data import atomic_path

    me = _owner_id(job)
    marker = out / OWNER
    owners: list[str] = []
    if marker.is_file():
        try:
            owners = [str(x) for x in json.loads(marker.read_text(encoding="utf-8")).get("jobs", [])]
        except (ValueError, AttributeError, OSError):
            owners = []
    if me in owners:
        return
    if owners and not share:
        raise OutputError(f"{out}: output folder of {owners[0]} (recorded in {OWNER}); job '{job.name}' "
                          f"({me}) would overwrite its results: give the job its own 'output', or --force to share it")
    with atomic_path(marker) as tmp:
        tmp.write_text(json.dumps({"jobs": owners + [me]}, indent=1), encoding="utf-8")


def check_job_outputs(job: Job, tasks: Sequence[Task]) -> None:
    """Before anything runs: no result and no report of ``job`` may replace an input, a result or the job file."""
    from flexid.data.io import ReadLog

    out = Path(job.output)
    taken = ReadLog()
    if job.path is not None:
        taken.add(job.path, "the job file")
    for t in tasks:
        taken.add(t.input, "an input of the job")
    for t in tasks:
        hit = taken.find(t.out)
        if hit is not None:
            raise OutputError(f"{t.out}: is {hit[1]} (task {t.id} would write its result there); "
                              "inputs are never modified")
        taken.add(t.out, f"the result file of task {t.id}")
    for n in ("summary.csv", "summary.parquet", OWNER):
        hit = taken.find(out / n)
        if hit is not None:
            raise OutputError(f"{out / n}: is {hit[1]}; the job writes its summary there")
        taken.add(out / n, "the job's summary" if n != OWNER else "the job's owner record")
    if job.report is not None:
        target = out / job.report.file
        hit = taken.find(target)
        if hit is not None:
            raise OutputError(f"{target}: is {hit[1]} (report.file = {job.report.file!r}); "
                              "the report must be a file of its own; inputs and results are never replaced")


# ----------------------------------------------------------------------------- the task
_PINNED = False


def _pin_once() -> None:
    global _PINNED
    if not _PINNED:
        pin_blas_threads(1)
        _PINNED = True


def execute_task(task: Task) -> dict[str, Any]:
    """Run one task and write its result file atomically; never raises for a task failure.

    Returns a dict (``status`` ``"ok"`` or ``"failed"``, ``error``, ``seconds``,
    ``method``) so that it crosses process and Dask boundaries unchanged.
    """
    _pin_once()
    t0 = time.perf_counter()
    busy = Path(task.partial_dir) / RUNNING / str(os.getpid())
    try:
        from flexid.batch.steps import StepInput, run_step
        from flexid.data.io import file_sha256, guard_output, read_scope
        from flexid.results import load_result

        busy.parent.mkdir(parents=True, exist_ok=True)
        busy.write_text(task.id, encoding="utf-8")  # which task this worker runs, if it dies
        with read_scope(fresh=True) as log:
            deps = {a: load_result(f) for a, (_, f) in task.uses.items()}
            res = run_step(task.run, StepInput(task.input, task.experiments, deps), task.options)
            staging = Path(os.path.realpath(task.partial_dir))
            reads = {str(q): file_sha256(q) for q in log.reads
                     if q.is_file() and staging not in q.parents and str(q) != os.path.realpath(task.out)}
            settings = dict(res.settings)
            settings["batch"] = {"job": task.job, "step": task.step, "run": task.run, "key": task.key,
                                 "input": task.input, "input_sha256": task.input_sha256, "reads": reads,
                                 # the summary row of a rerun that reuses this file, without loading it
                                 "row": {"method": res.method, "metrics": _metrics_of(res)}}
            res = res.replace(settings=settings, name=task.step.replace(".", "_"))
            guard_output(task.out)  # a result never replaces a file its task read
            Path(task.out).parent.mkdir(parents=True, exist_ok=True)
            tmp = Path(task.partial_dir) / f"{task.id.replace('/', '__')}.{os.getpid()}.h5"
            res.save(tmp)  # itself atomic inside .partial/
            os.replace(tmp, task.out)
            log.written.add(Path(os.path.realpath(task.out)))
        return {"id": task.id, "status": "ok", "error": None, "seconds": time.perf_counter() - t0,
                "method": res.method, "metrics": _metrics_of(res)}
    except Exception as e:  # one failing input never stops the others
        msg = str(e).strip().splitlines()[0] if str(e).strip() else ""
        err = f"{type(e).__name__}: {msg}" if msg else type(e).__name__
        from flexid.errors import FlexidError

        if not isinstance(e, (FlexidError, OSError, KeyError, ValueError)):
            err += " | " + traceback.format_exc(limit=3).strip().splitlines()[-1]
        return {"id": task.id, "status": "failed", "error": err, "seconds": time.perf_counter() - t0, "method": None}
    finally:
        with contextlib.suppress(OSError):
            busy.unlink()


# ----------------------------------------------------------------------------- executors
def warm_imports(runs: Sequence[str] = ()) -> int:
    """Import what :func:`execute_task` needs and the modules of the step kinds ``runs``
    (in each worker, once, before its first task); returns the worker's pid."""
    from flexid.batch import steps
    from flexid.data import io  # noqa: F401
    from flexid.results import load_result  # noqa: F401

    _pin_once()
    for r in runs:
        _ = r in steps.STEPS  # a lazy step imports its module here (an unknown one fails in its task)
    return os.getpid()


@contextlib.contextmanager
def _blas_env() -> Iterator[None]:
    old = {k: os.environ.get(k) for k in blas_env()}
    os.environ.update(blas_env())
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _mp_context():
    """``forkserver`` (POSIX): workers fork from a server that imported flexid once, with the
    BLAS variables already set; ``spawn`` elsewhere. Never plain ``fork`` (threads)."""
    import multiprocessing as mp

    if "forkserver" in mp.get_all_start_methods():
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(["flexid.batch.runner", "flexid.batch.steps"])
        return ctx
    return mp.get_context("spawn")


def _run_pool(tasks: list[Task], ready: Callable[[], list[Task]], finish: Callable[[dict], None], workers: int,
              scheduler: str | None, timings: dict[str, float]) -> None:
    """Submit ready tasks, wait for any to finish, repeat, on a process pool or Dask.
    ``timings["startup"]``: seconds until the workers were ready (imports included)."""
    if workers == 0 and scheduler is None:
        while True:
            batch = ready()
            if not batch:
                return
            for t in batch:
                finish(execute_task(t))
    if scheduler is None:
        return _run_process_pool(ready, finish, workers, Path(tasks[0].partial_dir) if tasks else None,
                                 sorted({t.run for t in tasks}), timings)
    try:
        from flexid.batch import _dask
    except ImportError:
        from flexid.errors import OptionError

        raise OptionError(f"batch: --scheduler {scheduler} needs dask.distributed, which is not installed "
                          "(pip install 'flexid[dask]')") from None
    with _blas_env():
        client, cluster, startup = _dask.connect(scheduler, workers, sorted({t.run for t in tasks}))
    timings["startup"] = startup
    try:
        _dask.run_dask(client, ready, finish, execute_task, _failed)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return None


def _failed(t: Task, error: str) -> dict:
    return {"id": t.id, "status": "failed", "error": error, "seconds": 0.0, "method": None}


def _exit_reason(code: int | None) -> str:
    import signal

    if code is None:
        return "exit status unknown"
    if code < 0:
        try:
            return f"killed by signal {-code} ({signal.Signals(-code).name})"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit status {code}"


def _busy_workers(staging: Path | None) -> dict[int, str]:
    """pid -> task id of the workers that were running a task (their ``.running`` files), then cleared."""
    out: dict[int, str] = {}
    if staging is None or not (staging / RUNNING).is_dir():
        return out
    for f in (staging / RUNNING).iterdir():
        with contextlib.suppress(OSError, ValueError):
            out[int(f.name)] = f.read_text(encoding="utf-8").strip()
        with contextlib.suppress(OSError):
            f.unlink()
    return out


def _run_process_pool(ready: Callable[[], list[Task]], finish: Callable[[dict], None], workers: int,
                      staging: Path | None, runs: Sequence[str] = (), timings: dict[str, float] | None = None) -> None:
    """The local process pool. At most ``workers`` tasks are on the pool at once, so that when a
    worker dies (``BrokenProcessPool``) the task it ran is known: that task fails with the signal
    or exit status, the pool is restarted, and the other tasks that were on it run again."""
    import concurrent.futures as cf
    import signal
    from concurrent.futures.process import BrokenProcessPool

    def new_pool() -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(max_workers=workers, mp_context=_mp_context(), initializer=init_worker,
                                      initargs=(1, os.getpid()))

    queue: list[Task] = []
    again: set[str] = set()  # tasks already rerun once after a pool failure they did not cause
    with _blas_env():
        t0 = time.perf_counter()
        ex = new_pool()
        cf.wait([ex.submit(warm_imports, runs) for _ in range(workers)])  # the start-up, timed apart
        if timings is not None:
            timings["startup"] = time.perf_counter() - t0
        procs: dict[int, Any] = {}
        pending: dict = {}
        try:
            while True:
                queue.extend(ready())
                while queue and len(pending) < workers:
                    t = queue.pop(0)
                    pending[ex.submit(execute_task, t)] = t
                    procs.update(getattr(ex, "_processes", None) or {})
                if not pending:
                    return
                done, _ = cf.wait(list(pending), return_when=cf.FIRST_COMPLETED)
                broken: list[Task] = []
                for f in done:
                    t = pending.pop(f)
                    try:
                        finish(f.result())
                    except BrokenProcessPool:
                        broken.append(t)
                    except Exception as e:  # noqa: BLE001 - e.g. the task could not be pickled
                        finish(_failed(t, f"{type(e).__name__}: {e}"))
                if not broken:
                    continue
                # the pool is gone: every task still on it is broken too
                cf.wait(list(pending))
                for f, t in pending.items():
                    try:
                        finish(f.result())
                    except BrokenProcessPool:
                        broken.append(t)
                    except Exception as e:  # noqa: BLE001
                        finish(_failed(t, f"{type(e).__name__}: {e}"))
                pending.clear()
                procs.update(getattr(ex, "_processes", None) or {})
                ex.shutdown(wait=True)
                codes = {}
                for pid, pr in procs.items():
                    with contextlib.suppress(Exception):
                        pr.join(1.0)
                        codes[pid] = pr.exitcode
                busy = _busy_workers(staging)
                # the pool terminates (SIGTERM) the workers it did not lose: any other end is the cause
                culprits = {tid: (pid, codes.get(pid)) for pid, tid in busy.items()
                            if codes.get(pid) not in (None, 0, -int(signal.SIGTERM))}
                started = set(busy.values())
                for t in broken:
                    if t.id in culprits:
                        pid, code = culprits[t.id]
                        finish(_failed(t, f"WorkerDied: worker process {pid} died while running this task "
                                          f"({_exit_reason(code)}); the pool was restarted for the other tasks"))
                    elif t.id in started and (t.id in again or not culprits):
                        if t.id in again:
                            finish(_failed(t, "WorkerDied: the process pool broke twice while this task was running "
                                              "(a worker process died)"))
                        else:
                            again.add(t.id)
                            queue.insert(0, t)
                    else:  # queued on the pool, not started, or innocent: run it on the new pool
                        queue.insert(0, t)
                procs = {}
                ex = new_pool()
        finally:
            ex.shutdown(wait=True, cancel_futures=True)


# ----------------------------------------------------------------------------- run
def _metrics(path: str) -> tuple[str | None, dict]:
    """Method and headline numbers of a result file."""
    from flexid.results import load_result

    r = load_result(path)
    return r.method, _metrics_of(r)


def _metrics_of(r: Any) -> dict:
    """Headline numbers of a result for the summary table (fit.*, first poles)."""
    m: dict[str, Any] = {"n_params": len(r.names)}
    for k, v in r.fit.items():
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            m[f"fit.{k}"] = float(v)
    for i, p in enumerate([p for p in r.poles if p.damping < 1][:2]):
        m[f"pole{i + 1}_hz"] = float(p.freq_hz)
        m[f"pole{i + 1}_damping"] = float(p.damping)
    m["n_warnings"] = len(r.warnings)
    return m


def _have_pyarrow() -> bool:
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return False
    return True


def _write_summary(summary: BatchSummary, out: Path) -> None:
    from flexid.data import atomic_path

    df = summary.to_pandas()
    for c in df.columns:  # parquet wants one type per column
        if df[c].dtype == object:
            df[c] = df[c].map(lambda v: None if v is None else str(v))
    with atomic_path(out / "summary.csv") as tmp:
        df.to_csv(tmp, index=False)
    summary.summary_csv = out / "summary.csv"
    summary.summary_parquet = None
    if not _have_pyarrow():  # Parquet is the optional extra flexid[parquet]; the CSV is always written
        (out / "summary.parquet").unlink(missing_ok=True)  # no stale one from an earlier run
        return
    with atomic_path(out / "summary.parquet") as tmp:
        df.to_parquet(tmp, index=False, engine="pyarrow")
    summary.summary_parquet = out / "summary.parquet"


def run_job(job: Job | str | os.PathLike, *, workers: int | None = None, scheduler: str | None = None,
            progress: Callable[[Progress], None] | None = None, force: bool = False,
            report: bool = True, share: bool = False, allow_model_code: bool = False) -> BatchSummary:
    """Run every task of a job; see the module docstring.

    Parameters
    ----------
    job : Job or path of a job file
        A job with ``include`` runs each included job in turn (``children``).
    workers : int, optional
        Worker processes; 0 runs in this process. Default: the job's ``workers``, else
        the number of CPUs.
    scheduler : str, optional
        ``None``: local process pool. ``"local"``: a Dask LocalCluster with ``workers``
        single-threaded workers. Anything else: the address of a Dask scheduler.
    progress : callable, optional
        Called with a :class:`Progress` after every task.
    force : bool
        Recompute tasks even if their result file is current (and share the output folder,
        as ``share``).
    allow_model_code : bool
        Let regress steps import model modules outside flexid that their job files name
        (running that code). Not part of the cache key.
    report : bool
        Build the job's ``[report]`` (if any) from its results.
    share : bool
        Write into an output folder another job owns (``.flexid-job.json``); without it
        that is an :class:`~flexid.errors.OutputError`.

    Returns
    -------
    BatchSummary
        ``exit_code`` is 1 if any task failed or a report could not be built.
    """
    from flexid.data.io import read_scope

    with read_scope():  # every file the run reads; the summary and report may not replace one
        return _run_job(job, workers=workers, scheduler=scheduler, progress=progress, force=force, report=report,
                        share=share, allow_model_code=allow_model_code)


def _run_job(job: Job | str | os.PathLike, *, workers: int | None, scheduler: str | None,
             progress: Callable[[Progress], None] | None, force: bool, report: bool, share: bool,
             allow_model_code: bool) -> BatchSummary:
    if not isinstance(job, Job):
        job = load_job(job)
    t0 = time.perf_counter()
    if workers is None:
        workers = job.workers if job.workers is not None else (os.cpu_count() or 1)
    if workers < 0:
        raise ConfigError(f"batch: workers must be >= 0, got {workers}")
    if job.include:
        top = BatchSummary(job.name, [], None, scheduler=scheduler or "local", workers=workers)
        entries = []
        for p in job.include:
            cj = load_job(p)
            child = _run_job(cj, workers=workers, scheduler=scheduler, progress=progress, force=force, report=report,
                             share=share, allow_model_code=allow_model_code)
            entries.append((cj, child))
            top.children.append(child)
            top.records.extend(child.records)
            top.reports.extend(child.reports)
            top.report_errors.extend(child.report_errors)
        outs = {Path(c.output).parent for c in top.children if c.output is not None}
        if report and len(outs) == 1 and top.reports:
            # the children share one build folder (reports/_build): an index of their reports
            try:
                from flexid.report import write_index

                top.index = write_index(entries, outs.pop() / "index.html", title=job.description or job.name)
            except Exception as e:  # noqa: BLE001 - reported, the reports themselves exist
                top.report_errors.append(f"{job.name}: index: {type(e).__name__}: {e}")
        top.seconds = time.perf_counter() - t0
        return top

    timings: dict[str, float] = {}
    tc = time.perf_counter()
    tasks = plan_tasks(job)
    check_job_outputs(job, tasks)  # before anything is written
    timings["plan"] = time.perf_counter() - tc
    if allow_model_code:  # after the keys are computed: a permission, not a setting of the result
        for t in tasks:
            if t.run == "regress":
                t.options["allow_model_code"] = True
    out = Path(job.output)
    out.mkdir(parents=True, exist_ok=True)
    claim_output(job, out, share=share or force)
    _clean_partial(out)  # what killed runs left half-written
    tc = time.perf_counter()
    records: dict[str, TaskRecord] = {}
    by_id = {t.id: t for t in tasks}
    status: dict[str, str] = {}
    memo: dict[str, str | None] = {t.input: t.input_sha256 for t in tasks}
    stored: dict[str, dict] = {}
    for t in tasks:
        # current: same key, nothing it read has changed, and every result it uses is current too
        if not force and all(status.get(d) == "cached" for d, _ in t.uses.values()):
            b = _current_batch(t, memo)
            if b is not None:
                status[t.id] = "cached"
                stored[t.id] = b
                records[t.id] = TaskRecord(t.id, t.job, t.input, t.input_sha256, t.step, t.run, "cached", t.out)
    timings["cache_check"] = time.perf_counter() - tc
    counts = {"ok": 0, "failed": 0, "cached": len(records), "running": 0}
    own = [0.0]  # the runner's own time per task: ready(), finish(), the progress callback

    def emit(last: str | None = None) -> None:
        if progress is not None:
            progress(Progress(len(tasks), counts["ok"], counts["failed"], counts["cached"], counts["running"], last,
                              job.name))

    # a task is submitted once all the tasks it uses are done: count what each waits for
    waiting = {t.id: {d for d, _ in t.uses.values() if status.get(d) != "cached"} for t in tasks if t.id not in status}
    users: dict[str, list[str]] = {}
    for tid, deps in waiting.items():
        for d in deps:
            users.setdefault(d, []).append(tid)
    order = {t.id: i for i, t in enumerate(tasks)}
    fresh = [tid for tid, deps in waiting.items() if not deps]

    def ready() -> list[Task]:
        tr = time.perf_counter()
        out_ = [by_id[tid] for tid in sorted(fresh, key=order.__getitem__)]
        fresh.clear()
        counts["running"] += len(out_)
        own[0] += time.perf_counter() - tr
        return out_

    def settle(tid: str) -> None:
        """Task ``tid`` finished: a user of it whose dependencies are all done is ready, or fails
        (naming every dependency that failed)."""
        for u in users.get(tid, ()):
            waiting[u].discard(tid)
            if waiting[u] or u in status:
                continue
            t = by_id[u]
            bad = [by_id[d].step for d, _ in t.uses.values() if status.get(d) == "failed"]
            if not bad:
                fresh.append(u)
                continue
            status[u] = "failed"
            records[u] = TaskRecord(u, t.job, t.input, t.input_sha256, t.step, t.run, "failed",
                                    error=f"dependency {', '.join(bad)} failed")
            counts["failed"] += 1
            emit(u)
            settle(u)

    def finish(r: dict) -> None:
        tr = time.perf_counter()
        t = by_id[r["id"]]
        status[t.id] = r["status"]
        counts["running"] -= 1
        counts[r["status"]] += 1
        records[t.id] = TaskRecord(t.id, t.job, t.input, t.input_sha256, t.step, t.run, r["status"],
                                   t.out if r["status"] == "ok" else None, r["error"], float(r["seconds"]),
                                   r.get("method"), dict(r.get("metrics") or {}))
        emit(t.id)
        settle(t.id)
        own[0] += time.perf_counter() - tr

    emit()
    if len(status) < len(tasks):  # a rerun with every result current starts no pool and no cluster
        _run_pool(tasks, ready, finish, workers, scheduler, timings)
    timings["runner"] = own[0]
    with contextlib.suppress(OSError):
        (Path(tasks[0].partial_dir) / RUNNING).rmdir()
    with contextlib.suppress(OSError):
        Path(tasks[0].partial_dir).rmdir()  # empty after a complete run
    with contextlib.suppress(OSError):
        (out / PARTIAL).rmdir()
    summary = BatchSummary(job.name, [records[t.id] for t in tasks], out, scheduler=scheduler or "local",
                           workers=workers)
    tc = time.perf_counter()
    for rec in summary.records:
        if rec.status == "cached" and rec.result_file:
            row = stored.get(rec.id, {}).get("row")
            if isinstance(row, dict) and isinstance(row.get("metrics"), dict):
                rec.method, rec.metrics = row.get("method"), dict(row["metrics"])
                continue
            try:
                rec.method, rec.metrics = _metrics(rec.result_file)
            except Exception as e:  # noqa: BLE001 - reported, not fatal
                rec.metrics = {"metrics_error": str(e)}
    if report and job.report is not None:
        try:
            from flexid.report import build_job_report

            summary.reports.append(build_job_report(job, summary))
        except Exception as e:  # noqa: BLE001 - the results stay; the failure is reported
            summary.report_errors.append(f"{job.name}: report: {type(e).__name__}: {e}")
    timings["cached_rows"] = time.perf_counter() - tc
    tc = time.perf_counter()
    _write_summary(summary, out)
    timings["summary"] = time.perf_counter() - tc
    summary.timings = timings
    summary.seconds = time.perf_counter() - t0
    return summary
