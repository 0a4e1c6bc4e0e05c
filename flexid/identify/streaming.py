"""Pipelines on a recording read from HDF5 in chunks (issue 21, item 2): records larger than memory.

A record longer than memory cannot be given to the in-memory pipelines, which hold the
signals. Each of them needs only sufficient statistics of the samples, accumulated
over chunks, with the in-memory pipeline's own code:

* :func:`fit_arx_stream` -- ARX least squares. The Gram matrix ``Phi^T Phi`` [p x p],
  ``Phi^T y`` [p] and, for the residual variance, the sums of one refinement pass. The
  input and output are read in chunks of ``chunk_samples`` rows (each chunk extended by
  the ``k0 = max(na, nk + nb)`` samples its first rows look back on, kept from the
  previous chunk, so that the rows are exactly those of the in-memory fit; every entry a
  dot product of two shifted views of the chunk, the regressor never built); the normal
  equations are solved after equilibration and refined with further passes over the
  file, as ``fit_arx``'s Gram path does. With ``scheduler`` the sums of every chunk are
  one Dask task (the workers open the file at the same path) and are added up in the
  caller. Memory is ``O(chunk_samples * p)`` whatever the length of the record; the
  result equals the in-memory one to about 1e-12 relative on a well-conditioned
  regressor (the tests ask 1e-10). ``detrend`` as ``fit_arx`` (the trend from one more
  pass, removed from every chunk read). Least squares only: one experiment, no prefilter,
  no fixed coefficients, no diagnostics (they need the whole residual): those options of
  ``fit_arx`` are refused by name with the reason (:attr:`ArxStreamOptions.REFUSED`); a
  regressor whose equilibrated condition number is too large for the normal equations is
  refused with the advice to fit in memory.
* :func:`measure_frf_stream` -- the stepped-sine FRF of
  :func:`~flexid.identify.stepped_sine.measure_frf`: the per-block projections of every
  segment (a block's coefficients depend on its own samples only), read in runs of whole
  blocks of at most ``chunk_samples`` samples.
* :func:`measure_broadband_frf_stream` -- the Welch FRF of
  :func:`~flexid.identify.broadband.measure_broadband_frf`: the spectra ``S_uu, S_yy,
  S_uy`` are sums over segments, read in runs of whole segments
  (:func:`flexid.signals.frf.welch_frf_from`, the kernel of ``welch_frf``). The LPM and
  the periodic method need the whole record and are refused by name.

Every chunk read is checked finite (the error names the file, experiment, signal and
sample), since the record is never validated as a whole.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from dataclasses import dataclass
from typing import Any, ClassVar, Sequence

import h5py
import numpy as np

from flexid.data import Experiment
from flexid.data.io import _read_experiment, file_sha256, open_h5
from flexid.errors import DataFormatError, IdentificationError, NotFoundError, OptionError, check_int
from flexid.identify._linalg import blas_single_thread, solve_scaled_spd
from flexid.identify.arx import ArxBaseOptions, ArxResult, _first_row, _modes_with_stderr
from flexid.identify.broadband import BroadbandFrfOptions, _measure_broadband_frf
from flexid.identify.options import option, option_fields, takes_options
from flexid.identify.stepped_sine import SteppedSineFrfOptions, _measure_frf
from flexid.lti import TransferFunction
from flexid.results import InputRef
from flexid.signals.preprocess import Trend

__all__ = ["fit_arx_stream", "measure_frf_stream", "measure_broadband_frf_stream", "read_experiment_info",
           "ArxStreamOptions", "SteppedSineFrfStreamOptions", "BroadbandFrfStreamOptions"]

_EPS = np.finfo(float).eps

#: default samples per read
CHUNK_SAMPLES = 1 << 18


# ----------------------------------------------------------------------------- options
def _chunk_samples_option(what: str) -> Any:
    """The ``chunk_samples`` field (``--chunk-samples``, help as ``cli.common.chunk_samples_option``)."""
    return option(CHUNK_SAMPLES, f"{what} with --stream (default {CHUNK_SAMPLES}).", units="samples", integer=True,
                  minimum=1)


def _in_memory(why: str) -> str:
    return f"needs the in-memory fit (fit_arx; flexid arx without --stream): {why}"


_WHOLE_RESIDUAL = _in_memory("the residual tests, fits and Welch check need the whole residual and record")


@dataclass(frozen=True)
class ArxStreamOptions(ArxBaseOptions):
    """The options of :func:`fit_arx_stream` (batch step ``arx.stream``, ``flexid arx --stream``):
    those of :func:`~flexid.identify.arx.fit_arx` the streamed sums can honour
    (:class:`~flexid.identify.arx.ArxBaseOptions`: ``solver`` ``"qr"`` only, ``detrend``),
    same names, defaults and rules, and the chunking; the orders and signals are the
    function's own parameters, as in ``fit_arx``. The other options of ``fit_arx`` are
    refused by name with the reason (:attr:`REFUSED`, the one place: library, batch step and
    ``flexid arx --stream``)."""

    #: fit_arx's options and parameters the streamed fit cannot honour -> why (one line each)
    REFUSED: ClassVar[dict[str, str]] = {
        "prefilter": _in_memory("the streamed sums are made of the samples as stored (filter the record first)"),
        "fixed_den": _in_memory("the streamed fit estimates every coefficient"),
        "fixed_num": _in_memory("the streamed fit estimates every coefficient"),
        "diagnostics": _WHOLE_RESIDUAL, "max_lag": _WHOLE_RESIDUAL, "coherence_min": _WHOLE_RESIDUAL,
        "iv_max_iter": _in_memory("SRIV (solver 'iv') simulates the model over the whole record"),
        "iv_tol": _in_memory("SRIV (solver 'iv') simulates the model over the whole record"),
        "validate_on": _in_memory("the streamed fit scores one estimation record (flexid validate-model scores "
                                  "another)"),
    }

    chunk_samples: int = _chunk_samples_option("Rows per chunk")
    max_refinements: int = option(4, "With --stream: most refinement passes over the file (default 4; stops when "
                                     "the step is below 1e-13).", integer=True, minimum=1)
    scheduler: str | None = option(None, "With --stream: address of a Dask scheduler (tcp://host:8786); every "
                                         "chunk's sums are one task on its workers, which read the file at the same "
                                         "path.", rule="an address like tcp://host:8786",
                                   check=lambda v: isinstance(v, str) and bool(v))

    def check_together(self, who: str) -> None:
        """The one solver the sums serve: least squares on the normal equations."""
        if self.solver != "qr":
            raise OptionError(f"{who}: solver {self.solver!r} " + _in_memory(
                "the streamed fit is least squares on the normal equations (qr); tls and iv need the whole "
                "regressor"))


@dataclass(frozen=True)
class SteppedSineFrfStreamOptions(SteppedSineFrfOptions):
    """The options of :func:`measure_frf_stream` (batch step ``frf.stream``, ``flexid frf --stream``):
    those of :func:`~flexid.identify.stepped_sine.measure_frf`, same names and defaults, and
    ``chunk_samples``."""

    chunk_samples: int = _chunk_samples_option("Most samples per read")


@dataclass(frozen=True)
class BroadbandFrfStreamOptions(BroadbandFrfOptions):
    """The options of :func:`measure_broadband_frf_stream` (batch step ``broadband_frf.stream``,
    ``flexid frf --stream``): those of :func:`~flexid.identify.broadband.measure_broadband_frf`,
    same names and defaults (``method`` None is Welch here, the one method read in chunks), and
    ``chunk_samples``."""

    chunk_samples: int = _chunk_samples_option("Most samples per read")


def _base(cls: type, opts: Any) -> Any:
    """The ``cls`` options (the in-memory pipeline's, a base of ``type(opts)``), already checked."""
    return cls(**{f.name: getattr(opts, f.name) for f in option_fields(cls)})


# ----------------------------------------------------------------------------- reading
class _Samples:
    """A signal's HDF5 dataset, sliced into float64 arrays that are checked finite."""

    def __init__(self, ds: h5py.Dataset, where: str):
        self.ds, self.where = ds, where
        self.shape = ds.shape
        self.size = int(ds.shape[0])

    def __len__(self) -> int:
        return self.size

    def __getitem__(self, sl: slice) -> np.ndarray:
        v = np.asarray(self.ds[sl], dtype=np.float64)
        bad = ~np.isfinite(v)
        if bad.any():
            i = int(np.argmax(bad))
            raise DataFormatError(f"{self.where}: values must be finite, got {v[i]} at sample "
                                  f"{(sl.start or 0) + i}")
        return v


def _experiment(f: h5py.File, src: str, experiment: str, signals: Sequence[str]) -> Experiment:
    """The experiment's metadata (kind, sample rate, segments, attributes, units; placeholder samples)."""
    exps = f.get("experiments")
    if not isinstance(exps, h5py.Group) or experiment not in exps:
        have = ", ".join(exps) if isinstance(exps, h5py.Group) else "none"
        raise NotFoundError(f"{src}: no experiment '{experiment}' (has: {have})")
    g = exps[experiment]
    for s in signals:
        if s not in g or not isinstance(g[s], h5py.Dataset):
            have = ", ".join(k for k in g if isinstance(g[k], h5py.Dataset))
            raise NotFoundError(f"{src}: experiment '{experiment}' has no signal '{s}' (has: {have})")
    return _read_experiment(g, experiment, src, samples=None)


def read_experiment_info(path: str | os.PathLike, experiment: str) -> Experiment:
    """An experiment's kind, sample rate, attributes, segments table and signal units, without its samples.

    Parameters
    ----------
    path : str or path-like
        A flexid recording.
    experiment : str
        The experiment.

    Returns
    -------
    Experiment
        Every signal holds a constant placeholder of its length (NOT for pipelines;
        the streamed functions here read the samples).
    """
    src = str(path)
    with open_h5(src, "a recording") as f:
        return _experiment(f, src, experiment, ())


def _source(f: h5py.File, src: str):
    """``source(experiment, signal)`` -> the checked dataset (what the in-memory kernels slice)."""
    def get(e: Experiment, name: str) -> _Samples:
        e.signal(name)  # a missing signal: the experiment's own message
        return _Samples(f["experiments"][e.name][name], f"{src}: experiment '{e.name}': signal '{name}'")
    return get


def _inputs(src: str, names: Sequence[str]) -> tuple[InputRef, ...]:
    sha = file_sha256(src)
    return tuple(InputRef(path=os.path.abspath(src), sha256=sha, experiment=n) for n in names)


# ----------------------------------------------------------------------------- ARX
def _read(ds, start: int, stop: int, trend: Trend | None) -> np.ndarray:
    """Samples ``start .. stop-1`` of ``ds`` less the trend (``x - (offset + slope k)``, as
    :func:`flexid.signals.preprocess.detrend` removes it from the whole record)."""
    x = ds[start:stop]
    return x if trend is None else x - (trend.offset + trend.slope * np.arange(start, stop, dtype=float))


def _trend(ds, n: int, chunk: int, kind: str) -> Trend | None:
    """The trend :func:`flexid.signals.preprocess.detrend` removes from the whole record (its mean, or
    its least-squares line about the centre sample), from sums over chunks: one pass over the signal."""
    if kind == "none":
        return None
    c = (n - 1) / 2.0
    s0 = s1 = 0.0
    for start in range(0, n, chunk):
        x = ds[start:min(start + chunk, n)]
        s0 += float(np.sum(x))
        s1 += float(np.dot(np.arange(start, start + x.size, dtype=float) - c, x))
    mean = s0 / n
    if kind == "constant" or n == 1:
        return Trend(kind, mean, 0.0)
    slope = s1 / (n * (n * n - 1.0) / 12.0)      # sum of (k - c)^2 over k = 0 .. n-1
    return Trend(kind, mean - slope * c, slope)


def _chunks(du, dy, a: int, b: int, k0: int, chunk: int, trends: tuple[Trend | None, Trend | None] = (None, None)):
    """``(y, u)`` samples of each chunk of rows ``a .. b-1``, starting ``k0`` samples before the chunk's
    first row: those are kept from the previous chunk (each sample is read once), or read for the first;
    ``trends`` (of ``u`` and ``y``) removed."""
    tu = ty = None
    for start in range(a, b, chunk):
        stop = min(start + chunk, b)
        if tu is None:
            u, y = _read(du, start - k0, stop, trends[0]), _read(dy, start - k0, stop, trends[1])
        else:
            u = np.concatenate([tu, _read(du, start, stop, trends[0])])
            y = np.concatenate([ty, _read(dy, start, stop, trends[1])])
        tu, ty = u[u.size - k0:].copy(), y[y.size - k0:].copy()
        yield y, u


def _columns(y: np.ndarray, u: np.ndarray, k0: int, orders: dict) -> tuple[list[np.ndarray], list[float]]:
    """The regressor's columns as views of the chunk (no copy), with their signs: column ``i`` of
    :func:`~flexid.identify.arx.build_arx_regressor`'s ``phi`` is ``signs[i] * cols[i]``."""
    n, na, nb, nk = y.size, orders["na"], orders["nb"], orders["nk"]
    cols = [y[k0 - i: n - i] for i in range(1, na + 1)] + [u[k0 - nk - j: n - nk - j] for j in range(nb + 1)]
    return cols, [-1.0] * na + [1.0] * (nb + 1)


def _sums(du, dy, a: int, b: int, k0: int, chunk: int, orders: dict, trends: tuple, x: np.ndarray | None):
    """Sums over rows ``a .. b-1`` of the detrended record (``trends`` of ``u`` and ``y``):
    ``(Phi^T Phi, Phi^T y)`` (``x`` None), else for the residual ``r = y - Phi x``:
    ``(Phi^T r, r^T r)``. The one accumulation of the local and the Dask path.

    Every entry is a dot product of two shifted views of the chunk's samples (the columns of
    ``phi`` are lagged copies of ``y`` and ``u``): the regressor matrix is never built, so a
    chunk costs its ``p (p + 3) / 2`` dot products from cache."""
    p = orders["na"] + orders["nb"] + 1
    if x is None:
        G, h = np.zeros((p, p)), np.zeros(p)
        for y, u in _chunks(du, dy, a, b, k0, chunk, trends):
            cols, sg = _columns(y, u, k0, orders)
            t = y[k0:]
            for i in range(p):
                h[i] += sg[i] * np.dot(cols[i], t)
                for j in range(i, p):
                    G[i, j] += sg[i] * sg[j] * np.dot(cols[i], cols[j])
        iu = np.triu_indices(p, 1)
        G.T[iu] = G[iu]
        return G, h
    hr, rr = np.zeros(p), 0.0
    for y, u in _chunks(du, dy, a, b, k0, chunk, trends):
        cols, sg = _columns(y, u, k0, orders)
        r = y[k0:].copy()
        for i in range(p):
            r -= (sg[i] * x[i]) * cols[i]
        for i in range(p):
            hr[i] += sg[i] * np.dot(cols[i], r)
        rr += float(np.dot(r, r))
    return hr, rr


def _range_task(src: str, experiment: str, input: str, output: str, k0: int, chunk: int, orders: dict,
                trends: tuple, x: np.ndarray | None, a: int, b: int):
    """One Dask task: the sums of rows ``a .. b-1``, the file opened on the worker."""
    with open_h5(src, "a recording") as f:
        e = _experiment(f, src, experiment, (input, output))
        get = _source(f, src)
        with blas_single_thread():
            return _sums(get(e, input), get(e, output), a, b, k0, chunk, orders, trends, x)


class _Dask:
    """The per-chunk sums as Dask tasks (one per chunk range), added up here in chunk order."""

    def __init__(self, scheduler: str, args: tuple, k0: int, n: int, chunk: int):
        try:
            import distributed
        except ImportError:  # pragma: no cover - the dask extra
            raise OptionError(f"fit_arx_stream: scheduler={scheduler!r} needs dask.distributed, which is not installed "
                              f"(pip install 'flexid[dask]')") from None
        try:
            self.client = distributed.Client(scheduler, set_as_default=False)  # waits distributed.comm.timeouts.connect
        except (OSError, TimeoutError, ValueError) as e:
            raise OptionError(f"fit_arx_stream: scheduler {scheduler}: no Dask scheduler answers there "
                              f"({type(e).__name__}: {e}); expected an address like tcp://host:8786") from None
        self.args = args
        self.ranges = [(a, min(a + chunk, n)) for a in range(k0, n, chunk)]

    def __call__(self, x: np.ndarray | None):
        fn = functools.partial(_range_task, *self.args, x)
        futs = self.client.map(fn, [a for a, _ in self.ranges], [b for _, b in self.ranges], pure=False)
        parts = self.client.gather(futs)
        out0, out1 = parts[0]
        for u, v in parts[1:]:
            out0 = out0 + u
            out1 = out1 + v
        return out0, out1

    def close(self) -> None:
        self.client.close()


@takes_options(ArxStreamOptions)
def fit_arx_stream(path: str | os.PathLike, experiment: str, *, input: str, output: str, na: int, nb: int,
                   nk: int = 1, name: str = "arx", options: ArxStreamOptions) -> ArxResult:
    """Least-squares ARX fit of one experiment of an HDF5 recording, read in chunks.

    The options are the fields of :class:`ArxStreamOptions` (keyword arguments).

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
    solver : {"qr"}
        Least squares, as ``fit_arx``'s default (``"tls"`` and ``"iv"`` are refused: they
        need the whole regressor).
    detrend : {"none", "constant", "linear"}
        Removed from input and output before the fit, as ``fit_arx`` does: the record's
        mean or least-squares line, from one more pass over the file (made here, also with
        ``scheduler``); reported in ``settings["trends"]``.
    chunk_samples : int
        Rows per chunk (memory is about ``8 * chunk_samples * (na + nb + 3)`` bytes).
    max_refinements : int
        Most refinement passes over the file (stops when the step is below 1e-13 of
        the solution).
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``): the sums of every chunk of
        ``chunk_samples`` rows are one task on its workers, which must have flexid
        installed and see the file at the same path (shared storage). Default: here.
    name : str
        The result's name.

    Returns
    -------
    ArxResult
        Parameters ``a1..a_na, b0..b_nb`` with covariance ``sigma^2 (Phi^T Phi)^-1``,
        model, poles and zeros with standard errors; ``settings``: ``solver``, ``detrend``,
        ``trends`` (what was removed, as ``fit_arx`` reports it) and ``streaming`` (the
        chunk size, the passes made and the scheduler).

    Raises
    ------
    NotFoundError, DataFormatError
        A missing experiment or signal, signals of unequal length, a non-finite sample.
    IdentificationError
        Too few samples, or a regressor too badly conditioned for the normal equations.
    OptionError
        A scheduler that cannot be reached, a bad option value (one line naming the option,
        from :class:`ArxStreamOptions`), an option of ``fit_arx`` the streamed sums cannot
        honour (:attr:`ArxStreamOptions.REFUSED`: the reason) or a solver other than qr.
    """
    na, nb, nk = (check_int("fit_arx_stream", k, v) for k, v in (("na", na), ("nb", nb), ("nk", nk)))
    chunk, scheduler = options.chunk_samples, options.scheduler
    p = na + nb + 1
    k0 = _first_row(na, nb, nk)
    src = str(path)
    with open_h5(src, "a recording") as f:
        e = _experiment(f, src, experiment, (input, output))
        get = _source(f, src)
        du, dy = get(e, input), get(e, output)
        if du.shape != dy.shape or len(du.shape) != 1:
            raise DataFormatError(f"{src}: experiment '{experiment}': signals '{input}' and '{output}' must be "
                                  f"1-D of equal length, got {du.shape} and {dy.shape}")
        fs = e.sample_rate
        if fs is None or not float(fs) > 0:
            raise DataFormatError(f"{src}: experiment '{experiment}' has no sample_rate")
        dt = 1.0 / float(fs)
        units_u, units_y = e.signal(input).units, e.signal(output).units
        n = du.size
        if n <= k0 + p:
            raise IdentificationError(f"fit_arx_stream: {n} samples are too few for na={na}, nb={nb}, nk={nk}")
        orders = {"na": na, "nb": nb, "nk": nk}
        trends = (_trend(du, n, chunk, options.detrend), _trend(dy, n, chunk, options.detrend))
        if scheduler is None:
            dask = None

            def sums(x):
                with blas_single_thread():  # dot products of one chunk: BLAS threads only add synchronisation
                    return _sums(du, dy, k0, n, k0, chunk, orders, trends, x)
        else:
            dask = _Dask(str(scheduler), (src, experiment, input, output, k0, chunk, orders, trends), k0, n, chunk)
            sums = dask
        try:
            G, h = sums(None)
            x, kappa = solve_scaled_spd(G, h)
            if not (np.isfinite(kappa) and kappa * _EPS < 1e-4 and np.all(np.isfinite(x))):
                raise IdentificationError(f"fit_arx_stream: {src} [{experiment}]: the regressor is too badly "
                                          f"conditioned for the normal equations (equilibrated condition number "
                                          f"{kappa:.3g}); fit it in memory with fit_arx (QR)")
            contraction = min(1.0, kappa * _EPS * 10 * p)
            passes, rss = (1 if options.detrend == "none" else 2), None
            for _ in range(options.max_refinements):
                hr, rr = sums(x)
                d, _ = solve_scaled_spd(G, hr)
                x = x + d
                rss = rr - float(d @ hr)
                passes += 1
                if np.linalg.norm(d) * contraction <= 1e-13 * max(np.linalg.norm(x), 1e-300):
                    break
        finally:
            if dask is not None:
                dask.close()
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
                               "detrend": options.detrend,
                               "trends": {} if trends[0] is None else {experiment: {
                                   input: {**trends[0].to_dict(), "units": units_u},
                                   output: {**trends[1].to_dict(), "units": units_y}}},
                               "experiments": [experiment], "sample_rate_hz": float(fs), "chunk_samples": chunk,
                               "max_refinements": options.max_refinements, "scheduler": scheduler,
                               "streaming": {"chunk_samples": chunk, "passes_over_the_file": passes,
                                             "scheduler": scheduler}},
                     inputs=_inputs(src, [experiment]),
                     model=model, poles=tuple(poles), zeros=tuple(zeros),
                     fit={"rms_residual": float(np.sqrt(max(rss, 0.0) / n_rows))},
                     diagnostics={"n_rows": n_rows, "condition_number": float(np.sqrt(w[-1] / w[0])) if w[0] > 0
                                  else float("inf"), "solver_path": "normal equations + iterative refinement, "
                                                                    "streamed from HDF5"},
                     name=name)


# ----------------------------------------------------------------------------- FRFs
def _names(experiment: str | Sequence[str], who: str) -> list[str]:
    names = [experiment] if isinstance(experiment, str) else list(experiment)
    if not names or not all(isinstance(n, str) for n in names):
        raise OptionError(f"{who}: experiment must be a name or a non-empty list of names, got {experiment!r}")
    return names


@takes_options(SteppedSineFrfStreamOptions)
def measure_frf_stream(path: str | os.PathLike, experiment: str | Sequence[str], *, input: str,
                       output: str | Sequence[str], options: SteppedSineFrfStreamOptions) -> Any:
    """Stepped-sine FRF (:func:`~flexid.identify.stepped_sine.measure_frf`) of a recording read in chunks.

    The same computation as ``measure_frf`` on the experiment(s) read into memory (the
    per-block projections of every segment; settling, statistics and repeats on the
    block coefficients), reading each segment in runs of whole blocks of at most
    ``chunk_samples`` samples (at least one block). Memory: one read, one block basis
    and the block coefficients (at most about 128 blocks per segment), whatever the
    length of the record. The options are the fields of
    :class:`SteppedSineFrfStreamOptions` (keyword arguments): those of ``measure_frf``,
    same names and defaults, and ``chunk_samples`` (most samples per read).

    Parameters
    ----------
    path : str or path-like
        A flexid recording.
    experiment : str or sequence of str
        One ``stepped_sine`` experiment, or several ``sine`` experiments.
    input, output : str
        Excitation and response signal name(s).

    Returns
    -------
    FrfResult
        As ``measure_frf``; ``settings["chunk_samples"]``; ``inputs`` the file with
        its SHA-256 and the experiment(s).
    """
    names = _names(experiment, "measure_frf")
    chunk = options.chunk_samples
    src = str(path)
    with open_h5(src, "a recording") as f:
        exps = [_experiment(f, src, n, ()) for n in names]
        res = _measure_frf(exps, input=input, output=output, options=_base(SteppedSineFrfOptions, options),
                           source=_source(f, src), chunk=chunk)
    return res.replace(settings={**res.settings, "chunk_samples": chunk}, inputs=_inputs(src, names))


@takes_options(BroadbandFrfStreamOptions)
def measure_broadband_frf_stream(path: str | os.PathLike, experiment: str, *, input: str,
                                 output: str | Sequence[str], options: BroadbandFrfStreamOptions) -> Any:
    """Welch FRF (:func:`~flexid.identify.broadband.measure_broadband_frf`) of a recording read in chunks.

    The spectra are sums over the Welch segments, accumulated over reads of whole
    segments of at most ``chunk_samples`` samples (at least one segment) by the kernel
    of :func:`flexid.signals.frf.welch_frf`. The options are the fields of
    :class:`BroadbandFrfStreamOptions` (keyword arguments): those of
    ``measure_broadband_frf``, same names and defaults, and ``chunk_samples``. Only Welch
    can be read in chunks: ``method`` None (the default) is Welch here, and the LPM and
    the periodic method, which need the whole record, are refused by name.

    Parameters
    ----------
    path : str or path-like
        A flexid recording.
    experiment : str
        The broadband experiment.
    input, output : str
        Excitation and response signal name(s).

    Returns
    -------
    FrfResult
        As ``measure_broadband_frf`` (``settings["method"]`` is ``"welch"``).
    """
    who = "measure_broadband_frf"
    if not isinstance(experiment, str):
        names = _names(experiment, who)
        if len(names) != 1:
            raise OptionError(f"{who}: takes one experiment, got {len(names)} ({', '.join(names)}); "
                              f"run it per experiment")
        experiment = names[0]
    opts = _base(BroadbandFrfOptions, options)
    if opts.method is None:
        opts = dataclasses.replace(opts, method="welch")  # the one method that reads in chunks
    src = str(path)
    with open_h5(src, "a recording") as f:
        e = _experiment(f, src, experiment, ())
        res = _measure_broadband_frf([e], input=input, output=output, options=opts, source=_source(f, src),
                                     chunk=options.chunk_samples)
    return res.replace(inputs=_inputs(src, [experiment]))
