"""Nonparametric frequency responses from broadband data: Welch H1/H2, the local polynomial
method (LPM) and periodic (multisine) averaging, all returning one :class:`FrequencyResponse`.

Pure numerics on arrays (``u`` the input, ``y`` the output, time along the last axis,
``fs`` in Hz); :func:`flexid.identify.broadband.measure_broadband_frf` applies them to
experiments. The stepped-sine FRF (:func:`flexid.identify.stepped_sine.measure_frf`)
returns the same type through ``FrfResult.frequency_response``.

Conventions
-----------
``variance`` is ``E|H_hat - H|^2`` of the complex value (each of re and im carries half of
it), as in the stepped-sine FRF. ``dof`` is the number of complex degrees of freedom of
that variance estimate; the confidence region at ``level`` is the circle of radius
``sqrt(var * dof ((1 - level)^(-1/dof) - 1))`` (the ``F(2, 2 dof)`` quantile of a
circular complex Gaussian with an estimated variance), which tends to
``sqrt(-ln(1 - level) var)`` (the stepped-sine radius) as ``dof -> inf``.

Welch (H1, H2)
    ``S_uu, S_yy, S_uy = mean_m conj(U_m) Y_m`` over windowed, detrended, overlapping
    segments (``scipy.signal.spectrogram`` with ``mode="complex"``: one FFT pass over
    each signal, the cost of one ``scipy.signal.csd``). ``H1 = S_uy / S_uu`` (noise on
    ``y``), ``H2 = S_yy / S_yu`` (noise on ``u``), coherence
    ``g2 = |S_uy|^2 / (S_uu S_yy)``. Variance (Bendat and Piersol, Random Data, eq. 9.90)
    ``var = (1 - g2) / (g2 n_eff) |H|^2`` with ``n_eff`` the equivalent number of
    independent averages of overlapping windowed segments (Welch 1967), ``dof = n_eff - 1``.

Local polynomial method (Pintelon and Schoukens 2012, ch. 7, eq. 7-14 to 7-27; Pintelon
et al. 2010)
    With the DFT ``X(k) = sum_t x(t) exp(-2 pi j k t / N)`` of the whole record, around
    every line ``k`` the ``2n + 1`` lines ``k + r`` (``r = -n .. n``, shifted at the band
    edges) are fitted by least squares with
    ``Y(k + r) = G(k + r) U(k + r) + T(k + r) + V(k + r)``, ``G`` and ``T`` polynomials of
    degree ``R`` in ``r``. ``G(k)`` is the FRF, ``T(k)`` the transient (leakage) term the
    Welch estimate cannot separate, and the residual gives the output noise variance
    ``sigma_V^2(k) = |e|^2 / q`` with ``q = 2n + 1 - 2(R + 1)`` (eq. 7-24); the FRF
    variance is ``sigma_V^2 [(K^H K)^-1]_00`` and ``dof = q``. The transient columns
    are the same matrix for every line, so they are projected out once and the per-line
    work is a ``(R+1)``-square Hermitian solve.

Periodic excitation (ch. 2-3)
    ``P`` periods of ``N_p`` samples: per-period DFTs ``U_p, Y_p``; means ``U, Y``,
    ``G = Y / U`` at the excited lines, and the sample (co)variances of the means
    ``var(G) = |G|^2 (s_Y^2/|Y|^2 + s_U^2/|U|^2 - 2 Re(s_YU^2 / (Y conj U)))`` with
    ``dof = P - 1``. Lines not excited between the lowest and highest excited one hold
    only noise and nonlinear distortion; for a random-phase odd multisine the even ones
    detect even and the odd ones odd nonlinearities (the best linear approximation,
    ch. 3). Their output power minus the noise variance is the distortion level.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Callable

import numpy as np

from flexid.errors import IdentificationError, OptionError, check_int

__all__ = ["FrequencyResponse", "DistortionAnalysis", "ci_radius", "welch_frf", "lpm_frf", "periodic_frf",
           "WINDOWS", "ESTIMATORS", "welch_frf_from", "WelchSpectra", "welch_spectra_from"]

#: windows accepted by :func:`welch_frf` (scipy.signal.get_window names without parameters)
WINDOWS = ("hann", "hamming", "blackman", "boxcar", "flattop", "bartlett")
#: Welch estimators
ESTIMATORS = ("H1", "H2")


@dataclass(frozen=True, eq=False)
class FrequencyResponse:
    """A nonparametric frequency response of one output to one input.

    Attributes
    ----------
    freq_hz : ndarray, shape (K,)
        Frequencies [Hz].
    response : ndarray of complex, shape (K,)
        ``H(f)`` [output unit / input unit].
    variance : ndarray, shape (K,)
        ``E|H_hat - H|^2`` of the complex value (the squared standard deviation).
    dof : ndarray, shape (K,)
        Complex degrees of freedom of ``variance`` (``inf``: the variance is taken as
        known, e.g. the stepped-sine block spread over many blocks).
    method : str
        ``"welch_h1"``, ``"welch_h2"``, ``"lpm"``, ``"periodic"`` or ``"stepped_sine"``.
    coherence : ndarray, shape (K,), or None
        Ordinary coherence ``|S_uy|^2 / (S_uu S_yy)`` in [0, 1] (Welch), or the
        coherence equivalent of the output SNR (``snr / (1 + snr)``) for the others.
    snr_db : ndarray, shape (K,), or None
        Output signal-to-noise ratio [dB] per line: ``|Y|^2 / sigma_V^2`` (LPM,
        periodic), ``g2 / (1 - g2)`` (Welch), the stepped-sine quality.
    noise_variance : ndarray, shape (K,), or None
        Output noise variance ``sigma_V^2`` per DFT line (LPM, periodic) [output unit^2,
        unnormalised DFT ``sum_t``].
    transient : ndarray of complex, shape (K,), or None
        The transient term ``T(k)`` removed by the LPM.
    distortion : ndarray, shape (K,), or None
        Nonlinear distortion to output ratio [1] (amplitudes), NaN where not measured.
    """

    freq_hz: np.ndarray
    response: np.ndarray
    variance: np.ndarray
    dof: np.ndarray
    method: str
    coherence: np.ndarray | None = None
    snr_db: np.ndarray | None = None
    noise_variance: np.ndarray | None = None
    transient: np.ndarray | None = None
    distortion: np.ndarray | None = None

    def __post_init__(self) -> None:
        f = np.asarray(self.freq_hz, float).ravel()
        K = f.size
        object.__setattr__(self, "freq_hz", f)
        object.__setattr__(self, "response", np.asarray(self.response, complex).ravel())
        object.__setattr__(self, "variance", np.asarray(self.variance, float).ravel())
        object.__setattr__(self, "dof", np.broadcast_to(np.asarray(self.dof, float), (K,)).copy())
        for name in ("coherence", "snr_db", "noise_variance", "distortion"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, np.asarray(v, float).ravel())
        if self.transient is not None:
            object.__setattr__(self, "transient", np.asarray(self.transient, complex).ravel())
        for name in ("response", "variance", "dof", "coherence", "snr_db", "noise_variance", "transient",
                     "distortion"):
            v = getattr(self, name)
            if v is not None and v.size != K:
                raise OptionError(f"FrequencyResponse: {name} has {v.size} values for {K} frequencies")

    @property
    def std(self) -> np.ndarray:
        """Standard deviation of the complex value, shape (K,)."""
        return np.sqrt(self.variance)

    def ci_radius(self, level: float = 0.95) -> np.ndarray:
        """Radius of the confidence circle at ``level`` around each point, shape (K,) (:func:`ci_radius`)."""
        return ci_radius(self.variance, self.dof, level)

    def covers(self, truth: np.ndarray, level: float = 0.95) -> np.ndarray:
        """Whether each confidence circle holds the value ``truth`` (shape (K,)), as booleans."""
        return np.abs(self.response - np.asarray(truth)) <= self.ci_radius(level)


@dataclass(frozen=True, eq=False)
class DistortionAnalysis:
    """The even/odd-line analysis of a periodic record (best linear approximation, ch. 3).

    Attributes
    ----------
    excited_lines, odd_lines, even_lines : ndarray of int
        DFT lines (of one period) excited, and not excited (odd, even) inside the band.
    odd_level_db, even_level_db : float
        Distortion power at the unexcited odd / even lines with the noise variance
        removed, relative to the mean output power at the excited lines [dB]
        (``-inf`` when below the noise, NaN without such lines).
    noise_level_db : float
        Noise variance of the averaged output at the excited lines, same reference [dB].
    distortion : ndarray, shape (len(excited_lines),)
        Distortion to output amplitude ratio at each excited line: the distortion power
        of the nearest unexcited odd and even lines (noise removed) interpolated.
    """

    excited_lines: np.ndarray
    odd_lines: np.ndarray
    even_lines: np.ndarray
    odd_level_db: float
    even_level_db: float
    noise_level_db: float
    distortion: np.ndarray


# ----------------------------------------------------------------------------- checks
def _level(level: object, who: str) -> float:
    if isinstance(level, bool) or not isinstance(level, numbers.Real) or not (0 < level < 1):
        raise OptionError(f"{who}: level must be in (0, 1), got {level!r}")
    return float(level)


def _fs(fs: object, who: str) -> float:
    if isinstance(fs, bool) or not isinstance(fs, numbers.Real) or not (math.isfinite(fs) and fs > 0):
        raise OptionError(f"{who}: fs must be a finite sample rate > 0 Hz, got {fs!r}")
    return float(fs)


def _pair(u: object, y: object, who: str, min_n: int) -> tuple[np.ndarray, np.ndarray]:
    u = np.asarray(u, float)
    y = np.asarray(y, float)
    if u.ndim != 1 or y.ndim != 1 or u.size != y.size:
        raise OptionError(f"{who}: u and y must be 1-D arrays of one length, got shapes {u.shape} and {y.shape}")
    if u.size < min_n:
        raise IdentificationError(f"{who}: {u.size} samples; need at least {min_n}")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        raise OptionError(f"{who}: u and y must be finite (NaN or inf found)")
    return u, y


def ci_radius(variance: np.ndarray, dof: np.ndarray | float, level: float = 0.95) -> np.ndarray:
    """Radius of the confidence circle of a complex estimate with an estimated variance.

    Parameters
    ----------
    variance : array_like
        ``E|dH|^2`` per point.
    dof : array_like or float
        Complex degrees of freedom of the variance estimate (``inf``: known variance).
    level : float
        Confidence level in (0, 1).

    Returns
    -------
    ndarray
        ``sqrt(var * dof ((1 - level)^(-1/dof) - 1))`` (the ``F(2, 2 dof)`` quantile);
        ``sqrt(-ln(1 - level) var)`` where ``dof`` is infinite.

    Examples
    --------
    >>> round(float(ci_radius(1.0, np.inf, 0.95) ** 2), 6)  # -ln(0.05)
    2.995732
    >>> bool(ci_radius(1.0, 4, 0.95) > ci_radius(1.0, 40, 0.95))
    True
    """
    level = _level(level, "ci_radius")
    v = np.asarray(variance, float)
    d = np.asarray(dof, float)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        fin = np.where(np.isfinite(d) & (d > 0), d * np.expm1(-np.log1p(-level) / np.where(d > 0, d, 1.0)), np.nan)
    k = np.where(np.isinf(d), -np.log(1 - level), fin)
    return np.sqrt(v * k)


# ----------------------------------------------------------------------------- Welch
def _n_eff(window: np.ndarray, step: int, n_seg: int) -> float:
    """Equivalent number of independent averages of ``n_seg`` overlapping windowed segments (Welch 1967)."""
    w2 = window ** 2
    s = 0.0
    L = window.size
    for j in range(1, n_seg):
        if j * step >= L:
            break
        rho = float(np.sum(w2[j * step:] * w2[:L - j * step]) / np.sum(w2 * w2))
        s += (1 - j / n_seg) * rho ** 2
    return n_seg / (1 + 2 * s)


def welch_frf(u: np.ndarray, y: np.ndarray, fs: float, *, segment_length: int | None = None,
              window: str = "hann", overlap: float = 0.5, estimator: str = "H1",
              detrend: str = "constant") -> FrequencyResponse:
    """Welch H1 or H2 frequency response with coherence and variance.

    Parameters
    ----------
    u, y : array_like, shape (N,)
        Input and output samples.
    fs : float
        Sample rate [Hz].
    segment_length : int, optional
        Samples per segment (frequency resolution ``fs / segment_length``); default the
        largest power of two not above ``N / 8`` (at least 16; about 15 averages with
        half overlap).
    window : str
        One of :data:`WINDOWS`.
    overlap : float
        Fraction of a segment shared with the next, in [0, 1).
    estimator : {"H1", "H2"}
        ``H1 = S_uy/S_uu`` (output noise) or ``H2 = S_yy/S_yu`` (input noise).
    detrend : {"constant", "linear", "none"}
        Trend removed from every segment before windowing.

    Returns
    -------
    FrequencyResponse
        Lines ``k fs / segment_length`` for ``k = 1 .. segment_length/2`` (DC left out),
        with ``coherence``, ``snr_db = 10 log10(g2 / (1 - g2))`` and ``dof = n_eff - 1``.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> u = rng.standard_normal(4096)
    >>> y = 2.0 * u
    >>> r = welch_frf(u, y, 100.0, segment_length=256)
    >>> bool(np.allclose(r.response, 2.0))
    True
    """
    who = "welch_frf"
    u, y = _pair(u, y, who, 16)
    x = np.stack([u, y])
    return welch_frf_from(lambda a, b: x[:, a:b], u.size, fs, segment_length=segment_length, window=window,
                          overlap=overlap, estimator=estimator, detrend=detrend)


def welch_frf_from(read: Callable[[int, int], np.ndarray], n: int, fs: float, *, segment_length: int | None = None,
                   window: str = "hann", overlap: float = 0.5, estimator: str = "H1", detrend: str = "constant",
                   chunk_samples: int | None = None, who: str = "welch_frf") -> FrequencyResponse:
    """The Welch kernel of :func:`welch_frf` on samples delivered by ``read``, in bounded memory.

    The spectra ``S_uu, S_yy, S_uy`` are sums over segments, so they are accumulated over
    reads of whole segments: each read covers the next ``k`` segments (samples
    ``k0 step .. (k0 + k - 1) step + segment_length``, consecutive reads overlapping by
    ``segment_length - step``), and the result is the same as one pass over the record up
    to rounding. :func:`welch_frf` calls it on arrays in memory,
    :func:`flexid.identify.streaming.measure_broadband_frf_stream` on HDF5 datasets.

    Parameters
    ----------
    read : callable
        ``read(a, b)`` -> array of shape (2, b - a): input and output samples ``a .. b-1``
        (finite: the caller checks).
    n : int
        Samples in the record.
    fs, segment_length, window, overlap, estimator, detrend
        As :func:`welch_frf`.
    chunk_samples : int, optional
        Most samples per read (at least one segment is read at a time). Default 512
        segments per read.
    who : str
        Name in error messages.

    Returns
    -------
    FrequencyResponse
        As :func:`welch_frf`.
    """
    fs = _fs(fs, who)
    N = int(n)
    if N < 16:
        raise IdentificationError(f"{who}: {N} samples; need at least 16")
    if estimator not in ESTIMATORS:
        raise OptionError(f"{who}: estimator must be one of {', '.join(ESTIMATORS)}, got {estimator!r}")
    if segment_length is None:
        segment_length = max(16, 2 ** int(math.floor(math.log2(max(N / 8, 16)))))
    sp = welch_spectra_from(read, N, fs, segment_length=check_int(who, "segment_length", segment_length, 8),
                            window=window, overlap=overlap, detrend=detrend, chunk_samples=chunk_samples, who=who)
    f, suu, syy, suy = sp.freq_hz, sp.cross[:, 0, 0].real, sp.cross[:, 1, 1].real, sp.cross[:, 0, 1]
    keep = f > 0
    f, suu, syy, suy = f[keep], np.asarray(suu)[keep], np.asarray(syy)[keep], np.asarray(suy)[keep]
    with np.errstate(divide="ignore", invalid="ignore"):
        H = suy / suu if estimator == "H1" else syy / np.conj(suy)
        g2 = np.clip(np.abs(suy) ** 2 / (suu * syy), 0.0, 1.0)
        ne = sp.n_eff
        var = (1 - g2) / (g2 * ne) * np.abs(H) ** 2
        snr = 10 * np.log10(g2 / (1 - g2))
    return FrequencyResponse(f, H, var, max(ne - 1.0, 1.0), f"welch_{estimator.lower()}", coherence=g2, snr_db=snr)


@dataclass(frozen=True, eq=False)
class WelchSpectra:
    """Welch auto- and cross-spectra of ``C`` channels, summed over segments (:func:`welch_spectra_from`).

    Attributes
    ----------
    freq_hz : ndarray, shape (F,)
        Lines ``k fs / segment_length``, ``k = 0 .. segment_length // 2`` (DC included).
    cross : ndarray of complex, shape (F, C, C)
        ``sum_m conj(Z_i,m) Z_j,m`` over the segments ``m`` of the windowed, detrended
        channels' DFTs divided by ``sum(window)`` (``scipy.signal.spectrogram``,
        ``mode="complex"``, ``scaling="spectrum"``): divided by ``n_segments`` it is the
        two-sided power spectrum estimate in ``x_i x_j`` units; the diagonal is real.
    n_segments : int
        Segments averaged.
    n_eff : float
        Equivalent number of independent averages of the overlapping windowed segments (Welch 1967).
    window : ndarray, shape (segment_length,)
        The window.
    step : int
        Samples from one segment to the next.
    fs : float
        Sample rate [Hz].
    """

    freq_hz: np.ndarray
    cross: np.ndarray
    n_segments: int
    n_eff: float
    window: np.ndarray
    step: int
    fs: float

    def density(self) -> np.ndarray:
        """``cross`` as the one-sided spectral density of ``scipy.signal.welch`` / ``csd``
        [x_i x_j / Hz], shape (F, C, C): mean over segments, scaled by ``(sum w)^2 / (fs sum w^2)``,
        lines other than DC (and Nyquist for an even segment length) doubled."""
        nper = self.window.size
        w = self.window
        d = self.cross * (float(np.sum(w)) ** 2 / (self.n_segments * self.fs * float(np.sum(w ** 2))))
        d[1:self.freq_hz.size - (1 if nper % 2 == 0 else 0)] *= 2
        return d


def welch_spectra_from(read: Callable[[int, int], np.ndarray], n: int, fs: float, *, segment_length: int,
                       window: str = "hann", overlap: float = 0.5, detrend: str = "constant",
                       chunk_samples: int | None = None, who: str = "welch_frf") -> WelchSpectra:
    """The Welch kernel: auto- and cross-spectra of the channels ``read`` delivers, in bounded memory.

    The spectra are sums over segments, so they are accumulated over reads of whole
    segments (each read covers the next ``k`` segments, consecutive reads overlapping by
    ``segment_length - step``): the result is the same as one pass over the record up to
    rounding. :func:`welch_frf_from` takes its ``S_uu, S_yy, S_uy`` from here, the ARX
    Welch check (:func:`flexid.identify.arx.fit_arx`) its single- and multi-input H1.

    Parameters
    ----------
    read : callable
        ``read(a, b)`` -> array of shape (C, b - a): samples ``a .. b-1`` of every channel
        (finite: the caller checks).
    n : int
        Samples in the record.
    fs : float
        Sample rate [Hz].
    segment_length : int
        Samples per segment (>= 2, at most ``n``).
    window, overlap, detrend, chunk_samples, who
        As :func:`welch_frf_from`.

    Returns
    -------
    WelchSpectra
    """
    import scipy.signal as ss

    fs = _fs(fs, who)
    N = int(n)
    if window not in WINDOWS:
        raise OptionError(f"{who}: window must be one of {', '.join(WINDOWS)}, got {window!r}")
    if detrend not in ("constant", "linear", "none"):
        raise OptionError(f"{who}: detrend must be 'constant', 'linear' or 'none', got {detrend!r}")
    if isinstance(overlap, bool) or not isinstance(overlap, numbers.Real) or not (0 <= overlap < 1):
        raise OptionError(f"{who}: overlap must be a fraction in [0, 1), got {overlap!r}")
    nper = check_int(who, "segment_length", segment_length, 2)
    if nper > N:
        raise OptionError(f"{who}: segment_length={nper} is longer than the record ({N} samples)")
    nov = min(int(round(overlap * nper)), nper - 1)
    step = nper - nov
    n_seg = (N - nper) // step + 1
    per_read = 512 if chunk_samples is None else \
        max(1, (check_int(who, "chunk_samples", chunk_samples, 1) - nper) // step + 1)
    win = ss.get_window(window, nper)
    # blocks of at most per_read segments: the same segments and averages as one call, in bounded memory
    auto: list = []     # real sums of |Z_i|^2, accumulated as (previous + re^2) + im^2
    cross: dict = {}    # complex sums of conj(Z_i) Z_j, i < j
    f = np.zeros(0)
    for k0 in range(0, n_seg, per_read):
        k = min(per_read, n_seg - k0)
        a = k0 * step
        f, _, Z = ss.spectrogram(read(a, a + (k - 1) * step + nper), fs=fs, window=win, nperseg=nper, noverlap=nov,
                                 detrend=False if detrend == "none" else detrend, mode="complex",
                                 scaling="spectrum")
        if not auto:
            auto = [0.0] * Z.shape[0]
        for i in range(Z.shape[0]):
            auto[i] = auto[i] + np.einsum("ij,ij->i", Z[i].real, Z[i].real) + np.einsum("ij,ij->i", Z[i].imag, Z[i].imag)
            for j in range(i + 1, Z.shape[0]):
                cross[i, j] = cross.get((i, j), 0.0) + np.einsum("ij,ij->i", Z[i].conj(), Z[j])
    S = np.empty((f.size, len(auto), len(auto)), complex)
    for i, v in enumerate(auto):
        S[:, i, i] = v
    for (i, j), v in cross.items():
        S[:, i, j], S[:, j, i] = v, np.conj(v)
    return WelchSpectra(f, np.asarray(S), n_seg, _n_eff(win, step, n_seg), win, step, fs)


# ----------------------------------------------------------------------------- LPM
def _hpd_solve(A: list[list[np.ndarray]], rhs: list[list[np.ndarray]]) -> list[list[np.ndarray]]:
    """Solve many small Hermitian positive definite systems at once by Cholesky.

    ``A[s][t]`` (L,) holds entry (s, t) of each of ``L`` matrices (only ``s <= t`` is
    read); ``rhs[c][s]`` (L,) entry ``s`` of right-hand side ``c``. Returns the solutions
    in the layout of ``rhs``. Vector operations over ``L`` with loops over the (small)
    matrix size: the batched ``numpy.linalg`` routines cost a call per matrix here.
    """
    m = len(A)
    Lc: list[list[np.ndarray]] = [[None] * m for _ in range(m)]  # type: ignore[list-item]
    for j in range(m):
        d = A[j][j].real - sum(np.abs(Lc[j][k]) ** 2 for k in range(j))
        d = np.sqrt(np.maximum(d, 1e-300))
        Lc[j][j] = d
        for i in range(j + 1, m):
            Lc[i][j] = (np.conj(A[j][i]) - sum(Lc[i][k] * np.conj(Lc[j][k]) for k in range(j))) / d
    out = []
    for b in rhs:
        z: list[np.ndarray] = []
        for i in range(m):                       # L z = b
            z.append((b[i] - sum(Lc[i][k] * z[k] for k in range(i))) / Lc[i][i])
        x: list[np.ndarray] = [None] * m  # type: ignore[list-item]
        for i in reversed(range(m)):             # L^H x = z
            x[i] = (z[i] - sum(np.conj(Lc[k][i]) * x[k] for k in range(i + 1, m))) / Lc[i][i]
        out.append(x)
    return out


def _lpm_lines(Uw: np.ndarray, Yw: np.ndarray, r: np.ndarray, R: int) -> tuple[np.ndarray, ...]:
    """LPM at lines whose windows share offsets ``r`` (W,): Uw, Yw (L, W) -> G, var G, T, sigma^2 (L,).

    With ``V`` the (W, R+1) basis ``s^0 .. s^R`` of the scaled offsets and
    ``P = I - V V^+`` the projector that removes the transient polynomial, the FRF
    columns are ``Z_t = P diag(V_t) U`` and ``theta = (Z^H Z)^-1 Z^H P Y``; ``G(k)`` is
    ``theta_0`` (``V`` is ``e_0`` at r = 0), its variance ``sigma^2 [(Z^H Z)^-1]_00``.
    """
    W = r.size
    s = r / max(1.0, float(np.max(np.abs(r))))          # scaled offsets: a well-conditioned basis
    V = np.vander(s, R + 1, increasing=True)              # (W, R+1): s^0 .. s^R
    Vp = np.linalg.pinv(V)
    P = np.eye(W) - V @ Vp                                # projector removing the transient polynomial
    r0 = int(np.argmin(np.abs(r)))                        # the line itself (r = 0)
    Uw = np.ascontiguousarray(Uw, complex)
    Yw = np.ascontiguousarray(Yw, complex)
    L = Uw.shape[0]
    m = R + 1
    w = Vp.T @ V[r0]                                      # T(k) = w^T (Y - sum_t diag(V_t) U theta_t)
    # complex (L, W) times real matrices: real products on the interleaved (re, im) views
    I2 = np.eye(2)
    CU = np.hstack([np.kron(V[:, t, None] * P.T, I2) for t in range(m)] + [np.kron(w[:, None] * V, I2)])
    CY = np.kron(np.hstack([P.T, w[:, None]]), I2)
    Zb = np.empty((L, m + 1, W), complex)                 # rows: Z_0 .. Z_R, P Y
    ZU = (Uw.view(float) @ CU).view(complex)              # (L, m W + m)
    Zb[:, :m] = ZU[:, :m * W].reshape(L, m, W)
    wU = ZU[:, m * W:]                                     # (L, m): w^T diag(V_t) U
    ZY = (Yw.view(float) @ CY).view(complex)              # (L, W + 1)
    Zb[:, m] = ZY[:, :W]
    M = Zb.conj() @ Zb.transpose(0, 2, 1)                 # (L, m+1, m+1): Gram and Z^H P Y at once
    Gram = [[M[:, i, j] if i <= j else None for j in range(m)] for i in range(m)]
    bvec = [M[:, i, m] for i in range(m)]
    e0 = [np.ones(L) if i == 0 else np.zeros(L) for i in range(m)]
    theta, g00 = _hpd_solve(Gram, [bvec, e0])          # type: ignore[arg-type]
    th = np.stack(theta, axis=1)                          # (L, m)
    e = Zb[:, m] - np.einsum("lt,lti->li", th, Zb[:, :m])
    q = W - 2 * m
    sig2 = (np.einsum("li,li->l", e.real, e.real) + np.einsum("li,li->l", e.imag, e.imag)) / q
    varG = sig2 * np.real(g00[0])
    T = ZY[:, W] - np.einsum("lt,lt->l", th, wU)
    return theta[0], varG, T, sig2


def _lpm_centred(Uf: np.ndarray, Yf: np.ndarray, n: int, R: int) -> tuple[np.ndarray, ...]:
    """LPM at every line with a centred window: lines ``n .. len(Uf) - n - 1`` of the DFTs ``Uf``, ``Yf``.

    The same least-squares problem as :func:`_lpm_lines`, written with sums over the
    window that are correlations of whole spectra with the short kernels ``s^p``
    (``s = r/n``): with ``M = diag(U) V``, ``C = (V^T V)^-1``, ``A_p = sum |U|^2 s^p``,
    ``B_p = sum U s^p``, ``D_t = sum conj(U) Y s^t``, ``E_a = sum Y s^a``, ``F = sum |Y|^2``:
    ``Z^H Z = [A_{s+t}] - H^H C H`` with the Hankel matrix ``H_at = B_{a+t}``,
    ``Z^H P Y = D - H^H C E``, ``|P Y|^2 = F - E^H C E`` and
    ``|e|^2 = |P Y|^2 - Re(b^H theta)``. Cost: ``4R + 4`` correlations and ``O(R^3)``
    vector operations, independent of the window length. Returns G, var G, T, sigma^2
    and ``F / q`` (the scale of sigma^2, to detect lost precision).
    """
    W = 2 * n + 1
    m = R + 1
    sk = np.arange(-n, n + 1) / n
    C = np.linalg.inv(np.vander(sk, m, increasing=True).T @ np.vander(sk, m, increasing=True))

    def corr(x: np.ndarray, p: int) -> np.ndarray:   # sum_i x[k - n + i] s_i^p for every centred k
        ker = sk ** p
        if x.dtype.kind == "c":
            return np.correlate(x.real, ker, "valid") + 1j * np.correlate(x.imag, ker, "valid")
        return np.correlate(x, ker, "valid")

    A = [corr(Uf.real ** 2 + Uf.imag ** 2, p) for p in range(2 * R + 1)]
    B = [corr(Uf, p) for p in range(2 * R + 1)]
    D = [corr(np.conj(Uf) * Yf, t) for t in range(m)]
    E = [corr(Yf, a) for a in range(m)]
    F = corr(Yf.real ** 2 + Yf.imag ** 2, 0)
    CB = [[sum(C[a, b] * B[b + t] for b in range(m)) for t in range(m)] for a in range(m)]   # C H
    CE = [sum(C[a, b] * E[b] for b in range(m)) for a in range(m)]                            # C E
    Gram = [[(A[s + t] - sum(np.conj(B[a + s]) * CB[a][t] for a in range(m))) if s <= t else None
             for t in range(m)] for s in range(m)]
    bvec = [D[s] - sum(np.conj(B[a + s]) * CE[a] for a in range(m)) for s in range(m)]
    py2 = F - np.real(sum(np.conj(E[a]) * CE[a] for a in range(m)))
    L = F.size
    e0 = [np.ones(L) if i == 0 else np.zeros(L) for i in range(m)]
    theta, g00 = _hpd_solve(Gram, [bvec, e0])          # type: ignore[arg-type]
    q = W - 2 * m
    sig2 = np.maximum(py2 - np.real(sum(np.conj(bvec[s]) * theta[s] for s in range(m))), 0.0) / q
    varG = sig2 * np.real(g00[0])
    # T(k) = c^T (E - H theta) with c = C e_0 (the transient polynomial at r = 0)
    T = sum(C[a, 0] * (E[a] - sum(B[a + t] * theta[t] for t in range(m))) for a in range(m))
    return theta[0], varG, T, sig2, F / q


def lpm_frf(u: np.ndarray, y: np.ndarray, fs: float, *, degree: int = 2, half_width: int | None = None,
            f_min: float | None = None, f_max: float | None = None) -> FrequencyResponse:
    """Local polynomial method FRF, transient and noise variance at every DFT line (ch. 7).

    Parameters
    ----------
    u, y : array_like, shape (N,)
        Input and output samples (any excitation: noise, sweep, multisine).
    fs : float
        Sample rate [Hz].
    degree : int
        Degree ``R`` of the local polynomials of ``G`` and ``T`` (Pintelon's default 2).
    half_width : int, optional
        ``n``: the local window holds ``2n + 1`` lines. Default ``n = R + 2`` (the
        smallest window leaving ``q = 3`` degrees of freedom for R = 2; eq. 7-24
        needs ``q = 2n + 1 - 2(R + 1) >= 1``).
    f_min, f_max : float, optional
        Frequency band [Hz] of the returned lines (default: every line from ``fs/N``
        to below Nyquist). The windows near the ends of the available lines are shifted
        inward.

    Returns
    -------
    FrequencyResponse
        Method ``"lpm"`` on the DFT lines ``k fs/N`` with ``variance``,
        ``noise_variance`` (output, per line), ``transient``, ``snr_db``
        (``|Y - T|^2 / sigma_V^2``), ``coherence`` (``snr / (1 + snr)``), ``dof = q``.

    Raises
    ------
    IdentificationError
        Fewer DFT lines than one local window.

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> u = rng.standard_normal(2048)
    >>> y = 0.5 * u + 0.3 * np.roll(u, 1)
    >>> r = lpm_frf(u, y, 1.0)
    >>> H = 0.5 + 0.3 * np.exp(-2j * np.pi * r.freq_hz)
    >>> bool(np.max(np.abs(r.response - H)) < 1e-3)
    True
    """
    who = "lpm_frf"
    fs = _fs(fs, who)
    R = check_int(who, "degree", degree, 0)
    n = R + 2 if half_width is None else check_int(who, "half_width", half_width, 1)
    W = 2 * n + 1
    q = W - 2 * (R + 1)
    if q < 1:
        raise OptionError(f"{who}: half_width={n} with degree={R} leaves q = 2n+1-2(R+1) = {q} degrees of freedom; "
                          f"need half_width >= {R + 1}")
    u, y = _pair(u, y, who, 2 * W + 2)
    N = u.size
    nl = N // 2 if N % 2 else N // 2 - 1          # lines 1 .. nl strictly below Nyquist
    Uf = np.fft.rfft(u)[1:nl + 1]
    Yf = np.fft.rfft(y)[1:nl + 1]
    lines = np.arange(1, nl + 1)
    if nl < W:
        raise IdentificationError(f"{who}: {N} samples give {nl} DFT lines below Nyquist; a local window needs "
                                  f"{W} (2 half_width + 1)")
    f_all = lines * fs / N
    lo = 0 if f_min is None else int(np.searchsorted(f_all, float(f_min), side="left"))
    hi = nl if f_max is None else int(np.searchsorted(f_all, float(f_max), side="right"))
    if f_min is not None and f_max is not None and not float(f_min) < float(f_max):
        raise OptionError(f"{who}: need f_min < f_max [Hz], got {f_min!r}, {f_max!r}")
    if hi <= lo:
        raise IdentificationError(f"{who}: no DFT line in [{f_min}, {f_max}] Hz (resolution {fs / N:g} Hz)")
    G = np.empty(hi - lo, complex)
    VG = np.empty(hi - lo)
    T = np.empty(hi - lo, complex)
    S2 = np.empty(hi - lo)
    # centred windows for indices n .. nl-1-n, shifted ones at both ends
    c0, c1 = max(lo, n), min(hi, nl - n)
    if c1 > c0:
        Uc, Yc_ = Uf[c0 - n:c1 + n], Yf[c0 - n:c1 + n]
        scale = np.empty(c1 - c0)
        # blocks of 4096 lines: the O(R^3) vector operations then run in cache
        for a in range(c0, c1, 4096):
            b = min(c1, a + 4096)
            out = _lpm_centred(Uf[a - n:b + n], Yf[a - n:b + n], n, R)
            for arr, o in zip((G, VG, T, S2), out):
                arr[a - lo:b - lo] = o
            scale[a - c0:b - c0] = out[4]
        # lines where the sums lose precision (noise power below 1e-10 of the output's): direct fit
        redo = np.nonzero(~(S2[c0 - lo:c1 - lo] > 1e-10 * scale))[0]
        if redo.size:
            from numpy.lib.stride_tricks import sliding_window_view

            Uv, Yv = sliding_window_view(Uc, W), sliding_window_view(Yc_, W)
            r = np.arange(-n, n + 1).astype(float)
            for a in range(0, redo.size, 32768):
                idx = redo[a:a + 32768]
                o2 = _lpm_lines(Uv[idx], Yv[idx], r, R)
                for arr, o in zip((G, VG, T, S2), o2):
                    arr[c0 - lo + idx] = o
    for i in [*range(lo, min(hi, n)), *range(max(lo, nl - n), hi)]:
        st = min(max(i - n, 0), nl - W)
        r = np.arange(st, st + W) - i
        out = _lpm_lines(Uf[None, st:st + W], Yf[None, st:st + W], r.astype(float), R)
        for arr, o in zip((G, VG, T, S2), out):
            arr[i - lo] = o[0]
    Yc = Yf[lo:hi] - T
    with np.errstate(divide="ignore", invalid="ignore"):
        snr = np.abs(Yc) ** 2 / S2
        coh = snr / (1 + snr)
        snr_db = 10 * np.log10(snr)
    return FrequencyResponse(f_all[lo:hi], G, VG, float(q), "lpm", coherence=coh, snr_db=snr_db,
                             noise_variance=S2, transient=T)


# ----------------------------------------------------------------------------- periodic
def _excited(Um: np.ndarray, su2: np.ndarray, P: int) -> np.ndarray:
    """Lines whose mean input power is above 1e-4 of the largest and well above its noise."""
    p = np.abs(Um) ** 2
    return (p > 1e-4 * p.max()) & (p > 100.0 * su2)


def periodic_frf(u: np.ndarray, y: np.ndarray, fs: float, *, period_samples: int, discard_periods: int = 0,
                 excited_lines: np.ndarray | None = None) -> tuple[FrequencyResponse, DistortionAnalysis]:
    """FRF of a periodic record by averaging over periods, with the even/odd-line distortion analysis.

    Parameters
    ----------
    u, y : array_like, shape (N,)
        Input and output samples; ``N >= (discard_periods + 2) period_samples``.
        Samples after the last whole period are not used.
    fs : float
        Sample rate [Hz].
    period_samples : int
        Samples per period ``N_p`` (lines ``k fs / N_p``).
    discard_periods : int
        Leading periods left out (the transient of the first period).
    excited_lines : array_like of int, optional
        DFT lines of one period that the input excites; default the lines whose mean
        input power is above 1e-4 of the largest and 20 dB above its own noise.

    Returns
    -------
    frf : FrequencyResponse
        Method ``"periodic"`` at the excited lines, ``dof = P - 1`` (``P`` periods used),
        ``noise_variance`` of the averaged output, ``snr_db``, ``distortion``.
    distortion : DistortionAnalysis

    Raises
    ------
    IdentificationError
        Fewer than 2 periods after discarding, no excited line.

    Examples
    --------
    >>> Np = 64
    >>> k = np.arange(Np * 4)
    >>> u = np.cos(2 * np.pi * 3 * k / Np) + np.cos(2 * np.pi * 7 * k / Np)
    >>> y = 2 * u + 0.01 * np.random.default_rng(0).standard_normal(k.size)
    >>> frf, nl = periodic_frf(u, y, 64.0, period_samples=Np)
    >>> frf.freq_hz.tolist(), bool(np.allclose(frf.response, 2, atol=0.01))
    ([3.0, 7.0], True)
    """
    who = "periodic_frf"
    fs = _fs(fs, who)
    Np = check_int(who, "period_samples", period_samples, 4)
    d = check_int(who, "discard_periods", discard_periods, 0)
    u, y = _pair(u, y, who, 1)
    Pall = u.size // Np
    P = Pall - d
    if P < 2:
        raise IdentificationError(f"{who}: {u.size} samples hold {Pall} period(s) of {Np} samples; need at least "
                                  f"{d + 2} ({d} discarded + 2 for a noise estimate)")
    seg = slice(d * Np, Pall * Np)
    Uk = np.fft.rfft(u[seg].reshape(P, Np), axis=1)
    Yk = np.fft.rfft(y[seg].reshape(P, Np), axis=1)
    Um, Ym = Uk.mean(axis=0), Yk.mean(axis=0)
    dU, dY = Uk - Um, Yk - Ym
    su2 = np.sum(np.abs(dU) ** 2, axis=0) / ((P - 1) * P)       # variances of the means
    sy2 = np.sum(np.abs(dY) ** 2, axis=0) / ((P - 1) * P)
    syu = np.sum(dY * dU.conj(), axis=0) / ((P - 1) * P)
    nlines = Um.size
    if excited_lines is None:
        exc = _excited(Um, su2, P)
        exc[0] = False
        if Np % 2 == 0:
            exc[-1] = False
    else:
        el = np.asarray(excited_lines)
        if el.ndim != 1 or el.size == 0 or not np.issubdtype(el.dtype, np.integer) or el.min() < 1 \
                or el.max() >= (Np + 1) // 2:
            raise OptionError(f"{who}: excited_lines must be DFT line numbers in 1 .. {(Np + 1) // 2 - 1}, "
                              f"got {excited_lines!r}")
        exc = np.zeros(nlines, bool)
        exc[el] = True
    ke = np.nonzero(exc)[0]
    if ke.size == 0:
        raise IdentificationError(f"{who}: no excited line found in the input (period {Np} samples)")
    G = Ym[ke] / Um[ke]
    with np.errstate(divide="ignore", invalid="ignore"):
        var = np.abs(G) ** 2 * (sy2[ke] / np.abs(Ym[ke]) ** 2 + su2[ke] / np.abs(Um[ke]) ** 2
                                - 2 * np.real(syu[ke] / (Ym[ke] * Um[ke].conj())))
    var = np.maximum(var, 0.0)
    # unexcited lines inside the band: noise + nonlinear distortion
    band = np.zeros(nlines, bool)
    band[ke.min():ke.max() + 1] = True
    idx = np.arange(nlines)
    free = band & ~exc
    odd = np.nonzero(free & (idx % 2 == 1))[0]
    even = np.nonzero(free & (idx % 2 == 0))[0]
    # distortion power of the averaged output: |Y|^2 - its noise variance (E|Y_mean|^2 = |Y_S|^2 + sy2)
    pd = np.abs(Ym) ** 2 - sy2
    ref = float(np.mean(np.abs(Ym[ke]) ** 2))

    def level_db(lines: np.ndarray) -> float:
        if lines.size == 0:
            return float("nan")
        v = float(np.mean(pd[lines]))
        return 10 * math.log10(v / ref) if v > 0 else float("-inf")

    # distortion at each excited line: interpolated from the unexcited lines (odd and even together)
    dl = np.nonzero(free)[0]
    if dl.size:
        pint = np.interp(ke, dl, np.maximum(pd[dl], 0.0))
        dist = np.sqrt(pint) / np.abs(Ym[ke])
    else:
        dist = np.full(ke.size, np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        snr = np.abs(Ym[ke]) ** 2 / sy2[ke]
        coh = np.where(np.isinf(snr), 1.0, snr / (1 + snr))
        snr_db = 10 * np.log10(snr)
    analysis = DistortionAnalysis(ke, odd, even, level_db(odd), level_db(even),
                                  10 * math.log10(float(np.mean(sy2[ke])) / ref) if ref > 0 else float("nan"), dist)
    frf = FrequencyResponse(ke * fs / Np, G, var, float(P - 1), "periodic", coherence=coh,
                            snr_db=snr_db, noise_variance=sy2[ke], distortion=dist)
    return frf, analysis
