"""``flexid design``: controller design from an identified model file (thesis 3.4-3.5, 4, 6.4, 8.4).

One command for every registered design method (:mod:`flexid.control.registry`). Each
flag below is a design option of one or more methods, spelled as that method's options
type spells it (:func:`flexid.identify.options.cli_spelling`: ``--no-integral`` for
``integral``); which method takes which option, and so which flags a method refuses, is
read from the registry, so a new method needs no change in this file: its options that
have no flag here are reached as ``--design-option NAME=VALUE`` (the job file's
``design_options`` spelling). Defaults are the method's own (``None`` here: "not given").
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, List, Optional

import typer

from cli import common


def _complex_list(text: str, flag: str) -> list[complex]:
    try:
        return [complex(x) for x in text.replace(" ", "").split(",") if x != ""]
    except ValueError:
        common.fail(f"{flag}: expected comma-separated (complex) numbers such as 0.9+0.1j,0.9-0.1j, got {text!r}")
        raise  # unreachable


def _friction(text: str) -> Any:
    try:
        return float(text)
    except ValueError:
        from flexid.results import load_result

        fpath = Path(text)
        if not fpath.is_file():
            common.fail(f"--friction: expected a level [N*m] or a friction result file, got {text!r} (no such file)")
        return load_result(fpath)


def _design_options(items: List[str]) -> dict[str, Any]:
    """``["f_dominant=7.0", "measurement_filter=[2, 10.0]"]`` -> their values, read as TOML (a bare word as a string)."""
    import tomllib

    out: dict[str, Any] = {}
    for item in items:
        name, eq, text = item.partition("=")
        name = name.strip()
        if not eq or not name.isidentifier() or name == "source":
            common.fail(f"--design-option: expected NAME=VALUE such as f_dominant=7.0, got {item!r}")
        try:
            out[name] = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            out[name] = text.strip()
    return out


def _takes(method: str, flag: str, option: str) -> bool:
    """Whether ``method`` has the design option ``option``, spelled ``flag`` on the command line."""
    from flexid.control.registry import design_method

    m = design_method(method)
    if option not in m.options:
        return False
    if m.options_type is None:
        return flag == "--" + option.replace("_", "-")
    import dataclasses

    from flexid.identify.options import cli_spelling

    f = next(f for f in dataclasses.fields(m.options_type) if f.name == option)
    return flag in (cli_spelling(f)[1], "--tip-from")


def register(app: typer.Typer) -> None:
    @app.command("design")
    def design_cmd(
        model: Path = typer.Argument(..., help="Model/result file: an ARX series (H1+H2) model, or a parameter "
                                               "(regression) result."),
        h2: Optional[Path] = typer.Argument(None, help="H2 (strain -> theta_m) model file when MODEL is H1."),
        method: str = typer.Option(..., "--method", "-m",
                                   help="Design method: a registered one, e.g. pole-placement, lqr, decoupling, "
                                        "rigid-decoupling, mbc (an unknown name is refused with the list of them)."),
        f_dominant: Optional[float] = typer.Option(
            None, "--f-dominant", help="Frequency of the replacing closed-loop poles [Hz] (pole placement, 6.4.2)."),
        poles: Optional[str] = typer.Option(
            None, "--poles", help="Closed-loop poles instead of the rule: z-plane (one-link) or continuous [rad/s] "
                                  "(two-link), e.g. 0.9+0.1j,0.9-0.1j."),
        f_estimator: Optional[float] = typer.Option(
            None, "--f-estimator", help="Estimator bandwidth [Hz] (6.4.1), pairs with zeta = 0.707."),
        estimator_poles: Optional[str] = typer.Option(
            None, "--estimator-poles", help="Estimator poles instead of the rule: z-plane (one-link) or continuous "
                                            "[rad/s] (two-link)."),
        estimator: Optional[str] = typer.Option(
            None, "--estimator", help="Reduced-order estimator: current (eq. 3.19-3.21) or prediction."),
        q_weight: Optional[float] = typer.Option(
            None, "--q-weight", help="LQR output weight [1/output^2] (default 1/(1 mrad)^2)."),
        r_weight: Optional[float] = typer.Option(
            None, "--r-weight", help="LQR torque weight [1/(N*m)^2] (default 1/(2 N*m)^2)."),
        tip: Optional[str] = typer.Option(
            None, "--tip", help="Static tip relation a_p1,a_p2 (eq. 6.6) [m, m/rad]; default: track the motor angle."),
        tip_from: Optional[Path] = typer.Option(None, "--tip-from",
                                                help="Recording with strain, theta_m, y_tip to fit a_p1, a_p2."),
        experiment: Optional[str] = typer.Option(None, "--experiment", "-e", help="Experiment of --tip-from."),
        ki: Optional[float] = typer.Option(
            None, "--ki", help="Integral gain [N*m/(output unit*s)] (default: K_static 2 pi ki_hz)."),
        ki_hz: Optional[float] = typer.Option(
            None, "--ki-hz", help="Integral gain as a frequency [Hz] times the loop's static stiffness. "
                                  "Default: one-link 0.5, two-link 1.0."),
        delta_i: Optional[float] = typer.Option(
            None, "--delta-i", help="One-link: Integral action zone around the target [output units] (default: "
                                    "2.5 mm for the tip, 3 mrad for the motor angle). Two-link: Integral action zone "
                                    "around the target [rad] (two-link: 5 mrad)."),
        delta_m: Optional[float] = typer.Option(
            None, "--delta-m", help="One-link: Phasing-out threshold on V [rad^2] (eq. 3.29; default (1.8 mrad)^2). "
                                    "Two-link: Phasing-out threshold on V [rad^2] (two-link: (2 mrad)^2)."),
        phasing_scope: Optional[str] = typer.Option(
            None, "--phasing-scope", help="Phasing out: all (the whole state feedback, eq. 3.28) or rigid (only the "
                                          "feedback of the rigid states, keeping the damping of the flexible ones)."),
        no_integral: bool = typer.Option(False, "--no-integral", help="No integral action near the target."),
        no_phasing: bool = typer.Option(False, "--no-phasing", help="No phasing out of the feedback."),
        phasing_measure: Optional[str] = typer.Option(
            None, "--phasing-measure", help="V of eq. 3.28: position (eq. 3.29) or energy (adds the beam's "
                                            "vibration energy)."),
        max_torque: Optional[float] = typer.Option(
            None, "--max-torque", help="Torque limit the law saturates to [N*m]."),
        measurement_filter: Optional[str] = typer.Option(
            None, "--measurement-filter", help="Butterworth low-pass ORDER:CUTOFF_HZ on the measured strain and motor "
                                               "angle, in the model (eq. 6.5: 2:10)."),
        friction: Optional[str] = typer.Option(
            None, "--friction", help="Motor Coulomb friction to compensate (eq. 5.22/8.11): a level [N*m] or a "
                                     "friction result. (A file .h5, e.g. of flexid friction breakaway -o.)"),
        no_friction: bool = typer.Option(False, "--no-friction",
                                         help="No Coulomb compensation of the identified friction (two-link)."),
        deadband: Optional[float] = typer.Option(
            None, "--deadband", help="Coulomb compensation velocity dead band [rad/s] (eq. 8.11)."),
        fraction: Optional[float] = typer.Option(
            None, "--fraction", help="Compensated part of the Coulomb friction (eq. 8.11: 0.9)."),
        ramp: bool = typer.Option(False, "--ramp", help="Coulomb compensation: linear ramp inside the dead band "
                                                        "(eq. 8.12) instead of zero."),
        no_phase_compensation: bool = typer.Option(
            False, "--no-phase-compensation", help="Do not phase out the Coulomb compensation with the feedback."),
        desired_states: Optional[str] = typer.Option(
            None, "--desired-states", help="Desired states: inverse (stable inversion of the identified model) or "
                                           "quasi-static (eq. 6.11-6.20)."),
        task: Optional[str] = typer.Option(
            None, "--task", help="Line task the decoupling gains are designed for (two-link)."),
        plant: Optional[str] = typer.Option(None, "--plant", help="Plant the decoupling law is written for."),
        dt: Optional[float] = typer.Option(
            None, "--dt", help="Control sample time [s] (default: the plant's, 100 Hz)."),
        f_rigid: Optional[float] = typer.Option(
            None, "--f-rigid", help="Bandwidth of the rigid decoupling baseline [Hz] (8.5.1)."),
        phasing_on: Optional[str] = typer.Option(
            None, "--phasing-on", help="Phasing-out V on the motor angles (eq. 3.29) or the link angles."),
        no_integral_reset: bool = typer.Option(False, "--no-integral-reset",
                                               help="No anti-windup reset of the integral torque."),
        gain_table: Optional[int] = typer.Option(
            None, "--gain-table", help="0: constant gains; n >= 2: gains placed at n poses along the path (4.5.4)."),
        fill_defaults: Optional[str] = typer.Option(
            None, "--fill-defaults", help="Parameters to take from the plant defaults, e.g. l1,l2."),
        t_r: Optional[float] = typer.Option(None, "--t-r", help="5 % response time [s] of the SCARA laws "
                                            "(mbc | rigid-ct | ff-pd; eq. 9-10)."),
        fs: Optional[float] = typer.Option(None, "--fs", help="Control rate [Hz] of the SCARA laws (default 1000)."),
        design_option: List[str] = typer.Option(
            [], "--design-option", help="Any design option of the method as NAME=VALUE, VALUE spelled as in a job "
                                        "file's design_options (TOML: 7.0, true, [2, 10.0], \"inverse\"); repeat."),
        json_out: bool = typer.Option(False, "--json", help="Print the controller as JSON."),
        out: Path = typer.Option(..., "-o", "--out", help="Controller file to write (.h5)."),
    ) -> None:
        """Design a controller from an identified model and write the controller file."""
        with common.run():
            from flexid.control.design import design
            from flexid.control.registry import design_method, methods

            common.check_output(out, [model] + ([h2] if h2 else []))
            m = design_method(method)
            # flag -> (design option, value or None when not given); the method's options type says
            # whether it takes the option under this spelling
            given = {"--f-dominant": ("f_dominant", f_dominant), "--poles": ("poles", poles),
                     "--f-estimator": ("f_estimator", f_estimator),
                     "--estimator-poles": ("estimator_poles", estimator_poles),
                     "--estimator": ("estimator", estimator), "--q-weight": ("q_weight", q_weight),
                     "--r-weight": ("r_weight", r_weight), "--tip": ("tip", tip), "--tip-from": ("tip", tip_from),
                     "--ki": ("ki", ki), "--ki-hz": ("ki_hz", ki_hz), "--delta-i": ("delta_i", delta_i),
                     "--delta-m": ("delta_m", delta_m), "--phasing-scope": ("phasing_scope", phasing_scope),
                     "--no-integral": ("integral", False if no_integral else None),
                     "--no-phasing": ("phasing", False if no_phasing else None),
                     "--phasing-measure": ("phasing_measure", phasing_measure),
                     "--max-torque": ("max_torque", max_torque),
                     "--measurement-filter": ("measurement_filter", measurement_filter),
                     "--friction": ("friction", friction),
                     "--no-friction": ("friction", False if no_friction else None),
                     "--deadband": ("deadband", deadband), "--fraction": ("fraction", fraction),
                     "--ramp": ("ramp", True if ramp else None),
                     "--no-phase-compensation": ("phase_compensation", False if no_phase_compensation else None),
                     "--desired-states": ("desired_states", desired_states), "--task": ("task", task),
                     "--plant": ("plant", plant), "--dt": ("dt", dt), "--f-rigid": ("f_rigid", f_rigid),
                     "--phasing-on": ("phasing_on", phasing_on),
                     "--no-integral-reset": ("integral_reset", False if no_integral_reset else None),
                     "--gain-table": ("gain_table", gain_table), "--fill-defaults": ("fill_defaults", fill_defaults),
                     "--t-r": ("t_r", t_r), "--fs": ("fs", fs)}
            for flag, (opt, val) in given.items():
                if val is not None and not _takes(method, flag, opt):
                    takers = [n for n in methods() if _takes(n, flag, opt)]
                    common.fail(f"{flag}: only for --method {' or '.join(takers)}")
            if tip and tip_from:
                common.fail("--tip and --tip-from: give one of them")
            if "t_r" in m.options and t_r is None:
                common.fail(f"--t-r: method {method} needs the 5 % response time [s] (flexid scara compare "
                            "searches the shortest that settles)")
            opts: dict = {opt: val for opt, val in given.values() if val is not None}
            for name, val in _design_options(design_option).items():
                if name in opts:
                    common.fail(f"--design-option {name}: given twice (also by its own flag)")
                opts[name] = val
            if tip:
                vals = common.parse_floats(tip, "--tip")
                if len(vals) != 2:
                    common.fail(f"--tip: expected two numbers a_p1,a_p2, got {tip!r}")
                opts["tip"] = (vals[0], vals[1])
            if tip_from:
                from flexid.control.linear import fit_tip_relation
                from flexid.data import read

                rec = read(tip_from)
                if experiment is None:
                    common.fail("--tip-from needs --experiment NAME")
                if experiment not in rec.experiments:
                    common.fail(f"--experiment: {tip_from} has no experiment '{experiment}' "
                                f"(has: {', '.join(rec.experiments)})")
                opts["tip"] = fit_tip_relation(rec.experiments[experiment])
            for flag, opt in (("--poles", "poles"), ("--estimator-poles", "estimator_poles")):
                if opt in opts:
                    opts[opt] = _complex_list(opts[opt], flag)
            if measurement_filter is not None:
                from flexid.errors import OptionError
                from flexid.signals.filters import parse_prefilter  # the --prefilter spelling ORDER:CUTOFF

                try:
                    opts["measurement_filter"] = parse_prefilter(measurement_filter)
                except OptionError as e:
                    common.fail(f"--measurement-filter: {str(e).split(': ', 1)[1]}")
            if friction is not None:
                opts["friction"] = _friction(friction)
            if fill_defaults is not None:
                opts["fill_defaults"] = tuple(x for x in fill_defaults.replace(" ", "").split(",") if x)
            ctrl = design(str(model), method=method, h2=str(h2) if h2 else None, **opts)
            ctrl.save(out)
            if json_out:
                common.print_json(ctrl.to_dict())
            else:
                typer.echo(ctrl.summary().text)
                typer.echo(f"written: {out}")
