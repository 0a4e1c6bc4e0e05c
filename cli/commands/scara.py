"""``flexid scara compare`` (Farah Table 4) and ``flexid scara sensitivity`` (Table 5)."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from cli import common


def _params(path: Optional[Path]):
    if path is None:
        return None
    from flexid.results import list_results, load_result

    names = list_results(path)
    if not names:
        common.fail(f"--params {path}: holds no result")
    return load_result(path, names[0])


def register(app: typer.Typer) -> None:
    scara = typer.Typer(help="SCARA S600 control laws (Farah et al. 2021): Table 4 comparison, Table 5 sensitivity.",
                        no_args_is_help=True)
    app.add_typer(scara, name="scara")

    @scara.command("compare")
    def compare_cmd(
        params: Optional[Path] = typer.Option(None, "--params", help="Parameter result (.h5), e.g. the modal fit "
                                              "(k1, k2, c1, c2); what it lacks comes from named defaults."),
        fs: float = typer.Option(1000.0, "--fs", help="Control rate [Hz] (the paper: 1 kHz)."),
        link: str = typer.Option("measured", "--link", help="MBC link angle: measured (the plant's) or "
                                 "estimated (eq. 7, from the motor side)."),
        t_motion: Optional[float] = typer.Option(None, "--t-motion", help="Duration of the Table 3 motion [s] "
                                                 "(default: the shortest within sec. 3.3's limits, 0.820 s)."),
        law: Optional[List[str]] = typer.Option(None, "--law", help="Law to run (repeat; default all three)."),
        json_out: bool = typer.Option(False, "--json", help="Print the result as JSON."),
        output: Optional[Path] = typer.Option(None, "-o", "--out", help="Write the result (.h5)."),
    ) -> None:
        """MBC vs rigid computed torque vs feedforward + PD on the Table 3 task (Table 4)."""
        with common.run():
            from flexid.validate.scara import LAWS, compare

            common.check_output(output, [params] if params else [])
            res = compare(_params(params), fs=fs, link=link, t_motion=t_motion, laws=tuple(law) if law else LAWS)
            common.emit(res, json_out=json_out, output=output)

    @scara.command("sensitivity")
    def sensitivity_cmd(
        parameter: str = typer.Option(..., "--parameter", help="inertia | stiffness | damping"),
        steps: int = typer.Option(..., "--steps", help="Number of error steps (2 % inertia, 1 % k and c)."),
        params: Optional[Path] = typer.Option(None, "--params", help="Parameter result (.h5)."),
        t_r0: Optional[float] = typer.Option(None, "--t-r", help="Nominal MBC t_r5% [s] (default: searched)."),
        json_out: bool = typer.Option(False, "--json", help="Print the result as JSON."),
        output: Optional[Path] = typer.Option(None, "-o", "--out", help="Write the result (.h5)."),
    ) -> None:
        """MBC with model errors on one parameter (Table 5)."""
        with common.run():
            from flexid.validate.scara import sensitivity

            common.check_output(output, [params] if params else [])
            res = sensitivity(parameter, steps, _params(params), t_r0=t_r0)
            common.emit(res, json_out=json_out, output=output)

    @app.command("sensitivity")
    def controller_sensitivity_cmd(
        controller: Path = typer.Argument(..., help="An MBC controller file (flexid design --method mbc -o ...)."),
        parameter: str = typer.Option(..., "--parameter", help="inertia | stiffness | damping"),
        steps: int = typer.Option(..., "--steps", help="Number of error steps (2 % inertia, 1 % k and c)."),
        json_out: bool = typer.Option(False, "--json", help="Print the result as JSON."),
        output: Optional[Path] = typer.Option(None, "-o", "--out", help="Write the result (.h5)."),
    ) -> None:
        """Farah Table 5 for a designed MBC: its model carries errors against the plant; vibration onset and retuning."""
        with common.run():
            from flexid.control.controller import Controller
            from flexid.validate.scara import controller_sensitivity

            common.check_output(output, [controller])
            res = controller_sensitivity(Controller.load(controller), parameter, steps)
            common.emit(res, json_out=json_out, output=output)
