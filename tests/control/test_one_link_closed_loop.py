"""Acceptance, one-link (issue 7): the identified-model controller on the simulated beam with Coulomb friction.

The model is ARX-identified (H1, H2, eq. 6.3) from a simulated random experiment; the plant
is the simulated beam with its true parameters and Fm = 6 N m (stick-slip). Measurements
are quantised (encoder 1024000 counts/rev, strain 1 um/m).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from _issue7_fixtures import beam_models
from flexid.control import design_state_feedback
from flexid.validate import simulate_closed_loop


@functools.lru_cache(maxsize=None)
def _run(**kw):
    _, _, s, tip, _ = beam_models()
    c = design_state_feedback(s, tip=tip, f_dominant=5.0, **kw)
    return c, simulate_closed_loop(c, "one-link-beam", "one-link-6.4.3")


def test_tracking_and_stability_on_the_true_plant():
    c, r = _run()
    f = r.fit
    assert np.max(np.abs(c.design_poles)) < 1
    assert f["max_closed_loop_pole_modulus"] < 0.95       # linearised loop on the TRUE plant
    assert f["max_error_m"] < 10e-3                        # 5.28 m of tip in 1.34 s (thesis: 11 mm)
    assert f["saturated_fraction"] == 0.0


def test_no_oscillation_at_the_resonance_after_the_motion():
    _, r = _run()
    assert r.fit["residual_amplitude_res_m"] < 0.5e-3


def test_integral_action_reduces_the_static_offset():
    _, r = _run()
    _, r0 = _run(integral=False)
    # motor angle error and signed mean tip error over the last 0.4 s (ringing averaged out);
    # the stop point inside the friction band is sensitive to details, so the margins are wide
    assert r.fit["steady_state_motor_error_rad"] < 0.2e-3          # 0.17 mm of tip arc
    assert r.fit["steady_state_offset_m"] < 0.5e-3                  # the thesis' 0.5 mm tolerance
    assert r.fit["steady_state_motor_error_rad"] < r0.fit["steady_state_motor_error_rad"]


def test_phasing_out_removes_the_limit_cycle():
    _, with_phasing = _run()
    _, without = _run(phasing=False)
    assert without.fit["motor_velocity_reversals_last_s"] >= 3      # stick-slip limit cycle
    assert without.fit["limit_cycle_pp_rad"] > 5e-3
    assert with_phasing.fit["motor_velocity_reversals_last_s"] == 0
    assert with_phasing.fit["limit_cycle_pp_rad"] < 1e-5


def test_keeping_the_strain_feedback_damps_the_antiresonance():
    # eq. 3.28 phases out everything and the beam rings on the stuck motor at the
    # anti-resonance (the clamped mode, damping 0.018); keeping the strain-state feedback
    # damps it, at the price of a moving motor (see the report)
    _, full = _run()
    _, rigid_only = _run(phasing_scope="rigid")
    assert full.fit["final_amplitude_antires_m"] > 1e-3                    # the shortfall, measured
    assert rigid_only.fit["final_amplitude_antires_m"] < 0.5 * full.fit["final_amplitude_antires_m"]
    assert rigid_only.fit["motor_velocity_reversals_last_s"] > 3            # ... and its price


def test_the_loop_is_unstable_past_the_bandwidth_limit():
    # thesis 6.4.2: "the controller becomes unstable if the dominant poles are larger than 8 Hz"
    _, _, s, tip, _ = beam_models()
    from flexid.validate import closed_loop_poles
    from flexid.plants import get_plant

    c = design_state_feedback(s, tip=tip, f_dominant=8.0)
    assert np.max(np.abs(closed_loop_poles(c, get_plant("one-link-beam"), "one-link-6.4.3"))) > 1


@pytest.mark.parametrize("bad", ["two-link-line"])
def test_wrong_task(bad):
    from flexid.errors import OptionError

    _, _, s, _, _ = beam_models()
    c = design_state_feedback(s)
    with pytest.raises(OptionError, match="task 'two-link-line' is for plant|joint-angle task"):
        simulate_closed_loop(c, "one-link-beam", bad)
