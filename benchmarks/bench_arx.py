"""ARX speed benchmark (issue 3): ratios measured in one run, printed as a markdown section.

* N = 1e6 samples, na = nb = 4, nk = 1: ``fit_arx`` (without the diagnostics pass, and
  with it) against building the regressor matrix + ``numpy.linalg.lstsq``; parameters
  compared with lstsq's;
* the same on noise-free data (regressor condition number >= 1e5);
* peak memory of the fit (tracemalloc) over the size of the input signals;
* SIPPY's ARX (``sippy_unipi`` / ``sippy``) and sysidentpy, when importable (they are not
  flexid dependencies).

Run: ``.venv/bin/python benchmarks/bench_arx.py [N]``.
"""

from __future__ import annotations

import sys
import time
import tracemalloc
import warnings

import numpy as np
from scipy import signal as ss

from flexid.data import Experiment, Signal
from flexid.errors import FlexidWarning
from flexid.identify import build_arx_regressor, fit_arx

from _timing import best

FS = 1000.0
NA = NB = 4
NK = 1


def _pair(f: float, z: float) -> np.ndarray:
    w = 2 * np.pi * f
    p = np.exp((-z * w + 1j * w * np.sqrt(1 - z * z)) / FS)
    return np.real(np.poly([p, np.conj(p)]))


DEN = np.convolve(_pair(3.0, 0.02), _pair(10.0, 0.03))  # modes 330x and 100x below fs: cond(Phi) ~ 3e5
NUM = np.array([0.0, 1e-3, 2e-3, -1e-3, 0.5e-3, 0.2e-3])


def data(n: int, noise: bool, seed: int = 0) -> Experiment:
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    y = ss.lfilter(NUM, DEN, u)
    if noise:
        y = y + 0.01 * np.std(y) * rng.standard_normal(n)
    return Experiment("bench", "random", [Signal("u", u, "V"), Signal("y", y, "rad")], FS)


def reference(e: Experiment):
    phi, t = build_arx_regressor(e["y"], e["u"], na=NA, nb=NB, nk=NK)
    return np.linalg.lstsq(phi, t, rcond=None)[0]


def fit(e: Experiment, diagnostics: bool = False):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlexidWarning)
        return fit_arx(e, input="u", output="y", na=NA, nb=NB, nk=NK, diagnostics=diagnostics)


def case(e: Experiment, label: str) -> list[str]:
    t_ref, th_ref = best(lambda: reference(e), 3)
    t_fit, r = best(lambda: fit(e), 7)
    t_full, _ = best(lambda: fit(e, True), 2)  # best of 2: the first call also imports scipy.stats
    rel = float(np.linalg.norm(r.values - th_ref) / np.linalg.norm(th_ref))
    rel_max = float(np.max(np.abs(r.values - th_ref) / np.abs(th_ref)))
    phi, _ = build_arx_regressor(e["y"][:200000], e["u"][:200000], na=NA, nb=NB, nk=NK)
    cond = float(np.linalg.cond(phi))
    return [f"| {label} | {cond:.3g} | {t_ref * 1e3:.0f} | {t_fit * 1e3:.1f} | **{t_fit / t_ref:.3f}** | "
            f"{t_full / t_ref:.2f} | {rel:.1e} | {rel_max:.1e} | {r.diagnostics['solver_path']} |"]


def memory(e: Experiment) -> float:
    fit(e)
    tracemalloc.start()
    tracemalloc.reset_peak()
    fit(e)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / (e["u"].nbytes + e["y"].nbytes)


def others(e: Experiment, t_ref: float) -> list[str]:
    rows = []
    y, u = np.asarray(e["y"]), np.asarray(e["u"])
    sippy = None
    for mod in ("sippy_unipi", "sippy"):
        try:
            sippy = __import__(mod)
            break
        except Exception:  # noqa: BLE001 - optional, any import failure means "not available"
            continue
    if sippy is None:
        rows.append("| SIPPY ARX | not installed | | |")
    else:
        try:
            t0 = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                sippy.system_identification(y, u, "ARX", ARX_orders=[NA, NB + 1, NK], tsample=1 / FS)
            dt_ = time.perf_counter() - t0
            rows.append(f"| SIPPY ARX ({sippy.__name__}) | {dt_ * 1e3:.0f} | {dt_ / t_ref:.2f} | |")
        except Exception as ex:  # noqa: BLE001
            rows.append(f"| SIPPY ARX ({sippy.__name__}) | failed: {type(ex).__name__}: {str(ex)[:80]} | | |")
    try:
        from sysidentpy.model_structure_selection import FROLS
        from sysidentpy.basis_function import Polynomial
        from sysidentpy.parameter_estimation import LeastSquares
        try:
            model = FROLS(order_selection=False, n_terms=NA + NB + 1, ylag=NA, xlag=NK + NB,
                          estimator=LeastSquares(), basis_function=Polynomial(degree=1))
        except TypeError:
            model = FROLS(order_selection=False, n_terms=NA + NB + 1, ylag=NA, xlag=NK + NB,
                          basis_function=Polynomial(degree=1))
        t0 = time.perf_counter()
        model.fit(X=u.reshape(-1, 1), y=y.reshape(-1, 1))
        dt_ = time.perf_counter() - t0
        rows.append(f"| sysidentpy FROLS (linear ARX, {NA + NB + 1} terms) | {dt_ * 1e3:.0f} | {dt_ / t_ref:.2f} | |")
    except ImportError:
        rows.append("| sysidentpy | not installed | | |")
    except Exception as ex:  # noqa: BLE001
        rows.append(f"| sysidentpy | failed: {type(ex).__name__}: {str(ex)[:80]} | | |")
    return rows


_RSS_CHILD = r"""
import resource, sys, warnings
import numpy as np
from scipy import signal as ss
from flexid.data import Experiment, Signal
from flexid.identify import fit_arx
N = int(float(sys.argv[1]))
rng = np.random.default_rng(0)
u = rng.standard_normal(N)
y = ss.lfilter([0, 0.1, 0.05, 0.02, 0.01], [1, -1.5, 0.7, -0.1, 0.02], u) + 0.01 * rng.standard_normal(N)
e = Experiment("e", "random", [Signal("u", u, "N*m"), Signal("y", y, "rad")], 1000.0)
del u, y
def rss():
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS"):
            return int(line.split()[1]) * 1024
before = rss()
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    fit_arx(e, input="u", output="y", na=4, nb=4, nk=1)
print(before, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)
"""


def peak_rss(n: int) -> tuple[float, float, float]:
    """Max RSS of a fresh process running ``fit_arx`` (with diagnostics) on ``n`` samples:
    (RSS before the fit, peak RSS, input size) [bytes]. The process' own high-water mark,
    which tracemalloc misses (it sees Python allocations only)."""
    import subprocess

    out = subprocess.run([sys.executable, "-c", _RSS_CHILD, str(n)], capture_output=True, text=True, check=True)
    before, peak = (float(x) for x in out.stdout.split())
    return before, peak, 2 * n * 8.0


def main(argv: list[str] | None = None) -> str:
    argv = sys.argv[1:] if argv is None else argv
    n = int(float(argv[0])) if argv else 10**6
    noisy = data(n, True)
    clean = data(n, False)
    out = [f"## ARX (issue 3): N = {n:g}, na = nb = {NA}, nk = {NK}", "",
           "Reference = build the regressor matrix + `numpy.linalg.lstsq`. `fit` = `fit_arx(..., diagnostics=False)`"
           " (parameters, covariance, poles/zeros with stderr, gains); `fit+diag` adds residual tests, NRMSE, "
           "Welch check and warnings.", "",
           "| data | cond(Phi) | reference [ms] | fit [ms] | fit / ref | fit+diag / ref | rel. diff vs lstsq "
           "(norm) | max rel. diff (per param) | path |",
           "|---|---|---|---|---|---|---|---|---|"]
    out += case(noisy, "1 % output noise")
    out += case(clean, "noise free")
    out += ["", f"Peak traced memory of `fit_arx` / size of u and y: **{memory(noisy):.2f}** "
            f"(inputs {2 * n * 8 / 1e6:.0f} MB)", ""]
    b, pk, inp = peak_rss(10**7)
    out += [f"Max RSS of a process fitting 1e7 samples (with diagnostics): {pk / 1e6:.0f} MB; RSS before the fit "
            f"{b / 1e6:.0f} MB (libraries and the experiment); the fit adds **{(pk - b) / inp:.2f}** times the "
            f"input signals ({inp / 1e6:.0f} MB); peak / input = {pk / inp:.2f} (target <= 3 for the increase).", ""]
    t_ref, _ = best(lambda: reference(noisy), 2)
    out += ["| other tool (same noisy data) | time [ms] | / reference | |", "|---|---|---|---|"]
    out += others(noisy, t_ref)
    text = "\n".join(out)
    print(text)
    return text


if __name__ == "__main__":
    main()
