"""Subspace identification benchmark (issue 17): N = 1e5, order 6, 2 inputs, 3 outputs.

Data: a lightly damped 3-mode structure (3, 7.5, 13 Hz; damping 0.02, 0.015, 0.03) at
100 Hz, ZOH-exact, 40 dB output noise. Ratios in one run against a plain numpy/scipy
baseline of the same subspace step (MOESP): the full block Hankel matrix built in memory,
``scipy.linalg.qr`` of its transpose, ``numpy.linalg.svd`` and A, C from shift
invariance, then B, D by a dense least-squares regression whose columns are
``scipy.signal.dlsim`` responses.

Second comparison (issue 17's goal: flexid at least as accurate and >= 10 times faster):
SIPPY's N4SID (``sippy_unipi.system_identification(y, u, "N4SID", SS_f=10,
SS_fixed_order=6)``, the same horizon and order) against ``fit_subspace(weighting="n4sid")``
on the same data, with the largest relative errors of the frequencies and dampings. SIPPY
is not a flexid dependency (install it with ``pip install sippy_unipi``); without it that
part is skipped and the section says so.

Run: ``.venv/bin/python benchmarks/bench_ss.py [N]``.
"""

from __future__ import annotations

import os

# single-threaded BLAS: CPU times then measure work, not idle spinning of BLAS threads
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402
import scipy.linalg as sla  # noqa: E402
from scipy import signal  # noqa: E402

from flexid.data import Experiment  # noqa: E402
from flexid.errors import FlexidWarning  # noqa: E402
from flexid.identify.subspace import fit_subspace  # noqa: E402

from _timing import best  # noqa: E402

FS = 100.0
F = np.array([3.0, 7.5, 13.0])
Z = np.array([0.02, 0.015, 0.03])
ORDER, HORIZON = 6, 10


def plant():
    w = 2 * np.pi * F
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-np.diag(w ** 2), -np.diag(2 * Z * w)]])
    B = np.vstack([np.zeros((3, 2)), [[1.0, 0.3], [0.5, -1.0], [-0.6, 0.8]]])
    C = np.hstack([[[1.0, 0.8, 0.4], [0.7, -0.5, -0.9], [0.3, -0.9, 0.8]], np.zeros((3, 3))])
    return signal.cont2discrete((A, B, C, np.zeros((3, 2))), 1 / FS, method="zoh")[:4]


def data(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    Ad, Bd, Cd, Dd = plant()
    u = rng.standard_normal((n, 2))
    _, y, _ = signal.dlsim((Ad, Bd, Cd, Dd, 1 / FS), u)
    y = y + 0.01 * y.std(0) * rng.standard_normal(y.shape)
    return u, y


def baseline(u: np.ndarray, y: np.ndarray, n: int = ORDER, i: int = HORIZON):
    """Textbook PO-MOESP with dense matrices, then B, D by regression on dlsim responses."""
    N, m = u.shape
    p = y.shape[1]
    j = N - 2 * i + 1
    hank = lambda x, s: np.vstack([x[s + k: s + k + j].T for k in range(i)])  # noqa: E731
    H = np.vstack([hank(u, i), hank(u, 0), hank(y, 0), hank(y, i)])
    R = sla.qr(H.T, mode="economic")[1]
    L = R.T
    r1, r2 = i * m, i * (m + p)
    U, s, _ = np.linalg.svd(L[r1 + r2:, r1:r1 + r2])
    G = U[:, :n] * np.sqrt(s[:n])
    A = np.linalg.lstsq(G[:-p], G[p:], rcond=None)[0]
    C = G[:p]
    cols = []
    for jj in range(m):
        for k in range(n):
            Bk = np.zeros((n, m))
            Bk[k, jj] = 1.0
            cols.append(signal.dlsim((A, Bk, C, np.zeros((p, m)), 1.0), u)[1])
    Phi = np.stack(cols, axis=-1).reshape(N * p, -1)
    b = np.linalg.lstsq(Phi, y.reshape(-1), rcond=None)[0]
    return A, C, b


def modal_err(A: np.ndarray) -> tuple[float, float]:
    """Largest relative errors of the natural frequencies and of the dampings of a discrete ``A``."""
    lam = np.linalg.eigvals(A)
    s = np.log(lam[lam.imag > 0].astype(complex)) * FS
    s = s[np.argsort(np.abs(s))]
    if s.size != 3:
        return float("nan"), float("nan")
    f, z = np.abs(s) / (2 * np.pi), -s.real / np.abs(s)
    return float(np.max(np.abs(f / F - 1))), float(np.max(np.abs(z / Z - 1)))


def freq_err(A: np.ndarray) -> float:
    return modal_err(A)[0]


def machine() -> str:
    """Load average and library versions, for the record."""
    import scipy
    from importlib.metadata import PackageNotFoundError, version

    vs = [f"numpy {np.__version__}", f"scipy {scipy.__version__}"]
    for pkg in ("control", "sippy_unipi", "casadi"):
        try:
            vs.append(f"{pkg} {version(pkg)}")
        except PackageNotFoundError:
            pass
    la = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return (f"load average {la[0]:.1f} / {la[1]:.1f} / {la[2]:.1f} (1 / 5 / 15 min) on {os.cpu_count()} cores; "
            + ", ".join(vs))


def sippy_section(e: Experiment, u: np.ndarray, y: np.ndarray, names: list[str]) -> list[str]:
    """flexid N4SID vs SIPPY N4SID: accuracy and CPU time (skipped when SIPPY is not installed)."""
    try:
        import sippy_unipi
        from importlib.metadata import version
    except ImportError:
        return ["SIPPY N4SID: skipped, `sippy_unipi` is not installed (not a flexid dependency; "
                "`pip install sippy_unipi` to include it).", ""]

    def fx():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FlexidWarning)
            return fit_subspace(e, input=names[:2], output=names[2:], order=ORDER, horizon=HORIZON,
                                weighting="n4sid", orders=[ORDER])

    def sp():
        return sippy_unipi.system_identification(y.T, u.T, "N4SID", SS_f=HORIZON, SS_fixed_order=ORDER,
                                                 tsample=1 / FS)

    t_sp, ms = best(sp, repeat=2, clock=time.process_time)
    t_fx, r = best(fx, repeat=2, clock=time.process_time)
    ef, ez = modal_err(r.ss.A)
    sf, sz = modal_err(np.asarray(ms.A))
    return [f"SIPPY {version('sippy_unipi')} N4SID against `fit_subspace(weighting=\"n4sid\")`, same data, horizon "
            f"{HORIZON} (SIPPY's `SS_f`), order {ORDER}; CPU time, best of 2 each. SIPPY (`OLSims`) returns A, B, C, "
            "D from one regression on the estimated states and K from a Riccati equation of its residual "
            "covariances. `fit_subspace` (nothing switched off) returns A, C by shift invariance, B and one x0 "
            "by output-error least squares, K and the noise covariance by Durbin's two stages, the modal form, "
            "the singular-value and stabilisation tables, the simulation and 1-step prediction fits and the "
            "residual tests.", "",
            "| | CPU time [s] | max rel. frequency error | max rel. damping error |", "|---|---:|---:|---:|",
            f"| SIPPY N4SID | {t_sp:.2f} | {sf:.1e} | {sz:.1e} |",
            f"| fit_subspace (n4sid) | {t_fx:.2f} | {ef:.1e} | {ez:.1e} |", "",
            f"SIPPY / flexid CPU time: **{t_sp / t_fx:.1f}** (goal >= 10). flexid's errors / SIPPY's: "
            f"frequency {ef / sf:.2f}, damping {ez / sz:.2f} (goal <= 1).", ""]


def main(n: int = 100_000) -> str:
    u, y = data(n)
    names = ["u1", "u2", "y1", "y2", "y3"]
    e = Experiment.from_arrays(dict(zip(names, np.hstack([u, y]).T)), units={k: "1" for k in names},
                               sample_rate=FS, name="bench")

    def fit():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FlexidWarning)
            return fit_subspace(e, input=names[:2], output=names[2:], order=ORDER, horizon=HORIZON,
                                weighting="moesp", orders=[ORDER])

    t_base, (A0, _, _) = best(lambda: baseline(u, y), repeat=2, clock=time.process_time)
    t_fit, r = best(fit, repeat=2, clock=time.process_time)
    out = [f"## Subspace identification (issue 17): N = {n:.0e}, order {ORDER}, 2 inputs, 3 outputs, horizon "
           f"{HORIZON}", "",
           "Baseline = textbook PO-MOESP with dense matrices (full block Hankel matrix, `scipy.linalg.qr`, "
           "`numpy.linalg.svd`) and B by least squares on `scipy.signal.dlsim` responses. `fit_subspace` = "
           "Hankel Gram from lagged products and Cholesky LQ, SVD, A, C, B, x0, K (Durbin), modal form, "
           "stabilisation table, simulation and prediction fits, residual tests. CPU time with single-threaded "
           f"BLAS, best of 2; {machine()}.", "",
           "| | CPU time [s] | / baseline | max rel. frequency error |", "|---|---:|---:|---:|",
           f"| baseline | {t_base:.2f} | 1 | {freq_err(A0):.1e} |",
           f"| fit_subspace (moesp) | {t_fit:.2f} | **{t_fit / t_base:.3f}** | "
           f"{max(abs(m.freq_hz / f - 1) for m, f in zip(r.poles, F)):.1e} |", "",
           ] + sippy_section(e, u, y, names)
    text = "\n".join(out)
    print(text)
    return text


if __name__ == "__main__":
    main(int(float(sys.argv[1])) if len(sys.argv) > 1 else 100_000)
