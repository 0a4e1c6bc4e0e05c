"""Issue 19, point 5: the report's figures as engineers expect them, checked in the SVG.

Units on the axes from the signals' metadata, the compare plot on the validation record
with "fit: xx %", symmetric residual plots with the shaded region and lag 0 off the
scale, a pole-zero map with the unit circle and pole regions, a model band on the Bode
plot, low-coherence Welch bins marked, wrapped phase, the legend outside the data, a
linear clipped ratio plot that draws every row, and a table of contents.
"""

from __future__ import annotations

import re
import warnings

import numpy as np
import scipy.signal as ss

from flexid.batch.job import Published
from flexid.data import Experiment, Recording, Signal, read, write
from flexid.errors import FlexidWarning
from flexid.identify.arx import fit_arx
from flexid.report import render_report
from flexid.report import svg
from flexid.report.render import _published_plot

FS = 100.0


def _two_records(*, seed: int, n: int, arx_noise: bool) -> list:
    """Estimation and validation records of the 2nd-order system (independent generator):
    equation noise through 1/A (``arx_noise``) or white output noise."""
    rng = np.random.default_rng(seed)
    den = [1.0, -1.6, 0.8]
    exps = []
    for name in ("est", "val"):
        u = rng.standard_normal(n)
        e = 0.01 * rng.standard_normal(n)
        y = ss.lfilter([0.0, 0.1, 0.05], den, u) + (ss.lfilter([1.0], den, e) if arx_noise else e)
        exps.append(Experiment(name, "random", [Signal("torque", u, "N*m"), Signal("theta", y, "rad")], FS))
    return exps


def _arx_with_validation(tmp_path):
    """2nd-order ARX system (independent generator); estimation and validation records."""
    exps = _two_records(seed=4, n=3000, arx_noise=True)
    path = tmp_path / "rec.h5"
    write(Recording(exps), path)
    rec = read(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlexidWarning)
        return fit_arx(["est"], recording=rec, input="torque", output="theta", na=2, nb=2, nk=0,
                       validate_on=["val"], name="arx")


def _sections(html: str) -> dict[str, str]:
    """Figure title -> its SVG markup."""
    return {t: body for t, body in re.findall(r"<h3>([^<]*)</h3><div class=\"plots\">(.*?)</div>", html, flags=re.S)}


def test_report_figures(tmp_path):
    r = _arx_with_validation(tmp_path)
    html = render_report([r, r.replace(name="arx2"), r.replace(name="arx3"), r.replace(name="arx4")])
    figs = _sections(html)
    # compare plot: the validation record first, "fit: xx %" in the legend, units on the axis
    val = next(b for t, b in figs.items() if t.startswith("Simulation on the validation record &#39;val&#39;"))
    fit = float(re.search(r"\(fit: ([0-9.]+) %\)", val).group(1))
    # the same convention as fit_arx(validate_on=) (the whole record is drawn here); printed to 0.1
    assert abs(fit - r.fit["validation_nrmse_simulation_pct"]) <= 0.051
    assert ">theta [rad]<" in val and "simulation error [rad]" in val
    assert any(t.startswith("Simulation on the estimation record &#39;est&#39;") for t in figs)
    # Welch/Bode: magnitude in dB re the signals' units, a delta-method band, wrapped phase
    bode = figs["Welch estimate from the time data against the model"]
    assert "magnitude [dB re 1 rad/(N*m)]" in bode
    assert "95 % band (delta method)" in bode and "<polygon" in bode
    assert "coherence &gt;= 0.9" in bode
    phase = bode.split("<svg")[2]
    ticks = [float(v) for v in re.findall(r'text-anchor="end">(-?\d+)</text>', phase)]
    assert min(ticks) == -200 and max(ticks) == 200  # a fixed, wrapped range
    box_h = float(re.search(r'<rect x="64" y="\d+" width="\d+" height="(\d+)"', phase).group(1))
    px_per_deg = box_h / 400.0
    for pts in re.findall(r'<polyline[^>]*points="([^"]+)"', phase):
        y = np.array([float(p.split(",")[1]) for p in pts.split()])
        # no line is drawn across a wrap: a jump of 360 degrees breaks the curve instead
        assert np.max(np.abs(np.diff(y)), initial=0.0) < 180 * px_per_deg
    # residuals: lags -25..25, shaded band at the test's level, lag 0 off the scale
    res = next(b for t, b in figs.items() if t.startswith("Residual autocorrelation"))
    assert "99 % confidence region" in res and "<polygon" in res
    ticks = [float(v) for v in re.findall(r'text-anchor="middle">(-?\d+)</text>', res)]
    assert min(ticks) <= -20 and max(ticks) >= 20
    # pole-zero map: the unit circle (radius 1 in data units: equal scales) and the pole regions
    pz = figs["Pole-zero map (z-plane)"]
    assert 'class="unit-circle"' in pz and 'class="ellipse"' in pz and 'class="pole"' in pz
    pts = np.array([[float(a), float(b)] for a, b in re.findall(r"([\d.]+),([\d.]+)",
                                                                   re.search(r'class="unit-circle"[^>]*points="([^"]+)"', pz).group(1))])
    w, h = np.ptp(pts[:, 0]), np.ptp(pts[:, 1])
    assert abs(w - h) < 2.0  # a circle, not an ellipse: both axes at one scale
    # a table of contents on a page of more than three results
    assert '<nav class="toc">' in html and html.count('<li><a href="#r') == 4


def test_legend_is_outside_the_data():
    x = np.linspace(0, 1, 50)
    out = svg.plot([svg.Series(x, x, "a long legend label for this curve")], width=800)
    rect = re.search(r'<rect x="(\d+)" y="(\d+)" width="(\d+)" height="(\d+)" fill="#fff"', out)
    right = int(rect.group(1)) + int(rect.group(3))
    legend_x = float(re.search(r'<text x="([\d.]+)" y="[\d.]+" class="l">a long legend', out).group(1))
    assert legend_x > right


def test_ratio_plot_draws_every_row():
    rows = [{"value": v, "published": 1.0, "cls": c} for v, c in ((1.0, "ok"), (0.0, "bad"), (5.0, "bad"), (-1.0, "bad"))]
    out = str(_published_plot(rows))
    # the log axis dropped the 0 and the -1 rows; now all four are drawn (two at the edges, hollow)
    assert out.count("<circle") == 4 and "off the scale" in out


def test_published_rows_and_toc_absent_for_short_pages(tmp_path):
    r = _arx_with_validation(tmp_path)
    html = render_report([r], published=[Published("pole", 1.0, "Hz", "eq. 1", "", "pole.freq_hz")])
    assert '<nav class="toc">' not in html


def test_a_quantity_that_does_not_exist_is_no_value():
    from flexid.report import compare_published
    from flexid.results import Result

    r = Result(method="validate.closed_loop", fit={"settling_time_s": None},
               settings={"batch": {"step": "rigid", "input": "x.h5"}})
    rows = compare_published([Published("settling", 3.0, "s", "thesis 8.5.1", "rigid", "fit.settling_time_s",
                                        kind="reproduction", why="stated")], [r])
    assert rows[0]["verdict"] == "no value" and rows[0]["kind"] == "reproduction"


def test_every_report_job_labels_every_row():
    from pathlib import Path

    from flexid.batch import load_job

    root = Path(__file__).resolve().parents[2] / "reports"
    kinds = {"recovery": 0, "reproduction": 0}
    for f in sorted(root.glob("*.toml")):
        job = load_job(f)  # refuses a row without kind or why
        for p in (job.report.published if job.report else ()):
            kinds[p.kind] += 1
            assert "fraction_inside_ci95" not in p.value  # a number the thesis does not state
    assert kinds["recovery"] > 0 and kinds["reproduction"] > 0


def test_order_selection_plot(tmp_path):
    from flexid.identify.arx import select_arx_order

    exps = _two_records(seed=5, n=2000, arx_noise=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlexidWarning)
        r = select_arx_order([exps[0]], input="torque", output="theta", orders=(1, 2, 3, 4), nk=(1,),
                             validate_on=[exps[1]])
    assert r.settings["recommended"]["na"] == 2  # the generator's order
    figs = _sections(render_report([r]))
    body = figs["Order selection: AIC and BIC (lower is better) and the validation fit"]
    assert "recommended: na = 2, nb = 1, nk = 1" in body and "BIC, nk = 1" in body and 'class="pole"' in body
