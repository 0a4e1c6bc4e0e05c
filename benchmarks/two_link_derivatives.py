"""Table 8.1 from the embedded two-link dataset at 100 and 400 Hz, four derivative estimators.

The built-in ``two-link`` template (``flexid regress``) bound to the experiments at each
sample rate with every stage's ``processing.derivative`` replaced
(``template(..., fs=, derivative=)``, the rest of the template kept: prefilter, ZOH
alignment, stiction rule): eq. 8.4 (``gear5``), central differences, filtered
differentiation (``filtered``, cut-off 0.2 fs: 20 Hz at 100 Hz, 80 Hz at 400 Hz) and the
Kalman smoother (``kalman``, the template's own at 100 Hz). Prints a
markdown table of each Table 8.1 parameter's error against the recording's ``/truth``
[%] (docs/methods.md and reports/two_link_81.toml quote it). Measured, not a test::

    PYTHONPATH=. python benchmarks/two_link_derivatives.py [--data datasets/two_link.h5] [--toml]

``--toml`` prints the same numbers as ``[[report.published]]`` "for information" rows.
"""

from __future__ import annotations

import argparse
import warnings

from flexid.data import read
from flexid.errors import FlexidWarning
from flexid.identify.regression import run_job
from flexid.identify.regression.templates import template
from flexid.simulate.datasets import dataset_path

PARAMS = ("Im1", "Cm1", "Fm1", "Cm2", "Fm2", "Kj1", "A1", "A2", "Ac")
METHODS = (("gear5", "Gear eq. 8.4"), ("central", "central differences"),
           ("filtered", "filtered differentiation (0.2 fs)"), ("kalman", "Kalman smoother"))
RATES = (100.0, 400.0)


def errors(rec, fs: float, derivative: str | None) -> dict[str, float]:
    """Error of each Table 8.1 parameter [%] with every stage's derivative replaced (None:
    the template's own choice)."""
    job = template("two-link", rec, fs=fs, derivative=derivative)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlexidWarning)
        res = run_job(job, rec)
    return {n: (res[n] / rec.truth[n].value - 1.0) * 100.0 for n in PARAMS}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(dataset_path("two_link")))
    ap.add_argument("--toml", action="store_true")
    a = ap.parse_args()
    rec = read(a.data)
    table = {(fs, m): errors(rec, fs, m) for fs in RATES for m, _ in METHODS}
    table[(100.0, None)] = errors(rec, 100.0, None)
    print("| fs [Hz] | derivative | " + " | ".join(PARAMS) + " | max abs |")
    print("|---|---|" + "---:|" * (len(PARAMS) + 1))
    for (fs, m), e in table.items():
        label = ("the template: Kalman smoother, central differences on the run-downs" if m is None
                 else dict(METHODS)[m] + (" (the template)" if m == "central" and fs >= 150 else ""))
        print(f"| {fs:g} | {label} | " + " | ".join(f"{e[n]:+.2f}" for n in PARAMS)
              + f" | {max(abs(v) for v in e.values()):.2f} |")
    if a.toml:
        for (fs, m), e in table.items():
            print(f"\n# {fs:g} Hz, {dict(METHODS).get(m, 'the template')}: " + ", ".join(f"{n} {e[n]:+.2f} %" for n in PARAMS))


if __name__ == "__main__":
    main()
