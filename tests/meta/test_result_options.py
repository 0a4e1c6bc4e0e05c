"""Result.options() (issue 14): a result gives back the options object it was computed with,
rebuilt from ``settings`` through its method's options type, in memory, after to_dict/from_dict
and after save/load; a key missing from an older file takes the option's default; a stored
value that breaks its option's rule is a one-line OptionError.

Inputs are the generators of tests/meta/test_typed_results.py (a noisy, offset, quantised
first-order plant; a stepped sine through it; friction run-downs, breakaway ramps and
velocity plateaus in both directions with noisy torque and a quantised angle). Each pipeline
is called with at least one option away from its default; the expected object is built from
the same keywords (the options as applied: a value the pipeline resolves from the data is
passed explicitly).
"""

from __future__ import annotations

import dataclasses
import warnings

import pytest

from flexid.errors import OptionError
from flexid.identify.options import build_options
from flexid.results import Result, load_result

import test_typed_results as gen


def _quiet(fn, *args, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*args, **kw)


def _arx(tmp=None):
    from flexid.identify.arx import fit_arx

    return _quiet(fit_arx, gen._first_order(1, "e1"), input="torque", output="angle", na=1, nb=0, nk=1,
                  detrend="constant", prefilter=(2, 20.0), fixed_den=(1.0, float("nan")), max_lag=10)


def _orders(tmp=None):
    from flexid.identify.arx import select_arx_order

    return _quiet(select_arx_order, gen._first_order(1, "e1"), input="torque", output="angle", orders=(1, 2),
                  solver="qr", detrend="constant")


def _ss(tmp=None):
    from flexid.identify.subspace import fit_subspace

    return _quiet(fit_subspace, gen._first_order(3, "e3", centred=True), input="torque", output="angle", order=1,
                  orders=(1, 2, 3), horizon=8, weighting="moesp", max_lag=10)


def _pem(tmp=None):
    from flexid.identify.subspace import refine_pem

    return _quiet(refine_pem, gen._ss(), gen._first_order(3, "e3", centred=True), predict=2, max_lag=12, max_nfev=400)


def _frf(tmp=None):
    from flexid.identify.stepped_sine import measure_frf

    return _quiet(measure_frf, gen._stepped_sine(), input="torque", output="angle", settle_tol=2e-4, level=0.9)


def _broadband(tmp=None):
    from flexid.identify.broadband import measure_broadband_frf

    return _quiet(measure_broadband_frf, gen._first_order(4, "e4"), input="torque", output="angle", method="welch",
                  segment_length=256, band=(0.5, 30.0), window="hann", overlap=0.5, estimator="H1")


def _stepped_sine(tmp=None):
    from flexid.identify.stepped_sine import fit_stepped_sine

    return _quiet(fit_stepped_sine, gen._stepped_sine(), input="torque", output="angle", na=1, nb=0, nk=1, dt=1 / gen.FS,
                  level=0.9)


def _validate(tmp=None):
    from flexid.validate.model import validate_model

    return _quiet(validate_model, gen._arx(), gen._first_order(2, "e2"), max_lag=10, residual_test_level=0.95,
                  detrend="constant")


def _compare(tmp=None):
    from flexid.identify.stepped_sine import compare_model_frf

    return _quiet(compare_model_frf, gen._arx(), gen._frf(), output="angle", min_quality_db=15.0)


def _rundown(tmp=None):
    from flexid.identify.friction import fit_rundown

    return _quiet(fit_rundown, gen._rundown_experiments(), inertia=gen.FR["I"], torque="torque", angle="theta",
                  stop_counts=3.0)


def _breakaway(tmp=None):
    from flexid.identify.friction import fit_breakaway

    return _quiet(fit_breakaway, gen._breakaway_experiment(), threshold_counts=3, refine=False)


def _friction_map(tmp=None):
    from flexid.identify.friction import fit_friction_map

    return _quiet(fit_friction_map, gen._friction_map_experiment(), settle=0.4)


def _file(tmp, e) -> str:
    from flexid.data import Recording, write

    p = str(tmp / f"{e.name}.h5")
    write(Recording([e], source="recorded"), p)
    return p


def _arx_stream(tmp):
    from flexid.identify.streaming import fit_arx_stream

    return _quiet(fit_arx_stream, _file(tmp, gen._first_order(1, "e1")), "e1", input="torque", output="angle", na=1,
                  nb=0, nk=1, detrend="constant", chunk_samples=400, max_refinements=2)


def _frf_stream(tmp):
    from flexid.identify.streaming import measure_frf_stream

    return _quiet(measure_frf_stream, _file(tmp, gen._stepped_sine()), "sweep", input="torque", output="angle",
                  chunk_samples=500, level=0.9)


def _broadband_stream(tmp):
    from flexid.identify.streaming import measure_broadband_frf_stream

    return _quiet(measure_broadband_frf_stream, _file(tmp, gen._first_order(4, "e4")), "e4", input="torque",
                  output="angle", chunk_samples=500, segment_length=256, window="hann", overlap=0.5, estimator="H1")


def _fit_broadband(tmp=None):
    from flexid.identify.stepped_sine import fit_frf

    return _quiet(fit_frf, _broadband(), na=1, nb=0, nk=1, dt=1 / gen.FS, weighting="none")


def _type(ref: str) -> type:
    import importlib

    mod, _, name = ref.partition(":")
    return getattr(importlib.import_module(mod), name)


#: case -> (pipeline, its options type, the keywords it was called with)
CASES = {
    "arx": (_arx, "flexid.identify.arx:ArxOptions",
            {"detrend": "constant", "prefilter": (2, 20.0), "fixed_den": (1.0, float("nan")), "max_lag": 10}),
    "arx.stream": (_arx_stream, "flexid.identify.streaming:ArxStreamOptions",
                   {"detrend": "constant", "chunk_samples": 400, "max_refinements": 2}),
    "frf.stream": (_frf_stream, "flexid.identify.streaming:SteppedSineFrfStreamOptions",
                   {"chunk_samples": 500, "level": 0.9}),
    "broadband.stream": (_broadband_stream, "flexid.identify.streaming:BroadbandFrfStreamOptions",
                         {"method": "welch", "chunk_samples": 500, "segment_length": 256, "window": "hann",
                          "overlap": 0.5, "estimator": "H1"}),
    "frf_fit.broadband": (_fit_broadband, "flexid.identify.stepped_sine:FrfFitOptions",  # no stepped-sine FRF options
                          {"na": 1, "nb": 0, "nk": 1, "dt": 1 / gen.FS, "weighting": "none"}),
    "arx.orders": (_orders, "flexid.identify.arx:ArxOrderOptions", {"orders": (1, 2), "solver": "qr",
                                                                     "detrend": "constant"}),
    "ss": (_ss, "flexid.identify.subspace:SubspaceOptions",
           {"order": 1, "orders": (1, 2, 3), "horizon": 8, "weighting": "moesp", "max_lag": 10}),
    "pem": (_pem, "flexid.identify.subspace:RefinePemOptions", {"predict": 2, "max_lag": 12, "max_nfev": 400}),
    "frf": (_frf, "flexid.identify.stepped_sine:SteppedSineFrfOptions", {"settle_tol": 2e-4, "level": 0.9}),
    "broadband": (_broadband, "flexid.identify.broadband:BroadbandFrfOptions",
                  {"method": "welch", "segment_length": 256, "band": (0.5, 30.0), "window": "hann", "overlap": 0.5,
                   "estimator": "H1"}),  # window, overlap, estimator: Welch's, as applied
    "stepped_sine": (_stepped_sine, "flexid.identify.stepped_sine:SteppedSineOptions",
                     {"na": 1, "nb": 0, "nk": 1, "dt": 1 / gen.FS, "level": 0.9}),
    "validate.model": (_validate, "flexid.validate.model:ValidateModelOptions",
                       {"max_lag": 10, "residual_test_level": 0.95, "detrend": "constant"}),
    "compare": (_compare, "flexid.identify.stepped_sine:CompareOptions", {"min_quality_db": 15.0}),
    "friction.rundown": (_rundown, "flexid.identify.friction:RundownOptions",
                         {"torque": "torque", "angle": "theta", "stop_counts": 3.0}),
    "friction.breakaway": (_breakaway, "flexid.identify.friction:BreakawayOptions",
                           {"threshold_counts": 3, "refine": False}),
    "friction.map": (_friction_map, "flexid.identify.friction:FrictionMapOptions", {"settle": 0.4}),
}


def _result(case: str, tmp=None) -> Result:
    return CASES[case][0](tmp)


def _same(a, b) -> bool:
    """Options equal field by field, NaN equal to NaN (fixed coefficients: NaN = estimate)."""
    if type(a) is not type(b):
        return False
    return all(repr(getattr(a, f.name)) == repr(getattr(b, f.name)) for f in dataclasses.fields(a))


@pytest.mark.parametrize("case", sorted(CASES))
def test_options_round_trip(case, tmp_path):
    r = _result(case, tmp_path)
    _, ref, kw = CASES[case]
    typ = _type(ref)
    want = build_options(typ, case, kw)
    assert any(getattr(want, f.name) != f.default for f in dataclasses.fields(typ))  # a non-default value
    assert _same(r.options(), want), (r.options(), want)
    assert _same(type(r).from_dict(r.to_dict()).options(), want)
    back = Result.from_dict(r.to_dict())  # the class registered for the method (arx.orders has none)
    assert type(back) is not type(r) or _same(back.options(), want)
    r.save(tmp_path / "r.h5")
    assert _same(load_result(tmp_path / "r.h5", cls=type(r)).options(), want)


@pytest.mark.parametrize("case, key", [("arx", "max_lag"), ("frf", "level"), ("friction.rundown", "stop_counts")])
def test_a_missing_key_takes_the_default(case, key):
    r = _result(case)
    typ = _type(CASES[case][1])
    old = r.replace(settings={k: v for k, v in r.settings.items() if k != key})
    default = next(f.default for f in dataclasses.fields(typ) if f.name == key)
    assert getattr(old.options(), key) == default and getattr(r.options(), key) != default
    assert key not in old.settings


def test_a_bad_stored_value_is_a_one_line_error():
    r = _result("arx")
    bad = r.replace(settings={**r.settings, "max_lag": 0})
    with pytest.raises(OptionError, match=r"^result 'arx' \(arx\): max_lag must be an integer >= 1, got 0 "
                                          r"\(in the result settings\)$"):
        bad.options()
    fm = _result("friction.map")
    bad = fm.replace(settings={**fm.settings, "settle": -1.0})
    with pytest.raises(OptionError, match=r"result 'friction_map' \(friction.map\): settle must be"):
        bad.options()


def test_extras_stay_in_settings_and_no_options_type_is_an_error():
    r = _result("arx")
    assert "trends" in r.settings and not hasattr(r.options(), "trends")
    with pytest.raises(OptionError, match=r"^result 'x' \(x\): method 'x' has no options type \(Result\)$"):
        Result(method="x").options()
