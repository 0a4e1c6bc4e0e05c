"""SCARA S600 control laws (Farah et al. 2021, sec. 3-4): Table 4 ordering, stability, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from cli.main import app
from flexid.control.scara import (TABLE3_Q0, TABLE3_Q1, design_scara, gains_eq9, gains_eq10, scara_model,
                                  table3_trajectory)
from flexid.errors import OptionError
from flexid.plants import get_plant
from flexid.plants.scara_s600 import ScaraS600
from flexid.results import Result
from flexid.simulate.integrate import integrate
from flexid.validate.scara import PAPER_TABLE4, compare, sensitivity, simulate_task

runner = CliRunner()


@pytest.fixture(scope="module")
def table4():
    return compare()


def test_gain_rules_reproduce_the_paper():
    g = gains_eq9(5.0 / 350.0)
    assert g.kp == pytest.approx(122500.0) and g.kd == pytest.approx(700.0)
    g = gains_eq9(0.3846)
    assert g.kp == pytest.approx(169.0, rel=1e-3) and g.kd == pytest.approx(26.0, rel=1e-3)
    # eq. 10 with a11 = 1.9117, c11 = 1.14: Table 4's Kp = 4441, Kd = 184 (wd = 48.2)
    g = gains_eq10(5.0 / 48.2, 1.9117)
    assert g.kp == pytest.approx(4441.0, rel=1e-3) and g.kd == pytest.approx(183.2, abs=1.0)


def test_table3_task():
    tr = table3_trajectory()
    np.testing.assert_allclose(tr.position(0.0), TABLE3_Q0)
    np.testing.assert_allclose(tr.position(tr.T), TABLE3_Q1, atol=1e-12)
    t = np.linspace(0, tr.T, 2001)
    assert np.all(np.abs(tr.velocity(t)) <= np.radians([386, 720]) * (1 + 1e-9))
    assert np.all(np.abs(tr.acceleration(t)) <= np.radians([386, 720]) * (1 + 1e-9))
    x, y = ScaraS600().forward_kinematics(*TABLE3_Q1)
    assert (x, y) == pytest.approx((-0.1709, 0.498), abs=2e-3)  # Table 3 desired position


class _GeneralScara(ScaraS600):
    """The plant without its rotor declaration: integrate's general (numpy, locked-solve) loop."""

    def rotor_dynamics(self):
        return None


def test_fast_simulation_matches_integrate():
    plant = ScaraS600()
    ctrl = design_scara("rigid-ct", 0.3, plant)
    run = simulate_task(ctrl, plant, duration=1.0, substeps=6)
    ctrl.reset()
    ref = integrate(_GeneralScara(), fs=1000.0, n_samples=1000, controller=ctrl,
                    q0=np.concatenate([TABLE3_Q0, TABLE3_Q0]), substeps=6)
    np.testing.assert_allclose(run.q, ref.q, atol=1e-10)


def test_ordering_and_stability(table4):
    d = table4.diagnostics
    t1 = d["time_to_1um"]
    assert d["all_stable"], d["laws"]
    for law, v in d["laws"].items():
        assert v["spectral_radius"] < 1.0, law
        assert v["settled"] and v["final_precision"] < 1e-6, law
    # the paper's ordering: MBC first, feedforward + PD second, rigid CT last
    assert t1["mbc"] < t1["ff-pd"] < t1["rigid-ct"], t1
    assert d["ordering_holds"]
    # MBC at least as fast as the paper's tuning, the rigid laws much slower
    assert d["laws"]["mbc"]["t_r"] <= PAPER_TABLE4["mbc"][2]
    assert d["laws"]["rigid-ct"]["t_r"] > 10 * d["laws"]["mbc"]["t_r"]
    tab = table4.tables["table4"]
    assert "time to 1 um paper [s]" in tab.columns and len(tab.rows) == 3


def test_params_taken_from_result_and_recorded():
    fit = Result("modal_fit", ("k1", "k2", "c1", "c2"), np.array([120000.0, 12500.0, 55.0, 13.5]),
                 ("N*m/rad", "N*m/rad", "N*m*s/rad", "N*m*s/rad"), settings={"plant": "scara-s600"})
    m = scara_model(fit)
    assert (m.params.k1, m.params.k2, m.params.c1, m.params.c2) == (120000.0, 12500.0, 55.0, 13.5)
    assert m.sources["k1"] == "result:modal_fit"
    assert m.sources["m2"].startswith("default:") and "m2" in m.from_defaults
    ctrl = design_scara("mbc", 0.0143, fit, plant=ScaraS600())
    assert ctrl.model.params.k2 == 12500.0


def test_non_scara_model_refused():
    with pytest.raises(OptionError, match="not a SCARA S600 model"):
        design_scara("mbc", 0.0143, get_plant("two-link-flexible-joint"))
    kuka = Result("regress", ("k2",), np.array([1.0]), settings={"plant": "kuka-ir161"})
    with pytest.raises(OptionError, match="'kuka-ir161' is not a SCARA"):
        scara_model(kuka)
    other = Result("arx", ("a1", "b1"), np.array([0.5, 1.0]))
    with pytest.raises(OptionError, match="none of the SCARA S600 parameters"):
        scara_model(other)
    with pytest.raises(OptionError, match="unknown law"):
        design_scara("lqr", 0.1)


def test_unstable_t_r_refused_with_reason():
    with pytest.raises(OptionError, match=r"unstable at the control rate 1000 Hz.*spectral radius"):
        design_scara("rigid-ct", 0.0143)  # the MBC's t_r on the rigid law
    with pytest.raises(OptionError, match="unstable at the control rate"):
        design_scara("ff-pd", 0.103)  # the paper's FF tuning, with flexid's rotor inertia at 1 kHz
    with pytest.raises(OptionError, match="t_r5% must be > 0"):
        design_scara("mbc", 0.0)


def test_sensitivity_without_steps_refused():
    with pytest.raises(OptionError, match="at least one error step"):
        sensitivity("damping", 0)
    with pytest.raises(OptionError, match="parameter must be one of"):
        sensitivity("mass", 3)
    r = runner.invoke(app, ["scara", "sensitivity", "--parameter", "damping", "--steps", "0"])
    assert r.exit_code == 2
    assert "at least one error step" in r.output


def test_sensitivity_one_step_runs():
    r = sensitivity("inertia", 1, t_r0=0.0143, workers=1)
    rows = r.tables["table5"].rows
    assert len(rows) == 2 and rows[0][0] == "no" and rows[0][1] is True


def test_literal_eq7_link_estimate_refused_at_paper_gains():
    # link angle estimated from the motor-side elastic torque (eq. 7): unstable at 1 kHz at the paper's t_r5%
    with pytest.raises(OptionError, match="unstable at the control rate"):
        design_scara("mbc", 0.0143, link="estimated")
    with pytest.raises(OptionError, match="link must be"):
        design_scara("mbc", 0.0143, link="observer")


# ---- issue 20.2: eq. 7 with the estimated link angle, the Table 4 factors
def test_table3_motion_of_a_given_duration_and_bad_durations():
    tr = table3_trajectory(0.5)
    assert tr.T == pytest.approx(0.5)
    np.testing.assert_allclose(tr.position(0.5), TABLE3_Q1, atol=1e-12)
    assert table3_trajectory().T == pytest.approx(0.82, abs=0.005)   # sec. 3.3's limits: 0.820 s
    with pytest.raises(OptionError, match="t_motion must be > 0 s, got -1"):
        table3_trajectory(-1.0)


def test_compare_refuses_unknown_laws_and_bad_link():
    with pytest.raises(OptionError, match=r"laws must be some of mbc, rigid-ct, ff-pd, got \['pid'\]"):
        compare(laws=("pid",), workers=1)
    with pytest.raises(OptionError, match="link must be 'measured' or 'estimated', got 'guessed'"):
        design_scara("mbc", 0.4, link="guessed", check=False)


def test_paper_ff_pd_gains_need_a_heavier_rotor_at_1khz():
    """Table 4's FF+PD Kp = 4441, Kd = 184 on the motor-side error: a sampled derivative loop on a
    rotor of inertia Jm is stable only for about Kd T / Jm < 2 (T = 1 ms)."""
    import dataclasses

    from flexid.control.scara import ScaraController, ScaraGains, closed_loop_spectral_radius
    from flexid.plants.scara_s600 import ScaraS600Params

    g = ScaraGains("ff-pd", 0.103, 5 / 0.103, 4441.0, 184.0, "Table 4")
    out = {}
    for jm in (0.02, 0.2):                     # Kd T / Jm = 9.2 and 0.92
        p = dataclasses.replace(ScaraS600Params(), Jm1=jm, Jm2=jm)
        c = ScaraController("ff-pd", g, scara_model({"Jm1": jm, "Jm2": jm}), 1000.0, table3_trajectory())
        out[jm] = closed_loop_spectral_radius(c, ScaraS600(p))
    assert out[0.02] > 2.0 and out[0.2] < 1.0


@pytest.mark.slow
def test_sensitivity_reports_the_row_error_of_table5_or_nan():
    # Table 5's stiffness row is at 10 %: one step of 10 % reaches it, one of 1 % does not
    r = sensitivity("stiffness", 1, step=0.10, t_r0=0.0125, workers=1)
    row = [x for x in r.tables["table5"].rows if x[0] == "+10% on stiffness"][0]
    assert r["t_r_at_row_error"] == pytest.approx(row[2])
    assert r["t_r_ratio_at_row_error"] == pytest.approx(row[2] / 0.0125)
    assert r["t_1um_at_row_error"] == pytest.approx(row[5])
    short = sensitivity("stiffness", 1, step=0.01, t_r0=0.0125, workers=1)
    assert np.isnan(short["t_r_at_row_error"]) and np.isnan(short["t_1um_at_row_error"])


def test_cli_scara_compare_refuses_an_unknown_law_in_one_line():
    out = runner.invoke(app, ["scara", "compare", "--law", "pid"])
    assert out.exit_code == 2 and "laws must be some of mbc, rigid-ct, ff-pd, got ['pid']" in out.output
    assert "Traceback" not in out.output


def test_a_scara_controller_runs_only_on_a_plant_that_declares_its_law():
    """The plant declares the state laws it runs (Plant.state_laws), not a plant-name literal: a
    SCARA controller file on another plant (given by name or as an object) is refused before any
    simulation, and so is a sensitivity of a controller for another plant."""
    from flexid.control.controller import Controller, DesignError
    from flexid.validate.scara import controller_sensitivity, validate_scara_controller

    assert ScaraS600.state_laws == ("mbc", "rigid-ct", "ff-pd") and get_plant("kuka-ir161").state_laws == ()
    ctrl = Controller(method="mbc", plant="scara-s600", dt=1e-3, settings={"t_r": 0.0125, "fs": 1000.0})
    msg = r"^validate: controller 'mbc' is for plant 'scara-s600', got 'two-link-flexible-joint'$"
    with pytest.raises(OptionError, match=msg):
        validate_scara_controller(ctrl, "two-link-flexible-joint")
    with pytest.raises(OptionError, match=msg):
        validate_scara_controller(ctrl, get_plant("two-link-flexible-joint"))
    other = Controller(method="mbc", plant="kuka-ir161", dt=1e-3, settings={"t_r": 0.0125})
    with pytest.raises(DesignError, match=r"^sensitivity: needs an MBC controller for the scara-s600 .*for "
                                          r"'kuka-ir161'$"):
        controller_sensitivity(other, "damping", 1)


def test_scara_law_options_are_one_type_designed_and_read_back():
    """t_r and fs are ScaraLawOptions: refused by their rule on design, and read back from a
    controller file with the same rules and the design's default fs."""
    from flexid.control.controller import Controller
    from flexid.control.design import design
    from flexid.control.scara import ScaraLawOptions, design_scara_controller, law_options
    from flexid.validate.scara import validate_scara_controller

    modal = Result("modal", ("k1", "k2"), [3.5e4, 1.2e4])
    with pytest.raises(OptionError, match=r"^design_scara_controller: fs must be > 0 Hz, got -1.0$"):
        design(modal, method="mbc", t_r=0.0125, fs=-1.0)
    with pytest.raises(OptionError, match=r"^design_scara_controller: unknown option\(s\) tr \(options: law, source, "
                                          r"t_r, fs\)"):
        design_scara_controller(modal, law="mbc", tr=0.0125)
    assert law_options(Controller(method="mbc", plant="scara-s600", dt=1e-3, settings={"t_r": 0.02}),
                       "validate") == ScaraLawOptions(t_r=0.02, fs=1000.0)
    bad = Controller(method="mbc", plant="scara-s600", dt=1e-3, settings={"t_r": -0.02})
    with pytest.raises(OptionError, match=r"^validate: t_r must be > 0 s, got -0.02 \(in the controller settings\)$"):
        validate_scara_controller(bad)
    none = Controller(method="mbc", plant="scara-s600", dt=1e-3, settings={"fs": 500.0})
    with pytest.raises(OptionError, match=r"^validate: controller 'mbc' holds no t_r "):
        validate_scara_controller(none)
