"""Staged-regression speed benchmark (issue 5): one ratio, measured in one run, as markdown.

N = 1e6 samples of the two-link model (the embedded 400 Hz noise record at pose 0,
tiled): building the regressor of eq. 8.2 + 8.3 and solving the ``links`` stage
(unknowns A1, A2, Ac; Kj1, Cm2, Fm2 known) with :func:`run_stage`, against the
prefilter and derivative passes alone (zero-phase 2nd-order Butterworth over the five
recorded signals, velocity and acceleration of the three position signals), the work
any regressor pipeline has to do. Target: ratio <= 3.

Times are the best CPU (process) time of 7 runs with single-threaded BLAS, so that a
loaded, shared machine does not distort the ratio (wall-clock ratios under load ranged
from 2.8 to 5.3 in the same session).

Run: ``.venv/bin/python benchmarks/bench_regress.py [N]``.
"""

from __future__ import annotations

import os

# single-threaded BLAS: CPU times then measure work, not idle spinning of BLAS threads
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from flexid.data import Experiment, Recording, Signal, read  # noqa: E402
from flexid.identify.regression import Processing, Selection, StageConfig, run_stage  # noqa: E402
from flexid.signals import butterworth, derivatives  # noqa: E402
from flexid.simulate.datasets import dataset_path  # noqa: E402

from _timing import best  # noqa: E402


def _big(n: int) -> Recording:
    rec = read(dataset_path("two_link"))
    e = rec["noise_pose0_400"]
    reps = int(np.ceil(n / e.n_samples))
    sigs = [Signal(s.name, np.tile(s.values, reps)[:n], s.units, s.quantity, s.axis, s.resolution, s.role)
            for s in e.signals.values()]
    big = Experiment("big", "random", sigs, e.sample_rate, e.pose)
    return Recording([big], setup=rec.setup, nominal=dict(rec.nominal))


def main(n: int = 1_000_000) -> str:
    rec = _big(n)
    e = rec["big"]
    pr = Processing(derivative="central", prefilter_cutoff_hz=20.0)
    stage = StageConfig("links", ("8.2", "8.3"), ("A1", "A2", "Ac"), Selection(names=("big",)),
                        known=("Kj1", "Cm2", "Fm2"), estimator="ols", repeat=False, processing=pr)
    known = {"Kj1": (1223.0, 1.0), "Cm2": (0.4, 0.001), "Fm2": (1.37, 0.001)}
    filt = butterworth(2, 20.0, e.sample_rate)

    def passes() -> None:
        X = np.vstack([e[k] for k in ("theta_m1", "q_j1", "theta_l2", "torque1", "torque2")])
        Y = filt.apply(X, zero_phase=True, axis=-1)
        pos = np.vstack([Y[0], Y[0] + Y[1], Y[2]])
        derivatives(pos, e.sample_rate, method="central")

    def full() -> None:
        run_stage(stage, rec, model="two-link-flexible-joint", known=known)

    import dataclasses

    stage_sig = dataclasses.replace(stage, processing=dataclasses.replace(pr, filter_on="signals"))

    def full_sig() -> None:
        run_stage(stage_sig, rec, model="two-link-flexible-joint", known=known)

    full()  # warm-up (imports, model registry)
    t_pass = best(passes, 7, clock=time.process_time)[0]
    t_full = best(full, 7, clock=time.process_time)[0]
    t_sig = best(full_sig, 7, clock=time.process_time)[0]
    ratio = t_full / t_pass
    lines = [
        "## Staged regression (issue 5): regressor + one stage vs prefilter + derivatives",
        "",
        f"N = {n:.0e} samples, two-link eq. 8.2 + 8.3, unknowns A1, A2, Ac (Kj1, Cm2, Fm2 known), "
        f"prefilter 2nd order 20 Hz zero phase, central differences, columns filtered in parallel.",
        "",
        "| step | CPU time [s] |",
        "|---|---|",
        f"| prefilter (5 signals) + derivatives (3 positions) | {t_pass:.3f} |",
        f"| build regressor + solve one stage (`run_stage`) | {t_full:.3f} |",
        f"| **ratio** (target <= 3) | **{ratio:.2f}** |",
        f"| same with `filter_on = \"signals\"` (prefilter the 5 signals, thesis 8.3) | {t_sig:.3f} "
        f"(ratio {t_sig / t_pass:.2f}) |",
        "",
        "The default parallel filtering of the assembled equation filters every non-zero column and the "
        "right-hand side (9 rows for eq. 8.2 + 8.3) instead of the 5 recorded signals; it is the one that "
        "stays exact for the sgn() and product columns. (The tiled record has jumps at the joins, so its "
        "estimates are meaningless; only the timing counts.)",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    print(main(int(float(sys.argv[1])) if len(sys.argv) > 1 else 1_000_000))
