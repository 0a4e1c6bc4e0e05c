"""ARX least squares streamed from HDF5 in chunks (issue 21.2) against the in-memory fit.

The record comes from an independent generator (a 2nd-order ARX system, noise on the
output through 1/A, an offset-free random input), written with flexid's writer; the
streamed fit must equal ``fit_arx`` (LS, no diagnostics) to 1e-10 relative whatever the
chunk size, and its peak memory must not grow with the record.
"""

import tracemalloc

import numpy as np
import pytest
from scipy import signal

from flexid.data import Experiment, Recording, Signal, read, write
from flexid.errors import IdentificationError, NotFoundError
from flexid.identify.arx import fit_arx
from flexid.identify.streaming import fit_arx_stream

DEN = [1.0, -1.5, 0.7]
NUM = [0.0, 0.2, 0.1]


def _record(path, n, seed=0):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    y = signal.lfilter(NUM, DEN, u) + signal.lfilter([1.0], DEN, 0.02 * rng.standard_normal(n))
    e = Experiment("run", "random", [Signal("torque", u, "N*m"), Signal("theta", y, "rad")], 1000.0)
    write(Recording([e], source="recorded"), path)
    return path


@pytest.mark.parametrize("chunk", [997, 20_000, 1 << 20])
def test_streamed_fit_equals_the_in_memory_fit(tmp_path, chunk):
    p = _record(tmp_path / "r.h5", 60_000)
    ref = fit_arx(read(p)["run"], input="torque", output="theta", na=2, nb=1, nk=1, diagnostics=False)
    s = fit_arx_stream(p, "run", input="torque", output="theta", na=2, nb=1, nk=1, chunk_samples=chunk)
    np.testing.assert_allclose(s.values, ref.values, rtol=1e-10)
    np.testing.assert_allclose(s.covariance, ref.covariance, rtol=1e-8)
    assert s.names == ref.names and s.units == ref.units
    # and the generator's truth, within 4 standard errors
    truth = np.r_[DEN[1:], NUM[1:]]
    assert np.all(np.abs(s.values - truth) < 4 * s.stderr)
    np.testing.assert_allclose(sorted(m.freq_hz for m in s.poles), sorted(m.freq_hz for m in ref.poles), rtol=1e-9)


def test_memory_does_not_grow_with_the_record(tmp_path):
    peaks = []
    for n in (200_000, 800_000):
        p = _record(tmp_path / f"r{n}.h5", n, seed=1)
        tracemalloc.start()
        fit_arx_stream(p, "run", input="torque", output="theta", na=2, nb=1, nk=1, chunk_samples=20_000)
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
    # 4x the samples (12.8 MB of signals for the long one): the peak stays that of a chunk
    assert peaks[1] < 1.5 * peaks[0] and peaks[1] < 6e6, peaks


def test_bad_input(tmp_path):
    p = _record(tmp_path / "r.h5", 2000)
    with pytest.raises(NotFoundError, match=r"r.h5: no experiment 'walk' \(has: run\)"):
        fit_arx_stream(p, "walk", input="torque", output="theta", na=2, nb=1)
    with pytest.raises(NotFoundError, match=r"experiment 'run' has no signal 'force' \(has: "):
        fit_arx_stream(p, "run", input="force", output="theta", na=2, nb=1)
    with pytest.raises(IdentificationError, match=r"2000 samples are too few for na=1500"):
        fit_arx_stream(p, "run", input="torque", output="theta", na=1500, nb=1)


def test_cli_stream_equals_the_in_memory_cli_and_refuses_what_it_cannot_do(tmp_path):
    import json

    from typer.testing import CliRunner

    from cli.main import app

    p = _record(tmp_path / "r.h5", 30_000, seed=2)
    before = p.read_bytes()
    runner = CliRunner()
    base = ["arx", str(p), "-e", "run", "-u", "torque", "-y", "theta", "--na", "2", "--nb", "1", "--json"]
    a = runner.invoke(app, base + ["--no-diagnostics"])
    b = runner.invoke(app, base + ["--stream", "--chunk-samples", "4096", "-o", str(tmp_path / "s.h5")])
    assert a.exit_code == 0 and b.exit_code == 0, (a.output, b.output)
    pa, pb = json.loads(a.output)["params"], json.loads(b.output)["params"]
    for k in pa:
        assert pb[k]["value"] == pytest.approx(pa[k]["value"], rel=1e-10)
    assert p.read_bytes() == before and (tmp_path / "s.h5").exists()
    bad = runner.invoke(app, base + ["--stream", "--prefilter", "2:10", "--detrend", "constant"])
    assert bad.exit_code == 2 and "fit_arx_stream: prefilter needs the in-memory fit (fit_arx; flexid arx without " \
                                  "--stream): the streamed sums are made of the samples as stored" in bad.output
    c = runner.invoke(app, base + ["--stream", "--detrend", "linear"])     # a shared option reaches the stream
    ref = fit_arx(read(p)["run"], input="torque", output="theta", na=2, nb=1, diagnostics=False, detrend="linear")
    assert c.exit_code == 0, c.output
    np.testing.assert_allclose([v["value"] for v in json.loads(c.output)["params"].values()], ref.values, rtol=1e-10)
    bad = runner.invoke(app, base + ["--stream", "--solver", "iv"])
    assert bad.exit_code == 2 and "fit_arx_stream: solver 'iv' needs the in-memory fit" in bad.output
    bad = runner.invoke(app, base + ["--chunk-samples", "10"])
    assert bad.exit_code == 2 and "--chunk-samples: only with --stream" in bad.output


def test_dask_per_chunk_sums_equal_the_in_memory_fit(tmp_path):
    """One task per chunk range on a LocalCluster started outside flexid, passed by address."""
    distributed = pytest.importorskip("distributed")
    p = _record(tmp_path / "r.h5", 40_000, seed=4)
    ref = fit_arx(read(p)["run"], input="torque", output="theta", na=2, nb=1, nk=1, diagnostics=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None,
                                  silence_logs=40) as cluster:
        with distributed.Client(cluster.scheduler_address) as c, distributed.get_task_stream(client=c) as ts:
            s = fit_arx_stream(p, "run", input="torque", output="theta", na=2, nb=1, nk=1, chunk_samples=6001,
                               scheduler=cluster.scheduler_address)
        done = sum("_range_task" in str(t["key"]) for t in ts.data)   # the tasks ran there: one per chunk and pass
    np.testing.assert_allclose(s.values, ref.values, rtol=1e-10)
    np.testing.assert_allclose(s.covariance, ref.covariance, rtol=1e-8)
    passes = s.settings["streaming"]["passes_over_the_file"]
    assert s.settings["streaming"]["scheduler"] == cluster.scheduler_address
    assert done == 7 * passes, (done, passes)   # (40000 - 2 rows) / 6001 -> 7 chunks
    truth = np.r_[DEN[1:], NUM[1:]]
    assert np.all(np.abs(s.values - truth) < 4 * s.stderr)


def test_unreachable_scheduler_is_one_line_error(tmp_path):
    pytest.importorskip("distributed")
    dask = pytest.importorskip("dask")
    from flexid.errors import OptionError

    p = _record(tmp_path / "r.h5", 2000)
    with dask.config.set({"distributed.comm.timeouts.connect": "0.5s"}), \
            pytest.raises(OptionError, match=r"arx stream: scheduler tcp://127\.0\.0\.1:9: no Dask scheduler answers"):
        fit_arx_stream(p, "run", input="torque", output="theta", na=2, nb=1, scheduler="tcp://127.0.0.1:9")


def test_batch_step_arx_stream_equals_the_in_memory_step(tmp_path):
    from flexid.batch import load_job, run_job
    from flexid.results import load_result

    (tmp_path / "data").mkdir()
    _record(tmp_path / "data" / "r.h5", 30_000, seed=5)
    job = tmp_path / "job.toml"
    step = ('[[steps]]\nname = "{n}"\nrun = "{r}"\nexperiments = ["run"]\n[steps.options]\ninput = "torque"\n'
            'output = "theta"\nna = 2\nnb = 1\n{extra}\n')
    job.write_text('name = "s"\ninputs = ["data/*.h5"]\noutput = "out"\n\n'
                   + step.format(n="mem", r="arx", extra="diagnostics = false")
                   + step.format(n="stream", r="arx.stream", extra="chunk_samples = 4099"))
    s = run_job(load_job(job), workers=0)
    assert s.n_ok == 2 and s.n_failed == 0, [r.error for r in s.records]
    v = {r.id.split("/")[-1]: load_result(r.result_file) for r in s.records}
    np.testing.assert_allclose(v["stream"].values, v["mem"].values, rtol=1e-10)
    assert v["stream"].settings["streaming"]["chunk_samples"] == 4099
    # an option the streamed fit does not have is refused by name before anything runs
    from flexid.batch.steps import check_options

    bad = check_options("arx.stream", {"input": "torque", "output": "theta", "na": 2, "nb": 1, "prefilter": [2, 10]})
    assert bad == ("prefilter", "step 'arx.stream': prefilter needs the in-memory fit (fit_arx; flexid arx without "
                                "--stream): the streamed sums are made of the samples as stored (filter the record "
                                "first)")


@pytest.mark.parametrize("na,nb,nk", [(2, 1, 1), (0, 3, 0), (3, 0, 2)])
def test_the_streamed_columns_are_the_regressor_of_fit_arx(na, nb, nk):
    """The shifted views the sums are built from, with their signs, are build_arx_regressor's phi exactly."""
    from flexid.identify.arx import build_arx_regressor
    from flexid.identify.streaming import _columns

    rng = np.random.default_rng(7)
    y, u = rng.standard_normal(50), rng.standard_normal(50)
    phi, t = build_arx_regressor(y, u, na=na, nb=nb, nk=nk)
    k0 = max(na, nk + nb)
    cols, signs = _columns(y, u, k0, {"na": na, "nb": nb, "nk": nk})
    np.testing.assert_array_equal(np.column_stack([s * c for s, c in zip(signs, cols)]), phi)
    np.testing.assert_array_equal(y[k0:], t)


def test_streamed_fit_refuses_bad_options_by_name():
    """The options type's rules (ArxStreamOptions), before the file is opened."""
    from flexid.errors import OptionError

    kw = dict(input="torque", output="theta", na=2, nb=1)
    with pytest.raises(OptionError, match=r"^fit_arx_stream: max_refinements must be an integer >= 1, got 0$"):
        fit_arx_stream("missing.h5", "run", max_refinements=0, **kw)
    with pytest.raises(OptionError, match=r"^fit_arx_stream: scheduler must be an address like tcp://host:8786, "
                                          r"got 8786$"):
        fit_arx_stream("missing.h5", "run", scheduler=8786, **kw)
    with pytest.raises(OptionError, match=r"^fit_arx_stream: chunk_samples must be an integer >= 1, got 2.5$"):
        fit_arx_stream("missing.h5", "run", chunk_samples=2.5, **kw)
    with pytest.raises(OptionError, match=r"^fit_arx_stream: unknown option\(s\) chunk \(options: input, output, "):
        fit_arx_stream("missing.h5", "run", chunk=100, **kw)


def _offset_record(path, n, seed):
    """The generator's system measured as a rig measures it: the input sensor with noise, an offset
    and a drift, the output encoder quantised (1e-4 rad) with an offset and a drift."""
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    y = signal.lfilter(NUM, DEN, u) + signal.lfilter([1.0], DEN, 0.02 * rng.standard_normal(n))
    k = np.arange(n)
    um = u + 0.01 * rng.standard_normal(n) + 0.4 + 2e-5 * k
    ym = np.round((y - 1.2 + 1e-5 * k) / 1e-4) * 1e-4
    e = Experiment("run", "random", [Signal("torque", um, "N*m"), Signal("theta", ym, "rad")], 1000.0)
    write(Recording([e], source="recorded"), path)
    return path


@pytest.mark.parametrize("detrend", ["constant", "linear"])
def test_streamed_detrend_is_the_in_memory_fits(tmp_path, detrend):
    """``detrend`` is shared with fit_arx (ArxBaseOptions): the streamed trend (one more pass over the
    file) and fit equal the in-memory ones to 1e-10 relative, and the trends are reported alike."""
    p = _offset_record(tmp_path / "r.h5", 20_000, seed=3)
    kw = dict(input="torque", output="theta", na=2, nb=1, nk=1, detrend=detrend)
    ref = fit_arx(read(p)["run"], diagnostics=False, **kw)
    s = fit_arx_stream(p, "run", chunk_samples=997, **kw)
    np.testing.assert_allclose(s.values, ref.values, rtol=1e-10)
    np.testing.assert_allclose(s.covariance, ref.covariance, rtol=1e-8)
    for sig in ("torque", "theta"):
        a, b = s.settings["trends"]["run"][sig], ref.settings["trends"]["run"][sig]
        assert a["kind"] == b["kind"] == detrend and a["units"] == b["units"]
        assert a["offset"] == pytest.approx(b["offset"], rel=1e-12) and a["slope"] == pytest.approx(b["slope"],
                                                                                                    rel=1e-9, abs=0)
    if detrend == "linear":   # the drift removed: the generator's truth within 4 standard errors
        assert np.all(np.abs(s.values - np.r_[DEN[1:], NUM[1:]]) < 4 * s.stderr)


def test_fit_arx_options_the_stream_cannot_honour_are_refused_with_the_reason(tmp_path):
    """Every option of fit_arx is either shared (ArxBaseOptions) or refused by name with a reason."""
    import dataclasses

    from flexid.errors import OptionError
    from flexid.identify.arx import ArxBaseOptions, ArxOptions
    from flexid.identify.streaming import ArxStreamOptions

    shared = {f.name for f in dataclasses.fields(ArxBaseOptions)}
    assert {f.name for f in dataclasses.fields(ArxOptions)} - shared <= set(ArxStreamOptions.REFUSED)
    assert shared <= {f.name for f in dataclasses.fields(ArxStreamOptions)}
    kw = dict(input="torque", output="theta", na=2, nb=1)
    with pytest.raises(OptionError, match=r"^fit_arx_stream: fixed_den needs the in-memory fit \(fit_arx; flexid arx "
                                          r"without --stream\): the streamed fit estimates every coefficient$"):
        fit_arx_stream("missing.h5", "run", fixed_den=[1.0, float("nan"), float("nan")], **kw)
    with pytest.raises(OptionError, match=r"^fit_arx_stream: max_lag, coherence_min needs the in-memory fit .*the "
                                          r"whole residual and record$"):
        fit_arx_stream("missing.h5", "run", max_lag=5, coherence_min=0.5, **kw)
    with pytest.raises(OptionError, match=r"^fit_arx_stream: solver 'tls' needs the in-memory fit .*tls and iv need "
                                          r"the whole regressor$"):
        fit_arx_stream("missing.h5", "run", solver="tls", **kw)
    with pytest.raises(OptionError, match=r"^fit_arx_stream: detrend must be one of none, constant, linear, "
                                          r"got 'mean'$"):
        fit_arx_stream("missing.h5", "run", detrend="mean", **kw)
