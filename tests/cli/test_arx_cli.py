"""``flexid arx`` through typer's CliRunner."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import signal as ss
from typer.testing import CliRunner

from cli.main import app
from flexid.data import Experiment, Recording, Signal, write
from flexid.identify import ArxResult

FS = 200.0


def _pair(f, z):
    w = 2 * np.pi * f
    p = np.exp((-z * w + 1j * w * np.sqrt(1 - z * z)) / FS)
    return np.real(np.poly([p, np.conj(p)]))


@pytest.fixture()
def rec_file(tmp_path):
    a = _pair(5.0, 0.03)
    exps = []
    for k, name in enumerate(["noise_1", "noise_2"]):
        rng = np.random.default_rng(k)
        u = rng.standard_normal(2000)
        y = ss.lfilter([0, 0.01, 0.005], a, u) + 1e-4 * rng.standard_normal(2000)
        exps.append(Experiment(name, "random", [Signal("torque", u, "N*m"), Signal("theta", y, "rad")], FS))
    path = tmp_path / "rec.h5"
    write(Recording(exps), path)
    return path


def _runner():
    try:
        return CliRunner(mix_stderr=False)
    except TypeError:  # click >= 8.2 keeps stderr apart already
        return CliRunner()


def test_arx_json(rec_file, tmp_path):
    out = tmp_path / "model.h5"
    r = _runner().invoke(app, ["arx", str(rec_file), "--experiment", "noise_1", "--input", "torque",
                               "--output", "theta", "--na", "2", "--nb", "1", "--nk", "1", "--solver", "iv",
                               "--prefilter", "2:20", "--validate-on", "noise_2", "--json", "-o", str(out)])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert d["method"] == "arx"
    assert d["settings"]["prefilter"] == {"order": 2, "cutoff_hz": 20.0}
    assert list(d["params"]) == ["a1", "a2", "b0", "b1"]
    assert d["poles"][0]["freq_hz"] == pytest.approx(5.0, rel=1e-3)
    assert "validation_nrmse_simulation_pct" in d["fit"]
    assert d["inputs"][0]["experiment"] == "noise_1" and d["inputs"][0]["sha256"]
    back = ArxResult.load(out)
    np.testing.assert_allclose(back.values, [d["params"][k]["value"] for k in d["params"]])


def test_arx_summary_and_stacking(rec_file):
    r = _runner().invoke(app, ["arx", str(rec_file), "-e", "noise_1", "-e", "noise_2", "--input", "torque",
                               "--output", "theta", "--na", "2", "--nb", "1"])
    assert r.exit_code == 0, r.output
    assert "poles:" in r.stdout and "a1" in r.stdout


def test_arx_fixed_den_option(rec_file):
    r = _runner().invoke(app, ["arx", str(rec_file), "-e", "noise_1", "--input", "torque", "--output", "theta",
                               "--na", "2", "--nb", "1", "--fixed-den", "1,-2,1", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert d["params"]["a1"]["value"] == -2 and d["params"]["a1"]["stderr"] == 0


@pytest.mark.parametrize("args, message", [
    (["-e", "nope"], "no experiment 'nope' (has: noise_1, noise_2)"),
    (["-e", "noise_1", "--prefilter", "2:150"], "Nyquist"),
    (["-e", "noise_1", "--nk", "-1"], "nk must be an integer >= 0"),
    (["-e", "noise_1", "--solver", "lsq"], "solver must be one of qr, tls, iv"),
    (["-e", "noise_1", "--fixed-den", "1,x"], "--fixed-den: expected comma-separated numbers"),
])
def test_arx_bad_input_exit_2_no_output(rec_file, tmp_path, args, message):
    out = tmp_path / "m.h5"
    base = ["arx", str(rec_file), "--input", "torque", "--output", "theta", "--na", "2", "--nb", "1", "-o", str(out)]
    r = _runner().invoke(app, base + args)
    assert r.exit_code == 2
    err = r.stderr.strip()
    assert len(err.splitlines()) == 1 and err.startswith("flexid: error:")
    assert message in err
    assert not out.exists()


def test_arx_unknown_signal(rec_file):
    r = _runner().invoke(app, ["arx", str(rec_file), "-e", "noise_1", "--input", "volts", "--output", "theta",
                               "--na", "2", "--nb", "1"])
    assert r.exit_code == 2
    assert "has no signal 'volts' (has: torque, theta)" in r.stderr
