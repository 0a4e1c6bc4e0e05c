"""Acceptance, one-link (issue 7): the identified-model controller on the simulated beam with Coulomb friction.

The model is ARX-identified (H1, H2, eq. 6.3) from a simulated random experiment and the
Coulomb friction from simulated breakaway ramps; the plant is the simulated beam with its
true parameters and Fm = 6 N m (stick-slip). Measurements are quantised (encoder 1024000
counts/rev, strain 1 um/m). The controller: pole placement at 5 Hz, desired states by
stable inversion of the identified model, 90 % Coulomb compensation, integral action and
phasing out (eq. 3.27-3.29).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from _issue7_fixtures import beam_models
from flexid.control import design_state_feedback
from flexid.validate import simulate_closed_loop


#: tip arc of one strain count (1 um/m) through a_p1 = 0.1234 mm/(um/m): what the strain
#: feedback can see of the beam (6.4.3 bounds the residual oscillation by it)
STRAIN_COUNT_TIP_M = 0.12e-3


@functools.lru_cache(maxsize=None)
def _friction():
    """Motor Coulomb friction identified by flexid from simulated breakaway ramps (9.4.1)."""
    from flexid.identify.friction import fit_breakaway
    from flexid.simulate import simulate_experiment

    return fit_breakaway(simulate_experiment("one-link-beam", "breakaway", seed=1))


@functools.lru_cache(maxsize=None)
def _run(**kw):
    _, _, s, tip, _ = beam_models()
    kw.setdefault("friction", _friction())
    c = design_state_feedback(s, tip=tip, f_dominant=5.0, **kw)
    return c, simulate_closed_loop(c, "one-link-beam", "one-link-6.4.3")


def test_identified_friction_is_not_the_truth_but_close():
    F = _friction()["Fm1"]
    assert F != 6.0 and abs(F - 6.0) < 0.3


def test_tracking_and_stability_on_the_true_plant():
    c, r = _run()
    f = r.fit
    T = 1.34
    assert np.max(np.abs(c.design_poles)) < 1
    assert f["max_closed_loop_pole_modulus"] < 0.95       # linearised loop on the TRUE plant
    assert f["max_error_m"] < 1e-3                         # 5.28 m of tip in 1.34 s (thesis: 11 mm)
    assert f["overshoot_m"] < 0.42e-3                      # thesis 6.4.3: 0.42 mm
    # thesis: within 0.5 mm 0.19 s after the motion and staying there
    assert f["settling_time_s"] is not None and f["settling_time_s"] < T + 0.19
    assert f["saturated_fraction"] == 0.0


def test_no_oscillation_at_the_resonance_or_antiresonance_after_the_motion():
    # thesis 6.4.3: less than 0.1 mm of oscillation remains after 0.86 s; the residuals are
    # fitted from 0.5 s after the motion to the end (4 s), the final ones over the last 1 s.
    # The anti-resonance (clamped mode, damping 0.018, decay time 3 s) is what rings
    # when the motor sticks with energy left in the beam.
    _, r = _run()
    f = r.fit
    assert f["residual_amplitude_res_m"] < 0.1e-3
    assert f["residual_amplitude_antires_m"] < 0.15e-3
    assert f["final_amplitude_antires_m"] < STRAIN_COUNT_TIP_M


def test_the_quasi_static_desired_states_ring_the_beam_at_the_stop():
    # eq. 6.11-6.20 neglect the beam dynamics: the tip is 2 mm off when the motor stops,
    # and that energy is trapped on the stuck motor at the anti-resonance
    _, exact = _run()
    _, qs = _run(desired_states="quasi-static")
    assert qs.fit["max_error_m"] > 2e-3
    # the exact states leave less than one strain count of ringing (what the feedback can see),
    # the quasi-static ones more than two and at least 3 times the exact ones' (the ratio was 5
    # with the older breakaway fit's Fm = 5.952 N m; the back-extrapolated onset gives 5.985 for
    # the true 6, and the 90 % compensation of it leaves the exact run 0.10 mm instead of less)
    assert exact.fit["residual_amplitude_antires_m"] < STRAIN_COUNT_TIP_M
    assert qs.fit["residual_amplitude_antires_m"] > 2 * STRAIN_COUNT_TIP_M
    assert qs.fit["residual_amplitude_antires_m"] > 3 * exact.fit["residual_amplitude_antires_m"]


def test_integral_action_zeroes_the_static_offset():
    _, r = _run()
    _, r0 = _run(integral=False)
    # mean tip error over the last 0.4 s and motor angle error: below what one strain count
    # shows at the tip (0.12 mm = 0.14 mrad of tip arc); without the integral the motor stops
    # wherever the 10 % uncompensated friction holds it (0.22 mrad here, measured)
    assert r.fit["steady_state_offset_m"] < STRAIN_COUNT_TIP_M
    assert r.fit["steady_state_error_m"] < STRAIN_COUNT_TIP_M
    assert r.fit["steady_state_motor_error_rad"] < STRAIN_COUNT_TIP_M / 0.84
    assert r.fit["steady_state_motor_error_rad"] < 0.5 * r0.fit["steady_state_motor_error_rad"]


def test_phasing_out_removes_the_limit_cycle():
    _, with_phasing = _run()
    _, without = _run(phasing=False)
    # without phasing out the motor hunts on its friction (the compensation and the clean
    # stop make the cycle smaller than before - 1.4 mrad, 23 reversals, measured - but it
    # is still 200 encoder counts)
    assert without.fit["motor_velocity_reversals_last_s"] >= 3
    assert without.fit["limit_cycle_pp_rad"] > 0.5e-3
    assert with_phasing.fit["motor_velocity_reversals_last_s"] == 0
    assert with_phasing.fit["limit_cycle_pp_rad"] < 1e-5


def test_phasing_out_only_the_rigid_feedback_keeps_the_motor_moving():
    # phasing_scope="rigid" keeps the strain-state feedback: the motor never comes to rest
    _, rigid_only = _run(phasing_scope="rigid")
    assert rigid_only.fit["motor_velocity_reversals_last_s"] > 3
    assert rigid_only.fit["limit_cycle_pp_rad"] > 1e-3


def test_near_target_options_are_checked():
    from flexid.errors import OptionError

    _, _, s, tip, _ = beam_models()
    with pytest.raises(OptionError, match="phasing_measure"):
        design_state_feedback(s, tip=tip, phasing_measure="lyapunov")
    with pytest.raises(OptionError, match="desired_states"):
        design_state_feedback(s, tip=tip, desired_states="exact")
    with pytest.raises(OptionError, match="friction must be >= 0"):
        design_state_feedback(s, tip=tip, friction=-1.0)
    with pytest.raises(OptionError, match="deadband"):
        design_state_feedback(s, tip=tip, friction=6.0, deadband=0.0)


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
