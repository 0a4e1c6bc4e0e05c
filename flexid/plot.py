"""Figures from the Python API, drawn with matplotlib (imported only when a plot is asked for).

Every function takes a result (and where needed an experiment), draws on ``ax`` (new
axes when None) and returns the matplotlib figure, so that a notebook shows it and a
script can ``fig.savefig(...)``. The HTML report draws the same content as inline SVG
(:mod:`flexid.report.svg`) and does not use this module.

Model uncertainty is propagated by the delta method from the parameter covariance of
the result, for ARX-type parameters (``a1..a_na``, ``b0..b_nb``) whose values rebuild the
stored model exactly; other results are drawn without a model band (the function says so
in the legend rather than draw a band it cannot justify).

- :func:`plot_bode`: magnitude and phase of the model (band at ``level``) and of any
  measured FRF the result holds (its interval, low-coherence bins marked).
- :func:`plot_pzmap`: poles and zeros in the z-plane (s-plane for continuous models),
  with the unit circle and the poles' standard-error ellipses.
- :func:`plot_compare`: measured output against the model's simulation on an
  experiment (the initial state fitted, as ``validate-model`` does), "fit: xx %".
- :func:`plot_residuals`: residual autocorrelation (lags -L..L, lag 0 left out of the
  scale) and residual-input cross-correlation, with the test's confidence region shaded.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

from flexid.errors import OptionError
from flexid.lti import StateSpace, TransferFunction, TransferMatrix
from flexid.results import ResidualDiagnostics, Result

__all__ = ["arx_model_covariance", "model_response_stderr", "plot_bode", "plot_compare", "plot_pzmap",
           "plot_residuals", "plot_result", "pole_covariances", "pole_ellipses"]

_COEF = re.compile(r"^([ab])(\d+)$")


def _axes(ax: Any, n: int = 1):
    import matplotlib.pyplot as plt

    if ax is not None:
        axes = list(np.atleast_1d(ax))
        if len(axes) != n:
            raise OptionError(f"plot: ax must hold {n} axes for this figure, got {len(axes)}")
        return axes[0].figure, axes
    fig, axs = plt.subplots(n, 1, figsize=(8.0, 3.0 * n + 0.6), squeeze=False, layout="constrained")
    return fig, list(axs[:, 0])


def _signal_label(result: Result, key: str) -> str:
    v = result.settings.get(key)
    return v if isinstance(v, str) else ("u" if key == "input" else "y")


def arx_model_covariance(result: Result) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Which parameters are the model's polynomial coefficients, for the delta method.

    Parameters
    ----------
    result : Result
        A result whose parameters are named ``a1..a_na`` and ``b0..b_nb`` (ARX).

    Returns
    -------
    (den_index, num_index, cov) or None
        ``den_index[k]`` is the parameter index of the coefficient of ``z^-k`` in the
        denominator (-1 when fixed), ``num_index`` the same for the numerator, ``cov``
        the parameter covariance; None when the parameters do not rebuild the stored
        discrete transfer function to 1e-12 (then no band is drawn).
    """
    m = result.model
    if not isinstance(m, TransferFunction) or m.dt is None or result.covariance is None:
        return None
    den_idx = -np.ones(len(m.den), dtype=int)
    num_idx = -np.ones(len(m.num), dtype=int)
    nk = int(result.settings.get("nk", 0) or 0)
    for i, name in enumerate(result.names):
        hit = _COEF.match(name)
        if hit is None:
            return None
        kind, k = hit.group(1), int(hit.group(2))
        if kind == "a":
            if not 1 <= k < len(m.den):
                return None
            den_idx[k] = i
        else:
            if not 0 <= k + nk < len(m.num):
                return None
            num_idx[k + nk] = i
    rebuilt_den = np.where(den_idx >= 0, result.values[np.clip(den_idx, 0, None)], m.den)
    rebuilt_num = np.where(num_idx >= 0, result.values[np.clip(num_idx, 0, None)], m.num)
    scale = max(1.0, float(np.max(np.abs(m.den))))
    if not (np.allclose(rebuilt_den, m.den, rtol=1e-12, atol=1e-12 * scale)
            and np.allclose(rebuilt_num, m.num, rtol=1e-12, atol=1e-14)):
        return None
    return den_idx, num_idx, np.asarray(result.covariance, float)


def model_response_stderr(result: Result, f: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """Model response and, where the delta method applies, its standard deviation.

    Parameters
    ----------
    result : Result
        With an LTI model (the first input and output of a state-space model).
    f : ndarray, shape (F,)
        Frequencies [Hz].

    Returns
    -------
    G : ndarray, shape (F,), complex
        The model's frequency response.
    sd : ndarray, shape (2, F), or None
        Standard deviation of ``|G|`` (output units / input units) and of ``arg G``
        [rad], first-order propagation of the parameter covariance
        (:func:`arx_model_covariance`); None when it does not apply.
    """
    m = result.model
    G = m.freqresp(f) if isinstance(m, TransferFunction) else m.freqresp(f)[0, 0]
    info = arx_model_covariance(result)
    if info is None:
        return G, None
    den_idx, num_idx, cov = info
    zi = np.exp(-2j * np.pi * f * m.dt)
    A = np.polyval(m.den[::-1], zi)
    B = np.polyval(m.num[::-1], zi)
    J = np.zeros((f.size, result.values.size), complex)  # dG/dtheta
    for k, i in enumerate(den_idx):
        if i >= 0:
            J[:, i] += -B * zi**k / A**2
    for k, i in enumerate(num_idx):
        if i >= 0:
            J[:, i] += zi**k / A
    # first-order propagation to |G| and arg G: d|G| = Re(conj(G) dG)/|G|, d arg = Im(dG/G)
    dmag = np.real(np.conj(G)[:, None] * J) / np.abs(G)[:, None]
    dph = np.imag(J / G[:, None])
    smag = np.sqrt(np.maximum(np.einsum("fi,ij,fj->f", dmag, cov, dmag), 0.0))
    sph = np.sqrt(np.maximum(np.einsum("fi,ij,fj->f", dph, cov, dph), 0.0))
    return G, np.vstack([smag, sph])


def plot_bode(result: Result, *, ax: Any = None, freq_hz: np.ndarray | None = None, level: float = 0.95,
              coherence_min: float = 0.9) -> Any:
    """Bode plot (magnitude in dB, wrapped phase in degrees) of a result.

    Parameters
    ----------
    result : Result
        With an LTI ``model`` (drawn with a band at ``level`` from its covariance where
        :func:`arx_model_covariance` applies), and/or a measured FRF in its arrays
        (``freq_hz``/``frf`` with ``ci95_radius``, or ``welch_freq_hz``/``welch_frf``
        with ``welch_coherence``: bins below ``coherence_min`` drawn hollow).
    ax : sequence of 2 matplotlib axes, optional
        Magnitude and phase axes; new ones when None.
    freq_hz : ndarray, shape (F,), optional
        Frequencies [Hz] for the model curve; default 400 log-spaced points below Nyquist.
    level : float
        Confidence level of the model band (normal approximation).
    coherence_min : float
        Coherence below which a Welch bin is marked as unreliable.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from scipy.stats import norm

    if not 0 < level < 1:
        raise OptionError(f"plot_bode: level must be in (0, 1), got {level}")
    a = result.arrays
    measured = []
    if "freq_hz" in a and "frf" in a:
        H = np.atleast_2d(np.asarray(a["frf"]))[0]
        rad = a.get("ci95_radius")
        measured.append(("measured FRF", np.asarray(a["freq_hz"], float), H,
                         None if rad is None else np.atleast_2d(np.asarray(rad, float))[0], None))
    if "welch_freq_hz" in a and "welch_frf" in a:
        coh = a.get("welch_coherence")
        W = np.asarray(a["welch_frf"])
        ins = result.settings.get("input")
        # several inputs (MISO ARX): one multi-input Welch estimate per input
        rows = [("Welch estimate", W)] if W.ndim == 1 else [
            (f"Welch estimate, {ins[i] if isinstance(ins, list) else i + 1}", W[i]) for i in range(W.shape[0])]
        for label, Wi in rows:
            measured.append((label, np.asarray(a["welch_freq_hz"], float)[1:], Wi[1:],
                             None, None if coh is None else np.asarray(coh, float)[1:]))
    m = result.model
    if m is None and not measured:
        raise OptionError(f"plot_bode: result '{result.name}' (method {result.method!r}) holds no model and no FRF")
    fig, (am, ap) = _axes(ax, 2)
    inp, out = _signal_label(result, "input"), _signal_label(result, "output")
    fmax = 0.0
    for label, f, H, rad, coh in measured:
        keep = f > 0
        f, H = f[keep], H[keep]
        fmax = max(fmax, float(f.max(initial=0.0)))
        mag = 20 * np.log10(np.abs(H))
        if coh is not None:
            good = coh[keep] >= coherence_min
            am.semilogx(f[good], mag[good], ".", ms=3, color="C0", label=f"{label} (coherence >= {coherence_min:g})")
            am.semilogx(f[~good], mag[~good], ".", ms=3, color="0.7", label=f"{label} (coherence < {coherence_min:g})")
            ap.semilogx(f[good], np.degrees(np.angle(H[good])), ".", ms=3, color="C0")
            ap.semilogx(f[~good], np.degrees(np.angle(H[~good])), ".", ms=3, color="0.7")
        else:
            am.semilogx(f, mag, "o", ms=3, color="C0", label=label)
            ap.semilogx(f, np.degrees(np.angle(H)), "o", ms=3, color="C0")
            if rad is not None:
                r = rad[keep]
                lo = 20 * np.log10(np.maximum(np.abs(H) - r, 1e-300))
                hi = 20 * np.log10(np.abs(H) + r)
                am.fill_between(f, lo, hi, color="C0", alpha=0.2, lw=0, label=f"{label}, 95 % interval")
    if m is not None:
        nyq = 0.5 / m.dt if m.dt else None
        if freq_hz is None:
            top = nyq * 0.999 if nyq else max(fmax, 100.0)
            freq_hz = np.logspace(np.log10(top) - 3.0, np.log10(top), 400)
        f = np.asarray(freq_hz, float)
        if isinstance(m, TransferMatrix):  # multivariable ARX: every input/output pair on the same axes
            G_all = m.freqresp(f)
            for o_, y_ in enumerate(m.outputs):
                for i_, u_ in enumerate(m.inputs):
                    am.semilogx(f, 20 * np.log10(np.abs(G_all[o_, i_])), label=f"model {u_} -> {y_}")
                    ap.semilogx(f, np.degrees(np.angle(G_all[o_, i_])))
            G, sd = G_all[0, 0], None
            mag = np.abs(G)
        else:
            G, sd = model_response_stderr(result, f)
            mag = np.abs(G)
            am.semilogx(f, 20 * np.log10(mag), color="C1", label=f"model {result.name}")
            ap.semilogx(f, np.degrees(np.angle(G)), color="C1")
        if isinstance(m, TransferMatrix):
            pass
        elif sd is not None:
            z = norm.ppf(0.5 + level / 2)
            am.fill_between(f, 20 * np.log10(np.maximum(mag - z * sd[0], 1e-300)), 20 * np.log10(mag + z * sd[0]),
                            color="C1", alpha=0.25, lw=0, label=f"model, {100 * level:.0f} % band (delta method)")
            ph = np.degrees(np.angle(G))
            ap.fill_between(f, ph - np.degrees(z * sd[1]), ph + np.degrees(z * sd[1]), color="C1", alpha=0.25, lw=0)
        else:
            am.plot([], [], " ", label="model band: not available for these parameters")
    am.set_ylabel(f"|{out}/{inp}| [dB]")
    ap.set_ylabel("phase [deg]")
    ap.set_ylim(-180, 180)
    ap.set_yticks([-180, -90, 0, 90, 180])
    ap.set_xlabel("frequency [Hz]")
    am.set_title(f"Bode plot: {inp} \u2192 {out}")
    for x in (am, ap):
        x.grid(True, which="both", alpha=0.3)
    am.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    return fig


def pole_covariances(result: Result) -> list[np.ndarray | None] | None:
    """2x2 covariance of (Re, Im) of each pole of an ARX result (delta method), or None.

    An entry is None for a pole the first-order propagation does not describe: a repeated
    root (the double integrator ``1 -2 1`` of the thesis' beam) or one of fixed
    coefficients only.

    For ``A(z) = z^n + a1 z^(n-1) + ... + an`` a root ``r`` moves by
    ``dr/da_k = -r^(n-k) / A'(r)``; the (Re, Im) covariance follows from the ``a``
    block of the parameter covariance.
    """
    info = arx_model_covariance(result)
    if info is None:
        return None
    den_idx, _, cov = info
    den = result.model.den
    n = len(den) - 1
    roots = np.roots(den)
    dpoly = np.polyder(den)
    out: list[np.ndarray | None] = []
    scale = float(np.max(np.abs(den)))
    for r in roots:
        slope = np.polyval(dpoly, r)
        if not np.any(den_idx[1:] >= 0) or abs(slope) < 1e-8 * scale * max(1.0, abs(r)) ** (n - 1):
            out.append(None)  # a fixed or repeated root: no first-order region
            continue
        g = np.zeros(result.values.size, complex)
        for k in range(1, n + 1):
            if den_idx[k] >= 0:
                g[den_idx[k]] = -r ** (n - k) / slope
        Jr = np.vstack([g.real, g.imag])
        out.append(Jr @ cov @ Jr.T)
    return out


def pole_ellipses(result: Result, level: float = 0.95, n_points: int = 90) -> list[np.ndarray]:
    """Curves around each pole holding it with probability ``level`` (delta method).

    Returns
    -------
    list of ndarray, each shape (2, n_points)
        Real and imaginary parts of the ellipse of each pole (empty when
        :func:`pole_covariances` does not apply).
    """
    from scipy.stats import chi2

    covs = pole_covariances(result)
    if covs is None:
        return []
    c = np.sqrt(chi2.ppf(level, 2))
    t = np.linspace(0, 2 * np.pi, n_points)
    circle = np.vstack([np.cos(t), np.sin(t)])
    out = []
    for r, S in zip(np.roots(result.model.den), covs):
        if S is None:
            continue
        w, V = np.linalg.eigh(0.5 * (S + S.T))
        e = V @ (np.sqrt(np.maximum(w, 0.0))[:, None] * circle) * c
        out.append(np.vstack([r.real + e[0], r.imag + e[1]]))
    return out


def plot_pzmap(result: Result, *, ax: Any = None, level: float = 0.95) -> Any:
    """Pole-zero map: the z-plane with the unit circle (or the s-plane), poles as x, zeros as o.

    Parameters
    ----------
    result : Result
        With an LTI model. For ARX-type parameters each pole gets the ellipse holding it
        with probability ``level`` (delta method, normal approximation).
    ax : matplotlib axes, optional
    level : float
        Probability of the ellipses.

    Returns
    -------
    matplotlib.figure.Figure
    """
    m = result.model
    if m is None:
        raise OptionError(f"plot_pzmap: result '{result.name}' (method {result.method!r}) holds no LTI model")
    fig, (x,) = _axes(ax, 1)
    if isinstance(m, StateSpace):
        poles, zeros = np.linalg.eigvals(m.A), np.array([])
    elif isinstance(m, TransferMatrix):  # every output's poles; per-pair zeros are in tables["zeros"]
        poles, zeros = m.poles(), np.array([])
    else:
        poles, zeros = m.poles(), m.zeros()
    discrete = m.dt is not None
    if discrete:
        t = np.linspace(0, 2 * np.pi, 361)
        x.plot(np.cos(t), np.sin(t), color="0.5", lw=0.8, label="unit circle")
    x.axhline(0, color="0.85", lw=0.6)
    x.axvline(0, color="0.85", lw=0.6)
    x.plot(poles.real, poles.imag, "x", color="C3", ms=8, mew=2, label="poles")
    if zeros.size:
        x.plot(zeros.real, zeros.imag, "o", mfc="none", color="C0", ms=8, mew=1.5, label="zeros")
    for k, e in enumerate(pole_ellipses(result, level)):
        x.plot(e[0], e[1], color="C3", lw=0.8, label=f"{100 * level:.0f} % ellipse (delta method)" if k == 0 else None)
    x.set_aspect("equal", adjustable="datalim")
    x.set_xlabel("real part" + (" (z-plane)" if discrete else " [rad/s] (s-plane)"))
    x.set_ylabel("imaginary part")
    x.set_title(f"Pole-zero map of '{result.name}'")
    x.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    return fig


def plot_compare(result: Result, experiment: Any, *, ax: Any = None, max_samples: int | None = None) -> Any:
    """Measured output against the model's simulation on an experiment, with "fit: xx %".

    The simulation starts from the initial state that best explains the first samples
    (:func:`flexid.signals.metrics.simulate_response`, the convention of ``fit_arx`` and
    ``validate-model``); the fit is :func:`flexid.signals.metrics.fit_percent`.

    Parameters
    ----------
    result : Result
        With a discrete transfer function and ``input``/``output`` settings.
    experiment : Experiment
        Holds both signals (use the validation record).
    ax : sequence of 2 matplotlib axes, optional
        The output and the simulation error.
    max_samples : int, optional
        Draw only the first samples.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from flexid.signals.metrics import fit_percent, simulate_response

    m = result.model
    if not isinstance(m, TransferFunction) or m.dt is None:
        raise OptionError(f"plot_compare: result '{result.name}' holds no discrete transfer function")
    inp, out = _signal_label(result, "input"), _signal_label(result, "output")
    u, y = np.asarray(experiment[inp], float), np.asarray(experiment[out], float)
    ysim = simulate_response(m.num, m.den, u, y)
    fit = fit_percent(y, ysim)
    n = y.size if max_samples is None else min(int(max_samples), y.size)
    t = np.arange(n) / float(experiment.sample_rate)
    unit = experiment.signal(out).units
    fig, (a0, a1) = _axes(ax, 2)
    a0.plot(t, y[:n], color="0.2", lw=1.0, label=f"measured {out}")
    a0.plot(t, ysim[:n], color="C1", lw=1.0, ls="--", label=f"model {result.name} (fit: {fit:.1f} %)")
    a0.set_ylabel(f"{out} [{unit}]")
    a0.set_title(f"Simulation on '{experiment.name}'")
    a1.plot(t, (y - ysim)[:n], color="C3", lw=0.8)
    a1.set_ylabel(f"measured - simulated [{unit}]")
    a1.set_xlabel("time [s]")
    a0.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    for x in (a0, a1):
        x.grid(True, alpha=0.3)
    return fig


def plot_residuals(result: Result, *, ax: Any = None) -> Any:
    """Residual autocorrelation (lags -L..L) and residual-input cross-correlation.

    The shaded region is the test's confidence band (``residual_corr_bound`` at
    ``residual_test_level`` of the result's diagnostics); lag 0 of the autocorrelation
    (1 by definition) is drawn but left out of the vertical scale.

    Parameters
    ----------
    result : Result
        With ``residual_autocorr`` (lags 0..L) and/or ``residual_input_xcorr`` (lags -L..L)
        arrays.
    ax : sequence of 2 matplotlib axes, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    a = result.arrays
    if "residual_autocorr" not in a and "residual_input_xcorr" not in a:
        raise OptionError(f"plot_residuals: result '{result.name}' holds no residual correlations")
    fig, axes = _axes(ax, 2)
    d = result.diagnostics
    bound, level = (d.band() if isinstance(d, ResidualDiagnostics) else None) or (None, None)
    shade = f"{100 * level:.0f} % confidence region" if level is not None else "confidence region"
    for x, key, title in ((axes[0], "residual_autocorr", "residual autocorrelation"),
                          (axes[1], "residual_input_xcorr", "residual-input cross-correlation")):
        if key not in a:
            x.set_visible(False)
            continue
        v = np.asarray(a[key], float).ravel()
        if key == "residual_autocorr":
            v = np.concatenate([v[:0:-1], v])  # symmetric: r(-k) = r(k)
        lags = np.arange(v.size) - v.size // 2
        x.vlines(lags, 0, v, color="C0")
        x.plot(lags, v, "o", ms=3, color="C0", label=title)
        if bound is not None:
            x.axhspan(-bound, bound, color="C2", alpha=0.15, label=shade)
        rest = np.abs(v[lags != 0]) if key == "residual_autocorr" else np.abs(v)
        top = max(float(rest.max(initial=0.0)), bound or 0.0) * 1.3
        if top > 0:
            x.set_ylim(-top, top)
        x.set_ylabel("correlation [1]")
        x.set_title(title)
        x.grid(True, alpha=0.3)
        x.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    axes[1].set_xlabel("lag [samples]")
    return fig


def plot_result(result: Result, **kw: Any) -> Any:
    """The natural figure of a result: a Bode plot for models and FRFs, else the
    parameters with their 95 % intervals. Keywords go to the function chosen."""
    if result.model is not None or ("frf" in result.arrays and "freq_hz" in result.arrays):
        return plot_bode(result, **kw)
    if not result.names:
        raise OptionError(f"plot: result '{result.name}' (method {result.method!r}) has nothing to plot")
    fig, (x,) = _axes(kw.get("ax"), 1)
    ci = result.conf_int()
    k = np.arange(result.values.size)
    x.errorbar(k, result.values, yerr=np.abs(ci[:, 1] - result.values), fmt="o", capsize=3)
    x.set_xticks(k, [f"{n} [{u}]" for n, u in zip(result.names, result.units)], rotation=30, ha="right")
    x.set_title(f"'{result.name}': estimates with 95 % intervals")
    x.grid(True, alpha=0.3)
    return fig
