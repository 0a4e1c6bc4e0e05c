"""Data objects are validated when constructed (issue 14): a pipeline that receives a
``Signal``, ``Experiment`` or ``Recording`` can trust it without re-checking."""

from __future__ import annotations

import numpy as np
import pytest

from flexid.data import Experiment, Recording, Signal
from flexid.errors import ValidationError


def _sig(name="u", n=10, units="N*m", **kw):
    return Signal(name, kw.pop("values", np.zeros(n)), units, **kw)


def test_the_issue_example_does_not_construct():
    with pytest.raises(ValidationError):
        Experiment("e", "nonsense", [Signal("u", [1.0, np.nan], "N*m"), Signal("y", [1.0, 2.0, 3.0], "rad")], -5.0)


@pytest.mark.parametrize("make, match", [
    (lambda: _sig(values=[0.0, np.nan, 1.0]), r"signal 'u': values must be finite, got nan at sample 1"),
    (lambda: _sig(units=""), r"attribute 'units' is required"),
    (lambda: _sig(name="a b"), r"signal name 'a b' must match"),
    (lambda: _sig(role="driven"), r"attribute 'role' must be one of"),
    (lambda: _sig(resolution=-1.0), r"attribute 'resolution' must be > 0, got -1.0"),
    (lambda: _sig(values=np.zeros((2, 3))), r"must be 1-D, got shape \(2, 3\)"),
])
def test_a_bad_signal_does_not_construct(make, match):
    with pytest.raises(ValidationError, match=match):
        make()


@pytest.mark.parametrize("kw, match", [
    ({"kind": "nonsense"}, r"experiment 'e': attribute 'kind' must be one of"),
    ({"sample_rate": -5.0}, r"attribute 'sample_rate' must be a finite number > 0 Hz, got -5.0"),
    ({"sample_rate": None}, r"attribute 'sample_rate' \[Hz\] is required for kind 'random'"),
    ({"signals": [_sig(), _sig("y", 7, "rad")]}, r"all signals must have the same length; 'u' has 10 samples, "
                                                 r"'y' has 7"),
    ({"signals": []}, r"holds no signal"),
    ({"excited": ["torque9"]}, r"attribute 'excited' names signal\(s\) \['torque9'\]"),
])
def test_a_bad_experiment_does_not_construct(kw, match):
    args = {"name": "e", "kind": "random", "signals": [_sig()], "sample_rate": 100.0, **kw}
    with pytest.raises(ValidationError, match=match):
        Experiment(**args)


def test_a_bad_recording_does_not_construct():
    e = Experiment("e", "random", [_sig()], 100.0)
    with pytest.raises(ValidationError, match=r"root attribute 'source' must be one of"):
        Recording([e], "measured")
    with pytest.raises(ValidationError, match=r"/truth is only allowed in synthetic recordings"):
        Recording([e], "recorded", truth={"K": (1.0, "N*m/rad")})


def test_the_reader_still_names_the_file(tmp_path):
    """The reader builds objects with validation deferred and validates once, naming the file."""
    import h5py

    from flexid.data import read
    from flexid.errors import DataFormatError

    p = tmp_path / "bad.h5"
    with h5py.File(p, "w") as f:
        f.attrs["flexid_format"] = 1
        f.attrs["source"] = "recorded"
        g = f.create_group("experiments/e")
        g.attrs["kind"] = "random"
        g.attrs["sample_rate"] = 100.0
        d = g.create_dataset("u", data=[0.0, np.nan, 1.0])
        d.attrs["units"] = "N*m"
    with pytest.raises(DataFormatError, match=rf"{p}: experiment 'e': signal 'u': values must be finite"):
        read(p)
