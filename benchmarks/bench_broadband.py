"""Broadband FRF speed (issue 16): the LPM and Welch H1 against one ``scipy.signal.csd`` pass.

A 1e6-sample noise record through a second-order system (output noise) is reduced by
:func:`flexid.signals.frf.lpm_frf` (degree 2, 9-line windows: every DFT line of the
record) and :func:`flexid.signals.frf.welch_frf` (H1 with coherence and variance, Hann,
half overlap), and timed against ``scipy.signal.csd(u, y)`` over the same data with the
same segment length as the Welch estimate, in the same run (best of several, CPU time:
``time.process_time``, which the other engineers' jobs on a shared machine disturb less
than wall time; none of the three uses threads here; wall-time ratios are printed too).
Targets: LPM <= 10 x csd, Welch <= 1.5 x csd. Also reported against csd with 1024-sample
segments (a cheaper baseline: shorter FFTs).

Run: ``.venv/bin/python benchmarks/bench_broadband.py``.
"""

from __future__ import annotations

import os
import time

import numpy as np
import scipy.signal as ss

from flexid.signals.frf import lpm_frf, welch_frf

from _timing import best
from run import machine


def main(n: int = 1_000_000) -> str:
    rng = np.random.default_rng(0)
    u = rng.standard_normal(n)
    y = ss.lfilter([0.02, 0.01], [1.0, -1.9, 0.95], u) + 0.05 * rng.standard_normal(n)
    w = welch_frf(u, y, 1000.0)                                    # warm up; default segment length
    nper = int(round(1000.0 / (w.freq_hz[1] - w.freq_hz[0])))
    lpm_frf(u[:100_000], y[:100_000], 1000.0)
    cpu = time.process_time
    t_csd = best(lambda: ss.csd(u, y, fs=1000.0, nperseg=nper), 7, clock=cpu)[0]
    t_csd1k = best(lambda: ss.csd(u, y, fs=1000.0, nperseg=1024), 7, clock=cpu)[0]
    t_welch = best(lambda: welch_frf(u, y, 1000.0), 7, clock=cpu)[0]
    t_lpm = best(lambda: lpm_frf(u, y, 1000.0), 3, clock=cpu)[0]
    w_csd = best(lambda: ss.csd(u, y, fs=1000.0, nperseg=nper), 5)[0]
    w_welch = best(lambda: welch_frf(u, y, 1000.0), 5)[0]
    w_lpm = best(lambda: lpm_frf(u, y, 1000.0), 3)[0]
    load = os.getloadavg()[0]
    lines = [
        "## Broadband FRF (benchmarks/bench_broadband.py)",
        "",
        f"Machine: {machine()}.",
        "",
        f"N = {n:.0e} samples, one input, one output. Baseline: `scipy.signal.csd(u, y)` with the Welch "
        f"segment length ({nper} samples), {t_csd * 1e3:.0f} ms CPU in this run. CPU-time ratios; "
        f"wall-time ratios in brackets (load average {load:.1f} on {os.cpu_count()} cores).",
        "",
        "| estimator | time / csd pass | target |",
        "|---|---|---|",
        f"| Welch H1 with coherence and variance (`welch_frf`) | {t_welch / t_csd:.2f} ({w_welch / w_csd:.2f}) | <= 1.5 |",
        f"| local polynomial method, R = 2, 9-line windows, {n // 2 - 1} lines (`lpm_frf`) | "
        f"{t_lpm / t_csd:.2f} ({w_lpm / w_csd:.2f}) | <= 10 |",
        f"| LPM against csd with 1024-sample segments ({t_csd1k * 1e3:.0f} ms) | {t_lpm / t_csd1k:.2f} | - |",
        "",
    ]
    text = "\n".join(lines)
    print(text)
    return text


if __name__ == "__main__":
    main()
