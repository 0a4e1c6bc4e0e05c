"""The regression plan (formerly ``Job``) read from TOML names the line of a bad key, with
the batch parser's checker (``flexid.data.tomlcheck``): ``plan.toml:LINE: ...``, as
``flexid batch`` job errors do (issue 14.6)."""

from __future__ import annotations

import warnings

import pytest

from flexid.errors import ConfigError
from flexid.identify.regression import RegressionPlan, load_job, parse_job

PLAN = """\
[job]
model = "two-link-flexible-joint"

[defaults]
derivative = "central"

[[stage]]
name = "motors"
equations = ["stand1"]
unknowns = ["Im1", "Cm1", "Fm1"]
experiments = ["stand1_random"]

[[stage]]
name = "spring"
experiments = ["noise_pose0"]
processing = {stiction_margin = 2}
equations = ["8.1"]
known = ["Im1", "Cm1", "Fm1"]
unknowns = ["Kj1"]
"""


def _line(text: str, needle: str) -> int:
    """1-based line of the first line that starts with ``needle``."""
    return next(i for i, s in enumerate(text.splitlines()) if s.startswith(needle)) + 1


def _stage_lines(text: str) -> list[int]:
    return [i + 1 for i, s in enumerate(text.splitlines()) if s == "[[stage]]"]


def _write(tmp_path, text: str):
    p = tmp_path / "plan.toml"
    p.write_text(text)
    return p


def test_a_good_plan_loads(tmp_path):
    p = _write(tmp_path, PLAN)
    plan = load_job(p)
    assert isinstance(plan, RegressionPlan) and [s.name for s in plan.stages] == ["motors", "spring"]
    assert plan.check().name == "two-link-flexible-joint"
    assert dict(plan.locations) == {"motors": f"{p}:7", "spring": f"{p}:13"} and _stage_lines(PLAN) == [7, 13]


@pytest.mark.parametrize("old, new, line_of, match", [
    ('unknowns = ["Kj1"]', 'unknwons = ["Kj1"]', 'unknwons', r"stage 2 'spring': unknown key\(s\) \['unknwons'\]"),
    ('derivative = "central"', 'derivativ = "central"', 'derivativ', r"\[defaults\]: unknown processing key\(s\) \['derivativ'\]"),
    ('model = "two-link-flexible-joint"', 'model = "two-link-flexible-joint"\nmodle = 1', 'modle',
     r"unknown \[job\] key\(s\) \['modle'\]"),
    ('known = ["Im1", "Cm1", "Fm1"]', 'known = ["Im1", "Cm1", "Fm1"]\nfixed = {Kj1 = "x"}', 'fixed',
     r"stage 2 'spring': 'fixed' must be a table of numbers"),
    ('experiments = ["noise_pose0"]', 'experiments = 3', 'experiments = 3', r"'experiments' must be a list of names"),
])
def test_a_bad_key_names_its_line(tmp_path, old, new, line_of, match):
    text = PLAN.replace(old, new)
    line = _line(text, line_of)
    with pytest.raises(ConfigError, match=rf"plan\.toml:{line}: .*{match}"):
        load_job(_write(tmp_path, text))


def test_a_bad_stage_value_names_the_stage_line(tmp_path):
    text = PLAN.replace('name = "spring"', 'name = "spring"\nestimator = "olss"')
    second = _stage_lines(text)[1]
    with pytest.raises(ConfigError, match=rf"plan\.toml:{second}: stage 'spring': estimator must be one of"):
        load_job(_write(tmp_path, text))


def test_check_errors_name_the_stage_line(tmp_path):
    """A stage listing a parameter the model lacks is found by check(), which names the line too."""
    text = PLAN.replace('unknowns = ["Kj1"]', 'unknowns = ["Kj9"]')
    second = _stage_lines(text)[1]
    plan = load_job(_write(tmp_path, text))
    with pytest.raises(ConfigError, match=rf"plan\.toml:{second}: stage 'spring': unknowns lists 'Kj9', not a "
                                          r"parameter of model 'two-link-flexible-joint'"):
        plan.check()


def test_a_plan_parsed_from_a_dict_has_no_lines():
    import tomllib

    with pytest.raises(ConfigError, match=r"^<job>: stage 2 'spring': unknown key\(s\) \['unknwons'\]"):
        parse_job(tomllib.loads(PLAN.replace("unknowns = [\"Kj1\"]", "unknwons = [\"Kj1\"]")))


def test_job_is_a_deprecated_alias():
    import flexid.identify.regression as reg

    with pytest.warns(DeprecationWarning, match="use RegressionPlan"):
        old = reg.Job
    assert old is RegressionPlan
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        from flexid.identify.regression import RegressionPlan as again  # no warning for the new name
    assert again is RegressionPlan
