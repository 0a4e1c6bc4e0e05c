"""Running jobs: pool and Dask agree, failures are isolated, reruns skip, kill -9 loses nothing."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from flexid.batch import load_job, run_job
from flexid.results import load_result

from .helpers import JOB, make_job, make_recording


def _values(summary):
    return {r.id: load_result(r.result_file).values for r in summary.records if r.result_file}


def test_inline_run_summary_and_cache(tmp_path):
    job = load_job(make_job(tmp_path, 3, bad=1))
    s = run_job(job, workers=0)
    assert (s.n_ok, s.n_failed, s.exit_code) == (4, 2, 1)
    failed = [r for r in s.records if r.status == "failed"]
    assert all(r.id.startswith("rec001/") for r in failed)
    assert "no signal 'theta'" in failed[0].error and "other" in failed[0].error
    # every result its own file, with the batch key stored in the settings
    for r in s.records:
        if r.status == "ok":
            res = load_result(r.result_file)
            assert res.settings["batch"]["input_sha256"] == r.input_sha256
            assert Path(r.result_file).parent.name == Path(r.input).stem
    df = pd.read_parquet(s.summary_parquet)
    assert list(df["status"]) == [r.status for r in s.records]
    assert pd.read_csv(s.summary_csv).shape[0] == 6
    assert df.loc[df.status == "failed", "error"].str.contains("theta").all()
    # rerun: finished ones are reused, failed ones retried (and fail again)
    s2 = run_job(job, workers=0)
    assert (s2.n_cached, s2.n_ok, s2.n_failed) == (4, 0, 2)
    # a changed input or changed settings invalidate exactly the affected results
    make_recording(tmp_path / "data" / "rec002.h5", 7)
    s3 = run_job(job, workers=0)
    assert {r.id for r in s3.records if r.status == "ok"} == {"rec002/fit", "rec002/iv"}
    job2 = load_job(make_job(tmp_path, 0, text=job.text.replace('solver = "iv"', 'solver = "tls"')))
    s4 = run_job(job2, workers=0)
    assert {r.id for r in s4.records if r.status == "ok"} == {"rec000/iv", "rec002/iv"}


def test_process_pool_and_dask_give_identical_results(tmp_path):
    pytest.importorskip("distributed")
    job = load_job(make_job(tmp_path, 3))
    a = run_job(job, workers=2)
    va = _values(a)
    b = run_job(job, workers=2, scheduler="local", force=True)
    vb = _values(b)
    assert a.n_ok == b.n_ok == 6 and b.scheduler == "local"
    assert va.keys() == vb.keys()
    for k in va:
        np.testing.assert_array_equal(va[k], vb[k])
    c = run_job(job, workers=0, force=True)
    for k, v in _values(c).items():
        np.testing.assert_array_equal(va[k], v)


def test_dependent_steps_and_failed_dependency(tmp_path):
    text = (JOB + '\n[[steps]]\nname = "cmp"\nrun = "arx.series"\nuses = {h1 = "fit", h2 = "iv"}\n')
    job = load_job(make_job(tmp_path, 2, bad=0, text=text))
    s = run_job(job, workers=0)
    st = {r.id: r for r in s.records}
    assert st["rec001/cmp"].status == "ok"
    assert st["rec000/cmp"].status == "failed" and "dependency fit, iv failed" in st["rec000/cmp"].error
    assert load_result(st["rec001/cmp"].result_file).method == "arx.series"


def test_progress_callback(tmp_path):
    seen = []
    run_job(load_job(make_job(tmp_path, 2)), workers=0, progress=seen.append)
    assert seen[0].remaining == 4 and seen[-1].done == 4 and seen[-1].remaining == 0


def test_sigkill_mid_run_then_resume(tmp_path):
    # 16 inputs x 2 steps, one worker; kill -9 the whole process group once a few results exist
    job_path = make_job(tmp_path, 16, n=30000)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "cli.main", "batch", str(job_path), "--workers", "1", "--no-progress", "--no-report"]
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2]))
    p = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         start_new_session=True)
    t0 = time.time()
    while time.time() - t0 < 60:
        done = list(out.glob("rec*/*.h5"))
        if len(done) >= 3 or p.poll() is not None:
            break
        time.sleep(0.01)
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    finished = sorted(out.glob("rec*/*.h5"))
    assert finished, "nothing finished before the kill"
    assert len(finished) < 32, "the run ended before it could be killed"
    # nothing finished is lost, nothing partial is left among the results
    for f in finished:
        load_result(f)
    stray = [q for q in out.rglob("*") if q.is_file() and ".partial" not in q.parts and q.suffix != ".h5"
             and q.name != ".flexid-job.json"]  # the folder's owner record is written first, on purpose
    assert not stray
    # resume: what was finished is reused, the rest computed, the staging area cleaned
    s = run_job(load_job(job_path), workers=0)
    assert s.n_failed == 0 and s.n_cached == len(finished) and s.n_ok == 32 - len(finished)
    assert not (out / ".partial").exists()
    assert len(list(out.glob("rec*/*.h5"))) == 32


def test_include_job_builds_reports_and_index(tmp_path):
    from .helpers import JOB

    make_job(tmp_path, 1)
    rep = '\n[report]\ntitle = "T"\n[[report.published]]\nquantity = "f"\npublished = 5.0\nunits = "Hz"\nstep = "fit"\nvalue = "pole.freq_hz"\ntol_pct = 5.0\nkind = "recovery"\nwhy = "the generator was built with it"\n'
    for k in ("a", "b"):
        (tmp_path / f"{k}.toml").write_text(JOB.replace('name = "t"', f'name = "{k}"').replace('output = "out"', f'output = "build/{k}"') + rep)
    (tmp_path / "all.toml").write_text('include = ["a.toml", "b.toml"]\n')
    s = run_job(load_job(tmp_path / "all.toml"), workers=0)
    assert s.exit_code == 0 and len(s.children) == 2 and len(s.reports) == 2
    html = s.index.read_text()
    assert s.index == tmp_path / "build" / "index.html" and 'href="a/report.html"' in html
    assert "agrees" in (tmp_path / "build" / "a" / "report.html").read_text()
    # one recovery row per report, both agreeing; no reproduction: counted apart, never added
    assert '<th class="s" colspan="4">all reports</th><th class="ok">0</th><th class="bad">0</th><th>0</th>' \
           '<th class="ok">2</th><th class="bad">0</th><th>0</th>' in html


def test_job_on_an_existing_cluster_by_address(tmp_path):
    """A cluster flexid did not start, passed by its address: the same result values as the local pool,
    the start-up timed apart, and a rerun reuses every result."""
    distributed = pytest.importorskip("distributed")
    job = load_job(make_job(tmp_path, 1))
    a = run_job(job, workers=0)  # in-process: the same values as the pool (test above)
    va = _values(a)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None,
                                  silence_logs=40) as cluster:
        b = run_job(job, workers=1, scheduler=cluster.scheduler_address, force=True)
        assert b.scheduler == cluster.scheduler_address and b.n_ok == 2 and b.n_failed == 0
        assert b.timings["startup"] > 0
        vb = _values(b)
        assert va.keys() == vb.keys()
        for k in va:
            np.testing.assert_array_equal(va[k], vb[k])
        c = run_job(job, workers=1, scheduler=cluster.scheduler_address)
        assert c.n_cached == 2 and "startup" not in c.timings  # nothing to run: no client, no plugin
        # the summary row of a reused result equals the computed one
        assert [r.metrics for r in c.records] == [r.metrics for r in b.records]


def test_unreachable_scheduler_is_one_line_error(tmp_path):
    pytest.importorskip("distributed")
    from flexid.errors import OptionError

    dask = pytest.importorskip("dask")
    job = load_job(make_job(tmp_path, 1))
    with dask.config.set({"distributed.comm.timeouts.connect": "0.5s"}), \
            pytest.raises(OptionError, match=r"--scheduler tcp://127\.0\.0\.1:9: no Dask scheduler answers"):
        run_job(job, workers=1, scheduler="tcp://127.0.0.1:9")
