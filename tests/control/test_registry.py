"""Design methods register themselves (issue 14, point 4): a new method is one module.

The test registers a method of its own and checks that ``design()``, ``Controller.runtime``
and ``flexid design`` find it without any other file naming it, and that the built-in
methods are registered by their own modules.
"""

import numpy as np
import pytest

from flexid.control import registry
from flexid.control.controller import Controller
from flexid.control.design import design
from flexid.control.registry import design_method, methods, register
from flexid.errors import OptionError
from flexid.results import Result


def test_builtin_methods_come_from_their_modules():
    assert set(methods()) >= {"pole-placement", "lqr", "decoupling", "rigid-decoupling", "mbc", "rigid-ct", "ff-pd"}
    assert design_method("lqr").module == "flexid.control.linear" and design_method("lqr").takes_h2
    assert design_method("decoupling").module == "flexid.control.decoupling"
    assert design_method("mbc").own_closed_loop and design_method("mbc").runtime is None
    assert "f_dominant" in design_method("pole-placement").options and "t_r" in design_method("ff-pd").options
    from flexid.control.controller import METHODS

    assert METHODS == methods()


class _Hold:
    """Runtime of the test's method: a constant torque."""

    signals = ("theta_m",)

    def __init__(self, ctrl, task, torque_limits=None):
        self.u = float(ctrl.settings["level"])
        self.N = 3

    def step(self, k, y):
        return np.array([self.u])


def _design_hold(model, h2=None, *, level: float = 1.0, source=None):
    return Controller(method="test-hold", plant="one-link-beam", dt=0.01, settings={"level": level})


def test_a_method_of_ones_own_is_found_everywhere(monkeypatch):
    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
    register("test-hold", _design_hold, runtime=_Hold, options=_design_hold)
    model = Result(method="regress", names=("Kj1",), values=[1.0])
    ctrl = design(model, method="test-hold", level=2.5)
    assert ctrl.settings["level"] == 2.5
    assert ctrl.runtime(None).step(0, None)[0] == 2.5
    with pytest.raises(OptionError, match=r"design: method 'test-hold' has no option\(s\) gain \(its options: level\)"):
        design(model, method="test-hold", gain=1.0)
    with pytest.raises(OptionError, match=r"design: method 'test-hold' takes one parameter result, not an H2 model"):
        design(model, method="test-hold", h2=model)


def test_unknown_method_lists_the_registered_ones():
    with pytest.raises(OptionError, match=r"design: method must be one of .*lqr.*got 'pid'"):
        design_method("pid")
    with pytest.raises(OptionError, match=r"registered twice"):
        register("lqr", _design_hold)


def test_a_method_with_an_options_type_needs_no_other_file(monkeypatch, tmp_path):
    """Its options type is checked by design(), the batch design steps and flexid design
    (--design-option for an option that has no flag of its own): issue 14, point 4."""
    from dataclasses import dataclass

    from typer.testing import CliRunner

    from cli.main import app
    from flexid.batch.steps import check_options
    from flexid.identify.options import finite_positive, option, takes_options

    @dataclass(frozen=True)
    class HoldOptions:
        level: float = option(1.0, "Constant torque [N*m].", units="N*m", rule="> 0 N*m", check=finite_positive)

    @takes_options(HoldOptions)
    def design_hold(model, h2=None, *, source=None, options: HoldOptions):
        return Controller(method="test-hold2", plant="one-link-beam", dt=0.01, settings={"level": options.level})

    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
    register("test-hold2", design_hold, runtime=_Hold, options=HoldOptions)
    assert design_method("test-hold2").options == ("level",)
    model = Result(method="regress", names=("Kj1",), values=[1.0])
    with pytest.raises(OptionError, match=r"^design_hold: level must be > 0 N\*m, got -1.0$"):
        design(model, method="test-hold2", level=-1.0)
    assert check_options("design", {"method": "test-hold2", "design_options": {"level": 2.0}}) is None
    res = check_options("design", {"method": "test-hold2", "design_options": {"level": -1.0}})
    assert res == ("design_options", "design: method 'test-hold2': level must be > 0 N*m, got -1.0")
    mfile, out = tmp_path / "m.h5", tmp_path / "c.h5"
    model.save(mfile)
    r = CliRunner().invoke(app, ["design", str(mfile), "-m", "test-hold2", "--design-option", "level=2.5",
                                 "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert Controller.load(out).settings["level"] == 2.5
    r = CliRunner().invoke(app, ["design", str(mfile), "-m", "test-hold2", "--f-dominant", "3", "-o", str(out)])
    assert r.exit_code == 2 and "--f-dominant: only for --method pole-placement\n" in r.output
