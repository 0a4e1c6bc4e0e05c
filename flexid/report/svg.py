"""Small inline-SVG plots (no JavaScript, no external files): lines, points, bands, stems.

Every text that reaches the SVG goes through :func:`html.escape`; the output is safe to
insert into the report as markup.
"""

from __future__ import annotations

import html
import itertools
import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

__all__ = ["Series", "Band", "plot", "bode", "pzmap", "WIDTH"]

#: figure width [px]: the report page is 1100 px wide
WIDTH = 1040

_IDS = itertools.count(1)

COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf")


@dataclass
class Series:
    x: np.ndarray
    y: np.ndarray
    label: str = ""
    color: str | None = None
    style: str = "line"  # line | points | stem | step
    dash: bool = False


@dataclass
class Band:
    x: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    label: str = ""
    color: str = "#1f77b4"


@dataclass
class _Axis:
    lo: float
    hi: float
    log: bool = False
    ticks: list[float] = field(default_factory=list)

    def f(self, v: np.ndarray) -> np.ndarray:
        v = np.asarray(v, float)
        if self.log:
            with np.errstate(divide="ignore", invalid="ignore"):
                v = np.log10(v)
            lo, hi = math.log10(self.lo), math.log10(self.hi)
        else:
            lo, hi = self.lo, self.hi
        return (v - lo) / (hi - lo if hi > lo else 1.0)


def _nice_ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [lo]
    raw = (hi - lo) / n
    mag = 10 ** math.floor(math.log10(raw))
    step = min((m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw), default=10 * mag)
    start = math.ceil(lo / step) * step
    return [round(start + i * step, 12) for i in range(int((hi - start) / step + 1e-9) + 1)]


def _log_ticks(lo: float, hi: float) -> list[float]:
    a, b = math.floor(math.log10(lo)), math.ceil(math.log10(hi))
    t = [10.0 ** k for k in range(a, b + 1) if lo <= 10.0 ** k <= hi]
    if len(t) < 2:
        t = sorted(set(t + [m * 10.0 ** k for k in range(a, b + 1) for m in (2, 5) if lo <= m * 10.0 ** k <= hi]))
    return t


def _fmt(v: float) -> str:
    if v == 0:
        return "0"
    a = abs(v)
    if a >= 1e4 or a < 1e-3:
        return f"{v:.0e}"
    return f"{v:g}"


def _range(values: list[np.ndarray], log: bool) -> tuple[float, float]:
    vs = np.concatenate([np.asarray(v, float).ravel() for v in values]) if values else np.zeros(0)
    vs = vs[np.isfinite(vs)]
    if log:
        vs = vs[vs > 0]
    if vs.size == 0:
        return (1.0, 10.0) if log else (0.0, 1.0)
    lo, hi = float(vs.min()), float(vs.max())
    if log:
        return (lo / 1.25, hi * 1.25) if hi > lo else (lo / 2, hi * 2)
    if hi == lo:
        d = abs(lo) * 0.1 or 1.0
        return lo - d, hi + d
    pad = 0.05 * (hi - lo)
    return lo - pad, hi + pad


def plot(series: Sequence[Series], *, bands: Sequence[Band] = (), title: str = "", xlabel: str = "",
         ylabel: str = "", xlog: bool = False, ylog: bool = False, width: int = WIDTH, height: int = 260,
         hlines: Sequence[float] = (), ylim: tuple[float, float] | None = None, equal: bool = False,
         xlim: tuple[float, float] | None = None) -> str:
    """One axes as an ``<svg>`` element string.

    The legend sits to the right of the data (never over it). Non-finite samples break a
    line (a wrapped phase, a gap in a record) instead of joining its neighbours.
    ``equal=True`` gives both axes the same scale (a pole-zero map).
    """
    labels = [(s.label, s.color or COLORS[i % len(COLORS)]) for i, s in enumerate(series) if s.label]
    labels += [(b.label, b.color) for b in bands if b.label]
    legend_w = min(260, 28 + 6 * max((len(lab) for lab, _ in labels), default=0)) if labels else 0
    ml, mr, mt, mb = 64, 12 + legend_w, 24 if title else 10, 40
    pw, ph = width - ml - mr, height - mt - mb
    xs = [s.x for s in series] + [b.x for b in bands]
    ys = [s.y for s in series] + [b.lo for b in bands] + [b.hi for b in bands] + [np.asarray(hlines, float)]
    xa = _Axis(*(xlim if xlim else _range(xs, xlog)), log=xlog)
    ya = _Axis(*(ylim if ylim else _range(ys, ylog)), log=ylog)
    if equal and not (xlog or ylog):
        # the same data units per pixel on both axes: widen the range that is too narrow
        per_x, per_y = (xa.hi - xa.lo) / pw, (ya.hi - ya.lo) / ph
        if per_x > per_y:
            c, half = 0.5 * (ya.lo + ya.hi), 0.5 * per_x * ph
            ya = _Axis(c - half, c + half)
        else:
            c, half = 0.5 * (xa.lo + xa.hi), 0.5 * per_y * pw
            xa = _Axis(c - half, c + half)
    xa.ticks = _log_ticks(xa.lo, xa.hi) if xlog else _nice_ticks(xa.lo, xa.hi)
    ya.ticks = _log_ticks(ya.lo, ya.hi) if ylog else _nice_ticks(ya.lo, ya.hi)

    def px(v):
        return ml + pw * xa.f(v)

    def py(v):
        return mt + ph * (1 - ya.f(v))

    e = html.escape
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" class="plot" width="{width}" height="{height}" '
           f'viewBox="0 0 {width} {height}" role="img" aria-label="{e(title or ylabel)}">',
           f'<rect x="{ml}" y="{mt}" width="{pw}" height="{ph}" fill="#fff" stroke="#999"/>']
    if title:
        out.append(f'<text x="{ml + pw / 2:.1f}" y="16" text-anchor="middle" class="t">{e(title)}</text>')
    for t in xa.ticks:
        x = float(px(t))
        out.append(f'<line x1="{x:.1f}" y1="{mt}" x2="{x:.1f}" y2="{mt + ph}" stroke="#eee"/>'
                   f'<text x="{x:.1f}" y="{mt + ph + 14}" text-anchor="middle">{e(_fmt(t))}</text>')
    for t in ya.ticks:
        y = float(py(t))
        out.append(f'<line x1="{ml}" y1="{y:.1f}" x2="{ml + pw}" y2="{y:.1f}" stroke="#eee"/>'
                   f'<text x="{ml - 4}" y="{y + 4:.1f}" text-anchor="end">{e(_fmt(t))}</text>')
    if xlabel:
        out.append(f'<text x="{ml + pw / 2:.1f}" y="{height - 6}" text-anchor="middle">{e(xlabel)}</text>')
    if ylabel:
        out.append(f'<text x="12" y="{mt + ph / 2:.1f}" text-anchor="middle" '
                   f'transform="rotate(-90 12 {mt + ph / 2:.1f})">{e(ylabel)}</text>')
    cid = f"clip{next(_IDS)}"
    out.append(f'<clipPath id="{cid}"><rect x="{ml}" y="{mt}" width="{pw}" height="{ph}"/></clipPath>'
               f'<g clip-path="url(#{cid})">')
    for h in hlines:
        y = float(py(h))
        out.append(f'<line x1="{ml}" y1="{y:.1f}" x2="{ml + pw}" y2="{y:.1f}" stroke="#888" stroke-dasharray="4 3"/>')
    for b in bands:
        x, lo, hi = (np.asarray(v, float) for v in (b.x, b.lo, b.hi))
        ok = np.isfinite(x) & np.isfinite(lo) & np.isfinite(hi)
        if ylog:
            ok &= (lo > 0) & (hi > 0)
        if xlog:
            ok &= x > 0
        if ok.sum() >= 2:
            pts = [(px(a), py(c)) for a, c in zip(x[ok], hi[ok])] + [(px(a), py(c)) for a, c in zip(x[ok][::-1], lo[ok][::-1])]
            out.append('<polygon fill="%s" fill-opacity="0.2" stroke="none" points="%s"/>'
                       % (e(b.color), " ".join(f"{a:.1f},{c:.1f}" for a, c in pts)))
    for i, s in enumerate(series):
        col = e(s.color or COLORS[i % len(COLORS)])
        x, y = np.asarray(s.x, float), np.asarray(s.y, float)
        ok = np.isfinite(x) & np.isfinite(y)
        if xlog:
            ok &= x > 0
        if ylog:
            ok &= y > 0
        # runs of drawable samples: a line is broken where a sample is not drawable
        edges = np.flatnonzero(np.diff(np.r_[0, ok.astype(int), 0]))
        runs = [(a, b) for a, b in zip(edges[::2], edges[1::2])]
        X, Y = px(x[ok]), py(y[ok])
        if s.style == "points":
            out.append("".join(f'<circle cx="{a:.1f}" cy="{c:.1f}" r="2.5" fill="{col}"/>' for a, c in zip(X, Y)))
        elif s.style == "hollow":
            out.append("".join(f'<circle cx="{a:.1f}" cy="{c:.1f}" r="3" fill="none" stroke="{col}"/>'
                               for a, c in zip(X, Y)))
        elif s.style == "cross":
            out.append("".join(f'<path d="M{a - 4:.1f},{c - 4:.1f}L{a + 4:.1f},{c + 4:.1f}M{a - 4:.1f},{c + 4:.1f}'
                               f'L{a + 4:.1f},{c - 4:.1f}" stroke="{col}" stroke-width="2" class="pole"/>'
                               for a, c in zip(X, Y)))
        elif s.style == "stem":
            y0 = float(py(0.0 if not ylog else ya.lo))
            out.append("".join(f'<line x1="{a:.1f}" y1="{y0:.1f}" x2="{a:.1f}" y2="{c:.1f}" stroke="{col}"/>'
                               for a, c in zip(X, Y)))
        else:
            dash = ' stroke-dasharray="5 3"' if s.dash else ""
            cls = f' class="{e(s.style)}"' if s.style not in ("line",) else ""
            for a, b in runs:
                Xr, Yr = px(x[a:b]), py(y[a:b])
                # decimate long histories to at most ~2 points per pixel column
                if Xr.size > 4 * pw:
                    k = int(math.ceil(Xr.size / (2 * pw)))
                    Xr, Yr = Xr[::k], Yr[::k]
                if Xr.size >= 2:
                    out.append(f'<polyline{cls} fill="none" stroke="{col}" stroke-width="1.4"{dash} points="'
                               + " ".join(f"{u:.1f},{v:.1f}" for u, v in zip(Xr, Yr)) + '"/>')
    out.append("</g>")
    # legend, to the right of the data
    for j, (lab, col) in enumerate(labels):
        y = mt + 14 + 14 * j
        lx = ml + pw + 10
        out.append(f'<rect x="{lx}" y="{y - 8}" width="10" height="8" fill="{e(col)}"/>'
                   f'<text x="{lx + 14}" y="{y}" class="l">{e(lab)}</text>')
    out.append("</svg>")
    return "".join(out)


def _wrapped_deg(H: np.ndarray) -> np.ndarray:
    """Phase in degrees wrapped to (-180, 180], with NaN where a line would jump across the
    wrap (so that a curve is broken there rather than drawn across the plot)."""
    ph = np.degrees(np.angle(H))
    out = ph.astype(float).copy()
    jump = np.flatnonzero(np.abs(np.diff(ph)) > 180.0)
    return np.insert(out, jump + 1, np.nan), jump


def _with_gaps(f: np.ndarray, jump: np.ndarray) -> np.ndarray:
    return np.insert(np.asarray(f, float), jump + 1, np.nan)


def bode(freq_hz: np.ndarray, measured: np.ndarray | None = None, radius: np.ndarray | None = None,
         models: Sequence[tuple] = (), *, title: str = "", units: str = "",
         measured_label: str = "measured FRF", quality: np.ndarray | None = None, quality_min: float | None = None,
         quality_label: str = "coherence") -> str:
    """Magnitude [dB] and wrapped phase [deg] plots.

    Parameters
    ----------
    freq_hz, measured, radius : ndarray, shape (F,)
        Measured FRF points and the radius of their 95 % confidence region (a band).
    models : sequence of (label, freq_hz, H) or (label, freq_hz, H, sd_mag)
        Model curves; with ``sd_mag`` (standard deviation of ``|H|``) a 95 % band is drawn.
    units : str
        Units of the response (output units / input units), shown on the magnitude axis.
    quality, quality_min : ndarray, float
        Per-point quality (e.g. Welch coherence); points below ``quality_min`` are drawn
        hollow and grey as unreliable.
    """
    mag_s, ph_s, bands = [], [], []
    if measured is not None:
        H = np.asarray(measured, complex)
        f = np.asarray(freq_hz, float)
        with np.errstate(divide="ignore", invalid="ignore"):
            mag = 20 * np.log10(np.abs(H))
            ph = np.degrees(np.angle(H))
            if quality is not None and quality_min is not None:
                good = np.asarray(quality, float) >= quality_min
                mag_s += [Series(f[good], mag[good], f"{measured_label} ({quality_label} >= {quality_min:g})", COLORS[0], "points"),
                          Series(f[~good], mag[~good], f"{measured_label} ({quality_label} < {quality_min:g})", "#9e9e9e", "hollow")]
                ph_s += [Series(f[good], ph[good], "", COLORS[0], "points"), Series(f[~good], ph[~good], "", "#9e9e9e", "hollow")]
            else:
                mag_s.append(Series(f, mag, measured_label, COLORS[0], "points"))
                ph_s.append(Series(f, ph, measured_label, COLORS[0], "points"))
            if radius is not None:
                r = np.asarray(radius, float)
                lo = np.abs(H) - r
                lo = np.where(lo > 0, lo, np.abs(H) * 1e-3)
                bands.append(Band(f, 20 * np.log10(lo), 20 * np.log10(np.abs(H) + r),
                                  f"{measured_label}: 95 % confidence", COLORS[0]))
    for i, m in enumerate(models):
        lab, f, G = m[0], np.asarray(m[1], float), np.asarray(m[2], complex)
        col = COLORS[(i + 1) % len(COLORS)]
        with np.errstate(divide="ignore", invalid="ignore"):
            mag_s.append(Series(f, 20 * np.log10(np.abs(G)), lab, col))
            phw, jump = _wrapped_deg(G)
            ph_s.append(Series(_with_gaps(f, jump), phw, lab, col))
            if len(m) > 3 and m[3] is not None:
                sd = 1.96 * np.asarray(m[3], float)
                lo = np.abs(G) - sd
                lo = np.where(lo > 0, lo, np.abs(G) * 1e-3)
                bands.append(Band(f, 20 * np.log10(lo), 20 * np.log10(np.abs(G) + sd),
                                  f"{lab}: 95 % band (delta method)", col))
    u = f" [dB re 1 {units}]" if units else " [dB]"
    return (plot(mag_s, bands=bands, title=title, xlabel="frequency [Hz]", ylabel="magnitude" + u, xlog=True)
            + plot(ph_s, xlabel="frequency [Hz]", ylabel="phase [deg]", xlog=True, height=220, ylim=(-200.0, 200.0)))


def pzmap(poles: np.ndarray, zeros: np.ndarray, *, discrete: bool, ellipses: Sequence[np.ndarray] = (),
          title: str = "") -> str:
    """Pole-zero map: poles as crosses, zeros as circles, the unit circle for a discrete
    model, and closed curves (shape (2, K) each, real and imaginary parts) around the poles."""
    ser = []
    if discrete:
        t = np.linspace(0.0, 2 * np.pi, 181)
        ser.append(Series(np.cos(t), np.sin(t), "unit circle", "#888888", "unit-circle"))
    for k, e in enumerate(ellipses):
        ser.append(Series(e[0], e[1], "95 % region of the poles (delta method)" if k == 0 else "", COLORS[1], "ellipse"))
    P, Z = np.asarray(poles, complex), np.asarray(zeros, complex)
    ser.append(Series(P.real, P.imag, "poles", COLORS[1], "cross"))
    if Z.size:
        ser.append(Series(Z.real, Z.imag, "zeros", COLORS[0], "hollow"))
    lim = None
    if discrete:
        r = max(1.1, float(np.max(np.abs(np.r_[P, Z]), initial=0.0)) * 1.05)
        r = min(r, 3.0)  # far zeros (beyond |z| = 3) are left outside the frame
        lim = (-r, r)
    return plot(ser, title=title, xlabel="real part" + ("" if discrete else " [rad/s]"),
                ylabel="imaginary part" + ("" if discrete else " [rad/s]"), height=420, width=720,
                xlim=lim, ylim=lim, equal=True)
