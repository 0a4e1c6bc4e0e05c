"""``flexid friction rundown|breakaway|map`` (thesis 8.3, 9.4.1; Farah fig. 8)."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from cli import common

friction_app = typer.Typer(help="Motor friction: run-down, breakaway, friction map.", no_args_is_help=True)


def _nominal_inertia(rec, exps, angle: Optional[str]) -> float:
    from flexid.errors import OptionError

    e = exps[0]
    ax = None
    for s in e.signals.values():
        if (angle is None and s.quantity == "angle") or s.name == angle:
            ax = s.axis
            break
    for key in ([f"Im{ax}"] if ax is not None else []) + ["I"]:
        if key in rec.nominal:
            return float(rec.nominal[key].value)
    raise OptionError(f"{rec.path}: /nominal has no inertia ({'Im' + str(ax) + ' or ' if ax else ''}I); "
                      f"pass --inertia [kg*m^2]")


@friction_app.command("rundown")
def rundown_cmd(
    file: Path = typer.Argument(..., help="Recording (.h5)."),
    experiment: List[str] = typer.Option([], "--experiment", "-e", help="Run-down experiment (repeat; default: all)."),
    inertia: Optional[float] = typer.Option(None, "--inertia", help="Known inertia [kg*m^2] (default: /nominal)."),
    method: str = typer.Option("trajectory", "--method", "-m", help="trajectory (closed form to the angle) or ls."),
    asymmetric: bool = typer.Option(False, "--asymmetric", help="Separate F_pos / F_neg."),
    torque: Optional[str] = typer.Option(None, "--torque", help="Torque signal."),
    angle: Optional[str] = typer.Option(None, "--angle", help="Angle signal."),
    resolution: Optional[float] = typer.Option(None, "--resolution",
                                               help="Encoder step [rad] (default: the angle signal's resolution)."),
    stop_counts: float = typer.Option(2.0, "--stop-counts", help="Rest detection threshold [encoder counts]."),
    edge_samples: int = typer.Option(3, "--edge-samples", help="Samples dropped at each end of the coast (ls)."),
    torque_tol: Optional[float] = typer.Option(None, "--torque-tol",
                                               help="Switch-off band around the final torque level [N*m] "
                                                    "(default: 5 noise floors of the smoothed torque)."),
    json_out: bool = typer.Option(False, "--json", help="Print the result as JSON."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write the result (.h5)."),
) -> None:
    """Viscous and Coulomb friction from run-downs (torque off at speed, coasting to rest).

    The switch-off is found as a step in the torque against the noise floor of the
    record's tail; the measured torque level after it (noise, offset) stays in the fit."""
    with common.run():
        from flexid.data import read
        from flexid.identify.friction import fit_rundown

        common.check_output(out, [file])
        rec = read(file)
        exps = common.select_experiments(rec, experiment, "rundown")
        I = inertia if inertia is not None else _nominal_inertia(rec, exps, angle)
        res = fit_rundown(exps, inertia=I, method=method, asymmetric=asymmetric, torque=torque, angle=angle,
                          resolution=resolution, stop_counts=stop_counts, edge_samples=edge_samples,
                          torque_tol=torque_tol)
        common.emit(res, json_out=json_out, output=out)


@friction_app.command("breakaway")
def breakaway_cmd(
    file: Path = typer.Argument(..., help="Recording (.h5)."),
    experiment: List[str] = typer.Option([], "--experiment", "-e", help="Breakaway experiment (repeat; default: all)."),
    threshold_counts: float = typer.Option(1.0, "--threshold-counts", help="Motion onset threshold [encoder counts]."),
    no_refine: bool = typer.Option(False, "--no-refine", help="Torque at the threshold crossing, no back-extrapolation."),
    torque: Optional[str] = typer.Option(None, "--torque", help="Torque signal."),
    angle: Optional[str] = typer.Option(None, "--angle", help="Angle signal."),
    resolution: Optional[float] = typer.Option(None, "--resolution",
                                               help="Encoder step [rad] (default: the angle signal's resolution)."),
    reference_torque: Optional[float] = typer.Option(None, "--reference-torque",
                                                     help="Torque at rest [N*m] the ramps start from "
                                                          "(default: the torque the record starts with)."),
    json_out: bool = typer.Option(False, "--json", help="Print the result as JSON."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write the result (.h5)."),
) -> None:
    """Coulomb friction F = (T+ - T-)/2 from slow torque ramps in both directions.

    A record may hold several cycles (up, back, down, back, ...): every excursion is one
    event, measured from the rest angle just before its own ramp."""
    with common.run():
        from flexid.data import read
        from flexid.identify.friction import fit_breakaway

        common.check_output(out, [file])
        rec = read(file)
        exps = common.select_experiments(rec, experiment, "breakaway")
        res = fit_breakaway(exps, threshold_counts=threshold_counts, refine=not no_refine, torque=torque, angle=angle,
                            resolution=resolution, reference_torque=reference_torque)
        common.emit(res, json_out=json_out, output=out)


@friction_app.command("map")
def map_cmd(
    file: Path = typer.Argument(..., help="Recording (.h5)."),
    experiment: List[str] = typer.Option([], "--experiment", "-e",
                                         help="Constant-velocity experiment (repeat; default: all)."),
    stribeck: bool = typer.Option(False, "--stribeck", help="Also fit a Stribeck curve (NLS)."),
    asymmetric: bool = typer.Option(False, "--asymmetric", help="Separate F_pos / F_neg."),
    torque: Optional[str] = typer.Option(None, "--torque", help="Torque signal."),
    angle: Optional[str] = typer.Option(None, "--angle", help="Angle signal."),
    setpoint: str = typer.Option("velocity_setpoint", "--setpoint",
                                 help="Signal whose constant stretches are the plateaus (a velocity setpoint, "
                                      "or the torque input of a torque-controlled drive)."),
    settle: float = typer.Option(0.5, "--settle", help="Fraction of each plateau dropped at its start, in [0, 1)."),
    delta: float = typer.Option(2.0, "--delta", help="Stribeck shape exponent (fixed)."),
    json_out: bool = typer.Option(False, "--json", help="Print the result as JSON."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write the result (.h5)."),
) -> None:
    """Friction torque against velocity from constant-velocity plateaus (Coulomb + viscous, Stribeck)."""
    with common.run():
        from flexid.data import read
        from flexid.identify.friction import fit_friction_map

        common.check_output(out, [file])
        rec = read(file)
        exps = common.select_experiments(rec, experiment, "constant_velocity")
        res = fit_friction_map(exps, stribeck=stribeck, asymmetric=asymmetric, torque=torque, angle=angle,
                               setpoint=setpoint, settle=settle, delta=delta)
        common.emit(res, json_out=json_out, output=out)


def register(app: typer.Typer) -> None:
    app.add_typer(friction_app, name="friction")
