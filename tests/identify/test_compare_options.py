"""compare_model_frf's options type (CompareOptions): each bad value refused by name, before
the model or the FRF is looked at."""

from __future__ import annotations

import pytest

from flexid.batch.steps import check_options
from flexid.errors import OptionError
from flexid.identify.stepped_sine import compare_model_frf


@pytest.mark.parametrize("kw,msg", [
    ({"min_quality_db": float("nan")}, r"min_quality_db must be a finite level \[dB\], got nan"),
    ({"exclude_nonlinear": "yes"}, r"exclude_nonlinear must be True or False, got 'yes'"),
    ({"band": (20.0, 5.0)}, r"band must be \(f_low, f_high\) with f_low < f_high \[Hz\], got \(20.0, 5.0\)"),
    ({"min_quality": 10.0}, r"unknown option\(s\) min_quality \(options: output, min_quality_db, "
                            r"exclude_nonlinear, band\); did you mean 'min_quality_db'\?"),
])
def test_bad_option_values_are_refused_by_name(kw, msg):
    with pytest.raises(OptionError, match=rf"^compare_model_frf: {msg}$"):
        compare_model_frf(None, None, **kw)


def test_the_compare_step_takes_every_option():
    assert check_options("compare", {"output": "theta", "min_quality_db": 10.0, "exclude_nonlinear": False,
                                     "band": [1.0, 20.0]}) is None
