"""One self-contained HTML report from result objects (never recomputes an identification).

The page has no script, no external URL, no web font: styles are inline, plots are
inline SVG from :mod:`flexid.report.svg`. Every string that comes from a data file, a
result or a job goes through jinja2's autoescape (the SVG code escapes its own labels).

Sections, each present only when a result carries the data:

* published (seed) numbers beside flexid's with a sentence on agreement;
* batch tasks (status, error, time);
* per result: parameters with 95 % intervals against ``/nominal`` and ``/truth`` of the
  input recording (names that match), poles and zeros, fit and diagnostics, warnings;
  Bode plots of a measured FRF (arrays ``freq_hz``/``frf``/``ci95_radius``) with its
  confidence band against the fitted models (every LTI result of the report whose
  input/output match); the Welch estimate against an ARX model; residual correlation
  tests; time histories (arrays ``time`` or ``t`` with arrays of the same length);
  friction maps (tables with a velocity and a torque/force column); every other table
  (spring cross-method, controller comparison, ...); stages;
* provenance: inputs with SHA-256, settings, flexid version, creation time.

Extension point: :data:`SECTION_HOOKS` maps a method prefix (``"friction"``,
``"validate"``...) to a function ``(result, context) -> list of (title, html)``; the
HTML it returns must be markup it escaped itself (e.g. from :func:`flexid.report.svg.plot`).
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from jinja2 import Environment
from markupsafe import Markup

from flexid import __version__
from flexid.data.io import open_h5
from flexid.report import svg
from flexid.report.select import select_value
from flexid.results import ABSENT, ResidualDiagnostics

__all__ = ["render_report", "write_report", "build_job_report", "write_index", "SECTION_HOOKS", "compare_published",
           "count_published"]

SECTION_HOOKS: dict[str, Callable[[Any, dict], list[tuple[str, str]]]] = {}

#: readable names, units and scale of the closed-loop histories
#: (:func:`flexid.validate.closed_loop.simulate_closed_loop`'s arrays); others keep their key
CLOSED_LOOP_LABELS: dict[str, tuple[str, str, float]] = {
    "u": ("torque", "N m", 1.0),
    "q": ("coordinate q", "rad or m", 1.0),
    "qd": ("velocity q\u0307", "rad/s or m/s", 1.0),
    "x_hat": ("estimated state", "", 1.0),
    "tip": ("tip position", "m", 1.0),
    "tip_desired": ("desired tip position", "m", 1.0),
    "error_normal": ("tip error, normal to the path", "mm", 1e3),
    "error_tangential": ("tip error, along the path", "mm", 1e3),
    "error": ("tip error", "mm", 1e3),
    "y_tip": ("tip deflection", "mm", 1e3),
    "y_desired": ("desired tip deflection", "mm", 1e3),
}

_CSS = """
body{font-family:-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:24px auto;max-width:1100px;color:#222;line-height:1.4}
h1{font-size:1.6em;margin-bottom:.2em} h2{border-bottom:2px solid #ddd;padding-bottom:4px;margin-top:2em}
h3{margin-top:1.4em} table{border-collapse:collapse;margin:.5em 0;font-size:.88em}
th,td{border:1px solid #ccc;padding:3px 7px;text-align:right} th{background:#f4f4f4}
td.s,th.s{text-align:left} .ok{color:#1a7f37;font-weight:600} .bad{color:#c62828;font-weight:600}
.meta{color:#666;font-size:.9em} .warn{background:#fff8e1;border-left:4px solid #f9a825;padding:4px 10px}
svg.plot text{font-size:11px;fill:#333} svg.plot text.t{font-size:12px;font-weight:600} svg.plot text.l{font-size:11px}
pre{background:#f7f7f7;padding:8px;overflow-x:auto;font-size:.8em} details{margin:.4em 0}
.plots{display:flex;flex-wrap:wrap;gap:8px} svg.plot{max-width:100%;height:auto}
nav.toc{background:#fafafa;border:1px solid #e5e5e5;padding:6px 14px} nav.toc ol{columns:2;margin:.3em 0}
"""

_TEMPLATE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta http-equiv="Content-Security-Policy" content="default-src 'none'; style-src 'unsafe-inline'; img-src data:">
<title>{{ title }}</title><style>{{ css }}</style></head>
<body>
<h1>{{ title }}</h1>
{% if description %}<p>{{ description }}</p>{% endif %}
<p class="meta">flexid {{ version }} &middot; generated {{ generated }} &middot; {{ results|length }} result(s)</p>
{% if results|length > 3 %}<nav class="toc"><b>Contents</b><ol>{% if published %}<li><a href="#published">Published values and flexid</a></li>{% endif %}
{% for r in results %}<li><a href="#r{{ loop.index }}">{{ r.label }}</a> <span class="meta">({{ r.method }})</span></li>{% endfor %}</ol></nav>{% endif %}
{% if published %}
<h2 id="published">Published values and flexid</h2>
<p class="counts"><b>Reproductions</b> (a seed result from its own published data, or a published claim tested under its stated conditions): {{ pub_counts.reproduction.n }} row(s), <span class="ok">{{ pub_counts.reproduction.agree }} agree</span>, <span class="bad">{{ pub_counts.reproduction.differ }} differ</span>, {{ pub_counts.reproduction.info }} for information.<br>
<b>Recoveries</b> (the simulator was built from the published number; the row shows the pipeline gets it back): {{ pub_counts.recovery.n }} row(s), <span class="ok">{{ pub_counts.recovery.agree }} agree</span>, <span class="bad">{{ pub_counts.recovery.differ }} differ</span>, {{ pub_counts.recovery.info }} for information.</p>
{% if pub_plot %}<div class="plots">{{ pub_plot }}</div>{% endif %}
<table><tr><th>#</th><th class="s">kind</th><th class="s">quantity</th><th class="s">source</th><th class="s">input</th><th>published</th><th>flexid</th><th>&plusmn; std</th><th class="s">units</th><th>difference</th><th class="s">agreement</th></tr>
{% for p in published %}<tr><td>{{ loop.index }}</td><td class="s"><b>{{ p.kind or "unlabelled" }}</b>{% if p.why %}<br><span class="meta">{{ p.why }}</span>{% endif %}</td><td class="s">{{ p.quantity }}</td><td class="s">{{ p.source }}</td><td class="s">{{ p.input }}</td>
<td>{{ p.published|num }}</td><td>{{ p.value|num }}</td><td>{{ p.stderr|num }}</td><td class="s">{{ p.units }}</td>
<td>{% if p.diff_pct is not none %}{{ "%+.2f"|format(p.diff_pct) }} %{% endif %}</td>
<td class="s"><span class="{{ p.cls }}">{{ p.verdict }}</span> {{ p.sentence }}</td></tr>
{% endfor %}</table>
{% if conclusion %}<p>{{ conclusion }}</p>{% endif %}
{% endif %}
{% if tasks %}
<h2 id="tasks">Batch tasks</h2>
<p>{{ tasks|length }} task(s): {{ counts.ok }} computed, {{ counts.cached }} reused, {{ counts.failed }} failed.</p>
<table><tr><th class="s">task</th><th class="s">step</th><th class="s">status</th><th>time [s]</th><th class="s">error</th></tr>
{% for t in tasks %}<tr><td class="s">{{ t.id }}</td><td class="s">{{ t.run }}</td>
<td class="s {{ 'bad' if t.status == 'failed' else 'ok' }}">{{ t.status }}</td><td>{{ "%.2f"|format(t.seconds) }}</td><td class="s">{{ t.error or '' }}</td></tr>
{% endfor %}</table>
{% endif %}
{% for rec in recordings %}
<h2>Input {{ rec.path }}</h2>
<p class="meta">SHA-256 {{ rec.sha256 }}{% if rec.setup %} &middot; setup {{ rec.setup }}{% endif %}{% if rec.source %} &middot; {{ rec.source }}{% endif %}</p>
{% if rec.description %}<p>{{ rec.description }}</p>{% endif %}
{% if rec.nominal or rec.truth %}<table><tr><th class="s">parameter</th><th>nominal</th><th>truth</th><th class="s">units</th></tr>
{% for n in rec.names %}<tr><td class="s">{{ n }}</td><td>{{ rec.nominal.get(n, {}).get('value')|num }}</td><td>{{ rec.truth.get(n, {}).get('value')|num }}</td><td class="s">{{ (rec.nominal.get(n) or rec.truth.get(n)).units }}</td></tr>
{% endfor %}</table>{% endif %}
{% endfor %}
{% for r in results %}
<h2 id="r{{ loop.index }}">{{ r.label }} <small class="meta">({{ r.method }})</small></h2>
{% if r.warnings %}<div class="warn"><b>Notes</b><ol>{% for w in r.warnings %}<li>{{ w }}</li>{% endfor %}</ol></div>{% endif %}
{% if r.params %}<h3>Parameters</h3>
<table><tr><th class="s">parameter</th><th>value</th><th>std</th><th>95 % low</th><th>95 % high</th><th class="s">units</th>{% if r.has_nominal %}<th>/nominal</th>{% endif %}{% if r.has_truth %}<th>/truth</th><th>truth inside 95 %</th>{% endif %}</tr>
{% for p in r.params %}<tr><td class="s">{{ p.name }}</td><td>{{ p.value|num }}</td><td>{{ p.stderr|num }}</td><td>{{ p.lo|num }}</td><td>{{ p.hi|num }}</td><td class="s">{{ p.units }}</td>{% if r.has_nominal %}<td>{{ p.nominal|num }}</td>{% endif %}{% if r.has_truth %}<td>{{ p.truth|num }}</td><td>{{ p.inside }}</td>{% endif %}</tr>
{% endfor %}</table>{% endif %}
{% if r.modes %}<h3>Poles and zeros</h3>
<table><tr><th class="s">kind</th><th>frequency [Hz]</th><th>&plusmn; [Hz]</th><th>damping [1]</th><th>&plusmn;</th></tr>
{% for m in r.modes %}<tr><td class="s">{{ m.kind }}</td><td>{{ m.f|num }}</td><td>{{ m.fs|num }}</td><td>{{ m.d|num }}</td><td>{{ m.ds|num }}</td></tr>{% endfor %}</table>{% endif %}
{% if r.model %}<p class="meta">model: {{ r.model }}</p>{% endif %}
{% if r.fit or r.diag %}<h3>Fit and diagnostics</h3><table>
{% for k, v in r.fit %}<tr><td class="s">fit: {{ k }}</td><td>{{ v|num }}</td></tr>{% endfor %}
{% for k, v in r.diag %}<tr><td class="s">{{ k }}</td><td class="s">{{ v }}</td></tr>{% endfor %}</table>{% endif %}
{% for title, body in r.plots %}<h3>{{ title }}</h3><div class="plots">{{ body }}</div>{% endfor %}
{% for t in r.tables %}{% if t.big %}<details><summary>table {{ t.name }} ({{ t.rows|length }} rows)</summary>{% else %}<h3>Table {{ t.name }}</h3>{% endif %}
<table><tr>{% for c in t.columns %}<th>{{ c }}</th>{% endfor %}</tr>
{% for row in t.rows %}<tr>{% for c in row %}<td{% if c is string %} class="s"{% endif %}>{{ c|num }}</td>{% endfor %}</tr>{% endfor %}</table>
{% if t.big %}</details>{% endif %}{% endfor %}
{% for s in r.stages %}<h3>Stage {{ s.name }}{% if s.how %} <small class="meta">({{ s.how }})</small>{% endif %}</h3><table><tr><th class="s">parameter</th><th>value</th><th>std</th><th class="s">units</th></tr>
{% for p in s.params %}<tr><td class="s">{{ p[0] }}</td><td>{{ p[1]|num }}</td><td>{{ p[2]|num }}</td><td class="s">{{ p[3] }}</td></tr>{% endfor %}</table>{% endfor %}
<details><summary>Provenance</summary>
<table>{% for i in r.inputs %}<tr><td class="s">input</td><td class="s">{{ i.path }}{% if i.experiment %} [{{ i.experiment }}]{% endif %}</td><td class="s">{{ i.sha256 }}</td></tr>{% endfor %}
<tr><td class="s">flexid</td><td class="s" colspan="2">{{ r.version }}, created {{ r.created }}</td></tr></table>
<pre>{{ r.settings }}</pre></details>
{% endfor %}
</body></html>
"""


def _num(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if not math.isfinite(v):
            return "" if math.isnan(v) else str(v)
        return f"{v:.6g}"
    return str(v)


_ENV = Environment(autoescape=True, trim_blocks=False)
_ENV.filters["num"] = _num
_TPL = _ENV.from_string(_TEMPLATE)


def _label(r: Any) -> str:
    b = r.settings.get("batch") if hasattr(r, "settings") else None
    if isinstance(b, Mapping) and b.get("step"):
        return f"{Path(str(b.get('input', ''))).stem} / {b['step']}"
    return r.name


def _recording_info(path: str) -> dict | None:
    try:
        from flexid.data import read_attr

        with open_h5(path, "a recording named in a result") as f:
            def group(n):
                out = {}
                if n in f:
                    for k, ds in f[n].items():
                        try:
                            out[k] = {"value": float(np.asarray(ds[()]).ravel()[0]), "units": read_attr(ds, "units", "")}
                        except Exception:  # noqa: BLE001 - a non-scalar entry is just not shown
                            pass
                return out

            nom, tru = group("nominal"), group("truth")
            return {"path": path, "setup": read_attr(f, "setup", ""), "source": read_attr(f, "source", ""),
                    "description": read_attr(f, "description", ""), "nominal": nom, "truth": tru,
                    "names": list(dict.fromkeys([*nom, *tru]))}
    except Exception:  # noqa: BLE001 - provenance only; a moved input must not break the report
        return None


def _frf_outputs(r: Any) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray | None]]:
    a = r.arrays
    if "freq_hz" not in a or "frf" not in a:
        return []
    f = np.asarray(a["freq_hz"], float)
    H = np.atleast_2d(np.asarray(a["frf"]))
    rad = a.get("ci95_radius")
    rad = None if rad is None else np.atleast_2d(np.asarray(rad, float))
    outs = list(r.settings.get("outputs") or [r.settings.get("output", "y")])
    res = []
    for i in range(H.shape[0]):
        res.append((outs[i] if i < len(outs) else f"y{i + 1}", f, H[i], None if rad is None else rad[i]))
    return res


def _signal_units(r: Any) -> dict[str, str]:
    """Units of the signals of the recording a result was computed from ({} when the file is
    not at hand): axis labels only."""
    for ref in r.inputs:
        if not ref.path or not ref.experiment or not os.path.exists(ref.path):
            continue
        try:
            with open_h5(ref.path, "a recording named in a result") as f:
                g = f["experiments"][ref.experiment]
                return {k: str(g[k].attrs.get("units", "")) for k in g if hasattr(g[k], "attrs") and "units" in g[k].attrs}
        except Exception:  # noqa: BLE001 - labels only; a moved or foreign file must not break the report
            continue
    return {}


def _ratio_units(units: Mapping[str, str], inp: str | None, out: str | None) -> str:
    uo, ui = units.get(out or "", ""), units.get(inp or "", "")
    if not uo or not ui:
        return ""
    return f"{uo}/({ui})" if any(c in ui for c in "*/") else f"{uo}/{ui}"


def _model_curves(models: Sequence[Any], inp: str | None, out: str, fmin: float, fmax: float, own: Any) -> list:
    """(label, f, G, sd_mag) of every model of this input/output; sd_mag (the delta-method
    standard deviation of |G|) only for the result's own model."""
    from flexid.plot import model_response_stderr

    curves = []
    f = np.logspace(math.log10(max(fmin, 1e-6) / 1.5), math.log10(fmax * 1.5), 400)
    for m in models:
        tf = m.model
        if tf is None:
            continue
        try:
            if hasattr(tf, "num"):
                if tf.output != out or (inp and tf.input != inp):
                    if m is not own:
                        continue
                ff = f[f < 0.5 / tf.dt] if tf.dt else f
                G, sd = model_response_stderr(m, ff)
                curves.append((f"model {_label(m)}", ff, G, None if sd is None else sd[0]))
            else:
                if out in tf.outputs and (not inp or inp in tf.inputs):
                    ff = f[f < 0.5 / tf.dt] if tf.dt else f
                    G = tf.freqresp(ff)[tf.outputs.index(out), tf.inputs.index(inp) if inp else 0]
                    curves.append((f"model {_label(m)}", ff, G, None))
        except Exception:  # noqa: BLE001 - a model that cannot be evaluated is left out of the plot
            continue
    return curves


def _time_fit(r: Any, max_samples: int = 3000) -> list[tuple[str, Markup]]:
    """Measured output against the model's simulation, on the validation record(s) when the
    result names any (the convention of MATLAB's ``compare``) and on the estimation record,
    with "fit: xx %" in the legend (first ``max_samples`` samples drawn; the fit is over them).

    Rendering only: the identified model is simulated on the recorded input with the initial
    state fitted (:func:`flexid.signals.metrics.simulate_response`, as ``fit_arx`` and
    ``validate-model`` do); nothing is re-estimated. Skipped when the input file is not at hand.
    """
    tf = r.model
    inp, out = r.settings.get("input"), r.settings.get("output")
    if tf is None or not hasattr(tf, "num") or not tf.dt or not r.inputs or not isinstance(inp, str) \
            or not isinstance(out, str):
        return []
    ref = r.inputs[0]
    if not ref.path or not os.path.exists(ref.path):
        return []
    val = r.settings.get("validate_on") or []
    est = r.settings.get("experiments") or ([ref.experiment] if ref.experiment else [])
    records = [(str(e), "validation") for e in (val if isinstance(val, (list, tuple)) else [val])][:2]
    records += [(str(e), "estimation") for e in (est if isinstance(est, (list, tuple)) else [est])][:1]
    from flexid.signals.metrics import fit_percent, simulate_response

    out_plots = []
    for name, role in records:
        try:
            with open_h5(ref.path, "a recording named in a result") as f:
                g = f["experiments"][name]
                u = np.asarray(g[inp][:max_samples], float)
                y = np.asarray(g[out][:max_samples], float)
                unit = str(g[out].attrs.get("units", ""))
            ysim = simulate_response(tf.num, tf.den, u, y)
            fit = fit_percent(y, ysim)
        except Exception:  # noqa: BLE001 - the plot is optional; the data may have moved or differ
            continue
        t = np.arange(u.size) * tf.dt
        yl = f"{out} [{unit}]" if unit else out
        out_plots.append((f"Simulation on the {role} record '{name}': measured {out} and the model (first {u.size} samples)",
                          Markup(svg.plot([svg.Series(t, y, f"measured {out}"),
                                           svg.Series(t, ysim, f"model {_label(r)} (fit: {fit:.1f} %)", dash=True)],
                                          xlabel="time [s]", ylabel=yl)
                                 + svg.plot([svg.Series(t, y - ysim, "measured - simulated")], xlabel="time [s]",
                                            ylabel=f"simulation error [{unit}]" if unit else "simulation error",
                                            height=180))))
    return out_plots


def _order_selection(r: Any) -> list[tuple[str, Markup]]:
    """AIC and BIC against the model order (one curve per delay), the recommended order marked,
    and the validation fit where there is one (:func:`flexid.identify.arx.select_arx_order`)."""
    t = r.tables.get("orders")
    if t is None or not {"n", "nk", "aic", "bic"} <= set(t.columns):
        return []
    col = {c: i for i, c in enumerate(t.columns)}
    rows = [row for row in t.rows if row[col["bic"]] is not None]
    if not rows:
        return []
    rec = r.settings.get("recommended") or {}
    crit, fits = [], []
    for j, nk in enumerate(sorted({row[col["nk"]] for row in rows})):
        sel = sorted((row for row in rows if row[col["nk"]] == nk), key=lambda row: row[col["n"]])
        n = np.array([row[col["n"]] for row in sel], float)
        c = svg.COLORS[j % len(svg.COLORS)]
        crit += [svg.Series(n, np.array([row[col["bic"]] for row in sel], float), f"BIC, nk = {nk}", c, "line"),
                 svg.Series(n, np.array([row[col["aic"]] for row in sel], float), f"AIC, nk = {nk}", c, "line", dash=True)]
        if "validation_fit_pct" in col:
            v = np.array([np.nan if row[col["validation_fit_pct"]] is None else row[col["validation_fit_pct"]]
                          for row in sel], float)
            if np.isfinite(v).any():
                fits.append(svg.Series(n, v, f"validation fit, nk = {nk}", c, "line"))
    if rec.get("na") is not None:
        best = [row for row in rows if row[col["na"]] == rec.get("na") and row[col["nk"]] == rec.get("nk")]
        if best:
            crit.append(svg.Series(np.array([best[0][col["n"]]], float), np.array([best[0][col["bic"]]], float),
                                   f"recommended: na = {rec.get('na')}, nb = {rec.get('nb')}, nk = {rec.get('nk')}",
                                   "#000000", "cross"))
    body = svg.plot(crit, xlabel="model order n (na = n, nb = n - 1)", ylabel="information criterion [1]")
    if fits:
        body += svg.plot(fits, xlabel="model order n", ylabel="validation simulation fit [%]", height=200)
    return [("Order selection: AIC and BIC (lower is better)" + (" and the validation fit" if fits else ""), Markup(body))]


def _pzmap(r: Any) -> list[tuple[str, Markup]]:
    """The pole-zero map of an LTI result, with the poles' 95 % regions where they apply."""
    from flexid.plot import pole_ellipses

    m = r.model
    if m is None:
        return []
    try:
        if hasattr(m, "num"):
            P, Z = m.poles(), m.zeros()
        elif hasattr(m, "tfs"):  # a transfer matrix: the poles of every output's denominator
            P, Z = m.poles(), np.array([])
        else:
            P, Z = np.linalg.eigvals(m.A), np.array([])
        ell = pole_ellipses(r) if hasattr(m, "num") else []
    except Exception:  # noqa: BLE001 - a degenerate model is shown without its map
        return []
    discrete = m.dt is not None
    return [(f"Pole-zero map ({'z' if discrete else 's'}-plane)",
             Markup(svg.pzmap(P, Z, discrete=discrete, ellipses=ell)))]


def _stabilisation(r: Any) -> list[tuple[str, Markup]]:
    """Stabilisation diagram of a subspace result: modes over the orders, stable ones marked."""
    t = r.tables.get("stabilisation")
    if t is None or not t.rows:
        return []
    rows = [row for row in t.rows if row[1] is not None]
    order = np.array([float(row[0]) for row in rows])
    freq = np.array([float(row[1]) for row in rows])
    stable = np.array([bool(row[-1]) for row in rows])
    series = [svg.Series(freq[~stable], order[~stable], "new or moving mode", color=svg.COLORS[7], style="points"),
              svg.Series(freq[stable], order[stable], "stable (frequency 1 %, damping 5 %, MAC 0.98)",
                         color=svg.COLORS[1], style="points")]
    return [("Stabilisation diagram: modes of each model order",
             Markup(svg.plot([s_ for s_ in series if s_.x.size], xlabel="frequency [Hz]", ylabel="model order [states]")))]


def _plots(r: Any, all_results: Sequence[Any]) -> list[tuple[str, Markup]]:
    plots: list[tuple[str, Markup]] = []
    a = r.arrays
    models = [m for m in all_results if m.model is not None and m.method != "compare"]
    units = _signal_units(r)
    if r.method in ("frf", "stepped_sine") or ("frf" in a and "freq_hz" in a and r.method != "compare"):
        for j, (out, f, H, rad) in enumerate(_frf_outputs(r)):
            own = r if r.model is not None else None
            curves = _model_curves(models, r.settings.get("input"), out, float(np.nanmin(f)), float(np.nanmax(f)), own)
            plots.append((f"Bode plot: {r.settings.get('input', 'u')} \u2192 {out}, measured FRF and models",
                          Markup(svg.bode(f, H, rad, curves, units=_ratio_units(units, r.settings.get("input"), out)))))
            if "dof" in a and "quality_db" in a:  # a broadband FRF: how well each line is measured
                q = np.atleast_2d(np.asarray(a["quality_db"], float))[j]
                fin = np.isfinite(q)
                if fin.any():
                    plots.append((f"Output SNR per line ({r.settings.get('method', 'frf')}): {out}",
                                  Markup(svg.plot([svg.Series(f[fin], q[fin], "output SNR [dB]")],
                                                  xlabel="frequency [Hz]", ylabel="SNR [dB]", xlog=True,
                                                  hlines=[0.0, 20.0]))))
            if rad is not None and "residual_normalized" in a:
                rn = np.asarray(a["residual_normalized"], float)
                plots.append(("FRF fit residual |H - H_model| / std", Markup(svg.plot(
                    [svg.Series(f, rn, "normalized residual", style="stem")], xlabel="frequency [Hz]",
                    ylabel="|residual| / std", xlog=True, hlines=[1.0, 2.0]))))
    if r.method == "compare" and "frf" in a and "model_frf" in a:
        f = np.asarray(a["freq_hz"], float)
        plots.append(("Model against measured FRF", Markup(svg.bode(f, a["frf"], None, [("model", f, a["model_frf"])]))))
    if "welch_freq_hz" in a and "welch_frf" in a and np.ndim(a["welch_frf"]) == 2:
        plots.extend(_welch_per_input(r, units))
    elif "welch_freq_hz" in a and "welch_frf" in a:
        f = np.asarray(a["welch_freq_hz"], float)
        curves = []
        if r.model is not None and hasattr(r.model, "num") and r.model.dt:
            from flexid.plot import model_response_stderr

            ff = f[1:][f[1:] < 0.5 / r.model.dt]
            G, sd = model_response_stderr(r, ff)
            curves = [(f"model {_label(r)}", ff, G, None if sd is None else sd[0])]
        elif "model_frf" in a and len(a["model_frf"]) == len(f):
            curves = [("ARX model", f[1:], np.asarray(a["model_frf"])[1:])]
        coh = a.get("welch_coherence")
        cmin = _welch_coherence_min(r)
        plots.append(("Welch estimate from the time data against the model",
                      Markup(svg.bode(f[1:], np.asarray(a["welch_frf"])[1:], None, curves, measured_label="Welch estimate",
                                      units=_ratio_units(units, r.settings.get("input"), r.settings.get("output")),
                                      quality=None if coh is None else np.asarray(coh, float)[1:], quality_min=cmin))))
    plots.extend(_time_fit(r))
    plots.extend(_pzmap(r))
    plots.extend(_order_selection(r))
    d = r.diagnostics
    bound, level = (d.band() if isinstance(d, ResidualDiagnostics) else None) or (None, None)
    shade = f"{100 * level:.0f} % confidence region" if level is not None else "confidence region"
    ins = r.settings.get("input")
    xcorr_rows = np.atleast_2d(np.asarray(a["residual_input_xcorr"], float)) \
        if "residual_input_xcorr" in a else np.zeros((0, 0))
    series = [("residual_autocorr", "Residual autocorrelation (whiteness test)", a.get("residual_autocorr"))]
    if xcorr_rows.shape[0] > 1 and isinstance(ins, list) and len(ins) == xcorr_rows.shape[0]:
        series += [("residual_input_xcorr", f"Residual-input cross-correlation (independence test): input {nm}", row)
                   for nm, row in zip(ins, xcorr_rows)]
    else:
        series.append(("residual_input_xcorr", "Residual-input cross-correlation (independence test)",
                       a.get("residual_input_xcorr")))
    for key, title, arr in series:
        if arr is not None:
            v = np.asarray(arr, float).ravel()
            if key == "residual_autocorr":
                v = np.concatenate([v[:0:-1], v])  # r(-k) = r(k): the usual symmetric picture
            lags = np.arange(v.size) - v.size // 2
            rest = np.abs(v[lags != 0]) if key == "residual_autocorr" else np.abs(v)
            top = max(float(rest.max(initial=0.0)), bound or 0.0) * 1.3
            bands = [svg.Band(lags, np.full(lags.size, -bound), np.full(lags.size, bound), shade, svg.COLORS[2])] \
                if bound is not None else []
            plots.append((title + (" (lag 0 = 1 is off the scale)" if key == "residual_autocorr" else ""),
                          Markup(svg.plot([svg.Series(lags, v, key.replace("_", " "), style="stem")], bands=bands,
                                          xlabel="lag [samples]", ylabel="correlation [1]",
                                          ylim=(-top, top) if top > 0 else None))))
    tkey = "time" if "time" in a else ("t" if "t" in a else None)
    if tkey is not None:
        t = np.asarray(a[tkey], float).ravel()
        groups: dict[str, list] = {}
        ylabels: dict[str, str] = {}
        for k, v in a.items():
            v = np.asarray(v)
            if k == tkey or np.iscomplexobj(v) or v.ndim > 2:
                continue
            if v.ndim == 2 and v.shape[0] != t.size and v.shape[1] == t.size:
                v = v.T
            if v.shape[0] != t.size:
                continue
            name, unit, scale = CLOSED_LOOP_LABELS.get(k, (k, "", 1.0))
            cols = [v] if v.ndim == 1 else [v[:, i] for i in range(v.shape[1])]
            for i, c in enumerate(cols):
                lab = name if len(cols) == 1 else f"{name} {i + 1}"
                dash = any(w in k for w in ("desired", "ref", "setpoint"))
                g = k.split("_")[0]
                groups.setdefault(g, []).append(svg.Series(t, scale * np.asarray(c, float), lab, dash=dash))
                gname, gunit, _ = CLOSED_LOOP_LABELS.get(g, (name, unit, 1.0))  # the group's own name if it has one
                ylabels.setdefault(g, f"{gname} [{gunit}]" if gunit else gname)
        for g, ss_ in list(groups.items())[:8]:
            plots.append((f"Time history: {ylabels.get(g, g)}", Markup(svg.plot(ss_, xlabel="time [s]",
                                                                                ylabel=ylabels.get(g, g)))))
    for name, tab in r.tables.items():
        cols = [c.lower() for c in tab.columns]
        vi = next((i for i, c in enumerate(cols) if c.startswith("velocity") or c.startswith("omega") or c.startswith("qd")), None)
        ti = next((i for i, c in enumerate(cols) if c.startswith(("torque", "friction", "force", "tau"))), None)
        if vi is not None and ti is not None and tab.rows:
            try:
                x = np.array([float(row[vi]) for row in tab.rows])
                y = np.array([float(row[ti]) for row in tab.rows])
                plots.append((f"Friction map ({name})", Markup(svg.plot([svg.Series(x, y, tab.columns[ti], style="points")],
                                                                       xlabel=tab.columns[vi], ylabel=tab.columns[ti]))))
            except (TypeError, ValueError):
                pass
    # regression-type fits: "<equation>:measured" against "<equation>:reconstructed" (own and stages')
    for owner, arrs in [("", a)] + [(f"stage {st.name}: ", st.arrays) for st in r.stages]:
        for k in arrs:
            if not k.endswith(":measured"):
                continue
            eq = k[: -len(":measured")]
            rk = f"{eq}:reconstructed"
            if rk not in arrs:
                continue
            m, rec = np.asarray(arrs[k], float).ravel(), np.asarray(arrs[rk], float).ravel()
            if m.size != rec.size or m.size < 2:
                continue
            n = np.arange(m.size)
            plots.append((f"{owner}equation {eq}: measured against reconstructed (time-domain fit) and residual",
                          Markup(svg.plot([svg.Series(n, m, "measured"), svg.Series(n, rec, "reconstructed", dash=True)],
                                          xlabel="sample (used rows)", ylabel=eq)
                                 + svg.plot([svg.Series(n, m - rec, "residual")], xlabel="sample (used rows)",
                                            ylabel="residual", height=160))))
    for k, v in a.items():
        v = np.asarray(v)
        if k.startswith("residual") and k not in ("residual_autocorr", "residual_input_xcorr", "residual_normalized") \
                and v.ndim == 1 and v.size > 2 and not np.iscomplexobj(v) and tkey is None:
            plots.append((f"Residual {k}", Markup(svg.plot([svg.Series(np.arange(v.size), v.astype(float), k)],
                                                            xlabel="sample", ylabel=k, height=180))))
    for prefix, hook in SECTION_HOOKS.items():
        if r.method.startswith(prefix):
            plots.extend((t, Markup(h)) for t, h in hook(r, {"results": all_results}))
    plots.extend(_stabilisation(r))
    if r.method == "arx" and r.stages and isinstance(r.settings.get("output"), list):
        # multivariable ARX: each output's MISO fit carries its own checks (one Bode per pair)
        for st in r.stages:
            plots.extend((f"output {st.name}: {t}", h) for t, h in _plots(st, []))
    return plots


def _welch_coherence_min(r: Any) -> float | None:
    """The least coherence of the Welch lines an ARX fit checked (its diagnostics), None for
    another result (the plot then marks no line)."""
    from flexid.identify.arx import ArxDiagnostics

    d = r.diagnostics
    return float(d.welch_coherence_min) if isinstance(d, ArxDiagnostics) and d.welch_coherence_min is not ABSENT \
        else None


def _welch_per_input(r: Any, units: Mapping[str, str]) -> list[tuple[str, Markup]]:
    """A MISO ARX fit: the multi-input Welch (H1) estimate of each input's path against the model's."""
    a = r.arrays
    f = np.asarray(a["welch_freq_hz"], float)
    H = np.asarray(a["welch_frf"])
    Hm = np.asarray(a.get("model_frf", np.zeros_like(H)))
    ins = r.settings.get("input") or [f"u{i + 1}" for i in range(H.shape[0])]
    out = r.settings.get("output")
    coh = a.get("welch_coherence")
    cmin = _welch_coherence_min(r)
    plots = []
    for i, nm in enumerate(ins[:H.shape[0]]):
        plots.append((f"Welch estimate from the time data against the model: {nm} \u2192 {out}",
                      Markup(svg.bode(f[1:], H[i, 1:], None, [(f"model {_label(r)}", f[1:], Hm[i, 1:])],
                                      measured_label="Welch estimate (multi-input H1)",
                                      units=_ratio_units(units, nm, out if isinstance(out, str) else None),
                                      quality=None if coh is None else np.asarray(coh, float)[1:],
                                      quality_min=cmin))))
    return plots


def _result_view(r: Any, all_results: Sequence[Any], rec: dict | None) -> dict:
    ci = r.conf_int() if len(r.names) else np.zeros((0, 2))
    nom = (rec or {}).get("nominal", {})
    tru = (rec or {}).get("truth", {})
    params = []
    for i, (n, e) in enumerate(r.params.items()):
        p = {"name": n, "value": e.value, "stderr": e.stderr, "lo": ci[i, 0], "hi": ci[i, 1], "units": e.units,
             "nominal": nom.get(n, {}).get("value"), "truth": tru.get(n, {}).get("value"), "inside": ""}
        if p["truth"] is not None and e.stderr is not None:
            p["inside"] = "yes" if ci[i, 0] <= p["truth"] <= ci[i, 1] else "no"
        params.append(p)
    modes = [{"kind": k, "f": m.freq_hz, "fs": m.freq_hz_stderr, "d": m.damping, "ds": m.damping_stderr}
             for k, ms in (("pole", r.poles), ("zero", r.zeros)) for m in ms]
    model = ""
    if r.model is not None and hasattr(r.model, "num"):
        md = r.model
        model = (f"{md.input} \u2192 {md.output}: num = [{', '.join(f'{v:.6g}' for v in md.num)}], "
                 f"den = [{', '.join(f'{v:.6g}' for v in md.den)}]" + (f", dt = {md.dt:g} s" if md.dt else " (continuous)"))
    elif r.model is not None and hasattr(r.model, "tfs"):
        md = r.model
        model = "; ".join(f"{t.input} \u2192 {t.output}: num = [{', '.join(f'{v:.6g}' for v in t.num)}], "
                          f"den = [{', '.join(f'{v:.6g}' for v in t.den)}]" for row in md.tfs for t in row) \
            + (f", dt = {md.dt:g} s" if md.dt else " (continuous)")
    tables = []
    for name, t in r.tables.items():
        tables.append({"name": name, "columns": t.columns, "rows": t.rows, "big": len(t.rows) > 12 or name.startswith("frf")})
    diag = [(k, _num(v) if not isinstance(v, (list, dict)) else json.dumps(v, default=str)[:200])
            for k, v in r.diagnostics.items()]
    settings = {k: v for k, v in r.settings.items()}
    return {"label": _label(r), "method": r.method, "warnings": list(r.warnings), "params": params,
            "has_nominal": any(p["nominal"] is not None for p in params),
            "has_truth": any(p["truth"] is not None for p in params), "modes": modes, "model": model,
            "fit": [(k, v) for k, v in r.fit.items()], "diag": diag, "plots": _plots(r, all_results),
            "tables": tables, "stages": [{"name": s.name, "how": s.how(), "params": [(e.name, e.value, e.stderr, e.units)
                                                                     for e in s.params.values()]} for s in r.stages],
            "inputs": [i.to_dict() for i in r.inputs], "version": r.flexid_version, "created": r.created,
            "settings": json.dumps(settings, indent=1, default=str, allow_nan=True)}


def compare_published(published: Sequence[Any], results: Sequence[Any]) -> list[dict]:
    """Rows of the published-vs-flexid table: value, difference and a sentence on agreement."""
    rows = []
    for p in published:
        matches = [r for r in results if (r.settings.get("batch") or {}).get("step") == p.step] if p.step else []
        if not matches:
            rows.append({"quantity": p.quantity, "source": p.source, "input": "", "published": p.published,
                         "kind": getattr(p, "kind", ""), "why": getattr(p, "why", ""), "value": None, "stderr": None, "units": p.units, "diff_pct": None, "cls": "",
                         "verdict": "not compared" if not p.step else "missing",
                         "sentence": p.note or ("" if not p.step else f"step {p.step!r} has no result (failed?)")})
            continue
        for r in matches:
            row = {"quantity": p.quantity, "source": p.source, "input": Path(str(r.settings["batch"].get("input", ""))).name,
                   "published": p.published, "units": p.units, "kind": getattr(p, "kind", ""), "why": getattr(p, "why", "")}
            try:
                near = p.near_hz if p.near_hz is not None else (p.published if p.value.endswith("freq_hz") else None)
                v = select_value(r, p.value, near=near)
            except Exception as e:  # noqa: BLE001 - shown in the row, not fatal
                row.update(value=None, stderr=None, diff_pct=None, cls="bad", verdict="error", sentence=str(e))
                rows.append(row)
                continue
            try:
                finite = math.isfinite(float(v))
            except TypeError:  # the selected quantity is None: the event did not happen (e.g. never settled)
                finite = False
            if not finite:
                row.update(value=None, stderr=None, diff_pct=None, cls="bad", verdict="no value",
                           sentence=f"flexid has no finite value for {p.value} (e.g. the event did not occur in the "
                                    f"range explored). " + p.note)
                rows.append(row)
                continue
            diff = (float(v) - p.published) / abs(p.published) * 100 if p.published != 0 else None
            se = v.stderr
            parts = []
            if p.bound:
                ok = float(v) <= p.published if p.bound == "upper" else float(v) >= p.published
                cls, verdict = ("ok", "agrees") if ok else ("bad", "differs")
                rel = "at or below" if p.bound == "upper" else "at or above"
                parts.append(f"flexid's {float(v):.4g} {p.units} is {'' if ok else 'not '}{rel} the published "
                             f"{'limit' if p.bound == 'upper' else 'minimum'} of {p.published:g} {p.units}.")
            elif diff is None:
                parts.append(f"flexid gives {float(v):.4g} {p.units} where the seed gives 0.")
                cls, verdict = "", "for information"
            elif p.tol_pct is not None:
                if abs(diff) <= p.tol_pct:
                    cls, verdict = "ok", "agrees"
                    parts.append(f"flexid is within {abs(diff):.2g} % of the published value (tolerance {p.tol_pct:g} %).")
                else:
                    cls, verdict = "bad", "differs"
                    parts.append(f"flexid differs by {abs(diff):.3g} %, more than the tolerance of {p.tol_pct:g} %.")
            else:
                cls, verdict = "", "for information"
                parts.append(f"flexid differs by {abs(diff):.3g} % (no tolerance given).")
            if se and not p.bound:
                k = abs(float(v) - p.published) / se
                parts.append(f"The published value is {k:.2g} standard errors from flexid's estimate.")
            if p.note:
                parts.append(p.note)
            row.update(value=float(v), stderr=se, diff_pct=diff, cls=cls, verdict=verdict, sentence=" ".join(parts))
            rows.append(row)
    return rows


def count_published(rows: Sequence[dict]) -> dict[str, dict[str, int]]:
    """``{kind: {"agree", "differ", "info", "n"}}`` for kinds ``reproduction`` and ``recovery``
    (and ``""`` for rows that say neither): the two are never added together."""
    out: dict[str, dict[str, int]] = {}
    for r in rows:
        c = out.setdefault(r.get("kind", ""), {"n": 0, "agree": 0, "differ": 0, "info": 0})
        c["n"] += 1
        if r["verdict"] == "agrees":
            c["agree"] += 1
        elif r["verdict"] in ("differs", "no value", "error", "missing"):
            c["differ"] += 1
        else:
            c["info"] += 1
    for k in ("reproduction", "recovery"):
        out.setdefault(k, {"n": 0, "agree": 0, "differ": 0, "info": 0})
    return out


def _published_plot(rows: Sequence[dict], clip: float = 2.0) -> Markup | None:
    """flexid / published for every compared row (row numbers of the table), on a linear
    axis from 0 to ``clip``: a ratio of 0 (a 100 % miss) or a negative one is drawn at 0 and
    one above ``clip`` at ``clip``, hollow, so that every row is drawn."""
    pts = [(i + 1, r["value"] / r["published"], r["cls"]) for i, r in enumerate(rows)
           if r.get("value") is not None and r.get("published")]
    if len(pts) < 2:
        return None
    ser = []
    for cls, col, lab in (("ok", "#1a7f37", "agrees"), ("bad", "#c62828", "differs"), ("", "#777777", "for information")):
        sel = [(i, q) for i, q, c in pts if c == cls]
        inside = [(i, q) for i, q in sel if 0 <= q <= clip]
        outside = [(i, min(max(q, 0.0), clip)) for i, q in sel if not 0 <= q <= clip]
        if inside:
            ser.append(svg.Series(np.array([i for i, _ in inside], float), np.array([q for _, q in inside]), lab, col, "points"))
        if outside:
            ser.append(svg.Series(np.array([i for i, _ in outside], float), np.array([q for _, q in outside]),
                                  f"{lab} (off the scale, drawn at the edge)", col, "hollow"))
    return Markup(svg.plot(ser, title="flexid / published, per row of the table", xlabel="row", ylabel="ratio [1]",
                           hlines=[1.0], height=220, ylim=(-0.05, clip + 0.05)))


def render_report(results: Sequence[Any], *, title: str = "flexid report", description: str = "",
                  published: Sequence[Any] = (), conclusion: str = "", tasks: Sequence[Any] = ()) -> str:
    """The report as one HTML string (see the module docstring).

    Parameters
    ----------
    results : sequence of Result
        What to show, in order.
    title, description, conclusion : str
        Free text (escaped).
    published : sequence of :class:`flexid.batch.Published`
        Seed numbers to put beside flexid's.
    tasks : sequence of :class:`flexid.batch.TaskRecord`
        Batch task records to list (status and errors).
    """
    paths = []
    for r in results:
        for i in r.inputs:
            if i.path and i.path not in paths and os.path.exists(i.path):
                try:
                    with open_h5(i.path, "a file named in a result") as f:
                        if f.attrs.get("content") == "result":
                            continue
                except Exception:  # noqa: BLE001
                    continue
                paths.append(i.path)
    recs = {p: _recording_info(p) for p in paths}
    sha = {i.path: i.sha256 for r in results for i in r.inputs}
    rec_views = [dict(v, sha256=sha.get(p)) for p, v in recs.items() if v is not None]

    def rec_of(r):
        for i in r.inputs:
            if recs.get(i.path):
                return recs[i.path]
        return None

    views = [_result_view(r, results, rec_of(r)) for r in results]
    pub = compare_published(published, results)
    pub_plot = _published_plot(pub)
    counts = {s: sum(t.status == s for t in tasks) for s in ("ok", "cached", "failed")}
    return _TPL.render(title=title, description=description, css=Markup(_CSS), version=__version__,
                       generated=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                       results=views, recordings=rec_views, published=pub, pub_plot=pub_plot,
                       pub_counts=count_published(pub),
                       conclusion=conclusion, tasks=list(tasks), counts=counts)


def write_report(results: Sequence[Any | str | os.PathLike], path: str | os.PathLike, **kw: Any) -> Path:
    """Render results (objects, or result files: every result in each file) to ``path``, atomically."""
    from flexid.data import atomic_path
    from flexid.results import list_results, load_result

    objs = []
    for r in results:
        if isinstance(r, (str, os.PathLike)) and Path(r).is_dir():
            # a batch output folder: every result file in it (not the staging area)
            for f in sorted(Path(r).rglob("*.h5")):
                if ".partial" not in f.parts:
                    objs.extend(load_result(f, n, check="warn") for n in list_results(f))
        elif isinstance(r, (str, os.PathLike)):
            objs.extend(load_result(r, n, check="warn") for n in list_results(r))
        else:
            objs.append(r)
    html_text = render_report(objs, **kw)
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(p, ".html.tmp") as tmp:
        tmp.write_text(html_text, encoding="utf-8")
    return p


_INDEX = """<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">
<meta http-equiv="Content-Security-Policy" content="default-src 'none'; style-src 'unsafe-inline'">
<title>{{ title }}</title><style>{{ css }}</style></head><body><h1>{{ title }}</h1>
<p class="meta">flexid {{ version }} &middot; generated {{ generated }}</p>
<p>Reproductions test the seeds (their published data, or their claims under their stated conditions); recoveries test that a pipeline gets back the published number the simulator was built from. They are counted apart and never added.</p>
<table><tr><th class="s" rowspan="2">report</th><th class="s" rowspan="2">job</th><th rowspan="2">tasks</th><th rowspan="2">failed</th><th colspan="3">reproductions</th><th colspan="3">recoveries</th><th class="s" rowspan="2">description</th></tr>
<tr><th>agree</th><th>differ</th><th>for information</th><th>agree</th><th>differ</th><th>for information</th></tr>
{% for r in rows %}<tr><td class="s"><a href="{{ r.href }}">{{ r.title }}</a></td><td class="s">{{ r.job }}</td><td>{{ r.tasks }}</td>
<td class="{{ 'bad' if r.failed else '' }}">{{ r.failed }}</td>
{% for k in ("reproduction", "recovery") %}<td class="ok">{{ r.counts[k].agree }}</td><td class="bad">{{ r.counts[k].differ }}</td><td>{{ r.counts[k].info }}</td>{% endfor %}
<td class="s">{{ r.description }}</td></tr>
{% endfor %}
<tr><th class="s" colspan="4">all reports</th>{% for k in ("reproduction", "recovery") %}<th class="ok">{{ total[k].agree }}</th><th class="bad">{{ total[k].differ }}</th><th>{{ total[k].info }}</th>{% endfor %}<th></th></tr>
</table></body></html>
"""


def write_index(entries: Sequence[tuple[Any, Any]], path: str | os.PathLike, *, title: str = "flexid reports") -> Path:
    """An index page linking the reports of several jobs: ``entries`` are ``(job, BatchSummary)``."""
    from flexid.data import atomic_path
    from flexid.results import load_result

    p = Path(path)
    rows = []
    for job, summary in entries:
        if job.report is None or not summary.reports:
            continue
        results = [load_result(t.result_file, check="warn") for t in summary.records if t.status in ("ok", "cached") and t.result_file]
        pub = compare_published(job.report.published, results)
        rows.append({"href": os.path.relpath(summary.reports[0], p.parent), "title": job.report.title or job.name,
                     "job": job.name, "tasks": len(summary.records), "failed": summary.n_failed, "n_pub": len(pub),
                     "counts": count_published(pub),
                     "agree": sum(r["verdict"] == "agrees" for r in pub),
                     "differ": sum(r["verdict"] in ("differs", "no value", "error", "missing") for r in pub),
                     "description": job.description})
    total = {k: {c: sum(r["counts"][k][c] for r in rows) for c in ("n", "agree", "differ", "info")}
             for k in ("reproduction", "recovery")}
    html_text = _ENV.from_string(_INDEX).render(title=title, css=Markup(_CSS), version=__version__, rows=rows, total=total,
                                                generated=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"))
    p.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(p, ".html.tmp") as tmp:
        tmp.write_text(html_text, encoding="utf-8")
    return p


def build_job_report(job: Any, summary: Any) -> Path:
    """The ``[report]`` of a batch job, from the results of its tasks (ok or cached)."""
    from flexid.results import load_result

    results = [load_result(t.result_file, check="warn") for t in summary.records if t.status in ("ok", "cached") and t.result_file]
    spec = job.report
    return write_report(results, Path(job.output) / spec.file, title=spec.title or job.name,
                        description=spec.description or job.description, published=spec.published,
                        conclusion=spec.conclusion, tasks=summary.records)
