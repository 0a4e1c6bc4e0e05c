"""``flexid batch``, ``flexid report`` and ``flexid demo`` through typer's CliRunner."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from cli.main import app


def _helpers():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "batch" / "helpers.py"
    spec = importlib.util.spec_from_file_location("_batch_helpers", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


_h = _helpers()
JOB, make_job = _h.JOB, _h.make_job


def _runner():
    try:
        return CliRunner(mix_stderr=False)
    except TypeError:
        return CliRunner()


def test_batch_ok_then_cached(tmp_path):
    job = make_job(tmp_path, 2)
    r = _runner().invoke(app, ["batch", str(job), "--workers", "0", "--no-progress"])
    assert r.exit_code == 0, r.output
    assert "4 tasks, 4 computed, 0 reused, 0 failed" in r.stdout
    r = _runner().invoke(app, ["batch", str(job), "--workers", "0", "--json"])
    assert r.exit_code == 0
    d = json.loads(r.stdout)
    assert d["cached"] == 4 and d["failed"] == 0 and d["summary_parquet"].endswith("summary.parquet")


def test_batch_some_inputs_fail_exit_1(tmp_path):
    job = make_job(tmp_path, 3, bad=2)
    r = _runner().invoke(app, ["batch", str(job), "--workers", "0", "--no-progress"])
    assert r.exit_code == 1
    assert "2 failed" in r.stdout and "failed t:rec002/fit" in r.stdout and "no signal 'theta'" in r.stdout


def test_batch_bad_job_exit_2_names_line(tmp_path):
    job = make_job(tmp_path, 1, text=JOB.replace("na = 2", "na = -1.5", 1))
    r = _runner().invoke(app, ["batch", str(job)])
    assert r.exit_code == 2
    line = JOB.splitlines().index("na = 2") + 1
    assert f"job.toml:{line}: steps[0].options.na: must be of type int" in (r.stderr or r.output)


def test_report_command(tmp_path):
    job = make_job(tmp_path, 1)
    assert _runner().invoke(app, ["batch", str(job), "-j", "0", "--no-progress"]).exit_code == 0
    files = sorted((tmp_path / "out").glob("rec000/*.h5"))
    out = tmp_path / "r.html"
    r = _runner().invoke(app, ["report", *map(str, files), "-o", str(out), "--title", "<b>x</b>"])
    assert r.exit_code == 0, r.output
    html = out.read_text()
    assert "&lt;b&gt;x&lt;/b&gt;" in html and html.count("<svg") >= 4
    r = _runner().invoke(app, ["report", str(tmp_path / "missing.h5"), "-o", str(out)])
    assert r.exit_code == 2 and "no such file" in (r.stderr or r.output)


def test_demo_command(tmp_path):
    r = _runner().invoke(app, ["demo", "--out", str(tmp_path / "demo")])
    assert r.exit_code == 0, r.output
    assert "report:" in r.stdout and (tmp_path / "demo" / "report.html").exists()
    assert "H1" in r.stdout and "arx.series" in r.stdout and "failed" not in r.stdout, r.stdout


def test_batch_scheduler_without_answer_exit_2(tmp_path):
    import pytest

    dask = pytest.importorskip("dask")
    pytest.importorskip("distributed")
    job = make_job(tmp_path, 1)
    with dask.config.set({"distributed.comm.timeouts.connect": "0.5s"}):
        r = _runner().invoke(app, ["batch", str(job), "--scheduler", "tcp://127.0.0.1:9", "--no-progress"])
    assert r.exit_code == 2
    err = r.stderr if hasattr(r, "stderr") else r.output
    assert "--scheduler tcp://127.0.0.1:9: no Dask scheduler answers" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
