"""A fleet-sized batch: many small recordings through an ARX step and an FRF step.

Measures, on the local process pool (2 workers) and on a Dask LocalCluster (2 workers):
tasks per second after the start-up (reported apart), the rerun from the cache (every
task reused, nothing recomputed), the summary written as Parquet and CSV, and the
runner's own time per task (its bookkeeping and a progress callback that updates a rich
progress bar like ``flexid batch``'s; goal under 2 ms).

The issue's size is 2,000 recordings (``FLEXID_BENCH_FLEET_N=2000``, 4,000 tasks);
the default is 250 recordings (500 tasks) because the 2 cores are shared (the per-task
costs do not depend on N once the runner is linear in it; the section says which size ran).
"""

from __future__ import annotations

import io
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_batch import ARX, _values, job_toml, make_data, prepare, same_values  # noqa: E402

N_NOISE = 2000
FREQS = np.array([2.0, 4.0, 5.0, 6.0, 8.0, 12.0])
SEG = 400

JOB = job_toml("fleet", [("arx", "arx", "noise", ARX), ("frf", "frf", "sine", {"input": "u", "output": "y"})])


def make_fleet(folder: Path, n: int) -> None:
    make_data(folder, n, n_noise=N_NOISE, freqs=FREQS, seg=SEG, damping=0.05, stem="robot{i:04d}")


def _bar():
    """A rich progress bar like ``flexid batch``'s, drawn into a buffer (its cost is the runner's)."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    bar = Progress(TextColumn("fleet"), BarColumn(), MofNCompleteColumn(),
                   TextColumn("done {task.fields[done]} failed {task.fields[failed]} left {task.fields[left]}"),
                   console=Console(file=io.StringIO(), force_terminal=True))
    tid = bar.add_task("fleet", total=1, done=0, failed=0, left=0)

    def update(p) -> None:
        bar.update(tid, total=p.total, completed=p.done + p.failed + p.cached, done=p.done, failed=p.failed,
                   left=p.remaining)

    return bar, update


def _run(job, **kw):
    from flexid.batch import run_job

    bar, update = _bar()
    bar.start()
    try:
        t = time.perf_counter()
        s = run_job(job, report=False, progress=update, **kw)
        return time.perf_counter() - t, s
    finally:
        bar.stop()


def main() -> None:
    n = int(os.environ.get("FLEXID_BENCH_FLEET_N", "250"))
    tmp, job, t_data = prepare("flexid_bench_fleet_", n, make_fleet, JOB)
    try:
        tasks = 2 * n
        load0 = os.getloadavg()[0]
        rows = []
        runs = {}
        paths = [("process pool, 2 workers", {"workers": 2})]
        try:
            import distributed  # noqa: F401

            paths.append(("Dask LocalCluster, 2 workers", {"workers": 2, "scheduler": "local"}))
        except ImportError:
            pass
        for name, kw in paths:
            shutil.rmtree(Path(job.output), ignore_errors=True)
            w, s = _run(job, force=True, **kw)
            wc, sc = _run(job, **kw)  # rerun: every result is current
            tm, tc = s.timings, sc.timings
            st = tm.get("startup", 0.0)
            runs[name] = s
            rows.append(f"| {name} | {w:.1f} | {st:.1f} | {tasks / (w - st):.1f} | "
                        f"{1e3 * sum(r.seconds for r in s.records) / tasks:.1f} | {1e3 * tm['runner'] / tasks:.2f} | "
                        f"{1e3 * (tm['plan'] + tm['cache_check']) / tasks:.2f} | {1e3 * tm['summary']:.0f} | "
                        f"{wc:.2f} ({sc.n_cached} of {tasks} reused, {sc.n_ok} recomputed; plan "
                        f"{tc['plan']:.2f} + cache check {tc['cache_check']:.2f} + rows {tc['cached_rows']:.2f} "
                        f"+ summary {tc['summary']:.2f}) |")
        same = "n/a"
        if len(runs) == 2:
            a, b = runs.values()
            same = same_values(_values(a), _values(b))
        fail = sum(s.n_failed for s in runs.values())
        print("## Fleet-sized batch (`benchmarks/bench_fleet.py`)\n")
        print(f"{n} recordings x (2000-sample random + 6 x {SEG}-sample stepped-sine experiment), ARX (2,1,1) step "
              f"+ FRF step (`measure_frf`) = {tasks} tasks"
              + ("" if n >= 2000 else " (scaled down from the issue's 2,000 recordings because the 2 cores are "
                 "shared; FLEXID_BENCH_FLEET_N=2000 for the full size)")
              + f". Data generation {t_data:.1f} s, not timed. One run each (the cores are shared: load average "
              f"{load0:.1f} on {os.cpu_count()} cores at the start), with a rich progress bar updated after every "
              "task.\n")
        print("| path | wall [s] | start-up [s] (in the wall) | tasks/s after start-up | mean task time in the "
              "worker [ms] | runner's own time [ms/task] (goal < 2) | plan + cache check [ms/task] | "
              "summary.parquet + .csv [ms] | rerun from the cache [s] |\n|---|---:|---:|---:|---:|---:|---:|---:|---|")
        for r in rows:
            print(r)
        print(f"\nIdentical result values on both paths (bit for bit): {same}. Failed tasks: {fail}. "
              "'runner's own time' = `BatchSummary.timings['runner']`: the runner's bookkeeping of every task "
              "(dependency counts, records) and the progress callback. 'plan' hashes every input (SHA-256) and "
              "computes the task keys; the cache check opens every result file once (its stored key, the files "
              "it read and its summary row).")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
    sys.exit(0)
