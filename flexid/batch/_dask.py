"""The Dask path of :func:`flexid.batch.run_job` (imported only with ``scheduler=``).

Where the per-task cost of the first Dask path went (benchmarks/RESULTS.md, "Dask
overhead"), and what this module does instead:

* every worker imported scipy/h5py/flexid inside its first task (several seconds on a
  loaded 2-core machine, charged to the tasks): :class:`FlexidWorkerSetup`, a worker
  plugin, pins BLAS to one thread and imports flexid and the job's step modules when it
  is registered, before any task runs; that time is the cluster's start-up
  (``BatchSummary.timings["startup"]``);
* the runner waited with ``distributed.wait(all pending, FIRST_COMPLETED)`` after every
  result, which re-subscribes to every pending future each time (quadratic in the
  number of tasks): one :class:`distributed.as_completed` iterator instead;
* the worker's statistical profiler samples the task thread every 10 ms and takes the
  GIL from it, and work stealing moves equal-sized tasks for nothing: both off on a
  LocalCluster flexid starts (an existing cluster keeps its own configuration).

Tasks are :class:`~flexid.batch.runner.Task` records (paths, options, keys: never
arrays); results come back as the small dict of
:func:`~flexid.batch.runner.execute_task`; the result files are written by the workers.
"""

from __future__ import annotations

import time
from typing import Callable, Sequence

import dask
import distributed
from distributed.diagnostics.plugin import WorkerPlugin

from flexid.batch._worker_init import blas_env, pin_blas_threads
from flexid.batch.runner import warm_imports
from flexid.errors import OptionError

#: Dask configuration of a LocalCluster started by flexid
LOCAL_CONFIG = {"distributed.worker.profile.enabled": False, "distributed.scheduler.work-stealing": False}


class FlexidWorkerSetup(WorkerPlugin):
    """On each worker (now and when it restarts): BLAS on one thread, flexid imported once."""

    name = "flexid-setup"

    def __init__(self, runs: Sequence[str] = ()):
        self.runs = tuple(sorted(set(runs)))

    def setup(self, worker) -> None:
        pin_blas_threads(1)
        warm_imports(self.runs)


def connect(scheduler: str, workers: int, runs: Sequence[str]) -> tuple[distributed.Client, object, float]:
    """A client on a LocalCluster (``"local"``) or on the scheduler at ``scheduler``, with every
    worker set up; returns ``(client, cluster or None, start-up seconds)``."""
    t0 = time.perf_counter()
    cluster = None
    if scheduler == "local":
        with dask.config.set(LOCAL_CONFIG):
            cluster = distributed.LocalCluster(n_workers=max(workers, 1), threads_per_worker=1, processes=True,
                                               dashboard_address=None, env=blas_env(), silence_logs=40)
        client = distributed.Client(cluster)
    else:
        try:
            client = distributed.Client(scheduler)  # waits distributed.comm.timeouts.connect
        except (OSError, TimeoutError) as e:
            raise OptionError(f"batch: --scheduler {scheduler}: no Dask scheduler answers there "
                              f"({type(e).__name__}: {e}); expected an address like tcp://host:8786") from None
    try:
        client.register_plugin(FlexidWorkerSetup(runs), name=FlexidWorkerSetup.name)
    except Exception as e:  # noqa: BLE001 - a worker without flexid (or another version)
        client.close()
        if cluster is not None:
            cluster.close()
        raise OptionError(f"batch: --scheduler {scheduler}: a worker could not import flexid and the job's "
                          f"steps ({type(e).__name__}: {e}); every worker needs flexid installed") from None
    return client, cluster, time.perf_counter() - t0


def run_dask(client: distributed.Client, ready: Callable[[], list], finish: Callable[[dict], None],
             execute: Callable[[object], dict], failed: Callable[[object, str], dict]) -> None:
    """Submit ready tasks and hand every result to ``finish`` as it arrives."""
    pending: dict = {}
    ac = distributed.as_completed()

    def submit() -> None:
        for t in ready():
            f = client.submit(execute, t, pure=False, key=f"flexid-{t.key[:16]}-{t.id}")
            pending[f] = t
            ac.add(f)

    submit()
    for f in ac:
        t = pending.pop(f)
        try:
            finish(f.result())
        except Exception as e:  # noqa: BLE001 - e.g. the worker died twice: this task fails, not the run
            finish(failed(t, f"{type(e).__name__}: {e}"))
        submit()
