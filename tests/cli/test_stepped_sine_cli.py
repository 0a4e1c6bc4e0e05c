"""``flexid frf``, ``flexid stepped-sine`` and ``flexid compare`` through typer's CliRunner."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import signal
from typer.testing import CliRunner

from cli.main import app
from flexid.data import Experiment, Recording, Segments, Signal, write
from flexid.results import Result

FS = 1000.0
# two-mass motor/load, torque -> motor velocity: resonance 20 Hz (zeta 0.02), anti-resonance 10 Hz
_JM, _JL = 0.01, 0.03
_K = _JL * (2 * np.pi * 10.0) ** 2
_C = 2 * 0.01 * np.sqrt(_K * _JL)
NUM = [_JL, _C, _K]
DEN = [_JM * _JL, _C * (_JM + _JL), _K * (_JM + _JL), 0.0]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("ss")
    bz, az = signal.cont2discrete((NUM, DEN), 1 / FS, method="zoh")[:2]
    freqs = np.sort(np.concatenate([np.geomspace(3, 60, 14), np.linspace(18.5, 21.5, 7), np.linspace(9, 11, 5)]))
    lengths = (4.0 * FS + 15 * FS / freqs).astype(int)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    u = np.concatenate([np.sin(2 * np.pi * f * np.arange(n) / FS) for f, n in zip(freqs, lengths)])
    y = signal.lfilter(np.ravel(bz), az, u) + 1e-3 * np.random.default_rng(0).standard_normal(u.size)
    ex = Experiment("sweep", "stepped_sine", {"torque": Signal("torque", u, "N*m"), "w_m": Signal("w_m", y, "rad/s")},
                    sample_rate=FS, segments=Segments(freqs, starts, starts + lengths))
    noise = Experiment("noise_1", "random", {"torque": Signal("torque", u, "N*m"), "w_m": Signal("w_m", y, "rad/s")},
                       sample_rate=FS)
    rec = d / "rec.h5"
    write(Recording({"sweep": ex, "noise_1": noise}), rec)
    return d, rec, (np.ravel(bz), az)


def run(*args):
    r = CliRunner().invoke(app, [str(a) for a in args])
    return r


def test_frf_json_and_file(files):
    d, rec, _ = files
    out = d / "frf.h5"
    r = run("frf", rec, "--experiment", "sweep", "--input", "torque", "--output", "w_m", "--json", "-o", out)
    assert r.exit_code == 0, r.stderr
    j = json.loads(r.stdout)
    assert j["method"] == "frf" and j["inputs"][0]["experiment"] == "sweep"
    assert j["tables"]["frf"]["columns"] == ["freq_hz", "re", "im", "std", "quality", "distortion"]
    assert len(j["tables"]["frf"]["rows"]) == 26
    back = Result.load(out)
    assert back.arrays["frf"].shape == (1, 26) and back.arrays["frf"].dtype.kind == "c"


def test_stepped_sine_fit_and_compare(files):
    d, rec, (bz, az) = files
    model = d / "model.h5"
    r = run("stepped-sine", rec, "-e", "sweep", "--input", "torque", "--output", "w_m", "--na", 3, "--nb", 3,
            "--json", "-o", model)
    assert r.exit_code == 0, r.stderr
    j = json.loads(r.stdout)
    assert j["method"] == "stepped_sine" and j["model"]["domain"] == "z" and j["model"]["den"][0] == 1.0
    res = [p for p in j["poles"] if abs(p["freq_hz"] - 20.0) < 1.0][0]
    assert abs(res["freq_hz"] / 20.0 - 1) < 0.002 and res["freq_hz_stderr"] > 0
    anti = [z for z in j["zeros"] if abs(z["freq_hz"] - 10.0) < 1.0][0]
    assert abs(anti["freq_hz"] / 10.0 - 1) < 0.002
    frf = d / "frf2.h5"
    assert run("frf", rec, "-e", "sweep", "--input", "torque", "--output", "w_m", "-o", frf).exit_code == 0
    r = run("compare", model, "--frf", frf, "--json")
    assert r.exit_code == 0, r.stderr
    c = json.loads(r.stdout)
    assert c["method"] == "compare" and c["fit"]["max_mag_error_db"] < 0.1
    assert isinstance(c["diagnostics"]["inside_confidence_band"], bool)
    assert c["fit"]["fraction_inside_ci95"] > 0.8
    r = run("stepped-sine", rec, "-e", "sweep", "--input", "torque", "--output", "w_m", "--na", 3, "--nb", 2,
            "--domain", "s", "--weighting", "none")
    assert r.exit_code == 0, r.stderr and "poles:" in r.stdout


def test_stepped_sine_with_a_known_denominator_factor(files):
    # torque -> motor velocity has the rigid-body pole at z = 1: given as the factor 1,-1
    d, rec, _ = files
    r = run("stepped-sine", rec, "-e", "sweep", "--input", "torque", "--output", "w_m", "--na", 2, "--nb", 3,
            "--den-factor", "1,-1", "--json")
    assert r.exit_code == 0, r.stderr
    j = json.loads(r.stdout)
    assert abs(sum(j["model"]["den"])) < 1e-12          # A(z = 1) = 0
    res = [p for p in j["poles"] if abs(p["freq_hz"] - 20.0) < 1.0][0]
    assert abs(res["freq_hz"] / 20.0 - 1) < 0.002
    assert j["settings"]["den_factor"] == [1.0, -1.0]


@pytest.mark.parametrize("args, message", [
    (["stepped-sine", "{rec}", "-e", "sweep", "--input", "torque", "--output", "w_m", "--na", 2, "--nb", 3,
      "--den-factor", "1,x"], "--den-factor"),
    (["stepped-sine", "{rec}", "-e", "sweep", "--input", "torque", "--output", "w_m", "--na", 2, "--nb", 3,
      "--den-factor", "0,1"], "nonzero leading"),
    # a random experiment gets the broadband FRF by default (issue 16); forcing the stepped-sine path still refuses it
    (["frf", "{rec}", "-e", "noise_1", "--input", "torque", "--output", "w_m", "--method", "stepped_sine"],
     "kind 'random'"),
    (["frf", "{rec}", "-e", "sweep", "--input", "torque", "--output", "nope"], "no signal 'nope'"),
    (["frf", "{rec}", "-e", "sweep", "--input", "torque", "--output", "w_m", "--settle-periods", "100000"],
     "need at least 2"),
    (["stepped-sine", "{rec}", "-e", "sweep", "--input", "torque", "--output", "w_m", "--na", 30, "--nb", 30],
     "52 real equations for 61 unknowns"),
    (["stepped-sine", "{rec}", "-e", "sweep", "--input", "torque", "--output", "w_m", "--na", 2, "--nb", 1,
      "--weighting", "bogus"], "weighting must be"),
])
def test_bad_input_exit_2_one_line_no_file(files, args, message):
    d, rec, _ = files
    out = d / "never.h5"
    r = run(*[str(a).format(rec=rec) for a in args], "-o", out)
    assert r.exit_code == 2
    assert message in r.stderr and r.stderr.count("\n") == 1 and r.stderr.startswith("flexid: error:")
    assert not out.exists()


def test_compare_bad_frf_file(files):
    d, rec, _ = files
    model = d / "m2.h5"
    assert run("stepped-sine", rec, "-e", "sweep", "--input", "torque", "--output", "w_m", "--na", 3, "--nb", 3,
               "-o", model).exit_code == 0
    r = run("compare", model, "--frf", rec)
    assert r.exit_code == 2 and "not a flexid result file" in r.stderr
