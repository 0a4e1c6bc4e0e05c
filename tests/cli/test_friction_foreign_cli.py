"""``flexid friction rundown|breakaway|map --asymmetric`` on records flexid did not make (issue 15).

Generated records come from the independent generators of
``tests/identify/test_friction_foreign.py`` (noisy measured torque with offset, quantised
noisy encoder, both directions, several cycles); the HSM150 recordings are loaded from
MATLAB with scipy and written as a flexid recording by the library, then the CLI runs on
that file. The HSM150 checks are computed with plain numpy in the test.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from cli.main import app
from flexid.data import Experiment, Recording, Signal, write

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "identify"))
from test_friction_foreign import breakaway_record, plateau_record, rundown_record  # noqa: E402

REAL = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real"
HSM = REAL / "hsm150_motor"
HSM_J = 1.2e-4  # catalogue rotor inertia [kg m^2] (the files' J)


def run(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def _params(r):
    assert r.exit_code == 0, r.output
    j = json.loads(r.stdout)
    return j, {k: (v["value"], v["stderr"]) for k, v in j["params"].items()}


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    rng = np.random.default_rng(11)
    exps = [rundown_record(rng, v0=v, name=f"rd{i}") for i, v in enumerate([100.0, -70.0])]
    exps.append(breakaway_record(rng, name="ba"))
    exps.append(plateau_record(rng, name="cv"))
    path = tmp_path_factory.mktemp("fric") / "drive.h5"
    write(Recording(exps, "synthetic", None, None, {"I": (2e-3, "kg*m^2")}), path)
    return path


def test_cli_rundown_noisy_torque(generated):
    j, p = _params(run("friction", "rundown", generated, "-e", "rd0", "-e", "rd1", "--json"))
    for name, true in (("Cm1", 1e-3), ("Fm1", 0.05)):
        assert abs(p[name][0] - true) < 3 * p[name][1] and abs(p[name][0] / true - 1) < 0.01
    cols = j["tables"]["rundowns"]["columns"]
    for row in j["tables"]["rundowns"]["rows"]:
        assert abs(row[cols.index("torque_off_time_s")] - 1.0) <= 0.002
        assert row[cols.index("torque_noise_floor_Nm")] == pytest.approx(0.01, rel=0.1)


def test_cli_breakaway_multi_cycle(generated):
    j, p = _params(run("friction", "breakaway", generated, "-e", "ba", "--json"))
    for name, true in (("Fm1", 0.06), ("T_pos", 0.063), ("T_neg", -0.057), ("T_offset", 0.003)):
        assert abs(p[name][0] - true) < 3 * p[name][1], (name, p[name])
    assert len(j["tables"]["onsets"]["rows"]) == 6


def test_cli_map_asymmetric(generated):
    _, p = _params(run("friction", "map", generated, "-e", "cv", "--asymmetric", "--json"))
    for name, true in (("Cm1", 1e-3), ("Fm1_pos", 0.052), ("Fm1_neg", 0.033)):
        assert abs(p[name][0] - true) < 3 * p[name][1], (name, p[name])


# ----------------------------------------------------------------------------- HSM150
def _hsm_files():
    return sorted(HSM.glob("idf_*.mat"))


@pytest.fixture(scope="module")
def hsm(tmp_path_factory):
    if not _hsm_files():
        pytest.skip("shared/data/real/hsm150_motor is absent")
    from scipy.io import loadmat

    exps, raw = [], {}
    for f in _hsm_files():
        d = loadmat(f)["data"]
        t, p, v, u_in, u_meas = d[:, 0], d[:, 2], d[:, 3], d[:, 4], d[:, 5]
        assert np.allclose(np.diff(t), 1e-3)
        name = f.stem.replace(".", "p")
        raw[name] = d
        exps.append(Experiment(name, "constant_velocity", {
            "torque": Signal("torque", u_in, "N*m", "torque", 1, None, "input"),
            "torque_meas": Signal("torque_meas", u_meas, "N*m", "torque", 1, None, "output"),
            # 2500-line encoder read x4 (the position steps are 2 pi / 10000 rad)
            "theta": Signal("theta", p, "rad", "angle", 1, 2 * math.pi / 10000, "output"),
            "omega": Signal("omega", v, "rad/s", "velocity", 1, None, "output")}, sample_rate=1000.0))
    path = tmp_path_factory.mktemp("hsm") / "hsm150.h5"
    write(Recording(exps, "recorded", "hsm150", "HSM150 identification runs", {"I": (HSM_J, "kg*m^2")}), path)
    return path, raw


def _plateaus(raw):
    """Mean commanded torque and least-squares speed over the second half of each torque level."""
    V, T = [], []
    for d in raw.values():
        t, p, u = d[:, 0], d[:, 2], d[:, 4]
        for a, b in ((5000, 10000), (15000, 20000)):
            V.append(np.polyfit(t[a:b], p[a:b], 1)[0])
            T.append(u[a:b].mean())
    return np.array(V), np.array(T)


def test_hsm150_map_asymmetric_fits_4_times_better(hsm):
    """Issue 15 item 10: separate Coulomb levels per direction fit the plateaus with a residual
    about 4 times smaller than one symmetric level (plain numpy, and the CLI agrees)."""
    path, raw = hsm
    V, T = _plateaus(raw)
    A_sym = np.column_stack([V, np.sign(V)])
    A_asym = np.column_stack([V, 1.0 * (V > 0), -1.0 * (V < 0)])
    x_s = np.linalg.lstsq(A_sym, T, rcond=None)[0]
    x_a = np.linalg.lstsq(A_asym, T, rcond=None)[0]
    rms_s = np.sqrt(np.mean((T - A_sym @ x_s) ** 2))
    rms_a = np.sqrt(np.mean((T - A_asym @ x_a) ** 2))
    assert 3.5 < rms_s / rms_a < 4.5
    js, ps = _params(run("friction", "map", path, "--setpoint", "torque", "--json"))
    ja, pa = _params(run("friction", "map", path, "--setpoint", "torque", "--asymmetric", "--json"))
    assert [ps[k][0] for k in ("Cm1", "Fm1")] == pytest.approx(x_s, rel=1e-6)
    assert [pa[k][0] for k in ("Cm1", "Fm1_pos", "Fm1_neg")] == pytest.approx(x_a, rel=1e-6)
    assert len(ja["tables"]["map"]["rows"]) == 24
    # the CLI's residual is per degree of freedom: 24 - 2 and 24 - 3
    assert js["fit"]["rms_residual_Nm"] / ja["fit"]["rms_residual_Nm"] == \
        pytest.approx(rms_s / rms_a * math.sqrt(21 / 22), rel=1e-6)
    # the dry friction differs by direction, well outside the uncertainty
    assert pa["Fm1_pos"][0] - pa["Fm1_neg"][0] > 3 * math.hypot(pa["Fm1_pos"][1], pa["Fm1_neg"][1])


@pytest.mark.parametrize("name", [f.stem.replace(".", "p") for f in _hsm_files()] or ["absent"])
def test_hsm150_rundown_on_the_torque_step(hsm, name):
    """No run-down in these records: the torque steps from the operating point to another level at
    10 s. The switch is found at the commanded step, the level after it stays on the right-hand
    side, and with the catalogue inertia the viscous term is J / tau of the measured speed within
    40 % (tau from an exponential fitted with numpy to the velocity column, not the angle; the
    records drift, the catalogue J is a plausibility value)."""
    path, raw = hsm
    d = raw[name]
    t, v, u = d[:, 0], d[:, 3], d[:, 4]
    k = int(np.nonzero(np.diff(u))[0][0]) + 1
    j, p = _params(run("friction", "rundown", path, "-e", name, "--json"))
    cols = j["tables"]["rundowns"]["columns"]
    row = j["tables"]["rundowns"]["rows"][0]
    assert row[cols.index("torque_off_sample")] == k
    assert row[cols.index("torque_off_time_s")] == pytest.approx(t[k] - t[0])
    assert row[cols.index("torque_offset_Nm")] == pytest.approx(u[-1]) and row[cols.index("at_rest")] is False
    assert any("not to zero" in w for w in j["warnings"])
    # the residual is hundreds of counts: the first-order model is an approximation here, and says so
    assert j["fit"]["rms_residual_counts"] > 10 and any("does not describe the record" in w for w in j["warnings"])
    v_end = v[-2000:].mean()
    tt = t[k:k + 4000].reshape(-1, 100).mean(axis=1)
    vv = v[k:k + 4000].reshape(-1, 100).mean(axis=1)
    tau = -1.0 / np.polyfit(tt[3:30], np.log(np.abs(vv[3:30] - v_end)), 1)[0]
    assert 0.6 < p["Cm1"][0] / (HSM_J / tau) < 1.4
    assert 0 < p["Fm1"][0] < abs(u[-1])


def test_hsm150_rundown_measured_torque_step_is_below_its_noise(hsm):
    """The measured torque (current x torque constant) changes by ~0.004 N*m at the step, under its
    noise floor of ~0.02 N*m per sample smoothed over 100 samples: refused, saying so."""
    path, raw = hsm
    name = next(iter(raw))
    r = run("friction", "rundown", path, "-e", name, "--torque", "torque_meas")
    assert r.exit_code == 2
    line = r.stderr.strip().splitlines()
    assert len(line) == 1 and "no switch-off in signal 'torque_meas'" in line[0] and "noise floor" in line[0]


def test_hsm150_breakaway_from_steps_is_an_upper_bound(hsm):
    """The runs start at rest with the torque stepped on (no ramp): the breakaway torques are upper
    bounds, said in a warning, and they bound the kinetic Coulomb levels of the map."""
    path, raw = hsm
    every = [a for n in raw for a in ("-e", n)]
    j, p = _params(run("friction", "breakaway", path, *every, "--reference-torque", 0, "--json"))
    assert p["T_pos"][0] == pytest.approx(0.05) and p["T_neg"][0] == pytest.approx(-0.03)
    assert sum("upper bound" in w for w in j["warnings"]) == 12
    _, pa = _params(run("friction", "map", path, "--setpoint", "torque", "--asymmetric", "--json"))
    assert pa["Fm1_pos"][0] < p["T_pos"][0] and pa["Fm1_neg"][0] < -p["T_neg"][0]


def test_cli_bad_reference_torque_is_one_line(generated):
    r = run("friction", "breakaway", generated, "-e", "ba", "--reference-torque", "nan")
    assert r.exit_code == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "reference_torque must be a finite torque" in lines[0]
