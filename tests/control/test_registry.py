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
