"""``flexid ss`` through typer's CliRunner (issue 17)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import signal
from typer.testing import CliRunner

from cli.main import app
from flexid.data import Experiment, Recording, Signal, write

FS = 100.0
F_TRUE = (4.0, 11.0)      # Hz
Z_TRUE = (0.02, 0.03)


@pytest.fixture()
def rec_file(tmp_path):
    """Two lightly damped modes, two torques, two angles: ZOH-exact, 40 dB output noise, offsets."""
    w = 2 * np.pi * np.array(F_TRUE)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.diag(w ** 2), -np.diag(2 * np.array(Z_TRUE) * w)]])
    B = np.vstack([np.zeros((2, 2)), [[1.0, 0.4], [-0.5, 1.0]]])
    C = np.hstack([[[1.0, 0.6], [0.5, -1.0]], np.zeros((2, 2))])
    Ad, Bd, Cd, _, _ = signal.cont2discrete((A, B, C, np.zeros((2, 2))), 1 / FS, method="zoh")
    rng = np.random.default_rng(3)
    n = 3000
    u = rng.standard_normal((n, 2))
    x, y = np.zeros(4), np.empty((n, 2))
    for k in range(n):
        y[k] = Cd @ x
        x = Ad @ x + Bd @ u[k]
    y = y + 0.01 * y.std(0) * rng.standard_normal(y.shape) + [0.1, -0.3]
    u = u + 1e-3 * rng.standard_normal(u.shape)
    e = Experiment("noise_1", "random", [Signal("tau1", u[:, 0], "N*m"), Signal("tau2", u[:, 1], "N*m"),
                                          Signal("q1", y[:, 0], "rad"), Signal("q2", y[:, 1], "rad")], FS)
    path = tmp_path / "rec.h5"
    write(Recording([e]), path)
    return path


ARGS = ["-e", "noise_1", "--input", "tau1", "--input", "tau2", "--output", "q1", "--output", "q2"]


def test_ss_json_reports_modes_stabilisation_and_writes_the_result(rec_file, tmp_path):
    out = tmp_path / "ss.h5"
    res = CliRunner().invoke(app, ["ss", str(rec_file), *ARGS, "--orders", "2:8", "--order", "4", "--refine",
                                   "--json", "-o", str(out)])
    assert res.exit_code == 0, res.output
    d = json.loads(res.output)
    assert d["method"] == "ss" and d["settings"]["input"] == ["tau1", "tau2"]
    f = [m["freq_hz"] for m in d["poles"]]
    z = [m["damping"] for m in d["poles"]]
    np.testing.assert_allclose(f, F_TRUE, rtol=1e-3)
    np.testing.assert_allclose(z, Z_TRUE, rtol=0.05)
    assert all(m["freq_hz_stderr"] > 0 for m in d["poles"])
    assert "stabilisation" in d["tables"] and "mode_shapes" in d["tables"]
    assert out.exists()
    html = tmp_path / "r.html"
    res = CliRunner().invoke(app, ["report", str(out), "-o", str(html)])
    assert res.exit_code == 0, res.output
    assert "Stabilisation diagram" in html.read_text()


def test_ss_bad_orders_and_unknown_signal_exit_2(rec_file):
    res = CliRunner().invoke(app, ["ss", str(rec_file), *ARGS, "--orders", "8:2"])
    assert res.exit_code == 2 and "--orders: expected LO:HI" in res.output
    res = CliRunner().invoke(app, ["ss", str(rec_file), "-e", "noise_1", "--input", "tau9", "--output", "q1"])
    assert res.exit_code == 2 and "no input signal 'tau9'" in res.output and "Traceback" not in res.output


def test_validate_model_predicts_k_steps_through_the_kalman_filter(rec_file, tmp_path):
    """40 dB output noise: simulation and 3-step prediction both explain ~99 % of each output."""
    out = tmp_path / "ss.h5"
    res = CliRunner().invoke(app, ["ss", str(rec_file), *ARGS, "--order", "4", "-o", str(out)])
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(app, ["validate-model", str(out), "--data", str(rec_file), "-e", "noise_1",
                                   "--predict", "3", "--json"])
    assert res.exit_code == 0, res.output
    fit = json.loads(res.output)["fit"]
    for o in ("q1", "q2"):
        assert 98.5 < fit[f"simulation_fit_pct[{o}]"] < 99.5
        assert 98.5 < fit[f"predict3_fit_pct[{o}]"] < 99.5
