"""The FRF pipelines' options types (issue 14): one-line refusals from the options' rules, on the
library, the batch step and the CLI; the result's settings are the options; fit_frf and
measure_frf leave what they are given untouched.

The data: sine experiments of a first-order lag ``H(f) = 2.5 / (1 + j f / 8 Hz)`` (a torque
in N*m to a speed in deg/s), generated here with noise on the input and the output, offsets
and a 0.01 deg/s quantisation, at several frequencies with one repeated.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flexid.data import Experiment, Signal
from flexid.errors import OptionError

FS = 400.0
F_POLE = 8.0
GAIN = 2.5


def _truth(f):
    return GAIN / (1 + 1j * np.asarray(f) / F_POLE)


def _sines(freqs=(2.0, 5.0, 8.0, 13.0, 21.0, 5.0), n=1600, seed=4):
    rng = np.random.default_rng(seed)
    out = []
    for i, f in enumerate(freqs):
        t = np.arange(n) / FS
        amp = 0.8 if i % 2 else -0.8  # both signs of the excitation
        u = amp * np.sin(2 * np.pi * f * t)
        g = _truth(f)
        y = abs(g) * amp * np.sin(2 * np.pi * f * t + np.angle(g))
        um = u + 0.3 + 0.01 * rng.standard_normal(n)                       # offset + noise on the torque
        ym = np.round((y - 4.0 + 0.02 * rng.standard_normal(n)) / 0.01) * 0.01  # offset, noise, quantisation
        out.append(Experiment(f"s{i}", "sine", {"torque": Signal("torque", um, "N*m"),
                                                 "speed": Signal("speed", ym, "deg/s")},
                              sample_rate=FS, attrs={"frequency": f}))
    return out


@pytest.mark.parametrize("call, match", [
    (lambda m, f, b: m([], input="u", output="y", settle_tol=1.5),
     r"^measure_frf: settle_tol must be in \(0, 1\), got 1.5$"),
    (lambda m, f, b: m([], input="u", output="y", detrend="quadratic"),
     r"^measure_frf: detrend must be 'linear', 'constant' or 'none', got 'quadratic'$"),
    (lambda m, f, b: m([], input="u", output="y", level=True), r"^measure_frf: level must be in \(0, 1\), got True$"),
    (lambda m, f, b: f(None, na=0, nb=0), r"^fit_frf: na must be an integer >= 1, got 0$"),
    (lambda m, f, b: f(None, nb=1), r"^fit_frf: option\(s\) na required$"),
    (lambda m, f, b: f(None, na=1, nb=0, sk_iterations=None), r"^fit_frf: sk_iterations must be an integer >= 0, got None$"),
    (lambda m, f, b: f(None, na=2, nb=1, domain="s", nk=1),
     r"^fit_frf: nk \(a delay in samples\) only applies to domain 'z', got nk=1$"),
    (lambda m, f, b: f(None, na=1, nb=2, domain="s"), r"^fit_frf: domain 's' needs nb <= na \(a proper model\)"),
    (lambda m, f, b: f(None, na=1, nb=0, band=(5.0, 5.0)),
     r"^fit_frf: band must be \(f_low, f_high\) with f_low < f_high \[Hz\], got \(5.0, 5.0\)$"),
    (lambda m, f, b: f(None, na=1, nb=0, freq_scale=-1.0), r"^fit_frf: freq_scale must be > 0 rad/s, got -1.0$"),
    (lambda m, f, b: b([], input="u", output="y", estimator="H3"),
     r"^measure_broadband_frf: estimator must be one of H1, H2, got 'H3'$"),
    (lambda m, f, b: b([], input="u", output="y", distortion_limit=0),
     r"^measure_broadband_frf: distortion_limit must be > 0, got 0$"),
])
def test_bad_options_are_refused_by_the_options_rules_before_the_data(call, match):
    from flexid.identify.broadband import measure_broadband_frf
    from flexid.identify.stepped_sine import fit_frf, measure_frf

    with pytest.raises(OptionError, match=match):
        call(measure_frf, fit_frf, measure_broadband_frf)


def test_fit_stepped_sine_takes_both_option_sets_and_needs_the_orders():
    from flexid.identify.stepped_sine import SteppedSineOptions, fit_stepped_sine

    names = [f.name for f in dataclasses.fields(SteppedSineOptions)]
    assert names[:2] == ["na", "nb"] and {"settle_tol", "den_factor", "band", "detrend"} <= set(names)
    with pytest.raises(OptionError, match=r"^fit_stepped_sine: option\(s\) na, nb required$"):
        fit_stepped_sine([], input="u", output="y")
    with pytest.raises(OptionError, match=r"^fit_stepped_sine: settle_tol must be in \(0, 1\), got 0$"):
        fit_stepped_sine([], input="u", output="y", na=1, nb=0, settle_tol=0)


def test_the_batch_step_and_the_cli_refuse_a_bad_value_in_one_line(tmp_path):
    from typer.testing import CliRunner

    from cli.main import app
    from flexid.batch.steps import check_options
    from flexid.data import Recording, write

    res = check_options("stepped_sine", {"input": "torque", "output": "speed", "na": 1, "nb": 0, "settle_tol": "x"})
    assert res is not None and res[0] == "settle_tol"
    assert check_options("frf.fit", {"nb": 1}) == (None, "step 'frf.fit' needs option(s) na")
    p = tmp_path / "r.h5"
    write(Recording({e.name: e for e in _sines()[:3]}, source="synthetic"), p)
    r = CliRunner().invoke(app, ["stepped-sine", str(p), "-e", "s0", "-e", "s1", "-e", "s2", "-u", "torque",
                                 "-y", "speed", "--na", "1", "--nb", "0", "--settle-tol", "2"])
    assert r.exit_code == 2 and "settle_tol must be in (0, 1), got 2.0" in r.output
    assert r.output.strip().count("\n") == 0 and "Traceback" not in r.output


def test_settings_are_the_options_and_the_fit_recovers_the_lag():
    """Every option under its own name (given values; the fit's dt and den_factor as applied);
    the FRF and the fitted pole against the lag the data were made from."""
    from flexid.identify.stepped_sine import FrfFitOptions, SteppedSineFrfOptions, fit_frf, measure_frf

    exps = _sines()
    frf = measure_frf(exps, input="torque", output="speed", settle_periods=1, detrend="constant", level=0.9)
    for f in dataclasses.fields(SteppedSineFrfOptions):
        assert f.name in frf.settings
    assert (frf.settings["settle_periods"], frf.settings["detrend"], frf.settings["level"],
            frf.settings["settle_tol"]) == (1, "constant", 0.9, 1e-4)
    f = frf.freq_hz
    assert f.tolist() == [2.0, 5.0, 8.0, 13.0, 21.0]                    # the repeat at 5 Hz combined
    assert np.max(np.abs(frf.response() - _truth(f)) / np.abs(_truth(f))) < 0.01
    before = frf.to_dict(arrays=True)
    res = fit_frf(frf, na=1, nb=0, domain="s")
    assert frf.to_dict(arrays=True) == before                           # the FRF given is left as it was
    for fl in dataclasses.fields(FrfFitOptions):
        assert fl.name in res.settings
    assert res.settings["dt"] is None and res.settings["domain"] == "s" and res.settings["output"] == "speed"
    assert res.settings["frf_settings"]["level"] == 0.9
    (pole,) = res.poles
    assert abs(pole.freq_hz / F_POLE - 1) < 0.01 and pole.damping > 0.99
    z = fit_frf(frf, na=1, nb=1, den_factor=[2.0, -1.0])                # z-domain, a known factor (1 - 0.5 z^-1)
    assert z.settings["dt"] == 1 / FS and z.settings["den_factor"] == [1.0, -0.5]
