"""ARX least squares on a recording read from HDF5 in chunks (issue 21, item 2, first part).

A record longer than memory cannot be given to :func:`flexid.identify.arx.fit_arx`, which
holds the signals. The least-squares estimate needs only the sufficient statistics of the
regressor: the Gram matrix ``Phi^T Phi`` [p x p], ``Phi^T y`` [p] and, for the residual
variance, the sums of one refinement pass. :func:`fit_arx_stream` reads the input and
output in chunks of ``chunk_samples`` (each chunk overlapping the previous one by the
``k0 = max(na, nk + nb)`` samples its first rows look back on, so that the rows are exactly
those of the in-memory fit), accumulates them, solves the normal equations after
equilibration and refines the solution with further passes over the file, as
``fit_arx``'s Gram path does. Memory is ``O(chunk_samples * p)``, whatever the length of the
record; the result equals the in-memory one to about 1e-12 relative on a well-conditioned
regressor (the test asks 1e-10).

It covers the plain LS path: one experiment, no prefilter, no fixed coefficients, no
diagnostics (they need the whole residual). A regressor whose equilibrated condition
number is too large for the normal equations is refused with the advice to fit in memory.
"""

from __future__ import annotations

import os

import numpy as np

from flexid.data.io import file_sha256, open_h5, read_attr
from flexid.errors import DataFormatError, IdentificationError, NotFoundError, check_int
from flexid.identify._linalg import solve_scaled_spd
from flexid.identify.arx import ArxResult, _first_row, _modes_with_stderr, build_arx_regressor
from flexid.lti import TransferFunction
from flexid.results import InputRef

__all__ = ["fit_arx_stream"]

_EPS = np.finfo(float).eps


def _chunks(du, dy, k0: int, n: int, chunk: int, orders: dict):
    """(phi, target) of each chunk of rows ``k0 .. n-1``, reading samples ``start - k0 .. stop``."""
    for start in range(k0, n, chunk):
        stop = min(start + chunk, n)
        y = np.asarray(dy[start - k0: stop], dtype=float)
        u = np.asarray(du[start - k0: stop], dtype=float)
        yield build_arx_regressor(y, u, **orders)


def fit_arx_stream(path: str | os.PathLike, experiment: str, *, input: str, output: str, na: int, nb: int,
                   nk: int = 1, chunk_samples: int = 1 << 18, max_refinements: int = 4,
                   name: str = "arx") -> ArxResult:
    """Least-squares ARX fit of one experiment of an HDF5 recording, read in chunks.

    Parameters
    ----------
    path : str or path-like
        A flexid recording (``/experiments/<name>/<signal>`` datasets).
    experiment : str
        The experiment to fit.
    input, output : str
        Signal names of ``u`` and ``y``.
    na, nb, nk : int
        Orders and delay as :func:`flexid.identify.arx.fit_arx`.
    chunk_samples : int
        Rows per chunk (memory is about ``8 * chunk_samples * (na + nb + 3)`` bytes).
    max_refinements : int
        Most refinement passes over the file (stops when the step is below 1e-13 of
        the solution).

    Returns
    -------
    ArxResult
        Parameters ``a1..a_na, b0..b_nb`` with covariance ``sigma^2 (Phi^T Phi)^-1``,
        model, poles and zeros with standard errors; ``settings["streaming"]`` the chunk
        size and the passes made.

    Raises
    ------
    NotFoundError, DataFormatError
        A missing experiment or signal, or signals of unequal length.
    IdentificationError
        Too few samples, or a regressor too badly conditioned for the normal equations.
    """
    na, nb, nk = check_int("arx", "na", na), check_int("arx", "nb", nb), check_int("arx", "nk", nk)
    chunk = check_int("arx", "chunk_samples", chunk_samples, 1)
    p = na + nb + 1
    k0 = _first_row(na, nb, nk)
    src = str(path)
    with open_h5(src, "a recording") as f:
        exps = f.get("experiments")
        if exps is None or experiment not in exps:
            have = ", ".join(exps) if exps is not None else "none"
            raise NotFoundError(f"{src}: no experiment '{experiment}' (has: {have})")
        g = exps[experiment]
        for s in (input, output):
            if s not in g:
                raise NotFoundError(f"{src}: experiment '{experiment}' has no signal '{s}' (has: {', '.join(g)})")
        du, dy = g[input], g[output]
        if du.shape != dy.shape or du.ndim != 1:
            raise DataFormatError(f"{src}: experiment '{experiment}': signals '{input}' and '{output}' must be "
                                  f"1-D of equal length, got {du.shape} and {dy.shape}")
        fs = read_attr(g, "sample_rate", None)
        if fs is None or not float(fs) > 0:
            raise DataFormatError(f"{src}: experiment '{experiment}' has no sample_rate")
        dt = 1.0 / float(fs)
        units_u, units_y = str(du.attrs.get("units", "1")), str(dy.attrs.get("units", "1"))
        n = int(du.shape[0])
        if n <= k0 + p:
            raise IdentificationError(f"arx stream: {n} samples are too few for na={na}, nb={nb}, nk={nk}")
        orders = {"na": na, "nb": nb, "nk": nk}
        G = np.zeros((p, p))
        h = np.zeros(p)
        for phi, t in _chunks(du, dy, k0, n, chunk, orders):
            G += phi.T @ phi
            h += phi.T @ t
        x, kappa = solve_scaled_spd(G, h)
        if not (np.isfinite(kappa) and kappa * _EPS < 1e-4 and np.all(np.isfinite(x))):
            raise IdentificationError(f"arx stream: {src} [{experiment}]: the regressor is too badly conditioned "
                                      f"for the normal equations (equilibrated condition number {kappa:.3g}); "
                                      f"fit it in memory with fit_arx (QR)")
        contraction = min(1.0, kappa * _EPS * 10 * p)
        passes, rss = 1, None
        for _ in range(max(1, int(max_refinements))):
            hr = np.zeros(p)
            rr = 0.0
            for phi, t in _chunks(du, dy, k0, n, chunk, orders):
                r = t - phi @ x
                hr += phi.T @ r
                rr += float(r @ r)
            d, _ = solve_scaled_spd(G, hr)
            x = x + d
            rss = rr - float(d @ hr)
            passes += 1
            if np.linalg.norm(d) * contraction <= 1e-13 * max(np.linalg.norm(x), 1e-300):
                break
    n_rows = n - k0
    ds = np.sqrt(np.diag(G))
    ginv = np.linalg.inv(G / np.outer(ds, ds)) / np.outer(ds, ds)
    cov = max(float(rss), 0.0) / max(n_rows - p, 1) * ginv
    den = np.r_[1.0, x[:na]]
    num = np.r_[np.zeros(nk), x[na:]]
    model = TransferFunction(num, den, dt, input, output)
    den_idx = np.array([-1] + list(range(na)))
    num_idx = np.array([-1] * nk + list(range(na, p)))
    poles, _ = _modes_with_stderr(den, den_idx, cov, dt)
    nz = np.flatnonzero(num)
    zeros, _ = _modes_with_stderr(num[nz[0]:], num_idx[nz[0]:], cov, dt) if nz.size else ([], [])
    uu = f"({units_u})" if any(c in units_u for c in "*/ ^") else units_u
    bu = units_y if units_u == "1" else (f"{units_y}/{uu}" if units_y != "1" else f"1/{uu}")
    names = tuple(f"a{i}" for i in range(1, na + 1)) + tuple(f"b{j}" for j in range(nb + 1))
    units = ("1",) * na + (bu,) * (nb + 1)
    w = np.linalg.eigvalsh(G)
    return ArxResult(method="arx", names=names, values=x, units=units, covariance=cov,
                     settings={"input": input, "output": output, "na": na, "nb": nb, "nk": nk, "solver": "qr",
                               "experiments": [experiment], "sample_rate_hz": float(fs),
                               "streaming": {"chunk_samples": chunk, "passes_over_the_file": passes}},
                     inputs=(InputRef(path=os.path.abspath(src), sha256=file_sha256(src), experiment=experiment),),
                     model=model, poles=tuple(poles), zeros=tuple(zeros),
                     fit={"rms_residual": float(np.sqrt(max(rss, 0.0) / n_rows))},
                     diagnostics={"n_rows": n_rows, "condition_number": float(np.sqrt(w[-1] / w[0])) if w[0] > 0
                                  else float("inf"), "solver_path": "normal equations + iterative refinement, "
                                                                    "streamed from HDF5"},
                     name=name)
