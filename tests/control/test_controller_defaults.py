"""A controller file that lacks an optional setting runs the law its design specified.

The runtimes used to carry fallbacks of their own (``desired_states`` fell back to
"quasi-static" where the design's default is "inverse"; ``phase_compensation`` and
``integral_reset`` to False where the design's are True), so a file missing a key ran a
different control law in silence (issue 14). Each case writes the designed controller,
removes one optional key from the file, reads it back, and drives both runtimes with the
same measurements: the torques must agree to the last bit of the law (1e-12 N m). The
runtimes read the settings back into the design's options type
(:func:`flexid.control.options.settings_options`), whose ``SETTINGS_KEYS`` are the keys
tested here.
"""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from flexid.control.controller import Controller
from flexid.control.decoupling import DecouplingOptions
from flexid.control.linear import StateFeedbackOptions

from _issue7_fixtures import beam_models, two_link_regression


#: settings key -> option, of the keys a runtime reads back
LINEAR_KEYS = {v: k for k, v in StateFeedbackOptions.SETTINGS_KEYS.items()}
DECOUPLING_KEYS = {v: k for k, v in DecouplingOptions.SETTINGS_KEYS.items()}


def _beam_design(**options):
    from flexid.control.linear import design_state_feedback

    _, _, series, tip, _ = beam_models()
    return design_state_feedback(series, tip=tip, **options)


#: the one-link controller's options besides the tip; friction on, so that the compensation's keys matter
BEAM_OPTIONS = {"friction": 6.0}


@pytest.fixture(scope="module")
def beam_controller():
    return _beam_design(**BEAM_OPTIONS)


@pytest.fixture(scope="module")
def decoupling_controller():
    from flexid.control.decoupling import design_decoupling

    return design_decoupling(two_link_regression())


def _without(ctrl: Controller, key: str, tmp_path) -> Controller:
    """``ctrl`` written to a file, ``key`` deleted from the file's settings, read back."""
    path = tmp_path / f"no_{key}.h5"
    ctrl.save(path)
    with h5py.File(path, "r+") as f:
        holder = f["controller"]
        settings = json.loads(holder.attrs["settings"])
        assert key in settings, f"the design wrote no '{key}'"
        del settings[key]
        holder.attrs["settings"] = json.dumps(settings)
    back = Controller.load(path)
    assert key not in back.settings
    return back


_REF: dict = {}


def _reference(ctrl: Controller, task: str, seed: int) -> np.ndarray:
    """``_drive`` of a designed controller, once per module (every key compares with it)."""
    key = (id(ctrl), task, seed)
    if key not in _REF:
        _REF[key] = (ctrl, _drive(ctrl, task, seed))
    return _REF[key][1]


def _drive(ctrl: Controller, task: str, seed: int) -> np.ndarray:
    """Torques of ``ctrl``'s runtime fed its own desired states plus 0.1 mrad noise, through
    the motion and 0.5 s past its end (where integral action and phasing-out act)."""
    rt = ctrl.runtime(task)
    rng = np.random.default_rng(seed)
    n = rt.N + int(round(0.5 / rt.dt))
    out = []
    for k in range(n):
        kk = min(k, rt.N - 1)
        if hasattr(rt, "theta_d"):  # one-link: motor angle and strain
            y = {"theta_m": float(rt.theta_d[kk]), "strain": float(rt.c_strain @ rt.xd[:, kk])}
        else:  # two-link: motor 1, link 2, joint deflection 1
            y = dict(zip(("theta_m1", "theta_l2", "q_j1"), map(float, rt.ds["x"][:3, kk])))
        y = {s: v + 1e-4 * rng.standard_normal() for s, v in y.items()}
        out.append(np.asarray(rt.step(k, y), float))
    return np.array(out)


@pytest.mark.parametrize("key", sorted(LINEAR_KEYS))
def test_one_link_file_missing_a_key_runs_the_designed_law(beam_controller, key, tmp_path):
    """Without ``key`` the law is the design's with that option at its default (for the
    friction level: no compensation, the design's default)."""
    option = LINEAR_KEYS[key]
    if option in BEAM_OPTIONS:
        ref = _drive(_beam_design(**{k: v for k, v in BEAM_OPTIONS.items() if k != option}), "one-link-6.4.3", 0)
    else:
        ref = _reference(beam_controller, "one-link-6.4.3", 0)
    got = _drive(_without(beam_controller, key, tmp_path), "one-link-6.4.3", 0)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12, err_msg=key)


@pytest.mark.parametrize("key", sorted(DECOUPLING_KEYS))
def test_decoupling_file_missing_a_key_runs_the_designed_law(decoupling_controller, key, tmp_path):
    ref = _reference(decoupling_controller, "two-link-line", 1)
    got = _drive(_without(decoupling_controller, key, tmp_path), "two-link-line", 1)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12, err_msg=key)


def test_runtime_keys_name_real_design_keywords():
    import inspect

    from flexid.control.decoupling import design_decoupling
    from flexid.control.linear import design_state_feedback

    for fn, keys in ((design_state_feedback, LINEAR_KEYS), (design_decoupling, DECOUPLING_KEYS)):
        params = inspect.signature(fn).parameters
        assert set(keys.values()) <= set(params), fn.__name__


def test_a_hand_edited_setting_breaks_the_option_rule(beam_controller, tmp_path):
    """The file's settings are checked by the same rules as the design's options."""
    from flexid.errors import OptionError

    path = tmp_path / "edited.h5"
    beam_controller.save(path)
    with h5py.File(path, "r+") as f:
        settings = json.loads(f["controller"].attrs["settings"])
        settings["deadband_rad_s"] = -0.01
        f["controller"].attrs["settings"] = json.dumps(settings)
    with pytest.raises(OptionError, match=r"^controller 'pole-placement': deadband must be a finite velocity > 0 "
                                          r"rad/s, got -0.01 \(in the controller settings\)$"):
        Controller.load(path).runtime("one-link-6.4.3")
