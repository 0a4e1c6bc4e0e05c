"""Job files are validated up front; errors name the file, the line and the key."""

from __future__ import annotations

import pytest

from flexid.batch import load_job, locate_key, parse_job
from flexid.errors import ConfigError

from .helpers import JOB, make_job


def test_valid_job(tmp_path):
    job = load_job(make_job(tmp_path, 2))
    assert job.name == "t" and [s.name for s in job.steps] == ["fit", "iv"]
    assert job.steps[0].options["na"] == 2
    assert job.output == (tmp_path / "out").resolve()


def test_locate_key_in_arrays_of_tables():
    assert locate_key(JOB, ("steps", 1, "options", "solver")) == JOB.splitlines().index('solver = "iv"') + 1
    assert locate_key(JOB, ("steps", 0, "options", "na")) == JOB.splitlines().index("na = 2") + 1
    assert locate_key(JOB, ("inputs",)) == 3


@pytest.mark.parametrize("old,new,at,match", [
    ("na = 2\nnb = 1\nnk = 1", "na = \"two\"\nnb = 1\nnk = 1", 'na = "two"', r"steps\[0\]\.options\.na: must be of type int"),
    ('solver = "iv"', 'solverr = "iv"', "solverr", r"steps\[1\]\.options\.solverr: step 'arx' has no option 'solverr'"),
    ('name = "iv"\nrun = "arx"', 'name = "iv"\nrun = "arxx"', "arxx", r"steps\[1\]\.run: unknown step 'arxx' \(known: .*arx"),
    ('output = "out"', 'outptu = "out"', "outptu", r"outptu: unknown key in the job"),
    ('inputs = ["data/*.h5"]', 'inputs = ["nothing/*.h5"]', "inputs", r"inputs: entry 0 \('nothing/\*\.h5'\) matches no file"),
    ('nb = 1\nnk = 1', 'nk = 1', "[steps.options]", r"steps\[0\]\.options: step 'arx' needs option\(s\) nb"),
    ('name = "iv"', 'name = "fit"', 'name = "fit"\nrun = "arx"\nexperiments = ["noise_1"]\n[steps.options]\ninput = "torque"\noutput = "theta"\nna = 2\nnb = 1\nsolver',
     r"steps\[1\]\.name: step name 'fit' is used twice"),
])
def test_errors_name_line_and_key(tmp_path, old, new, at, match):
    assert old in JOB
    text = JOB.replace(old, new, 1)
    line = text[:text.index(at)].count("\n") + 1
    p = make_job(tmp_path, 1, text=text)
    with pytest.raises(ConfigError, match=rf"job.toml:{line}: {match}"):
        load_job(p)


def test_bad_toml_and_uses(tmp_path):
    with pytest.raises(ConfigError, match="not valid TOML"):
        parse_job("name = ", path="x.toml")
    text = JOB + '\n[[steps]]\nname = "s"\nrun = "arx.series"\nuses = {h1 = "fit", h2 = "nope"}\n'
    p = make_job(tmp_path, 1, text=text)
    with pytest.raises(ConfigError, match=r"steps\[2\]\.uses\.h2: must name an earlier step"):
        load_job(p)


def test_report_selector_checked(tmp_path):
    text = JOB + '\n[report]\ntitle = "x"\n[[report.published]]\nquantity = "f"\npublished = 1.0\nstep = "fit"\nvalue = "pole.frq"\n'
    p = make_job(tmp_path, 1, text=text)
    with pytest.raises(ConfigError, match=r"report\.published\[0\]\.value: not a value selector"):
        load_job(p)


def test_published_rows_say_what_they_test(tmp_path):
    base = JOB + '\n[report]\ntitle = "x"\n[[report.published]]\nquantity = "f"\npublished = 1.0\n'
    p = make_job(tmp_path, 1, text=base)
    with pytest.raises(ConfigError, match=r"report\.published\[0\]: missing key 'kind' \('recovery' or 'reproduction'\)"):
        load_job(p)
    p = make_job(tmp_path, 1, text=base + 'kind = "agreement"\nwhy = "x"\n')
    with pytest.raises(ConfigError, match=r"report\.published\[0\]\.kind: must be 'recovery' \(the simulator was built from "
                                          r"this number\) or 'reproduction' .*got 'agreement'"):
        load_job(p)
    p = make_job(tmp_path, 1, text=base + 'kind = "reproduction"\nwhy = "  "\n')
    with pytest.raises(ConfigError, match=r"report\.published\[0\]\.why: must say in one line why the row is a reproduction"):
        load_job(p)
    job = load_job(make_job(tmp_path, 1, text=base + 'kind = "reproduction"\nwhy = "the seed\'s own data"\n'))
    assert job.report.published[0].kind == "reproduction" and job.report.published[0].why == "the seed's own data"
