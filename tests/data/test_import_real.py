"""The four public recordings import in one command each (issue 16.3), the commands of
`flexid import --help`; the values are checked against the files read independently
with numpy / scipy. Skipped when ../shared/data/real is absent."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.io
from typer.testing import CliRunner

from cli.main import app
from flexid.data import read

REAL = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "real"
pytestmark = [pytest.mark.real, pytest.mark.skipif(not REAL.exists(), reason="shared/data/real is absent")]
runner = CliRunner()


def _import(tmp_path, *args: str):
    out = tmp_path / "out.h5"
    r = runner.invoke(app, ["import", *args, "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert "warning" not in r.stderr, r.stderr
    return read(out)


def test_daisy_robot_arm(tmp_path):
    f = REAL / "daisy_robot_arm.csv"
    rec = _import(tmp_path, str(f), "--kind", "random", "--sample-rate", "1",
                  "--map", "u=u:N*m:role=input", "--map", "y=y:m/s^2:role=output")
    e = rec["daisy_robot_arm"]
    ref = np.loadtxt(f, delimiter=",", skiprows=1)
    assert e.n_samples == 1024 and e.signal("u").role == "input"
    np.testing.assert_array_equal(e["u"], ref[:, 0])
    np.testing.assert_array_equal(e["y"], ref[:, 1])


def test_ruler_robot_steps_and_sweeps(tmp_path):
    runs = sorted((REAL / "slfr_ruler_robot").glob("swept*-0-10hz.txt"))
    rec = _import(tmp_path, *map(str, runs), "--kind", "random", "--time-column", "t",
                  "--map", "u=u:counts:role=input", "--map", "v=v:counts",
                  "--map", "theta=theta:counts:role=output", "--map", "a=a:counts:role=output")
    assert len(rec) == 10
    ref = np.loadtxt(runs[0], comments="#")
    e = rec[runs[0].stem]
    assert e.sample_rate == 500.0 and e.n_samples == ref.shape[0] == 2000
    np.testing.assert_array_equal(e["theta"], ref[:, 4])
    np.testing.assert_array_equal(e["v"], ref[:, 3])
    steps = sorted((REAL / "slfr_ruler_robot").glob("step*.txt"))
    rec = _import(tmp_path, *map(str, steps), "--kind", "step", "--time-column", "t",
                  "--map", "u=u:counts:role=input", "--map", "theta=theta:counts:role=output")
    assert all(x.kind == "step" for x in rec) and len(rec) == 3
    np.testing.assert_array_equal(rec["step2"]["u"], np.loadtxt(steps[1], comments="#")[:, 2])


def test_silverbox_with_its_trailing_comma_and_a_row_range(tmp_path):
    f = REAL / "silverbox" / "SNLS80mV.csv"
    rec = _import(tmp_path, str(f), "--kind", "random", "--sample-rate", "610.3515625",
                  "--map", "V1=u:V:role=input", "--map", "V2=y:V:role=output", "--rows", "40700:")
    e = rec["SNLS80mV"]
    ref = np.loadtxt(f, delimiter=",", skiprows=1, usecols=(0, 1))
    assert ref.shape[0] == 131072 and e.n_samples == 131072 - 40700
    np.testing.assert_array_equal(e["u"], ref[40700:, 0])
    np.testing.assert_array_equal(e["y"], ref[40700:, 1])
    assert e.sample_rate == 610.3515625


def test_hsm150_mat(tmp_path):
    f = REAL / "hsm150_motor" / "idf_neg_0.04_2.mat"
    rec = _import(tmp_path, str(f), "--kind", "step", "--time-column", "data[:,0]",
                  "--map", "torque=data[:,4]:N*m:role=input:quantity=torque",
                  "--map", "theta=data[:,2]:rad:role=output:quantity=angle",
                  "--map", "omega=data[:,3]:rad/s:role=output:quantity=velocity")
    e = rec["idf_neg_0.04_2"]
    ref = scipy.io.loadmat(f)
    assert e.kind == "step" and e.sample_rate == pytest.approx(1000.0, rel=1e-9) and e.n_samples == 20000
    np.testing.assert_array_equal(e["theta"], ref["data"][:, 2])
    np.testing.assert_array_equal(e["torque"], ref["data"][:, 4])
    assert e.signal("omega").quantity == "velocity"
    assert float(e.attrs["mat.J"]) == float(ref["J"][0, 0]) == 1.2e-4
