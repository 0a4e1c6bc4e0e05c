"""Streaming ARX fit of a recording on disk against one sequential HDF5 read of its two signals.

Issue 21, item 2: a record of ``N`` samples (two float64 signals of ``8 N`` bytes each,
written as :func:`flexid.data.write` writes signals: chunks of 65536 samples, shuffle,
gzip) is fitted by :func:`flexid.identify.streaming.fit_arx_stream` (ARX 4/4/1, default
chunk of 262144 rows). Goal: the fit takes at most 2 times one sequential read of the two
signals (same file, same chunk size, in a fresh process), with peak memory under 300 MB
(the process' max RSS and tracemalloc's peak are both stated).

``FLEXID_BENCH_STREAM_N`` sets N: default 1e6 (a CI-size run of a few seconds); ``make
bench`` runs the issue's 1e8 (two 800 MB signals; writing the file takes minutes), as does
``FLEXID_BENCH_STREAM_N=1e8 python benchmarks/bench_stream.py``. The file is
written to a temporary folder (``FLEXID_BENCH_STREAM_DIR``, default the system's) and
deleted afterwards. Each measurement runs in a fresh interpreter; the file is in the page
cache for all of them (it was just written), so the times are decompression, HDF5 and
the fit, not the disk.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
NA, NB, NK = 4, 4, 1
FS = 1000.0
DEN = np.real(np.poly([0.97 * np.exp(0.2j), 0.97 * np.exp(-0.2j), 0.9 * np.exp(0.9j), 0.9 * np.exp(-0.9j)]))
NUM = [0.0, 0.05, 0.03, -0.02, 0.01, 0.005]


def write_record(path: Path, n: int, block: int = 1 << 20) -> float:
    """Write the record block by block (bounded memory): an ARX(4,4,1) system driven by noise,
    equation noise of 0.01, a quantised torque and angle; returns the seconds taken."""
    import h5py
    from scipy import signal

    from flexid.data.io import FORMAT_VERSION, signal_storage

    t0 = time.perf_counter()
    rng = np.random.default_rng(0)
    zb, za = np.zeros(len(NUM) - 1), np.zeros(len(DEN) - 1)
    with h5py.File(path, "w") as f:
        f.attrs["flexid_format"] = FORMAT_VERSION
        f.attrs["source"] = "synthetic"
        g = f.create_group("experiments").create_group("run")
        g.attrs["kind"] = "random"
        g.attrs["sample_rate"] = FS
        ds = {}
        for name, units in (("torque", "N*m"), ("theta", "rad")):
            ds[name] = g.create_dataset(name, shape=(n,), dtype="f8", **signal_storage(n))
            ds[name].attrs["units"] = units
        for a in range(0, n, block):
            b = min(n, a + block)
            u = np.round(rng.standard_normal(b - a) * 1000) / 1000
            v, zb = signal.lfilter(NUM, [1.0], u, zi=zb)      # A y = B u + e: the ARX model, e white
            y, za = signal.lfilter([1.0], DEN, v + 0.01 * rng.standard_normal(b - a), zi=za)
            y = np.round(y * 1e6) / 1e6
            ds["torque"][a:b] = u
            ds["theta"][a:b] = y
    return time.perf_counter() - t0


_CHILD = r"""
import json, resource, sys, time, tracemalloc
mode, path, chunk = sys.argv[1], sys.argv[2], int(sys.argv[3])
import numpy as np, h5py
from flexid.identify.streaming import fit_arx_stream
from flexid.data.io import file_sha256
rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
out = {"rss_before": rss0}
tracemalloc.start()
t0, c0 = time.perf_counter(), time.process_time()
if mode == "read":
    s = 0.0
    with h5py.File(path, "r") as f:
        for name in ("torque", "theta"):
            d = f["experiments/run/" + name]
            for a in range(0, d.shape[0], chunk):
                s += float(d[a:a + chunk][-1])
    out["check"] = s
elif mode == "sha256":
    file_sha256(path)
else:
    r = fit_arx_stream(path, "run", input="torque", output="theta", na=%d, nb=%d, nk=%d, chunk_samples=chunk)
    out["values"] = [float(v) for v in r.values]
    out["passes"] = r.settings["streaming"]["passes_over_the_file"]
out["wall"], out["cpu"] = time.perf_counter() - t0, time.process_time() - c0
out["traced_peak"] = tracemalloc.get_traced_memory()[1]
tracemalloc.stop()
out["rss_max"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print(json.dumps(out))
""" % (NA, NB, NK)


def _child(mode: str, path: Path, chunk: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
           "MKL_NUM_THREADS": "1"}
    p = subprocess.run([sys.executable, "-c", _CHILD, mode, str(path), str(chunk)], capture_output=True, text=True,
                       env=env, check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def main() -> str:
    n = int(float(os.environ.get("FLEXID_BENCH_STREAM_N", "1e6")))
    chunk = 1 << 18
    load0 = os.getloadavg()
    tmp = Path(tempfile.mkdtemp(prefix="flexid-bench-stream-", dir=os.environ.get("FLEXID_BENCH_STREAM_DIR")))
    try:
        path = tmp / "record.h5"
        t_write = write_record(path, n)
        size = path.stat().st_size
        read1 = _child("read", path, chunk)
        fit = _child("fit", path, chunk)
        read2 = _child("read", path, chunk)
        sha = _child("sha256", path, chunk)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    load1 = os.getloadavg()
    t_read = min(read1["wall"], read2["wall"])
    c_read = min(read1["cpu"], read2["cpu"])
    truth = np.r_[DEN[1:], NUM[1:]]
    err = float(np.max(np.abs(np.asarray(fit["values"]) - truth)))
    mb = 1e6
    lines = [
        f"## Streaming ARX fit (issue 21.2, `benchmarks/bench_stream.py`): N = {n:.0e}",
        "",
        f"Two float64 signals of {8 * n / mb:.0f} MB each, written as flexid writes signals (chunks of 65536 "
        f"samples, shuffle, gzip; file {size / mb:.0f} MB, written in {t_write:.1f} s, not timed below); ARX "
        f"({NA},{NB},{NK}), `chunk_samples` = {chunk}. Each row a fresh process, BLAS on 1 thread; the file is in "
        f"the page cache (just written), so the times are decompression, HDF5 and the fit. Load average "
        f"{load0[0]:.1f} at the start, {load1[0]:.1f} at the end, on {os.cpu_count()} cores.",
        "",
        "| run | wall [s] | CPU [s] | / sequential read (wall) | / read (CPU) | max RSS [MB] (before the run) "
        "| tracemalloc peak [MB] |",
        "|---|---:|---:|---:|---:|---:|---:|",
        f"| one sequential read of the two signals (best of 2) | {t_read:.2f} | {c_read:.2f} | 1 | 1 | "
        f"{max(read1['rss_max'], read2['rss_max']) / mb:.0f} ({read1['rss_before'] / mb:.0f}) | "
        f"{read1['traced_peak'] / mb:.1f} |",
        f"| `fit_arx_stream` ({fit['passes']} passes over the file) | {fit['wall']:.2f} | {fit['cpu']:.2f} | "
        f"**{fit['wall'] / t_read:.2f}** | {fit['cpu'] / c_read:.2f} | **{fit['rss_max'] / mb:.0f}** "
        f"({fit['rss_before'] / mb:.0f}) | {fit['traced_peak'] / mb:.1f} |",
        f"| of which the provenance hash (SHA-256 of the file) | {sha['wall']:.2f} | {sha['cpu']:.2f} | "
        f"{sha['wall'] / t_read:.2f} | {sha['cpu'] / c_read:.2f} | | |",
        "",
        f"Goal: fit <= 2 x the read, peak memory < 300 MB. Largest parameter error against the generator: "
        f"{err:.1e}.",
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    print(main())
