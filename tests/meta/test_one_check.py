"""The pipelines' option and sample-rate checks live in one place each (issue 14.5):
``flexid.errors.refuse_unknown_options`` and ``check_int``, ``flexid.data.model.same_rate``
and ``common_sample_rate`` (one tolerance, ``RATE_RTOL``). Data objects validate on
construction, so no pipeline re-checks them with a copy of its own.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from flexid.data import Experiment, Signal
from flexid.data.model import RATE_RTOL, common_sample_rate, same_rate
from flexid.errors import DataFormatError, OptionError, check_int, refuse_unknown_options

ROOT = Path(__file__).resolve().parents[2]


def _exp(name: str, fs: float, kind: str = "random") -> Experiment:
    rng = np.random.default_rng(7)
    n = 50
    return Experiment(name, kind, [Signal("u", rng.normal(size=n), "N*m"), Signal("y", rng.normal(size=n), "rad")],
                      fs)


def test_same_rate_is_one_relative_tolerance():
    assert RATE_RTOL == 1e-9
    assert same_rate(1000.0, 1000.0 * (1 + 1e-12)) and same_rate(1.0 / 1e-3, 1000.0)
    assert not same_rate(1000.0, 1000.0 * (1 + 1e-7))


def test_common_sample_rate_refuses_mixed_rates_and_static():
    assert common_sample_rate([_exp("a", 200.0), _exp("b", 200.0 * (1 + 1e-12))], who="fit_arx") == 200.0
    with pytest.raises(OptionError, match=r"^fit_arx: experiments must share one sample rate; 'a' has 200 Hz, 'b' has 250 Hz$"):
        common_sample_rate([_exp("a", 200.0), _exp("b", 250.0)], who="fit_arx")
    with pytest.raises(DataFormatError, match="measure_frf: experiments must share one sample rate"):
        common_sample_rate([_exp("a", 200.0), _exp("b", 200.0 * (1 + 1e-6))], who="measure_frf", error=DataFormatError)
    static = Experiment("poses", "static", [Signal("u", [1.0, 2.0], "N*m"), Signal("y", [0.1, 0.2], "rad")], None)
    with pytest.raises(OptionError, match=r"^fit_subspace: experiment 'poses' has no sample_rate$"):
        common_sample_rate([_exp("a", 200.0), static], who="fit_subspace")


def test_pipelines_refuse_mixed_rates_through_the_helper():
    from flexid.identify.arx import fit_arx
    from flexid.identify.subspace import fit_subspace

    exps = [_exp("a", 100.0), _exp("b", 100.0 * (1 + 1e-6))]
    with pytest.raises(OptionError, match="^fit_arx: experiments must share one sample rate; 'a' has 100 Hz"):
        fit_arx(exps, input="u", output="y", na=1, nb=1)
    with pytest.raises(OptionError, match="^fit_subspace: experiments must share one sample rate; 'a' has 100 Hz"):
        fit_subspace(exps, input="u", output="y", order=1)


def test_unknown_options_are_named_with_the_valid_ones():
    from flexid.identify.friction import fit_breakaway
    from flexid.identify.springs import fit_static_springs
    from flexid.identify.stepped_sine import fit_frf

    with pytest.raises(OptionError, match=r"^fit_static_springs: unknown option\(s\) torqe \(options: torques, "):
        fit_static_springs([], torqe=1)
    with pytest.raises(OptionError, match=r"^fit_frf: unknown option\(s\) domian \(options: output, na, nb, domain, "):
        fit_frf(None, na=1, nb=1, domian="z")
    with pytest.raises(OptionError, match=r"^fit_breakaway: unknown option\(s\) ramp \(options: "):
        fit_breakaway([], ramp=1)
    with pytest.raises(OptionError, match=r"^x: unknown option\(s\) a, b \(options: c\)$"):
        refuse_unknown_options("x", {"b": 1, "a": 2}, ["c"])
    refuse_unknown_options("x", {}, ["c"])


def test_check_int():
    assert check_int("fit_arx", "na", np.int64(3), 1) == 3 and check_int("f", "s", None, 0, allow_none=True) is None
    for bad in (True, 2.0, -1, "3"):
        with pytest.raises(OptionError, match=r"^fit_arx: nk must be an integer >= 0, got "):
            check_int("fit_arx", "nk", bad, 0)
    with pytest.raises(OptionError, match=r"^f: s must be an integer >= 0 or None, got 1.5$"):
        check_int("f", "s", 1.5, 0, allow_none=True)


def test_no_copies_left():
    """The re-checks the issue lists are gone from the library (one helper each)."""
    found = []
    for p in sorted((ROOT / "flexid").rglob("*.py")):
        rel = p.relative_to(ROOT).as_posix()
        src = p.read_text()
        for pat, what in ((r"def _check_kwargs\b", "a _check_kwargs copy"),
                          (r"def _int(_opt)?\(", "an integer-option checker copy"),
                          (r"abs\([^)]*(sample_rate|\bfs\b|\.dt\b)[^)]*\) > 1e-9",
                           "a sample-rate comparison with its own tolerance"),
                          (r"sample_rate != fs|float\(fs\) != ", "an exact sample-rate comparison")):
            for m in re.finditer(pat, src):
                found.append(f"{rel}:{src[:m.start()].count(chr(10)) + 1}: {what}")
    assert not found, "\n".join(found)
