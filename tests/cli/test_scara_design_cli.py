"""`flexid design --method mbc|rigid-ct|ff-pd` from a SCARA parameter result and `flexid sensitivity`."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from cli.main import app
from flexid.control.controller import Controller
from flexid.results import Result

runner = CliRunner()


@pytest.fixture()
def modal_file(tmp_path):
    # a modal-fit-like result: the Table 2 stiffness and the 2.4.3 damping of Farah et al.
    r = Result("spring.modal", ("k1", "k2", "c1", "c2"), [124743.0, 12062.0, 57.484, 12.983],
               ("N*m/rad", "N*m/rad", "N*m*s/rad", "N*m*s/rad"))
    p = tmp_path / "modal.h5"
    r.save(p)
    return p


def test_design_mbc_takes_k_and_c_from_the_result(tmp_path, modal_file):
    out = tmp_path / "mbc.h5"
    r = runner.invoke(app, ["design", str(modal_file), "--method", "mbc", "--t-r", "0.0125", "-o", str(out)])
    assert r.exit_code == 0, r.output
    c = Controller.load(out)
    assert c.method == "mbc" and c.plant == "scara-s600"
    assert c.params["k1"] == 124743.0 and c.params["c2"] == pytest.approx(12.983)
    assert c.settings["model_sources"]["k1"].startswith("result") and c.settings["model_sources"]["m1"].startswith("default")
    # eq. 9: wd = 5 / t_r, Kp = wd^2, Kd = 2 wd
    wd = 5 / 0.0125
    assert c.arrays["kp"][0] == pytest.approx(wd**2) and c.arrays["kd"][0] == pytest.approx(2 * wd)
    assert c.settings["spectral_radius"] < 1


def test_design_refusals(tmp_path, modal_file):
    r = runner.invoke(app, ["design", str(modal_file), "--method", "ff-pd", "--t-r", "0.103", "-o", str(tmp_path / "x.h5")])
    assert r.exit_code == 2 and "unstable at the control rate 1000 Hz" in r.stderr
    arx = Result("arx", ("a1", "b0"), [-0.9, 0.1])
    arx.save(tmp_path / "arx.h5")
    r = runner.invoke(app, ["design", str(tmp_path / "arx.h5"), "--method", "mbc", "--t-r", "0.1", "-o", str(tmp_path / "y.h5")])
    assert r.exit_code == 2 and "needs a SCARA (scara-s600) parameter result" in r.stderr
    r = runner.invoke(app, ["design", str(modal_file), "--method", "mbc", "-o", str(tmp_path / "z.h5")])
    assert r.exit_code == 2 and "--t-r" in r.stderr
    assert not any((tmp_path / n).exists() for n in ("x.h5", "y.h5", "z.h5"))


def test_sensitivity_of_a_controller_file(tmp_path, modal_file):
    out = tmp_path / "mbc.h5"
    assert runner.invoke(app, ["design", str(modal_file), "--method", "mbc", "--t-r", "0.0125", "-o", str(out)]).exit_code == 0
    r = runner.invoke(app, ["sensitivity", str(out), "--parameter", "damping", "--steps", "2", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert d["method"] == "scara.sensitivity" and d["params"]["t_r0"]["value"] == pytest.approx(0.0125)
    r = runner.invoke(app, ["sensitivity", str(out), "--parameter", "damping", "--steps", "0"])
    assert r.exit_code == 2


def test_validate_a_scara_controller_file(tmp_path, modal_file):
    out = tmp_path / "mbc.h5"
    assert runner.invoke(app, ["design", str(modal_file), "--method", "mbc", "--t-r", "0.0125", "-o", str(out)]).exit_code == 0
    r = runner.invoke(app, ["validate", str(out), "--plant", "scara-s600", "--task", "farah-table3", "--json"])
    assert r.exit_code == 0, r.output
    fit = json.loads(r.stdout)["fit"]
    # the exact model (Table 2 K and the 2.4.3 damping): MBC reaches 1 um when the motion ends (0.82 s)
    assert fit["settled"] is True and fit["t_1um"] < 0.85 and fit["max_err_x"] < 1e-5
    r = runner.invoke(app, ["validate", str(out), "--plant", "scara-s600", "--task", "two-link-line"])
    assert r.exit_code == 2 and "farah-table3" in r.stderr
