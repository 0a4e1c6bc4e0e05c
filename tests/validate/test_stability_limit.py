"""dominant_pole_limit (thesis 6.4.2's 8 Hz limit) and the batch steps around it."""

from __future__ import annotations

import numpy as np
import pytest

import flexid.control.linear as linear
import flexid.validate.closed_loop as closed_loop
from flexid.batch.steps import check_options, design_step, stability_limit_step
from flexid.errors import OptionError
from flexid.validate.stability import dominant_pole_limit


class _FakeCtrl:
    def __init__(self, f):
        self.f = f


def _fake(monkeypatch, f_crit):
    """A design whose loop modulus grows linearly with f and crosses 1 at ``f_crit`` Hz."""
    monkeypatch.setattr(linear, "design_state_feedback", lambda model, h2=None, *, f_dominant, **kw: _FakeCtrl(f_dominant))
    monkeypatch.setattr(closed_loop, "closed_loop_poles",
                        lambda c, plant, task: np.array([0.5, 1.0 + 0.04 * (c.f - f_crit)]))


class _Plant:
    name = "fake"


def test_bisection_finds_the_known_limit(monkeypatch):
    _fake(monkeypatch, 6.3)
    r = dominant_pole_limit(None, _Plant(), "one-link-6.4.3", f_lo=2.0, f_hi=12.0, tol_hz=0.01)
    assert r.fit["limit_hz"] == pytest.approx(6.3, abs=0.01) and r.fit["limit_hz"] < 6.3
    assert r.fit["stable_at_lo"] and r.fit["modulus_at_hi"] > 1


def test_unstable_at_the_low_end_gives_no_limit_and_says_so(monkeypatch):
    _fake(monkeypatch, 1.0)
    r = dominant_pole_limit(None, _Plant(), "one-link-6.4.3", f_lo=2.0, f_hi=12.0)
    assert r.fit["limit_hz"] is None and any("already unstable" in w for w in r.warnings)


def test_stable_everywhere_gives_the_upper_end(monkeypatch):
    _fake(monkeypatch, 50.0)
    r = dominant_pole_limit(None, _Plant(), "one-link-6.4.3", f_lo=2.0, f_hi=12.0)
    assert r.fit["limit_hz"] == 12.0 and any("whole interval" in w for w in r.warnings)


@pytest.mark.parametrize("kw, msg", [({"f_lo": 5.0, "f_hi": 5.0}, "need 0 < f_lo < f_hi, got f_lo = 5.0"),
                                     ({"tol_hz": 0.0}, "tol_hz must be > 0 Hz, got 0.0"),
                                     ({"design_options": {"f_dominant": 7.0}}, "must not set f_dominant")])
def test_bad_options_are_refused(kw, msg):
    with pytest.raises(OptionError, match=msg):
        dominant_pole_limit(None, _Plant(), "one-link-6.4.3", **kw)


def test_unknown_plant_parameter_is_refused_by_name():
    with pytest.raises(OptionError, match=r"unknown parameter\(s\) \['n_mode'\]"):
        stability_limit_step(model=None, plant="one-link-beam", task="one-link-6.4.3", plant_params={"n_mode": 2})


def test_steps_take_plant_params_and_the_design_step_gives_the_gains():
    assert check_options("design.validate", {"method": "pole-placement", "plant": "one-link-beam",
                                             "task": "one-link-6.4.3", "plant_params": {"n_modes": 2}}) is None
    from flexid.control.linear import published_one_link_model

    r = design_step(model=published_one_link_model(), method="pole-placement",
                    design_options={"f_dominant": 8.0, "measurement_filter": [2, 10.0]})
    assert r.names == ("K1", "K2", "K3", "K4", "K5", "K6")
    # thesis 6.4.2's printed gains (they belong to 8 Hz poles, see test_published_one_link.py)
    np.testing.assert_allclose(r.values, [0.641, -1.85, 1.46, -0.248, 1.12e4, -1.06e4], rtol=0.01)
    assert r.fit["max_design_pole_modulus"] < 1


def test_the_thesis_profile_task():
    from flexid.control.tasks import get_task

    t = get_task("one-link-6.4.3-poly5")
    assert (t.order, t.T, t.residual_after, t.end[0]) == (5, 1.34, 0.86, pytest.approx(2 * np.pi))
    assert get_task("one-link-6.4.3").order == 9
    # 6.4.3: 5.28 m of tip arc in 1.34 s; a fifth-order profile peaks at 1.875 and 5.774 times the mean rates
    v = t.profile().velocity(np.linspace(0, 1.34, 2001)) * 0.84
    assert np.max(v) == pytest.approx(1.875 * 5.28 / 1.34, rel=1e-3)
