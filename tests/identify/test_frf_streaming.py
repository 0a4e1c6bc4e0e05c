"""Stepped-sine and Welch FRFs read from HDF5 in chunks (issue 21.2) against the in-memory FRFs.

Records come from a generator written here: a lightly damped mode discretised exactly
(ZOH) and run with ``lfilter``, driven by stepped sines (segments starting at arbitrary
samples, frequencies whose period is no whole number of samples) or by seeded noise,
with noise on the input and the output, offsets on both, and quantisation of the output
(an encoder in mrad). The streamed FRF must equal the in-memory one to 1e-10 relative for
chunk sizes that split segments and blocks anywhere; both must match the system's own
frequency response within their confidence radius.
"""

from __future__ import annotations

import tracemalloc

import h5py
import numpy as np
import pytest
from scipy import signal

from flexid.data import Experiment, Recording, Segments, Signal, read, write
from flexid.errors import DataFormatError, OptionError
from flexid.identify.broadband import measure_broadband_frf
from flexid.identify.stepped_sine import measure_frf
from flexid.identify.streaming import measure_broadband_frf_stream, measure_frf_stream

FS = 500.0


def _plant(f0=12.0, zeta=0.05):
    """Torque [N m] -> angle [rad] of one mode, ZOH: (num, den) in z^-1."""
    w0 = 2 * np.pi * f0
    A = np.array([[0.0, 1.0], [-w0 ** 2, -2 * zeta * w0]])
    B = np.array([[0.0], [1.0]])
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, np.array([[1.0, 0.0]]), np.zeros((1, 1))), 1 / FS,
                                             method="zoh")
    b, a = signal.ss2tf(Ad, Bd, Cd, Dd)
    return b[0], a


def _truth(b, a, f):
    return signal.freqz(b, a, worN=np.asarray(f, float), fs=FS)[1]


def _measured(u, y, rng):
    """What the rig records: noise on both, offsets, the angle quantised to 1e-6 rad."""
    um = u + 0.02 * rng.standard_normal(u.size) + 0.3
    ym = y + 2e-6 * rng.standard_normal(y.size) - 0.01
    return um, np.round(ym / 1e-6) * 1e-6


def _stepped_sine(path, seg_len=6000, freqs=(3.3, 7.1, 11.7, 19.9, 31.0), seed=0):
    rng = np.random.default_rng(seed)
    b, a = _plant()
    lens = [seg_len + int(rng.integers(0, 997)) for _ in freqs]     # segments start at arbitrary samples
    start = np.concatenate([[0], np.cumsum(lens)[:-1]])
    stop = start + np.asarray(lens)
    u = np.concatenate([np.sin(2 * np.pi * f * np.arange(n) / FS + rng.uniform(0, 6)) * (1 + 0.5 * (-1) ** i)
                        for i, (f, n) in enumerate(zip(freqs, lens))])
    y = signal.lfilter(b, a, u)
    um, ym = _measured(u, y, rng)
    e = Experiment("sweep", "stepped_sine", [Signal("torque", um, "N*m"), Signal("theta", ym, "rad")], FS,
                   segments=Segments(np.asarray(freqs), start, stop))
    write(Recording([e], source="recorded"), path)
    return path, np.asarray(freqs), (b, a)


def _noise(path, n=60_000, seed=1):
    rng = np.random.default_rng(seed)
    b, a = _plant()
    u = rng.standard_normal(n)
    y = signal.lfilter(b, a, u)
    um, ym = _measured(u, y, rng)
    e = Experiment("noise", "random", [Signal("torque", um, "N*m"), Signal("theta", ym, "rad")], FS)
    write(Recording([e], source="recorded"), path)
    return path, (b, a)


def _close(streamed, ref, rtol=1e-10):
    for k in ("freq_hz", "frf", "frf_var", "coherence", "quality_db"):
        np.testing.assert_allclose(streamed.arrays[k], ref.arrays[k], rtol=rtol, atol=0, err_msg=k)


@pytest.mark.parametrize("chunk", [1000, 4097, 1 << 20])
def test_streamed_stepped_sine_frf_equals_the_in_memory_one(tmp_path, chunk):
    p, freqs, (b, a) = _stepped_sine(tmp_path / "s.h5")
    ref = measure_frf(read(p)["sweep"], input="torque", output="theta")
    s = measure_frf_stream(p, "sweep", input="torque", output="theta", chunk_samples=chunk)
    _close(s, ref)
    np.testing.assert_array_equal(s.arrays["settle_periods"], ref.arrays["settle_periods"])
    assert s.settings["chunk_samples"] == chunk and s.inputs[0].experiment == "sweep"
    # and the system's truth, inside a 5-sigma circle
    H = _truth(b, a, freqs)
    assert np.all(np.abs(s.response() - H) < 5 * s.std()), np.abs(s.response() - H) / s.std()


@pytest.mark.parametrize("chunk,opts", [(999, {}), (5000, {"segment_length": 1024, "overlap": 0.3}),
                                        (1 << 20, {"window": "hamming", "estimator": "H2"})])
def test_streamed_welch_frf_equals_the_in_memory_one(tmp_path, chunk, opts):
    p, (b, a) = _noise(tmp_path / "n.h5")
    ref = measure_broadband_frf(read(p)["noise"], input="torque", output="theta", method="welch", **opts)
    s = measure_broadband_frf_stream(p, "noise", input="torque", output="theta", chunk_samples=chunk, **opts)
    _close(s, ref)
    assert s.diagnostics["n_segments"] == ref.diagnostics["n_segments"]
    f = s.freq_hz
    band = (f > 2) & (f < 40)       # where the output is well above the quantisation and the noise
    H = _truth(b, a, f[band])
    rel = np.abs(s.response()[band] - H) / np.abs(H)
    assert np.median(rel) < 0.05, np.median(rel)


def test_streamed_frf_memory_does_not_grow_with_the_record(tmp_path):
    peaks = []
    for n in (100_000, 400_000):
        p, _ = _noise(tmp_path / f"n{n}.h5", n=n, seed=3)
        tracemalloc.start()
        measure_broadband_frf_stream(p, "noise", input="torque", output="theta", chunk_samples=20_000,
                                     segment_length=1024)
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
    # 4x the samples (6.4 MB of signals for the long one): the peak stays that of a read
    assert peaks[1] < 1.5 * peaks[0] and peaks[1] < 4e6, peaks


def test_streamed_frf_refuses_what_needs_the_whole_record_and_bad_samples(tmp_path):
    p, _ = _noise(tmp_path / "n.h5", n=5000)
    with pytest.raises(OptionError, match=r"method 'lpm' needs the whole record in memory; a record read in "
                                          r"chunks takes method 'welch' \(experiment 'noise'\)"):
        measure_broadband_frf_stream(p, "noise", input="torque", output="theta", method="lpm")
    with pytest.raises(OptionError, match=r"unknown option\(s\) settle_periodz"):
        measure_frf_stream(p, "noise", input="torque", output="theta", settle_periodz=3)
    with pytest.raises(OptionError, match=r"^measure_broadband_frf_stream: chunk_samples must be an integer >= 1, got 0$"):
        measure_broadband_frf_stream(p, "noise", input="torque", output="theta", chunk_samples=0)
    with h5py.File(p, "a") as f:
        f["experiments/noise/theta"][1234] = np.nan
    with pytest.raises(DataFormatError, match=r"n.h5: experiment 'noise': signal 'theta': values must be finite, "
                                              r"got nan at sample 1234"):
        measure_broadband_frf_stream(p, "noise", input="torque", output="theta", chunk_samples=1000)


def test_cli_frf_stream_equals_the_in_memory_cli_and_refuses_what_it_cannot_do(tmp_path):
    import json

    from typer.testing import CliRunner

    from cli.main import app

    runner = CliRunner()
    p, _, _ = _stepped_sine(tmp_path / "s.h5", seg_len=3000, freqs=(4.1, 9.3, 17.0))
    base = ["frf", str(p), "-e", "sweep", "-u", "torque", "-y", "theta", "--json"]
    a = runner.invoke(app, base)
    b = runner.invoke(app, base + ["--stream", "--chunk-samples", "777"])
    assert a.exit_code == 0 and b.exit_code == 0, (a.output, b.output)
    ta, tb = json.loads(a.output)["tables"]["frf"], json.loads(b.output)["tables"]["frf"]
    ra, rb = np.asarray(ta["rows"], float), np.asarray(tb["rows"], float)
    np.testing.assert_allclose(rb, ra, rtol=1e-10)
    n, _ = _noise(tmp_path / "n.h5", n=8000)
    nb = ["frf", str(n), "-e", "noise", "-u", "torque", "-y", "theta"]
    w = runner.invoke(app, nb + ["--stream", "--method", "welch", "--segment-length", "512", "--json"])
    assert w.exit_code == 0, w.output
    bad = runner.invoke(app, nb + ["--stream"])
    assert bad.exit_code == 2 and "--stream: method lpm (the default for experiment 'noise') needs the whole " \
                                  "record in memory; give --method welch or drop --stream" in bad.output
    bad = runner.invoke(app, nb + ["--chunk-samples", "100"])
    assert bad.exit_code == 2 and "--chunk-samples: only with --stream" in bad.output


def test_batch_steps_frf_stream_equal_the_in_memory_steps(tmp_path):
    from flexid.batch import load_job, run_job
    from flexid.results import load_result

    (tmp_path / "data").mkdir()
    _stepped_sine(tmp_path / "data" / "s.h5", seg_len=2500, freqs=(5.3, 13.1))
    step = ('[[steps]]\nname = "{n}"\nrun = "{r}"\nexperiments = ["sweep"]\n[steps.options]\ninput = "torque"\n'
            'output = ["theta"]\n{extra}\n')
    job = tmp_path / "job.toml"
    job.write_text('name = "s"\ninputs = ["data/*.h5"]\noutput = "out"\n\n'
                   + step.format(n="mem", r="frf", extra="") + step.format(n="stream", r="frf.stream",
                                                                          extra="chunk_samples = 1001"))
    s = run_job(load_job(job), workers=0)
    assert s.n_ok == 2 and s.n_failed == 0, [r.error for r in s.records]
    v = {r.id.split("/")[-1]: load_result(r.result_file) for r in s.records}
    _close(v["stream"], v["mem"])
