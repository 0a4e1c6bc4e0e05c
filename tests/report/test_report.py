"""The HTML report: self-contained, escaped, with the plots and tables results carry."""

from __future__ import annotations

import re

from flexid.batch.job import Published
from flexid.report import compare_published, render_report, select_value, write_report
from flexid.results import Result, Table

from .helpers import A, EVIL, make_results


def test_self_contained_with_plots_and_tables(tmp_path):
    _, results = make_results(tmp_path)
    html = render_report(results, title="beam report")
    # no external resources, no scripts of its own
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", html)
    assert "<script" not in html.lower()
    assert html.count("<svg") >= 6  # Bode (mag+phase) x 2, Welch, residual tests
    assert "Bode plot" in html and "95 % confidence" in html
    assert "Residual autocorrelation" in html and "cross-correlation" in html
    assert "Simulation on the estimation record &#39;noise_1&#39;" in html and "Welch estimate" in html
    # parameter table with intervals and /truth comparison from the input recording
    assert "95 % low" in html and "/truth" in html and "truth inside 95 %" in html
    assert "Provenance" in html and results[0].inputs[0].sha256 in html
    assert f"{A[1]:.6g}" in html


def test_strings_from_data_and_jobs_are_escaped(tmp_path):
    _, results = make_results(tmp_path, description=EVIL)
    bad = results[0].replace(warnings=(EVIL,), tables={"notes": Table(("what", "value"), ((EVIL, 1.0),))})
    pub = Published(EVIL, 1.0, EVIL, EVIL, "", "", note=EVIL)
    html = render_report([bad, *results[1:]], title=EVIL, description=EVIL, published=[pub], conclusion=EVIL)
    assert "<script>document" not in html and "<img src=x" not in html
    assert "&lt;script&gt;" in html
    assert "default-src 'none'" in html  # and a CSP that would block any script anyway


def test_published_comparison_and_selectors(tmp_path):
    _, results = make_results(tmp_path)
    arx = results[0].replace(settings={**results[0].settings, "batch": {"step": "H1", "input": "rec.h5"}})
    f = select_value(arx, "pole.freq_hz", near=5.0)
    assert abs(f - 5.0) < 0.05 and f.stderr > 0
    assert select_value(arx, "param.a1") == arx["a1"]
    assert select_value(arx, "den[1]") == arx.model.den[1]
    assert select_value(arx, "table.gains.dc_gain") == arx.dcgain
    rows = compare_published([Published("f", 5.0, "Hz", "eq. x", "H1", "pole.freq_hz", tol_pct=2.0),
                              Published("a1", 0.0 + 1.0, "1", "eq. y", "H1", "param.a1", tol_pct=1.0)], [arx])
    assert rows[0]["verdict"] == "agrees" and "within" in rows[0]["sentence"]
    assert rows[1]["verdict"] == "differs" and "more than the tolerance" in rows[1]["sentence"]


def test_write_report_from_files_and_generic_sections(tmp_path):
    _, results = make_results(tmp_path)
    files = []
    for i, r in enumerate(results):
        p = tmp_path / f"r{i}.h5"
        r.save(p)
        files.append(p)
    import numpy as np

    t = np.linspace(0, 1, 200)
    val = Result(method="validate", name="val", arrays={"time": t, "q1": np.sin(t), "q1_ref": np.cos(t)},
                 tables={"comparison": Table(("controller", "rms error [rad]"), (("rigid", 0.1), ("decoupling", 0.01)))})
    fric = Result(method="friction.map", name="fm",
                  tables={"points": Table(("velocity [rad/s]", "torque [N*m]"), ((-1.0, -2.0), (1.0, 2.0), (2.0, 2.5)))})
    stage = Result(method="regress.stage", name="links", names=("A1",), values=[6.4],
                   arrays={"8.2:measured": np.sin(t), "8.2:reconstructed": np.sin(t) + 0.01})
    reg = Result(method="regress", name="reg", names=("A1",), values=[6.4], stages=(stage,))
    vp, fp, rp = tmp_path / "val.h5", tmp_path / "fm.h5", tmp_path / "reg.h5"
    val.save(vp)
    fric.save(fp)
    reg.save(rp)
    out = write_report([*files, vp, fp, rp], tmp_path / "rep" / "r.html", title="files")
    html = out.read_text()
    assert "Time history: q1" in html and "Friction map (points)" in html and "decoupling" in html
    assert "stage links: equation 8.2: measured against reconstructed" in html
