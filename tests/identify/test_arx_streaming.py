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
    assert bad.exit_code == 2 and "--stream: fits plain least squares on the file as it is; --prefilter, " \
                                  "--detrend constant need the in-memory fit" in bad.output
    bad = runner.invoke(app, base + ["--chunk-samples", "10"])
    assert bad.exit_code == 2 and "--chunk-samples: only with --stream" in bad.output
