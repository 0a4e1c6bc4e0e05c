"""``flexid ss``: subspace state-space identification (N4SID / MOESP / CVA), optional
prediction-error refinement, modal parameters and the stabilisation diagram (issue 17)."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from cli import common


def parse_orders(text: str) -> list[int]:
    """``"2:20"`` -> 2..20 (inclusive), ``"2,4,6"`` -> [2, 4, 6]; an error naming --orders."""
    try:
        if ":" in text:
            lo, hi = (int(x) for x in text.split(":"))
            if lo < 1 or hi < lo:
                raise ValueError
            return list(range(lo, hi + 1))
        out = [int(x) for x in text.replace(" ", "").split(",") if x]
        if not out:
            raise ValueError
        return out
    except ValueError:
        common.fail(f"--orders: expected LO:HI (1 <= LO <= HI) or comma-separated orders, got {text!r}")
        raise  # unreachable


def register(app: typer.Typer) -> None:
    @app.command("ss")
    def ss_cmd(
        file: Path = typer.Argument(..., help="A flexid HDF5 recording."),
        experiment: List[str] = typer.Option(..., "--experiment", "-e",
                                             help="Estimation experiment; repeat to stack several."),
        input: List[str] = typer.Option(..., "--input", "-u", help="Input signal name; repeat for several."),
        output: List[str] = typer.Option(..., "--output", "-y", help="Output signal name; repeat for several."),
        order: Optional[int] = typer.Option(None, "--order", help="Model order [states] (default: singular-value gap)."),
        orders: Optional[str] = typer.Option(None, "--orders",
                                             help="Orders of the stabilisation diagram, LO:HI or a comma list."),
        horizon: Optional[int] = typer.Option(None, "--horizon", help="Past/future block rows [samples]."),
        weighting: str = typer.Option("n4sid", "--weighting", help="n4sid | moesp | cva."),
        feedthrough: bool = typer.Option(False, "--feedthrough", help="Estimate the direct term D."),
        refine: bool = typer.Option(False, "--refine",
                                    help="Prediction-error refinement (gives modal standard errors)."),
        criterion: str = typer.Option("output_error", "--criterion", help="output_error | innovation (refinement)."),
        predict: int = typer.Option(1, "--predict", help="Horizon of the k-step prediction fit [samples]."),
        max_lag: int = typer.Option(25, "--max-lag", help="Lags of the residual tests [samples]."),
        json_out: bool = typer.Option(False, "--json", help="Print the result as JSON (docs/results.md)."),
        out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write the result file (.h5)."),
    ) -> None:
        """Fit x(k+1) = A x + B u + K e, y = C x + D u + e; report modes, mode shapes and stabilisation."""
        with common.run():
            import warnings

            from flexid.data import read
            from flexid.errors import FlexidWarning
            from flexid.identify.subspace import fit_subspace

            common.check_output(out, [file])
            ords = parse_orders(orders) if orders else None
            rec = read(file)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", FlexidWarning)  # they are part of the result
                res = fit_subspace(list(experiment), recording=rec, input=list(input), output=list(output),
                                   order=order, orders=ords, horizon=horizon, weighting=weighting,
                                   feedthrough=feedthrough, refine=refine, criterion=criterion,
                                   predict=predict, max_lag=max_lag)
            common.emit(res, json_out=json_out, output=out)
