"""``flexid friction``, ``flexid spring`` and ``flexid geometry`` through typer's CliRunner."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from cli.main import app
from flexid.data import Experiment, Recording, Signal, write
from flexid.identify.geometry import simulate_circle_measurements
from flexid.plants import get_plant
from flexid.results import Result
from flexid.simulate import simulate_experiment

RES = {"theta": 2 * math.pi / 2**20}


def run(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("fs")
    p = get_plant("motor-stand")
    exps = [simulate_experiment(p, "rundown", seed=i, velocity=v, resolution=RES, noise={}, name=f"rd{i}")
            for i, v in enumerate([5.0, -4.0])]
    exps.append(simulate_experiment(p, "breakaway", seed=3, resolution=RES, noise={}, name="ba"))
    exps.append(simulate_experiment(p, "constant_velocity", seed=4, resolution=RES, name="cv"))
    fs = 100.0
    t = np.arange(300) / fs
    exps.append(Experiment("drive", "rundown",
                           {"torque": Signal("torque", np.full(300, 2.0), "N*m", "torque", 1, None, "input"),
                            "theta": Signal("theta", t, "rad", "angle", 1, RES["theta"], "output")}, sample_rate=fs))
    rec = d / "motor.h5"
    write(Recording(exps, "synthetic", p.name, None, p.nominal(), p.truth()), rec)
    k = get_plant("kuka-ir161")
    kexps = [simulate_experiment(k, "static", seed=1, name="st"),
             simulate_experiment(k, "quasi_static", seed=1, excited=["torque2"], name="qs2", duration=15.0),
             simulate_experiment(k, "random", seed=5, excited=["torque2"], name="n2", duration=10.0)]
    krec = d / "kuka.h5"
    write(Recording(kexps, "synthetic", k.name, None, k.nominal(), k.truth()), krec)
    return d, rec, krec


def _one_line_error(r, match):
    assert r.exit_code == 2, r.stdout
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("flexid: error:") and match in lines[0], r.stderr


def test_rundown_json_and_file(files):
    d, rec, _ = files
    out = d / "rd.h5"
    r = run("friction", "rundown", rec, "-e", "rd0", "-e", "rd1", "--inertia", 1.936, "--json", "-o", out)
    assert r.exit_code == 0, r.stderr
    j = json.loads(r.stdout)
    assert j["method"] == "friction.rundown" and j["params"]["Cm1"]["units"] == "N*m*s/rad"
    assert abs(j["params"]["Cm1"]["value"] / 1.4 - 1) < 0.01 and abs(j["params"]["Fm1"]["value"] / 5.28 - 1) < 0.01
    assert [i["experiment"] for i in j["inputs"]] == ["rd0", "rd1"]
    assert Result.load(out).names == ("Cm1", "Fm1")


def test_rundown_no_zero_torque_exit_2(files):
    d, rec, _ = files
    out = d / "bad.h5"
    r = run("friction", "rundown", rec, "-e", "drive", "--inertia", 1.936, "-o", out)
    _one_line_error(r, "no zero-torque segment")
    assert not out.exists()


def test_rundown_needs_inertia(files):
    _, rec, _ = files
    _one_line_error(run("friction", "rundown", rec, "-e", "rd0"), "--inertia")


def test_breakaway_and_map(files):
    d, rec, _ = files
    r = run("friction", "breakaway", rec, "-e", "ba", "--threshold-counts", 2, "--json")
    assert r.exit_code == 0, r.stderr
    assert abs(json.loads(r.stdout)["params"]["Fm1"]["value"] / 5.28 - 1) < 0.02
    r = run("friction", "map", rec, "-e", "cv")
    assert r.exit_code == 0, r.stderr
    assert "Cm1" in r.stdout


def test_breakaway_no_onset_exit_2(files):
    _, rec, _ = files
    _one_line_error(run("friction", "breakaway", rec, "-e", "ba", "--threshold-counts", 1e9), "no motion onset")


def test_spring_static_quasi_static_compare(files):
    d, _, krec = files
    a, b = d / "st.h5", d / "qs.h5"
    r = run("spring", "static", krec, "-e", "st", "-o", a)
    assert r.exit_code == 0, r.stderr
    r = run("spring", "quasi-static", krec, "-e", "qs2", "--json", "-o", b)
    assert r.exit_code == 0, r.stderr
    assert abs(json.loads(r.stdout)["params"]["Kj2"]["value"] / 1.722e6 - 1) < 0.01
    r = run("spring", "compare", a, b, "--label", "static", "--label", "quasi-static", "--table-9-5", "--json")
    assert r.exit_code == 0, r.stderr
    j = json.loads(r.stdout)
    assert j["method"] == "spring.compare"
    cols = j["tables"]["comparison"]["columns"]
    assert "static_ci_low" in cols and "thesis stepped-sine (reference)" in cols and cols[-1] == "verdict"
    r = run("spring", "compare", a, b)
    assert r.exit_code == 0 and "Kj2" in r.stdout and "->" in r.stdout


def test_spring_quasi_static_options_reach_the_fit(files):
    """--axes, --cutoff-hz (old spelling --cutoff), --min-speed, --all-axes, --no-friction: the
    options type's fields, recorded in the settings; Kj2 stays within 1 % of the truth."""
    _, _, krec = files
    r = run("spring", "quasi-static", krec, "-e", "qs2", "--axes", 2, "--cutoff", 4.0, "--min-speed", 0.01,
            "--all-axes", "--json")
    assert r.exit_code == 0, r.stderr
    j = json.loads(r.stdout)
    assert j["settings"]["cutoff_hz"] == 4.0 and j["settings"]["all_axes"] is True and list(j["params"]) == ["Kj2"]
    assert abs(j["params"]["Kj2"]["value"] / 1.722e6 - 1) < 0.01
    r = run("spring", "quasi-static", krec, "-e", "qs2", "--cutoff-hz", -1, "--no-friction")
    _one_line_error(r, "cutoff_hz must be a finite frequency > 0 Hz, got -1.0")


def test_spring_stepped_sine_and_modal(files):
    d, _, _ = files
    r = run("spring", "stepped-sine", "--plant", "kuka-ir161", "--table-9-4", "--source", "analytical", "--json")
    assert r.exit_code == 0, r.stderr
    j = json.loads(r.stdout)
    assert set(j["params"]) == {"Kj2", "Kj3"} and j["warnings"]
    tab = d / "one.json"
    tab.write_text(json.dumps([{"freq_hz": 8.6, "stderr_hz": 0.1, "kind": "antiresonance", "input": "torque2",
                                "output": "theta_l2", "clamped": ["theta_m3"], "formula": "wl"}]))
    out = d / "ss.h5"
    r = run("spring", "stepped-sine", "--plant", "kuka-ir161", "--table", tab, "-o", out)
    _one_line_error(r, "1 measured frequencies for 2 unknowns")
    assert not out.exists()
    r = run("spring", "stepped-sine", "--plant", "kuka-ir161", "--table", tab, "--param", "Kj3", "--json")
    assert r.exit_code == 0, r.stderr
    r = run("spring", "modal", "--farah", "--json")
    assert r.exit_code == 0, r.stderr
    j = json.loads(r.stdout)
    assert set(j["params"]) == {"k1", "k2", "c1", "c2"} and "reference_k" in j["tables"] and j["warnings"]
    r = run("spring", "modal", "--farah")
    assert "table poses:" in r.stdout


def test_geometry_circles(files):
    d, _, _ = files
    m = simulate_circle_measurements(get_plant("scara-s600"), seed=1)
    pts = d / "pts.json"
    pts.write_text(json.dumps(m.to_dict()))
    r = run("geometry", "circles", pts, "--json")
    assert r.exit_code == 0, r.stderr
    j = json.loads(r.stdout)
    assert abs(j["params"]["L2"]["value"] - 0.275019) < 1e-3 and "validation" in j["tables"]
    line = np.column_stack([np.linspace(0, 1, 10), np.linspace(0, 1, 10), np.zeros(10)]).tolist()
    bad = d / "line.json"
    bad.write_text(json.dumps({"points_q1": line, "points_q2": line}))
    out = d / "g.h5"
    _one_line_error(run("geometry", "circles", bad, "-o", out), "collinear")
    assert not out.exists()


def test_spring_noise(files):
    _, _, krec = files
    r = run("spring", "noise", krec, "-e", "n2", "--spring", "Kj2", "--fixed", "Im2=0.013,Cm2=0.006,Fm2=0.67", "--json")
    assert r.exit_code == 0, r.stderr
    j = json.loads(r.stdout)
    assert j["method"] == "spring.noise" and abs(j["params"]["Kj2"]["value"] / 1.722e6 - 1) < 0.01
    _one_line_error(run("spring", "noise", krec, "-e", "n2", "--spring", "Kj2", "--fixed", "Im2"), "NAME=VALUE")


def test_spring_modal_from_the_embedded_modal_tests(tmp_path):
    """`flexid spring modal --data` on the SCARA dataset's modal tests; the result feeds `flexid scara`."""
    from typer.testing import CliRunner as _R

    from cli.main import app as _app
    from flexid.plants import get_plant as _gp
    from flexid.simulate.datasets import dataset_path

    out = tmp_path / "modal.h5"
    r = _R().invoke(_app, ["spring", "modal", "--data", str(dataset_path("scara_s600")), "--json", "-o", str(out)])
    assert r.exit_code == 0, r.output
    p = _gp("scara-s600").params
    from flexid.results import Result as _Res

    res = _Res.load(out)
    assert res["k1"] == pytest.approx(p.k1, rel=0.01) and res["k2"] == pytest.approx(p.k2, rel=0.01)
    assert {i.experiment for i in res.inputs} == {"modal_q2_0", "modal_q2_45", "modal_q2_90"}
    r = _R().invoke(_app, ["spring", "modal", "--data", str(dataset_path("scara_s600")), "--farah"])
    assert r.exit_code == 2 and "exactly one of" in r.stderr
