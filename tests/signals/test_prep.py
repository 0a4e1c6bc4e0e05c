"""Preprocessing of experiments (issue 16.2): slice, split, detrend, resample, `flexid prep`.

Records come from a small generator in this file: a torque-driven first-order axis at an
operating point (offset and drift on the output, noise on the torque and the output, the
output quantised), excited by low-pass noise of known band. Truth is what the generator
put in: the offset and slope, the band edge, the amplitude and phase of a sine.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as ss
from typer.testing import CliRunner

from cli.main import app
from flexid.data import Experiment, Recording, Segments, Signal, read, write
from flexid.errors import FlexidWarning, NotFoundError, OptionError
from flexid.signals.prep import (detrend_experiment, excited_band, prepare, resample_experiment, slice_experiment,
                                 split_experiment)

runner = CliRunner()
FS = 1000.0
BAND = 20.0  # [Hz] the generator's excitation band
OFFSET, SLOPE = 0.3, 0.05  # [rad], [rad/s] operating point and drift on the output


def _record(n: int = 8000, seed: int = 1, extra: dict | None = None) -> Experiment:
    rng = np.random.default_rng(seed)
    b, a = ss.butter(8, BAND / (FS / 2))
    u = ss.lfilter(b, a, rng.standard_normal(n))  # excitation [N m]
    tau = u + 2e-3 * rng.standard_normal(n)  # measured torque with noise
    y = ss.lfilter([0.02], [1, -0.98], u)  # first-order axis
    t = np.arange(n) / FS
    theta = np.round((y + OFFSET + SLOPE * t + 1e-3 * rng.standard_normal(n)) / 1e-4) * 1e-4
    sigs = {"tau": Signal("tau", tau, "N*m", role="input"), "theta": Signal("theta", theta, "rad", role="output",
                                                                              resolution=1e-4)}
    for k, v in (extra or {}).items():
        sigs[k] = Signal(k, v, "1")
    return Experiment("run", "random", sigs, FS)


def test_slice_by_samples_and_time_keeps_values_and_provenance():
    e = _record()
    s = slice_experiment(e, samples=(1000, 3000))
    np.testing.assert_array_equal(s["theta"], e["theta"][1000:3000])
    assert s.attrs["source_experiment"] == "run" and s.attrs["source_time_s"] == [1.0, 3.0]
    s2 = slice_experiment(s, time=(0.5, 1.25))  # a slice of a slice: the times refer to the source
    np.testing.assert_array_equal(s2["tau"], e["tau"][1500:2250])
    assert s2.attrs["source_time_s"] == [1.5, 2.25] and s2.attrs["prep"] == "slice 1000:3000; slice 500:1250"
    with pytest.raises(OptionError, match=r"samples 7000:9000 is outside experiment 'run' \(8000 samples"):
        slice_experiment(e, samples=(7000, 9000))
    with pytest.raises(OptionError, match=r"time 2:9 s is outside experiment 'run'.*t1 <= 8 s"):
        slice_experiment(e, time=(2, 9))
    with pytest.raises(OptionError, match="either samples or time"):
        slice_experiment(e, samples=(0, 5), time=(0, 1))


def test_split_by_fraction_and_at_with_validation_first():
    e = _record()
    sp = split_experiment(e, fraction=0.75)
    assert sp.estimation.n_samples == 6000 and sp.validation.n_samples == 2000
    assert sp.estimation.name == "run_est" and sp.validation.attrs["split_part"] == "validation"
    np.testing.assert_array_equal(sp.validation["theta"], e["theta"][6000:])
    sp = split_experiment(e, at=3000, first="validation")  # the Silverbox layout: test data first
    np.testing.assert_array_equal(sp.validation["tau"], e["tau"][:3000])
    np.testing.assert_array_equal(sp.estimation["tau"], e["tau"][3000:])
    assert sp.estimation.attrs["source_time_s"] == [3.0, 8.0]
    with pytest.raises(OptionError, match="exactly one of split_at"):
        split_experiment(e)
    with pytest.raises(OptionError, match=r"split_fraction must be in \(0, 1\), got 1.5"):
        split_experiment(e, fraction=1.5)
    with pytest.raises(OptionError, match=r"split at sample 7999 leaves a part .* shorter than 2"):
        split_experiment(e, at=7999)
    with pytest.raises(OptionError, match="split_first must be 'estimation' or 'validation'"):
        split_experiment(e, at=10, first="est")


def test_detrend_recovers_the_operating_point_and_drift():
    e = _record()
    d = detrend_experiment(e, "linear", signals=["theta"])
    # the response of a zero-mean input is zero-mean: the removed line is the generator's
    assert d.attrs["trend_offset.theta"] == pytest.approx(OFFSET, abs=0.02)
    assert d.attrs["trend_slope.theta"] == pytest.approx(SLOPE, abs=0.01)
    assert "trend_offset.tau" not in d.attrs and d.attrs["trend_kind"] == "linear"
    t = np.arange(e.n_samples) / FS
    back = d["theta"] + d.attrs["trend_offset.theta"] + d.attrs["trend_slope.theta"] * t
    np.testing.assert_allclose(back, e["theta"], atol=1e-12)
    # a slice of a detrended record refers its trend to its own first sample
    s = slice_experiment(d, samples=(4000, 8000))
    back = s["theta"] + s.attrs["trend_offset.theta"] + s.attrs["trend_slope.theta"] * t[:4000]
    np.testing.assert_allclose(back, e["theta"][4000:], atol=1e-12)
    c = detrend_experiment(e, "constant")
    assert c.attrs["trend_offset.tau"] == pytest.approx(np.mean(e["tau"]), abs=1e-15)
    with pytest.raises(OptionError, match=r"detrend must be one of none, constant, linear; got 'quadratic'"):
        detrend_experiment(e, "quadratic")
    with pytest.raises(NotFoundError, match=r"no signal 'omega' \(has: tau, theta\)"):
        detrend_experiment(e, "constant", signals=["omega"])


def test_excited_band_finds_the_generators_band():
    band = excited_band(_record(), power_fraction=0.99)
    assert band.signals == ("tau",)
    assert 0.7 * BAND < band.edge_hz < 1.3 * BAND


def test_resample_keeps_a_sine_in_band_and_refuses_aliasing():
    n = 8000
    t = np.arange(n) / FS
    sine = 0.5 * np.sin(2 * np.pi * 7.0 * t + 0.4)
    e = _record(n, extra={"probe": sine})
    for method in ("poly", "decimate"):
        r = resample_experiment(e, sample_rate=100.0, resample_method=method)
        assert r.sample_rate == 100.0 and r.n_samples == 800
        tr = np.arange(800) / 100.0
        mid = slice(50, 750)  # away from the ends
        np.testing.assert_allclose(r["probe"][mid], (0.5 * np.sin(2 * np.pi * 7.0 * tr + 0.4))[mid], atol=5e-3)
        assert r.attrs["resample_band_hz"] == pytest.approx(excited_band(e).edge_hz)
        assert r.attrs["power_removed.probe"] < 1e-6
    up = resample_experiment(e, sample_rate=2500.0)
    assert up.n_samples == 20000 and "resample_band_hz" not in up.attrs
    with pytest.raises(OptionError, match=r"from 1000 Hz to 40 Hz would alias its excited band: 99 % of the power "
                                          r"of tau lies below .* use a sample rate of at least"):
        resample_experiment(e, sample_rate=40.0)
    with pytest.raises(OptionError, match=r"'decimate' needs an integer factor; 1000 Hz / 400 Hz = 2.5"):
        resample_experiment(e, sample_rate=400.0, resample_method="decimate")
    with pytest.raises(OptionError, match=r"sample_rate 333.3333 Hz is not a ratio p/q"):
        resample_experiment(e, sample_rate=333.3333)
    with pytest.raises(OptionError, match=r"resample_method must be one of poly, decimate; got 'fft'"):
        resample_experiment(e, sample_rate=100.0, resample_method="fft")


def test_resample_warns_when_the_filter_removes_an_outputs_power():
    n = 4000
    hf = np.sin(2 * np.pi * 45.0 * np.arange(n) / FS)  # above the 40 Hz passband of 100 Hz
    e = _record(n, extra={"hum": hf})
    with pytest.warns(FlexidWarning, match=r"removes 100.0 % of the power of 'hum' \(above 40 Hz\)"):
        r = resample_experiment(e, sample_rate=100.0)
    assert r.attrs["power_removed.hum"] == pytest.approx(1.0, abs=1e-3)


def test_stepped_sine_segments_follow_slices_and_rate_changes():
    fs, f = 1000.0, np.array([2.0, 4.0, 8.0])
    start, stop = np.array([0, 1000, 2000]), np.array([1000, 2000, 3000])
    u = np.concatenate([np.sin(2 * np.pi * fi * np.arange(1000) / fs) for fi in f])
    e = Experiment("ss", "stepped_sine", {"u": Signal("u", u, "N*m", role="input")}, fs,
                   segments=Segments(f, start, stop))
    with pytest.warns(FlexidWarning, match=r"drops 1 of 3 stepped-sine segments"):
        s = slice_experiment(e, samples=(500, 3000))
    assert s.segments.start.tolist() == [500, 1500] and s.segments.frequency.tolist() == [4.0, 8.0]
    r = resample_experiment(e, sample_rate=100.0)
    assert r.segments.start.tolist() == [0, 100, 200] and r.segments.stop.tolist() == [100, 200, 300]


def _file(tmp_path):
    rec = Recording({"run": _record(), "other": _record(seed=2).slice(0, 4000, name="other")}, source="recorded")
    path = tmp_path / "in.h5"
    write(rec, path)
    return path


def test_prepare_chains_the_steps_and_names_the_source(tmp_path):
    rec = read(_file(tmp_path))
    out = prepare(rec, experiments=["run"], samples=(0, 6000), detrend="constant", sample_rate=100.0,
                  split_fraction=0.5)
    assert list(out.experiments) == ["run_est", "run_val"]
    est = out["run_est"]
    assert est.n_samples == 300 and est.sample_rate == 100.0 and est.attrs["source_sha256"] == rec.sha256
    assert est.attrs["prep"].startswith("slice 0:6000; detrend constant (tau, theta); resample 1000 Hz -> 100 Hz")
    assert out["run_val"].attrs["source_time_s"] == pytest.approx([3.0, 6.0])


def test_cli_prep_writes_a_new_recording_and_refuses_bad_input(tmp_path):
    src = _file(tmp_path)
    out = tmp_path / "out.h5"
    r = runner.invoke(app, ["prep", str(src), "-o", str(out), "-e", "run", "--time", "1:7", "--detrend", "linear",
                            "--sample-rate", "200", "--split-at", "600", "--split-first", "validation"])
    assert r.exit_code == 0, r.output
    got = read(out)
    assert got["run_val"].n_samples == 600 and got["run_est"].n_samples == 600
    np.testing.assert_allclose(got["run_val"].attrs["source_time_s"], [1.0, 4.0])
    before = src.read_bytes()
    for args, msg in [(["-o", str(src), "--detrend", "constant"], "is an input"),
                      (["-o", str(tmp_path / "x.h5"), "--sample-rate", "30"], "would alias its excited band"),
                      (["-o", str(tmp_path / "x.h5"), "--samples", "a:b"], "--samples: expected START:STOP"),
                      (["-o", str(tmp_path / "x.h5"), "--detrend", "quadratic"], "detrend must be one of"),
                      (["-o", str(tmp_path / "x.h5"), "-e", "nope"], "no experiment 'nope' (has: run, other)"),
                      (["-o", str(tmp_path / "x.h5"), "--split-at", "10", "--split-fraction", "0.5"],
                       "exactly one of split_at")]:
        r = runner.invoke(app, ["prep", str(src), *args])
        lines = r.stderr.strip().splitlines()
        assert r.exit_code == 2 and len(lines) == 1 and msg in lines[0], r.output
    assert src.read_bytes() == before and not (tmp_path / "x.h5").exists()


REAL = __import__("pathlib").Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "real"


@pytest.mark.real
@pytest.mark.skipif(not REAL.exists(), reason="shared/data/real is absent")
def test_silverbox_split_and_a_refused_decimation(tmp_path):
    """The benchmark's usual split (test "arrow" first, then the multisines) and a rate that
    would fold its excitation (which reaches about 200 Hz of the 305 Hz Nyquist band)."""
    f = REAL / "silverbox" / "SNLS80mV.csv"
    ref = np.loadtxt(f, delimiter=",", skiprows=1, usecols=(0, 1))
    e = Experiment("sb", "random", {"u": Signal("u", ref[:, 0], "V", role="input"),
                                    "y": Signal("y", ref[:, 1], "V", role="output")}, 610.3515625)
    sp = split_experiment(e, at=40700, first="validation")
    np.testing.assert_array_equal(sp.validation["y"], ref[:40700, 1])
    np.testing.assert_array_equal(sp.estimation["u"], ref[40700:, 0])
    spec = np.abs(np.fft.rfft(ref[:, 0] - ref[:, 0].mean())) ** 2
    freq = np.fft.rfftfreq(ref.shape[0], 1 / 610.3515625)
    edge = freq[np.searchsorted(np.cumsum(spec) / spec.sum(), 0.99)]  # the 99 % power edge, by hand
    assert excited_band(e).edge_hz == pytest.approx(edge, abs=freq[1])
    with pytest.raises(OptionError, match=r"from 610.352 Hz to 305.176 Hz would alias its excited band"):
        resample_experiment(e, sample_rate=610.3515625 / 2)
