"""CLI skeleton: simulate, inspect, import, datasets; error conventions; the installed command."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from cli.main import app
from flexid.data import read

REAL = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real"
runner = CliRunner()


def test_help_lists_commands():
    r = runner.invoke(app, ["--help"])
    assert r.exit_code == 0
    for cmd in ("simulate", "inspect", "import", "datasets"):
        assert cmd in r.stdout


def test_simulate_then_inspect_json(tmp_path):
    out = tmp_path / "x.h5"
    r = runner.invoke(app, ["simulate", "two-link-flexible-joint", "--experiment", "random", "--duration", "2",
                            "-o", str(out)])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["inspect", str(out), "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    (e,) = d["experiments"]
    assert e["kind"] == "random" and e["sample_rate_hz"] == 100.0 and e["n_samples"] == 200
    units = {s["name"]: s["units"] for s in e["signals"]}
    assert units["torque1"] == "N*m" and units["theta_m1"] == "rad" and units["q_j1"] == "rad"
    assert d["truth"]["Kj1"] == {"value": 1223.0, "units": "N*m/rad"}


def test_bad_input_exit_code_2_one_line_no_traceback(tmp_path):
    bad = tmp_path / "bad.h5"
    bad.write_text("not hdf5")
    r = runner.invoke(app, ["inspect", str(bad)])
    assert r.exit_code == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "not an HDF5 file" in lines[0] and str(bad) in lines[0]
    assert "Traceback" not in r.output
    r = runner.invoke(app, ["simulate", "no-such-plant", "--experiment", "random", "-o", str(tmp_path / "y.h5")])
    assert r.exit_code == 2 and "unknown plant 'no-such-plant'" in r.stderr
    assert not (tmp_path / "y.h5").exists()  # nothing partial written
    r = runner.invoke(app, ["simulate", "one-link-beam", "--experiment", "sine", "--frequency", "500",
                            "-o", str(tmp_path / "z.h5")])
    assert r.exit_code == 2 and "Nyquist" in r.stderr
    assert list(tmp_path.glob("*.h5")) == [bad]


def test_debug_shows_traceback(tmp_path):
    bad = tmp_path / "bad.h5"
    bad.write_text("x")
    r = runner.invoke(app, ["--debug", "inspect", str(bad)])
    assert r.exit_code == 2 and "Traceback" in r.stderr


def test_import_text_with_scale_and_time_column(tmp_path):
    src = tmp_path / "d.txt"
    t = np.arange(100) * 0.002
    counts = np.arange(100) % 7
    src.write_text("#t\tu\ttheta\n" + "\n".join(f"{a:.3f}\t{b}\t{c}" for a, b, c in zip(t, counts, counts * 2)))
    out = tmp_path / "d.h5"
    r = runner.invoke(app, ["import", str(src), "-o", str(out), "--time-column", "t", "--map", "u=u:1",
                            "--map", "theta=theta_m:rad:2*pi/4096", "--inputs", "u"])
    assert r.exit_code == 0, r.output
    e = read(out)["d"]
    assert e.sample_rate == 500.0
    np.testing.assert_allclose(e["theta_m"], counts * 2 * 2 * np.pi / 4096)
    assert e.signal("theta_m").units == "rad" and e.signal("u").role == "input"


def test_import_errors(tmp_path):
    src = tmp_path / "d.csv"
    src.write_text("t,u\n0,1\n0.1,2\n0.2,3\n0.3,3\n0.5,1\n0.6,2\n")
    r = runner.invoke(app, ["import", str(src), "-o", str(tmp_path / "o.h5"), "--time-column", "t", "--map", "u"])
    assert r.exit_code == 2 and "not uniform" in r.stderr and "step 0.2 s at data row 4" in r.stderr
    r = runner.invoke(app, ["import", str(src), "-o", str(tmp_path / "o.h5"), "--sample-rate", "10", "--map", "zz=z"])
    assert r.exit_code == 2 and "no column 'zz' (has: t, u" in r.stderr
    r = runner.invoke(app, ["import", str(src), "-o", str(tmp_path / "o.h5"), "--map", "u"])
    assert r.exit_code == 2 and "sample rate is unknown" in r.stderr
    r = runner.invoke(app, ["import", str(src), "-o", str(tmp_path / "o.h5"), "--sample-rate", "10",
                            "--map", "u=u:1:__import__('os')"])
    assert r.exit_code == 2 and "scale must be a number" in r.stderr
    assert not (tmp_path / "o.h5").exists()


def test_datasets_list():
    r = runner.invoke(app, ["datasets", "list", "--json"])
    assert r.exit_code == 0, r.output
    names = {d["name"] for d in json.loads(r.stdout)["datasets"]}
    assert {"one_link_beam", "two_link", "kuka_ir161", "scara_s600"} <= names


@pytest.mark.skipif(not REAL.exists(), reason="shared/data/real is absent")
def test_import_real_recordings(tmp_path):
    out = tmp_path / "daisy.h5"
    r = runner.invoke(app, ["import", str(REAL / "daisy_robot_arm.csv"), "-o", str(out), "--sample-rate", "1",
                            "--map", "u=u:N*m", "--map", "y=y:m/s^2", "--inputs", "u", "--json"])
    assert r.exit_code == 0, r.output
    e = read(out)["daisy_robot_arm"]
    assert e.n_samples == 1024 and e.signal("y").units == "m/s^2"
    runs = sorted((REAL / "slfr_ruler_robot").glob("swept*-0-10hz.txt"))
    out2 = tmp_path / "ruler.h5"
    r = runner.invoke(app, ["import", *map(str, runs), "-o", str(out2), "--time-column", "t", "--map", "u=u:counts",
                            "--map", "v=v:counts", "--map", "theta=theta:counts", "--map", "a=a:counts"])
    assert r.exit_code == 0, r.output
    rec = read(out2)
    assert len(rec) == 10 and all(e.sample_rate == 500.0 and e.n_samples == 2000 for e in rec)
    # the saturated drive channel is visible in the data: +/-200 counts
    assert np.abs(rec["swept1-0-10hz"]["v"]).max() == 200.0


def test_installed_console_script(tmp_path):
    exe = shutil.which("flexid", path=str(Path(sys.executable).parent))
    assert exe, "the flexid console script is not installed next to this interpreter"
    out = tmp_path / "x.h5"
    p = subprocess.run([exe, "simulate", "one-link-beam", "--experiment", "random", "--duration", "1", "-o", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    p = subprocess.run([exe, "inspect", str(out), "--json"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and json.loads(p.stdout)["setup"] == "one-link-beam"
    p = subprocess.run([exe, "inspect", str(tmp_path / "missing.h5")], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "no such file" in p.stderr
