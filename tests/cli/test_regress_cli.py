"""``flexid regress`` through typer's CliRunner."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from cli.main import app

TRUTH = {"Im1": 1.936, "Cm1": 1.4, "Fm1": 5.28, "Kj1": 1223.0, "A1": 6.42, "A2": 0.853, "Ac": 1.05,
         "Cm2": 0.4, "Fm2": 1.37}


def _runner():
    try:
        return CliRunner(mix_stderr=False)
    except TypeError:  # click >= 8.2 keeps stderr apart already
        return CliRunner()


@pytest.fixture(scope="module")
def job_file(tmp_path_factory):
    from flexid.simulate.datasets import dataset_path

    p = tmp_path_factory.mktemp("job") / "two_link.toml"
    r = _runner().invoke(app, ["regress", "--template", "two-link-flexible-joint", "--data",
                               str(dataset_path("two_link")), "-o", str(p)])
    assert r.exit_code == 0, r.output
    return p


def test_template_then_run_recovers_truth_and_reports_nominal(job_file, tmp_path):
    out = tmp_path / "res.h5"
    r = _runner().invoke(app, ["regress", str(job_file), "--json", "-o", str(out)])
    assert r.exit_code == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["method"] == "regress"
    for n, v in TRUTH.items():
        assert d["params"][n]["value"] == pytest.approx(v, rel=0.02), n
    assert d["tables"]["nominal"]["columns"][5] == "nominal"
    assert [s["name"] for s in d["stages"]][-2:] == ["spring", "links"]
    assert out.exists()


def test_template_prints_toml_without_output():
    r = _runner().invoke(app, ["regress", "--template", "two-link"])
    assert r.exit_code == 0
    assert "[[stage]]" in r.stdout and 'model = "two-link-flexible-joint"' in r.stdout


def test_bad_toml_exit_2_with_line_and_column(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('[job]\nmodel = "two-link-flexible-joint"\n[[stage]\n')
    r = _runner().invoke(app, ["regress", str(p)])
    assert r.exit_code == 2
    assert "line 3, column" in r.stderr


def test_unknown_experiment_exit_2_lists_existing(job_file, tmp_path):
    text = job_file.read_text().replace('"noise_pose0_400"', '"noise_pose9"', 1)
    p = tmp_path / "j.toml"
    p.write_text(text)
    r = _runner().invoke(app, ["regress", str(p)])
    assert r.exit_code == 2
    assert "no experiment 'noise_pose9'" in r.stderr and "noise_pose0" in r.stderr


def test_unknown_template_and_known_without_stage_exit_2(tmp_path):
    r = _runner().invoke(app, ["regress", "--template", "puma"])
    assert r.exit_code == 2 and "unknown template 'puma'" in r.stderr
    p = tmp_path / "j.toml"
    p.write_text('[job]\nmodel = "two-link-flexible-joint"\ndata = "x.h5"\n[[stage]]\nname = "s"\n'
                 'equations = ["8.1"]\nunknowns = ["Kj1"]\nknown = ["Im1", "Cm1", "Fm1"]\nexperiments = ["a"]\n')
    from flexid.simulate.datasets import dataset_path

    r = _runner().invoke(app, ["regress", str(p), "--data", str(dataset_path("two_link"))])
    assert r.exit_code == 2 and "'Im1' is listed as known but no earlier stage" in r.stderr


def test_template_at_the_thesis_rate_and_bad_rate_or_derivative():
    # issue 18: --fs picks the experiments of one rate, --derivative every stage's estimator
    r = _runner().invoke(app, ["regress", "--template", "two-link", "--fs", "100", "--derivative", "central"])
    assert r.exit_code == 0, r.output
    assert "_400" not in r.stdout and '"noise_pose0"' in r.stdout and 'derivative = "central"' in r.stdout
    r = _runner().invoke(app, ["regress", "--template", "two-link", "--fs", "250"])
    assert r.exit_code == 2 and "Traceback" not in r.output
    assert "no experiment sampled at fs = 250 Hz (has: 100, 400 Hz)" in r.stderr


def test_rate_option_with_a_job_file_is_refused(job_file):
    r = _runner().invoke(app, ["regress", str(job_file), "--fs", "100"])
    assert r.exit_code == 2 and "--fs and --derivative go with --template" in r.stderr
