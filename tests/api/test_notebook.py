"""Issue 19, point 1 and 3: results, recordings and experiments as a notebook user meets them.

Short ``repr`` (under 2,000 characters), ``_repr_html_``, ``load_result`` returning the
class of the stored method, ``Result.from_dict``/``from_json`` inverting ``to_dict``/
``to_json`` for every registered result type, names carried into python-control, and
experiments built from numpy arrays and pandas frames.
"""

import json
from importlib.metadata import entry_points

import control
import numpy as np
import pandas as pd
import pytest
from scipy import signal

from flexid.data import Experiment, Recording, read
from flexid.errors import DataFormatError, ValidationError
from flexid.identify.arx import ArxResult, fit_arx
from flexid.identify.stepped_sine import FrfResult, SteppedSineResult, fit_stepped_sine, measure_frf
from flexid.results import Result, load_result, result_class
from flexid.simulate.datasets import dataset_path


def _first_order_record(n=3000, fs=100.0, seed=0):
    """ARX y(k) = 0.9 y(k-1) + 0.5 u(k-1) + e(k); an independent generator (not flexid's simulator)."""
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    y = signal.lfilter([0.0, 0.5], [1.0, -0.9], u) + signal.lfilter([1.0], [1.0, -0.9], 0.01 * rng.standard_normal(n))
    return Experiment.from_arrays({"torque": u, "theta_m": y}, units={"torque": "N*m", "theta_m": "rad"},
                                  sample_rate=fs, name="est", roles={"torque": "input", "theta_m": "output"})


@pytest.fixture(scope="module")
def results():
    e = _first_order_record()
    arx = fit_arx(e, input="torque", output="theta_m", na=1, nb=0, nk=1)
    beam = read(dataset_path("one_link_beam"))
    ss = beam.experiments["stepped_sine"]
    frf = measure_frf(ss, input="torque", output="theta_m")
    tf = fit_stepped_sine(ss, input="torque", output="theta_m", na=4, nb=3, nk=1, domain="z")
    return {"arx": arx, "frf": frf, "stepped_sine": tf}


def test_registered_classes_are_result_subclasses():
    eps = {ep.name: ep.value for ep in entry_points(group="flexid.results")}
    assert eps["arx"] == "flexid.identify.arx:ArxResult"
    for name in eps:
        assert issubclass(result_class(name), Result)
    assert result_class("no.such.method") is Result


def test_every_result_class_keeps_the_short_repr():
    # a subclass decorated with @dataclass must say repr=False, or it brings back the
    # field-by-field repr (115,770 characters for an ARX result)
    for ep in entry_points(group="flexid.results"):
        assert result_class(ep.name).__repr__ is Result.__repr__, ep.value


def test_repr_is_short_and_says_what_it_is(results):
    for method, r in results.items():
        text = repr(r)
        assert len(text) < 2000, (method, len(text))
        assert method in text
    a = repr(results["arx"])
    assert "torque -> theta_m" in a and "a1=-0.9" in a, a  # the generator's pole is 0.9
    html = results["arx"]._repr_html_()
    assert html.startswith("<h3>") and "<table" in html and "a1" in html


def test_recording_and_experiment_reprs():
    rec = read(dataset_path("two_link"))
    assert len(repr(rec)) < 2000 and "18 experiments" in repr(rec)
    e = rec.experiments["stand1_random"]
    assert len(repr(e)) < 2000 and f"{e.n_samples} samples" in repr(e)
    assert "<table>" in rec._repr_html_() and "<table>" in e._repr_html_()
    assert len(repr(e.signals[next(iter(e.signals))])) < 200


def test_save_and_load_keep_the_class(results, tmp_path):
    for method, r in results.items():
        p = tmp_path / f"{method}.h5"
        r.save(p)
        back = load_result(p)
        assert type(back) is type(r), method
    back = load_result(tmp_path / "arx.h5")
    assert back.dcgain == pytest.approx(results["arx"].dcgain, rel=1e-12)
    assert isinstance(back.to_control(), control.TransferFunction)
    assert type(Result.load(tmp_path / "frf.h5")) is FrfResult
    assert type(SteppedSineResult.load(tmp_path / "stepped_sine.h5")) is SteppedSineResult


def test_from_dict_inverts_to_dict_for_every_result_type(results):
    for method, r in results.items():
        d = r.to_dict(arrays=True)
        back = Result.from_json(json.dumps(d, allow_nan=False))
        assert type(back) is type(r), method
        assert back.to_dict(arrays=True) == json.loads(json.dumps(d, allow_nan=False)), method
        np.testing.assert_allclose(back.values, r.values, rtol=1e-15)
        if r.poles:
            np.testing.assert_allclose([m.root for m in back.poles], [m.root for m in r.poles], rtol=1e-15)


def test_from_dict_bad_input():
    with pytest.raises(DataFormatError, match=r"x.json: not a flexid result \(a mapping with 'method' expected, got list"):
        Result.from_dict([1, 2], where="x.json")
    with pytest.raises(DataFormatError, match=r"x.json: not valid JSON"):
        Result.from_json("{oops", where="x.json")
    with pytest.raises(DataFormatError, match=r"x.json: malformed result"):
        Result.from_dict({"method": "arx", "params": {"a1": 3.0}}, where="x.json")


def test_to_control_and_to_scipy_carry_names(results):
    arx = results["arx"]
    sys = arx.to_control()
    assert sys.input_labels == ["torque"] and sys.output_labels == ["theta_m"] and sys.name == "arx"
    assert sys.dt == pytest.approx(0.01)
    # the generator's pole, through python-control
    assert np.abs(control.poles(sys)) == pytest.approx([0.9], abs=5e-3)
    ssys = arx.ss().to_control(name="m")
    assert ssys.input_labels == ["torque"] and ssys.output_labels == ["theta_m"]
    sp = arx.to_scipy()
    assert sp.dt == pytest.approx(0.01)
    with pytest.raises(Exception, match=r"result 'frf' \(method 'frf'\) holds no LTI model"):
        results["frf"].to_control()


def test_experiment_from_arrays_and_pandas_round_trip():
    e = _first_order_record(n=500)
    df = e.to_pandas()
    back = Experiment.from_pandas(df)
    assert back.name == "est" and back.sample_rate == pytest.approx(100.0, rel=1e-12)
    assert {k: s.units for k, s in back.signals.items()} == {"torque": "N*m", "theta_m": "rad"}
    np.testing.assert_array_equal(back["theta_m"], e["theta_m"])
    r = fit_arx(Experiment.from_pandas(df.reset_index(drop=True), sample_rate=100.0, units=df.attrs["units"]),
                input="torque", output="theta_m", na=1, nb=0, nk=1)
    assert r["a1"] == pytest.approx(-0.9, abs=0.01)
    Recording([back], source="recorded")  # builds and validates


def test_experiment_from_arrays_and_pandas_bad_input():
    u = np.zeros(10)
    with pytest.raises(ValidationError, match=r"experiment 'data': no units for signal\(s\) \['y'\]"):
        Experiment.from_arrays({"u": u, "y": u}, units={"u": "N*m"}, sample_rate=10.0)
    with pytest.raises(ValidationError, match=r"units given for signal\(s\) \['z'\] that are not among the arrays"):
        Experiment.from_arrays({"u": u}, units={"u": "N*m", "z": "m"}, sample_rate=10.0)
    with pytest.raises(ValidationError, match=r"all signals must have the same length"):
        Experiment.from_arrays({"u": u, "y": u[:5]}, units={"u": "1", "y": "1"}, sample_rate=10.0)
    with pytest.raises(ValidationError, match=r"sample_rate= \[Hz\] is required"):
        Experiment.from_pandas(pd.DataFrame({"u": u}), units={"u": "1"})
    with pytest.raises(ValidationError, match=r"column\(s\) \['s'\] are not numeric"):
        Experiment.from_pandas(pd.DataFrame({"u": u, "s": ["a"] * 10}), units={"u": "1", "s": "1"}, sample_rate=1.0)
    t = pd.Index([0.0, 0.1, 0.3], name="time_s")
    with pytest.raises(ValidationError, match=r"the time index is not equally spaced"):
        Experiment.from_pandas(pd.DataFrame({"u": [1.0, 2.0, 3.0]}, index=t), units={"u": "1"})


# ----------------------------------------------------------------------------- export
def test_to_mat_matches_the_model_and_cli_export(results, tmp_path):
    from scipy.io import loadmat
    from typer.testing import CliRunner

    from cli.main import app

    arx = results["arx"]
    src = tmp_path / "arx.h5"
    arx.save(src)
    before = src.read_bytes()
    runner = CliRunner()
    for fmt in ("mat", "json", "csv"):
        out = tmp_path / f"out.{fmt}"
        res = runner.invoke(app, ["export", str(src), "-o", str(out)])
        assert res.exit_code == 0, res.output
        assert out.exists()
    assert src.read_bytes() == before
    m = loadmat(tmp_path / "out.mat", squeeze_me=True)
    # ascending z^-1, as MATLAB's tf(num, den, Ts, 'Variable', 'z^-1') takes them
    np.testing.assert_allclose(m["den"], [1.0, arx["a1"]], rtol=1e-15)
    np.testing.assert_allclose(np.atleast_1d(m["num"])[-1], arx["b0"], rtol=1e-15)
    assert m["Ts"] == pytest.approx(0.01) and m["input"] == "torque" and m["output"] == "theta_m"
    np.testing.assert_allclose(m["covariance"], arx.covariance, rtol=1e-15)
    back = Result.from_json((tmp_path / "out.json").read_text())
    assert type(back) is ArxResult and back["a1"] == pytest.approx(arx["a1"], rel=1e-15)
    rows = pd.read_csv(tmp_path / "out.csv")
    assert list(rows["parameter"]) == ["a1", "b0"]
    assert rows["value"].to_numpy() == pytest.approx(arx.values, rel=1e-5)


def test_export_bad_input(results, tmp_path):
    from typer.testing import CliRunner

    from cli.main import app

    src = tmp_path / "arx.h5"
    results["arx"].save(src)
    runner = CliRunner()
    res = runner.invoke(app, ["export", str(src), "-o", str(tmp_path / "x.xlsx")])
    assert res.exit_code == 2 and "suffix '.xlsx': expected one of mat, json, csv" in res.output
    res = runner.invoke(app, ["export", str(src), "-o", str(src), "--format", "json"])
    assert res.exit_code == 2 and "is an input" in res.output
    assert not (tmp_path / "x.xlsx").exists()


def test_to_frd_carries_the_measured_frf_and_names(results):
    frf = results["frf"]
    d = frf.to_frd()
    fr = frf.frequency_response()
    assert d.input_labels == ["torque"] and d.output_labels == ["theta_m"]
    np.testing.assert_allclose(d.omega, 2 * np.pi * np.sort(fr.freq_hz), rtol=1e-12)
    order = np.argsort(fr.freq_hz)
    np.testing.assert_allclose(np.squeeze(d.frdata), fr.response[order], rtol=1e-12)
    # python-control evaluates the stepped-sine fit on it: the model agrees with the FRF at
    # the first line within the FRF's own 95 % circle (the fit is exact by design here)
    G = results["stepped_sine"].to_control()
    w0 = d.omega[0]
    assert abs(G(np.exp(1j * w0 * G.dt)) - np.squeeze(d.frdata)[0]) < 3 * np.sqrt(fr.variance[order][0]) + 1e-9
