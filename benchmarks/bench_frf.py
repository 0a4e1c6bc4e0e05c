"""Stepped-sine FRF extraction speed (issue 4): linear in the samples, near one BLAS pass.

1e7 samples over 100 segments (one input, one output; fs = 1 kHz, 1 ... 200 Hz, the
default settling check on) are reduced by :func:`flexid.identify.stepped_sine.measure_frf`
and timed against one ``numpy.dot`` pass over the same data (``np.dot(u, y)``: both
signals read once), in the same run. Target: ratio <= 3. Also reported: the time per
sample at 1e6 and 1e7 samples (linearity).

Run: ``.venv/bin/python benchmarks/bench_frf.py [N]``.
"""

from __future__ import annotations

import sys

import numpy as np

from flexid.data import Experiment, Segments, Signal
from flexid.identify.stepped_sine import measure_frf

from _timing import best

FS = 1000.0


def make(n: int, n_seg: int = 100, seed: int = 0) -> Experiment:
    freqs = np.geomspace(1.0, 200.0, n_seg)
    L = n // n_seg
    starts = np.arange(n_seg) * L
    k = np.arange(L)
    u = np.concatenate([np.sin(2 * np.pi * f * k / FS) for f in freqs])
    rng = np.random.default_rng(seed)
    y = np.concatenate([0.5 * np.sin(2 * np.pi * f * k / FS - 0.3) for f in freqs]) + 1e-3 * rng.standard_normal(u.size)
    return Experiment("bench", "stepped_sine", {"u": Signal("u", u, "N*m"), "y": Signal("y", y, "rad")},
                      sample_rate=FS, segments=Segments(freqs, starts, starts + L))


def main(n: int = 10_000_000) -> str:
    ex = make(n)
    u, y = ex["u"], ex["y"]
    measure_frf(ex, input="u", output="y")  # warm up
    t_frf = best(lambda: measure_frf(ex, input="u", output="y"), 9)[0]
    t_dot = best(lambda: np.dot(u, y), 15)[0]
    # the irreducible part: the same least-squares projections (8 columns for u, 6 for y),
    # with the projectors already built, as bare BLAS products over the same data
    from flexid.identify._linalg import blas_single_thread
    prods = []
    for f, s0, s1 in zip(ex.segments.frequency, ex.segments.start, ex.segments.stop):
        L = int(round(FS / f * max(1, np.ceil((s1 - s0) / (128 * FS / f)))))
        q = (s1 - s0) // L
        prods.append((u[s0:s0 + q * L].reshape(q, L), y[s0:s0 + q * L].reshape(q, L), np.ones((L, 8))))
    with blas_single_thread():
        t_prod = best(lambda: [(a @ w, b @ w[:, :6]) for a, b, w in prods], 5)[0]
        t_dot1 = best(lambda: np.dot(u, y), 15)[0]  # the dot pass with BLAS on one thread, as measure_frf runs
    small = make(n // 10)
    t_small = best(lambda: measure_frf(small, input="u", output="y"), 3)[0]
    r = measure_frf(ex, input="u", output="y")
    err = float(np.max(np.abs(r.response() / (0.5 * np.exp(-0.3j)) - 1)))
    lines = [
        "## Stepped-sine FRF extraction (benchmarks/bench_frf.py)",
        "",
        f"{n:.0e} samples (input + output), 100 segments, fs = {FS:g} Hz, default settling check.",
        "",
        "| quantity | value |",
        "|---|---|",
        f"| measure_frf | {t_frf * 1e3:.1f} ms |",
        f"| one numpy.dot pass over the same data (np.dot(u, y), numpy's default BLAS threads) | {t_dot * 1e3:.1f} ms |",
        f"| **ratio (target <= 3)** | **{t_frf / t_dot:.2f}** |",
        f"| the dot pass with BLAS on one thread (measure_frf pins BLAS to one) | {t_dot1 * 1e3:.1f} ms: "
        f"ratio {t_frf / t_dot1:.2f} |",
        f"| of which the bare projection products (same data, projectors given) | {t_prod * 1e3:.1f} ms "
        f"= {t_prod / t_dot:.2f} x the dot pass |",
        f"| time per sample at {n // 10:.0e} / {n:.0e} samples | {t_small / (n // 10) * 1e9:.2f} / {t_frf / n * 1e9:.2f} ns |",
        f"| max relative FRF error (true H = 0.5 exp(-0.3 j)) | {err:.1e} |",
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    print(main(int(float(sys.argv[1])) if len(sys.argv) > 1 else 10_000_000))
