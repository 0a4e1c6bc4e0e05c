"""Batch throughput: N recordings of 1e5 samples through an ARX step plus a stepped-sine step.

Measures, in one run on this machine:

* parallel efficiency of the local process pool, 2 workers against 1:
  ``T(1) / (2 T(2))`` (wall time of the whole job, pool start-up included);
* the task overhead of the Dask path (LocalCluster, 2 single-threaded workers) against
  the process pool: ``(T_dask - T_pool) / tasks``, cluster start-up reported separately;
* that the results are identical on both paths.

The full size of the issue is 200 tasks (``FLEXID_BENCH_BATCH_N=100`` recordings); the
default is a scaled-down 30 recordings (60 tasks) so that ``make bench`` stays short on
the shared 2 cores (the per-task cost does not depend on N; the section says which size
ran). The start-up of the pool and of the cluster (workers ready, flexid imported) is
reported apart, from ``BatchSummary.timings["startup"]``.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy import signal as ss

FS = 200.0
N_SAMPLES = 100_000


def _pair(f: float, z: float) -> np.ndarray:
    w = 2 * np.pi * f
    p = np.exp((-z * w + 1j * w * np.sqrt(1 - z * z)) / FS)
    return np.real(np.poly([p, np.conj(p)]))


def make_data(folder: Path, n: int, *, n_noise: int = N_SAMPLES, freqs=None, seg: int | None = None,
              damping: float = 0.03, stem: str = "rec{i:03d}") -> None:
    """``n`` recordings: a random experiment of ``n_noise`` samples and a stepped sine at ``freqs``
    (default 25 from 1 to 20 Hz) of ``seg`` samples each, through a resonance of 4-6 Hz, 1e-4 noise."""
    from flexid.data import Experiment, Recording, Segments, Signal, write

    freqs = np.geomspace(1.0, 20.0, 25) if freqs is None else np.asarray(freqs, float)
    seg = seg or N_SAMPLES // freqs.size
    starts = np.arange(freqs.size) * seg
    t = np.arange(seg) / FS
    su = np.concatenate([np.sin(2 * np.pi * f * t) for f in freqs])
    for i in range(n):
        rng = np.random.default_rng(i)
        a = _pair(4.0 + 2.0 * i / n, damping)
        b = [0, 0.01, 0.005]
        u = rng.standard_normal(n_noise)
        y = ss.lfilter(b, a, u) + 1e-4 * rng.standard_normal(n_noise)
        sy = ss.lfilter(b, a, su) + 1e-4 * rng.standard_normal(su.size)
        e1 = Experiment("noise", "random", [Signal("u", u, "N*m"), Signal("y", y, "rad")], FS)
        e2 = Experiment("sine", "stepped_sine", [Signal("u", su, "N*m"), Signal("y", sy, "rad")], FS,
                        segments=Segments(freqs, starts, starts + seg))
        write(Recording([e1, e2]), folder / f"{stem.format(i=i)}.h5")


def job_toml(name: str, steps: list[tuple[str, str, str, dict]]) -> str:
    """A job file over ``data/*.h5`` into ``out``: steps as (name, run, experiment, options)."""
    out = [f'name = "{name}"', 'inputs = ["data/*.h5"]', 'output = "out"']
    for sname, run, exp, opts in steps:
        out += ["", "[[steps]]", f'name = "{sname}"', f'run = "{run}"', f'experiments = ["{exp}"]', "[steps.options]"]
        out += [f"{k} = {v!r}".replace("'", '"') for k, v in opts.items()]
    return "\n".join(out) + "\n"


ARX = {"input": "u", "output": "y", "na": 2, "nb": 1, "nk": 1}
JOB = job_toml("bench", [("arx", "arx", "noise", ARX), ("ss", "stepped_sine", "sine", ARX)])


def _probe(_: int) -> float:
    """A fixed single-threaded CPU load (numpy elementwise), timed inside the process."""
    t = time.perf_counter()
    x = np.linspace(0.0, 1.0, 1_000_000)
    for _ in range(40):
        x = np.sin(x) + 0.5
    return time.perf_counter() - t


def machine_efficiency() -> float:
    """How much 2 processes get done against 1 on this machine right now (other users' load)."""
    import concurrent.futures as cf
    import multiprocessing as mp

    with cf.ProcessPoolExecutor(2, mp_context=mp.get_context("spawn")) as ex:
        list(ex.map(_probe, range(2)))  # warm up
        t = time.perf_counter()
        list(ex.map(_probe, range(4)))
        t2 = time.perf_counter() - t
    with cf.ProcessPoolExecutor(1, mp_context=mp.get_context("spawn")) as ex:
        list(ex.map(_probe, range(1)))
        t = time.perf_counter()
        list(ex.map(_probe, range(4)))
        t1 = time.perf_counter() - t
    return t1 / (2 * t2)


def _timed(job, repeat: int = 2, **kw) -> tuple[float, object]:
    """Best of ``repeat`` runs (the machine is shared; the best run is the least disturbed), by the
    wall time after the start-up (``timings["startup"]``, reported apart); returns (wall, summary)."""
    from flexid.batch import run_job

    best = None
    for _ in range(repeat):
        shutil.rmtree(Path(job.output), ignore_errors=True)
        t, c = time.perf_counter(), time.process_time()
        r = run_job(job, force=True, report=False, **kw)
        w = time.perf_counter() - t
        r.runner_cpu = time.process_time() - c  # this process: the runner (and a LocalCluster's scheduler)
        if best is None or w - _startup(r) < best[0] - _startup(best[1]):
            best = (w, r)
    return best


def _timing(s, what: str) -> float:
    """``s.timings[what]``, 0 where the runner does not time it (the runner before issue 21)."""
    return float(getattr(s, "timings", {}).get(what, 0.0))


def _startup(s) -> float:
    return _timing(s, "startup")


def _values(s) -> dict:
    from flexid.results import load_result

    return {r.id: load_result(r.result_file).values for r in s.records if r.result_file}


def same_values(a: dict, b: dict) -> str:
    return "yes" if a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a) else "NO"


def prepare(prefix: str, n: int, make, text: str):
    """A temporary folder with ``make(folder / "data", n)`` and the job ``text`` on it: (folder, job, seconds)."""
    from flexid.batch import parse_job

    tmp = Path(tempfile.mkdtemp(prefix=prefix))
    (tmp / "data").mkdir()
    t = time.perf_counter()
    make(tmp / "data", n)
    return tmp, parse_job(text, base=tmp), time.perf_counter() - t


def main() -> None:
    n = int(os.environ.get("FLEXID_BENCH_BATCH_N", "30"))
    tmp, job, t_data = prepare("flexid_bench_batch_", n, make_data, JOB)
    try:
        tasks = 2 * n
        load0 = os.getloadavg()[0]
        m_before = machine_efficiency()
        t1, s1 = _timed(job, workers=1)
        t2, s2 = _timed(job, workers=2)
        m_after = machine_efficiency()
        v2 = _values(s2)
        eff = t1 / (2 * t2)
        m_mean = 0.5 * (m_before + m_after)
        rows = []
        same = "n/a"
        dask_note = "Dask not installed"
        try:
            import distributed

            t = time.perf_counter()
            with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                          dashboard_address=None, silence_logs=40):
                t_bare = time.perf_counter() - t
            td, sd = _timed(job, workers=2, scheduler="local")
            same = same_values(v2, _values(sd))
            steady_p = t2 - _startup(s2)
            steady_d = td - _startup(sd)
            over = (steady_d - steady_p) / tasks * 1e3
            over_old = (td - t_bare - t2) / tasks * 1e3  # the definition of the first measurement
            busyd = sum(r.seconds for r in sd.records)
            rows.append(f"| Dask LocalCluster, 2 workers | {td:.2f} | {_startup(sd):.2f} | {tasks / steady_d:.1f} | "
                        f"{1e3 * busyd / tasks:.1f} | {1e3 * _timing(sd, 'runner') / tasks:.2f} | {1e3 * sd.runner_cpu / tasks:.1f} | "
                        f"**{over:+.1f} ms/task** vs the pool after start-up; {over_old:+.1f} ms/task by the first "
                        f"definition (wall - a bare LocalCluster's start-up {t_bare:.1f} s - pool wall) |")
            dask_note = ""
        except ImportError:
            pass
        fail = s1.n_failed + s2.n_failed
        print("## Batch jobs (`benchmarks/bench_batch.py`)\n")
        print(f"{n} recordings x (1e5-sample random + 1e5-sample stepped-sine experiment), ARX (2,1,1) step + "
              f"stepped-sine step = {tasks} tasks"
              + ("" if n >= 100 else " (scaled down from the issue's 200 because the 2 cores are shared; "
                 "FLEXID_BENCH_BATCH_N=100 for the full size)")
              + f". Data generation {t_data:.1f} s, not timed below. Best of 2 runs (by the time after start-up); "
              f"BLAS pinned to 1 thread per worker. Load average at the start: {load0:.1f} on {os.cpu_count()} "
              f"cores (a shared machine lowers the efficiency and inflates every time).\n")
        busy1 = sum(r.seconds for r in s1.records)
        busy2 = sum(r.seconds for r in s2.records)
        print("| path | wall [s] | start-up [s] (in the wall) | tasks/s after start-up | mean task time in the "
              "worker [ms] | runner's own time [ms/task] | CPU of the runner's process [ms/task] | note |\n"
              "|---|---:|---:|---:|---:|---:|---:|---|")
        print(f"| process pool, 1 worker | {t1:.2f} | {_startup(s1):.2f} | {tasks / (t1 - _startup(s1)):.1f} | "
              f"{1e3 * busy1 / tasks:.1f} | {1e3 * _timing(s1, 'runner') / tasks:.2f} | {1e3 * s1.runner_cpu / tasks:.1f} | |")
        print(f"| process pool, 2 workers | {t2:.2f} | {_startup(s2):.2f} | {tasks / (t2 - _startup(s2)):.1f} | "
              f"{1e3 * busy2 / tasks:.1f} | {1e3 * _timing(s2, 'runner') / tasks:.2f} | {1e3 * s2.runner_cpu / tasks:.1f} | "
              f"parallel efficiency "
              f"{100 * eff:.0f} % ({'meets' if eff >= 0.85 else 'BELOW'} the 85 % target); relative to the "
              f"machine's own 2-vs-1 efficiency {100 * eff / m_mean:.0f} % |")
        for r in rows:
            print(r)
        if dask_note:
            print(f"\n{dask_note}")
        print(f"\nMachine check (a fixed CPU load in 1 vs 2 processes, before and after the pool runs): "
              f"{100 * m_before:.0f} % / {100 * m_after:.0f} %; 100 % on an idle 2-core machine.")
        print(f"\nIdentical result values on the pool and Dask paths (bit for bit): {same}. Failed tasks: {fail}. "
              "'start-up' = until every worker has imported flexid and the job's step modules (pool: forkserver "
              "+ first fork; Dask: LocalCluster, client, the `flexid-setup` worker plugin). 'runner's own time' = "
              "the runner's bookkeeping and progress callback per task (`BatchSummary.timings['runner']`). "
              "Wall times include the plan (hashing the inputs), the cache check and the summary files.")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
    sys.exit(0)
