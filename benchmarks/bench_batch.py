"""Batch throughput: N recordings of 1e5 samples through an ARX step plus a stepped-sine step.

Measures, in one run on this machine:

* parallel efficiency of the local process pool, 2 workers against 1:
  ``T(1) / (2 T(2))`` (wall time of the whole job, pool start-up included);
* the task overhead of the Dask path (LocalCluster, 2 single-threaded workers) against
  the process pool: ``(T_dask - T_pool) / tasks``, cluster start-up reported separately;
* that the results are identical on both paths.

The full size of the issue is 200 recordings (``FLEXID_BENCH_BATCH_N=200``); the default
is a scaled-down 60 so that ``make bench`` stays short (the per-task cost does not depend
on N; the section says which size ran).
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


def make_data(folder: Path, n: int) -> None:
    from flexid.data import Experiment, Recording, Segments, Signal, write

    freqs = np.geomspace(1.0, 20.0, 25)
    seg = N_SAMPLES // freqs.size
    starts = np.arange(freqs.size) * seg
    t = np.arange(seg) / FS
    su = np.concatenate([np.sin(2 * np.pi * f * t) for f in freqs])
    for i in range(n):
        rng = np.random.default_rng(i)
        a = _pair(4.0 + 2.0 * i / n, 0.03)
        b = [0, 0.01, 0.005]
        u = rng.standard_normal(N_SAMPLES)
        y = ss.lfilter(b, a, u) + 1e-4 * rng.standard_normal(N_SAMPLES)
        sy = ss.lfilter(b, a, su) + 1e-4 * rng.standard_normal(su.size)
        e1 = Experiment("noise", "random", [Signal("u", u, "N*m"), Signal("y", y, "rad")], FS)
        e2 = Experiment("sine", "stepped_sine", [Signal("u", su, "N*m"), Signal("y", sy, "rad")], FS,
                        segments=Segments(freqs, starts, starts + seg))
        write(Recording([e1, e2]), folder / f"rec{i:03d}.h5")


JOB = """
name = "bench"
inputs = ["data/*.h5"]
output = "out"

[[steps]]
name = "arx"
run = "arx"
experiments = ["noise"]
[steps.options]
input = "u"
output = "y"
na = 2
nb = 1
nk = 1

[[steps]]
name = "ss"
run = "stepped_sine"
experiments = ["sine"]
[steps.options]
input = "u"
output = "y"
na = 2
nb = 1
nk = 1
"""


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
    """Best of ``repeat`` wall times (the machine is shared; the best run is the least disturbed)."""
    from flexid.batch import run_job

    best, s = float("inf"), None
    for _ in range(repeat):
        shutil.rmtree(Path(job.output), ignore_errors=True)
        t = time.perf_counter()
        s = run_job(job, force=True, report=False, **kw)
        best = min(best, time.perf_counter() - t)
    return best, s


def _values(s) -> dict:
    from flexid.results import load_result

    return {r.id: load_result(r.result_file).values for r in s.records if r.result_file}


def main() -> None:
    from flexid.batch import parse_job

    n = int(os.environ.get("FLEXID_BENCH_BATCH_N", "60"))
    tmp = Path(tempfile.mkdtemp(prefix="flexid_bench_batch_"))
    try:
        (tmp / "data").mkdir()
        t = time.perf_counter()
        make_data(tmp / "data", n)
        t_data = time.perf_counter() - t
        job = parse_job(JOB, base=tmp)
        tasks = 2 * n
        m_before = machine_efficiency()
        t1, s1 = _timed(job, workers=1)
        t2, s2 = _timed(job, workers=2)
        m_after = machine_efficiency()
        v2 = _values(s2)
        eff = t1 / (2 * t2)
        m_mean = 0.5 * (m_before + m_after)
        dask_line = "Dask not installed"
        same = "n/a"
        try:
            import distributed

            t = time.perf_counter()
            with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                          dashboard_address=None, silence_logs=40):
                t_start = time.perf_counter() - t
            td, sd = _timed(job, workers=2, scheduler="local")
            vd = _values(sd)
            same = "yes" if v2.keys() == vd.keys() and all(np.array_equal(v2[k], vd[k]) for k in v2) else "NO"
            over = (td - t_start - t2) / tasks * 1e3
            busyd = sum(r.seconds for r in sd.records)
            dask_line = (f"| Dask LocalCluster, 2 workers (start-up {t_start:.1f} s incl.) | {td:.2f} | "
                         f"{tasks / td:.1f} | {1e3 * busyd / tasks:.1f} | {td - busyd / 2:.2f} | "
                         f"task overhead vs pool {over:+.1f} ms/task |")
        except ImportError:
            pass
        fail = s1.n_failed + s2.n_failed
        print("## Batch jobs (`benchmarks/bench_batch.py`)\n")
        print(f"{n} recordings x (1e5-sample random + 1e5-sample stepped-sine experiment), ARX (2,1,1) step + "
              f"stepped-sine step = {tasks} tasks"
              + ("" if n >= 200 else " (scaled down from the issue's 200; set FLEXID_BENCH_BATCH_N=200 for the full size)")
              + f". Data generation {t_data:.1f} s, not timed below. Wall times include pool start-up and the "
              f"summary; best of 2 runs; BLAS pinned to 1 thread per worker. Load average at the start: "
              f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (a shared machine lowers the efficiency).\n")
        busy1 = sum(r.seconds for r in s1.records)
        busy2 = sum(r.seconds for r in s2.records)
        print("| path | wall [s] | tasks/s | mean task time in the worker [ms] | runner overhead [s] | note |\n"
              "|---|---:|---:|---:|---:|---|")
        print(f"| process pool, 1 worker | {t1:.2f} | {tasks / t1:.1f} | {1e3 * busy1 / tasks:.1f} | "
              f"{t1 - busy1:.2f} | |")
        print(f"| process pool, 2 workers | {t2:.2f} | {tasks / t2:.1f} | {1e3 * busy2 / tasks:.1f} | "
              f"{t2 - busy2 / 2:.2f} | parallel efficiency {100 * eff:.0f} % "
              f"({'meets' if eff >= 0.85 else 'BELOW'} the 85 % target); relative to the machine's own 2-vs-1 "
              f"efficiency {100 * eff / m_mean:.0f} % |")
        print(dask_line)
        print(f"\nMachine check (a fixed CPU load in 1 vs 2 processes, before and after the pool runs): "
              f"{100 * m_before:.0f} % / {100 * m_after:.0f} %; 100 % on an idle 2-core machine.")
        print(f"\nIdentical results on the pool and Dask paths: {same}. Failed tasks: {fail}. "
              f"'runner overhead' = wall - (sum of the task times measured inside the workers) / workers: "
              f"pool start-up, scheduling, summary and the cache check. When the mean task time grows "
              f"from 1 to 2 workers the cores were shared with other processes (efficiency limited by the "
              f"machine, not by the runner).")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
    sys.exit(0)
