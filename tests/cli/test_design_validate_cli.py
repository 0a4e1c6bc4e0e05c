"""``flexid design``, ``flexid validate``, ``flexid validate-model`` through typer's CliRunner."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cli.main import app
from flexid.simulate.datasets import dataset_path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "control"))
from _issue7_fixtures import beam_models, two_link_regression  # noqa: E402

runner = CliRunner()


@pytest.fixture()
def beam_file(tmp_path):
    h1, h2, _, _, _ = beam_models()
    p = tmp_path / "beam_model.h5"
    h1.save(p, also=[h2])
    return p


def test_design_and_validate_one_link(beam_file, tmp_path):
    out = tmp_path / "c.h5"
    r = runner.invoke(app, ["design", str(beam_file), "--method", "pole-placement", "--tip", "123.4,0.84",
                            "--f-dominant", "5", "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert out.exists() and "written" in r.output
    r = runner.invoke(app, ["validate", str(out), "--plant", "one-link-beam", "--task", "one-link-6.4.3", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert d["method"] == "validate.closed_loop"
    assert d["fit"]["max_closed_loop_pole_modulus"] < 1
    assert d["settings"]["controller_source"]["path"].endswith("beam_model.h5")
    assert d["settings"]["controller_source"]["sha256"]


def test_design_two_link_and_validate_on_perturbed_plant(tmp_path):
    reg = tmp_path / "reg.h5"
    two_link_regression().save(reg)
    out = tmp_path / "d.h5"
    r = runner.invoke(app, ["design", str(reg), "--method", "decoupling", "-o", str(out), "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.output)["method"] == "decoupling"
    pp = tmp_path / "pp.json"
    pp.write_text(json.dumps({"Kj1": 1150.0, "A1": 6.6}))
    r = runner.invoke(app, ["validate", str(out), "--plant", "two-link-flexible-joint", "--plant-params", str(pp),
                            "--task", "two-link-line", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert d["settings"]["plant_params"]["Kj1"] == 1150.0
    assert d["fit"]["max_closed_loop_pole_modulus"] < 1


def test_bad_input_is_one_line_and_exit_2(beam_file, tmp_path):
    r = runner.invoke(app, ["design", str(beam_file), "--method", "decoupling", "-o", str(tmp_path / "x.h5")])
    assert r.exit_code == 2
    assert "flexid: error: decoupling: result" in r.output and "pole-placement" in r.output
    r = runner.invoke(app, ["design", str(beam_file), "--method", "magic", "-o", str(tmp_path / "x.h5")])
    assert r.exit_code == 2 and "method must be one of" in r.output
    out = tmp_path / "c.h5"
    runner.invoke(app, ["design", str(beam_file), "--method", "pole-placement", "-o", str(out)])
    r = runner.invoke(app, ["validate", str(out), "--plant", "one-link-beam", "--task", "nowhere"])
    assert r.exit_code == 2 and "unknown task 'nowhere'" in r.output
    pp = tmp_path / "pp.json"
    pp.write_text(json.dumps({"Kj9": 1.0}))
    r = runner.invoke(app, ["validate", str(out), "--plant", "one-link-beam", "--plant-params", str(pp),
                            "--task", "one-link-6.4.3"])
    assert r.exit_code == 2 and "unknown parameter(s) ['Kj9']" in r.output


def test_validate_model(beam_file):
    r = runner.invoke(app, ["validate-model", str(beam_file), "--data", str(dataset_path("one_link_beam")),
                            "--experiment", "noise_2", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert d["method"] == "validate.model" and "simulation_fit_pct" in d["fit"]
    r = runner.invoke(app, ["validate-model", str(beam_file), "--data", str(dataset_path("one_link_beam")),
                            "--experiment", "nope"])
    assert r.exit_code == 2 and "no experiment 'nope'" in r.output


def test_design_friction_compensation_from_a_value_or_a_friction_result(beam_file, tmp_path):
    from flexid.results import Result

    fric = tmp_path / "fric.h5"
    Result(method="friction.breakaway", names=("Fm",), values=[5.9]).save(fric)
    for arg in ("5.9", str(fric)):
        out = tmp_path / "cf.h5"
        out.unlink(missing_ok=True)
        r = runner.invoke(app, ["design", str(beam_file), "--method", "pole-placement", "--tip", "123.4,0.84",
                                "--friction", arg, "--desired-states", "quasi-static", "-o", str(out), "--json"])
        assert r.exit_code == 0, r.output
        s = json.loads(r.output)["settings"]
        assert s["friction_Fm"] == 5.9 and s["desired_states"] == "quasi-static"


@pytest.mark.parametrize("args, message", [
    (["--friction", "nofile.h5"], "--friction: expected a level"),
    (["--friction", "-1"], "friction must be >= 0 N m"),
    (["--desired-states", "magic"], "desired_states must be 'quasi-static' or 'inverse'"),
])
def test_design_friction_bad_input(beam_file, tmp_path, args, message):
    out = tmp_path / "bad.h5"
    r = runner.invoke(app, ["design", str(beam_file), "--method", "pole-placement", *args, "-o", str(out)])
    assert r.exit_code == 2 and message in r.output and not out.exists()
    r = runner.invoke(app, ["design", str(beam_file), "--method", "decoupling", *args, "-o", str(out)])
    assert r.exit_code == 2 and "only for --method pole-placement or lqr" in r.output


def test_design_options_without_a_library_call_reach_the_design(beam_file, tmp_path):
    """--measurement-filter (the --prefilter spelling ORDER:CUTOFF) and --design-option NAME=VALUE
    (a job file's design_options spelling) set the options they name (issue 14)."""
    out = tmp_path / "mf.h5"
    r = runner.invoke(app, ["design", str(beam_file), "-m", "pole-placement", "--measurement-filter", "2:10",
                            "--design-option", "f_dominant=4.0", "--design-option", 'desired_states="quasi-static"',
                            "--max-torque", "150", "--json", "-o", str(out)])
    assert r.exit_code == 0, r.output
    s = json.loads(r.output)["settings"]
    assert (s["measurement_filter"]["order"], s["measurement_filter"]["cutoff_hz"]) == (2, 10.0)
    assert (s["f_dominant_hz"], s["desired_states"], s["max_torque"]) == (4.0, "quasi-static", 150.0)


@pytest.mark.parametrize("args, message", [
    (["-m", "pole-placement", "--measurement-filter", "2-10"], "--measurement-filter: expected 'ORDER:CUTOFF_HZ'"),
    (["-m", "pole-placement", "--gain-table", "3"], "--gain-table: only for --method decoupling\n"),
    (["-m", "decoupling", "--f-dominant", "3"], "--f-dominant: only for --method pole-placement\n"),
    (["-m", "pole-placement", "--f-dominant", "3", "--design-option", "f_dominant=4"],
     "--design-option f_dominant: given twice"),
    (["-m", "pole-placement", "--design-option", "gain_table=3"],
     "design: method 'pole-placement' has no option(s) gain_table (its options: f_dominant, "),
    (["-m", "pole-placement", "--design-option", "7"], "--design-option: expected NAME=VALUE"),
    (["-m", "pole-placement", "--design-option", "f_dominant=-1"],
     "design_state_feedback: f_dominant must be a finite frequency > 0 Hz, got -1"),
])
def test_design_option_bad_input(beam_file, tmp_path, args, message):
    out = tmp_path / "bad.h5"
    r = runner.invoke(app, ["design", str(beam_file), *args, "-o", str(out)])
    assert r.exit_code == 2 and message in r.output and not out.exists(), r.output
