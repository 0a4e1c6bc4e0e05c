"""Process-pool worker initializer. Imports nothing numerical on purpose: the BLAS thread
limits must be in the environment before numpy is first imported in the worker.

:func:`init_worker` also makes the worker exit when the runner dies (``kill -9`` of
``flexid batch``): a daemon thread polls the runner's pid (with its start time, so a
reused pid does not count) and the worker's parent, and on Linux the worker asks for
SIGKILL when its parent (the forkserver) dies (``PR_SET_PDEATHSIG``).
"""

import os
import signal
import sys
import threading
import time

_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS",
         "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")

#: exit status of a worker that left because its runner is gone
ORPHAN_EXIT = 70


def pin_blas_threads(n: int = 1) -> None:
    """Set every BLAS/OpenMP thread-count variable to ``n`` (called in each worker)."""
    for v in _VARS:
        os.environ[v] = str(n)


def blas_env(n: int = 1) -> dict:
    return {v: str(n) for v in _VARS}


def process_start_time(pid: int) -> str | None:
    """The start time of ``pid`` (Linux ``/proc/<pid>/stat`` field 22), or None where unknown."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            data = f.read().decode(errors="replace")
    except OSError:
        return None
    fields = data[data.rfind(")") + 2:].split()
    return fields[19] if len(fields) > 19 else None


def process_alive(pid: int, start: str | None = None) -> bool:
    """True while ``pid`` runs (not a zombie) and, if ``start`` is given, is still the same process."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            data = f.read().decode(errors="replace")
    except FileNotFoundError:
        return False
    except OSError:
        return True
    rest = data[data.rfind(")") + 2:].split()
    if rest and rest[0] in ("Z", "X"):
        return False
    return start is None or (len(rest) > 19 and rest[19] == start)


def _set_pdeathsig() -> None:
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):  # pragma: no cover - no prctl
        pass


def watch_runner(runner_pid: int, interval: float = 0.2) -> None:
    """Exit this process (status :data:`ORPHAN_EXIT`) as soon as ``runner_pid`` or the parent is gone."""
    start = process_start_time(runner_pid)
    parent = os.getppid()
    _set_pdeathsig()

    def loop() -> None:
        while True:
            if not process_alive(runner_pid, start) or os.getppid() != parent:
                os._exit(ORPHAN_EXIT)
            time.sleep(interval)

    threading.Thread(target=loop, name="flexid-runner-watch", daemon=True).start()


def init_worker(n: int = 1, runner_pid: int | None = None) -> None:
    """Pool initializer: BLAS threads pinned to ``n``; exit when ``runner_pid`` dies."""
    pin_blas_threads(n)
    if runner_pid is not None:
        watch_runner(runner_pid)
