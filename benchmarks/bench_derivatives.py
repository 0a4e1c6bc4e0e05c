"""Kalman-smoother derivatives (issue 18) against the filtered differentiation, 1e6 samples.

One quantised encoder signal (2^20 counts/rev, 0.5 count of extra noise) at 1 kHz:
a slow swing, a 5 Hz and a 23 Hz component. ``derivatives(..., method="kalman")``
(maximum likelihood of the noise PSD on a 1e4-sample segment, time-varying filterpy
recursions at the ends, the vectorised steady-state smoother in between) against
``derivatives(..., method="filtered", cutoff_hz=50)`` (two zero-phase Butterworth
passes + central differences). Target: ratio <= 3. CPU time, best of 5.
"""

from __future__ import annotations

import time

import numpy as np
from _timing import best

from flexid.signals.derivatives import derivatives


def main() -> None:
    rng = np.random.default_rng(0)
    fs, n = 1000.0, 10 ** 6
    t = np.arange(n) / fs
    res = 2 * np.pi / 2 ** 20
    p = 0.5 * np.sin(2 * np.pi * 0.5 * t) + 0.02 * np.sin(2 * np.pi * 5 * t) + 0.001 * np.sin(2 * np.pi * 23 * t)
    y = np.round((p + rng.normal(0, 0.5 * res, n)) / res) * res
    derivatives(y[:2000], fs, method="kalman", resolution=res)  # imports (filterpy) outside the timing
    t_f, _ = best(lambda: derivatives(y, fs, method="filtered", cutoff_hz=50.0), clock=time.process_time)
    t_k, D = best(lambda: derivatives(y, fs, method="kalman", resolution=res), clock=time.process_time)
    t_q, _ = best(lambda: derivatives(y, fs, method="kalman", resolution=res, q=float(D.details.q[0])),
                  clock=time.process_time)
    print("## Kalman-smoother derivatives (issue 18): 1e6 samples of one signal\n")
    print("Quantised encoder signal (2^20 counts/rev + 0.5 count noise) at 1 kHz; CPU time, best of 5. "
          "`kalman` includes the maximum-likelihood search of the noise PSD (1e4-sample segment); "
          "`kalman, q given` is the smoother alone.\n")
    print("| method | time [ms] | / filtered |")
    print("|---|---:|---:|")
    print(f"| filtered (cutoff 50 Hz) | {1e3 * t_f:.0f} | 1 |")
    print(f"| kalman (ML of q) | {1e3 * t_k:.0f} | **{t_k / t_f:.2f}** (target <= 3) |")
    print(f"| kalman, q given | {1e3 * t_q:.0f} | {t_q / t_f:.2f} |")
    print(f"\nML estimate: q = {D.details.q[0]:.3g} rad^2/s^7, bandwidth {D.details.bandwidth_hz[0]:.1f} Hz.\n")


if __name__ == "__main__":
    main()
