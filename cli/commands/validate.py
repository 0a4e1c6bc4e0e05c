"""``flexid validate`` (closed loop on a simulated plant) and ``flexid validate-model`` (model on data)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from cli import common


def _plant_params(path: Path, plant_name: str):
    import dataclasses
    import json

    from flexid.data.io import read_text
    from flexid.plants.base import get_plant

    base = get_plant(plant_name)
    fields = {f.name for f in dataclasses.fields(base.params)}
    if path.suffix.lower() == ".json":
        text = read_text(path, "--plant-params JSON")
        try:
            vals = json.loads(text)
        except ValueError as e:
            common.fail(f"--plant-params {path}: not valid JSON ({e})")
        if not isinstance(vals, dict):
            common.fail(f"--plant-params {path}: expected a JSON object {{name: value}}")
    else:
        from flexid.results import Result

        r = Result.load(path)
        vals = {n: r[n] for n in r.names if n in fields}
    bad = sorted(set(vals) - fields)
    if bad:
        common.fail(f"--plant-params {path}: unknown parameter(s) {bad} for plant '{plant_name}' "
                    f"(has: {', '.join(sorted(fields))})")
    return get_plant(plant_name, **{k: float(v) for k, v in vals.items()})


def register(app: typer.Typer) -> None:
    @app.command("validate")
    def validate_cmd(
        controller: Path = typer.Argument(..., help="Controller file written by flexid design."),
        plant: str = typer.Option(..., "--plant", help="Simulated plant, e.g. one-link-beam."),
        plant_params: Optional[Path] = typer.Option(None, "--plant-params",
                                                    help="Perturbed plant parameters: JSON {name: value} or a "
                                                         "result file."),
        task: str = typer.Option(..., "--task", help="one-link-6.4.3 | one-link-6.4.3-poly5 | two-link-line | farah-table3."),
        no_quantise: bool = typer.Option(False, "--no-quantise", help="Do not quantise the measurements."),
        json_out: bool = typer.Option(False, "--json", help="Print the validation result as JSON."),
        out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write the validation result (.h5)."),
    ) -> None:
        """Simulate the closed loop on a plant doing a task; report tracking, settling and stability metrics."""
        with common.run():
            from flexid.control.controller import Controller
            from flexid.plants.base import get_plant
            from flexid.validate import simulate_closed_loop

            common.check_output(out, [controller])
            ctrl = Controller.load(controller)
            p = _plant_params(plant_params, plant) if plant_params else get_plant(plant)
            res = simulate_closed_loop(ctrl, p, task, quantise=not no_quantise)
            common.emit(res, json_out=json_out, output=out)

    @app.command("validate-model")
    def validate_model_cmd(
        model: Path = typer.Argument(..., help="Model file (ARX / stepped-sine / series)."),
        data: Path = typer.Option(..., "--data", "-d", help="Recording with the validation experiment."),
        experiment: str = typer.Option(..., "--experiment", "-e", help="Experiment name."),
        input: Optional[str] = typer.Option(None, "-u", "--input",
                                            help="Input signal (default: the model's input name)."),
        output_signal: Optional[str] = typer.Option(None, "-y", "--output",
                                                    help="Output signal (default: the model's output name)."),
        detrend: Optional[str] = typer.Option(None, "--detrend",
                                              help="none | constant | linear: removed from the record's input and "
                                                   "output (default: what the model was fitted with)."),
        predict: Optional[int] = typer.Option(None, "--predict",
                                              help="k-step prediction horizon through the Kalman filter "
                                                   "(state-space models) [samples]."),
        max_lag: int = typer.Option(25, "--max-lag", help="Lags of the residual correlation tests [samples]."),
        residual_test_level: float = typer.Option(0.99, "--residual-test-level",
                                                  help="Confidence level of the residual whiteness and independence "
                                                       "tests [1]."),
        json_out: bool = typer.Option(False, "--json", help="Print the result as JSON."),
        out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write the result (.h5)."),
    ) -> None:
        """Simulate the model with the recorded input; simulation (and k-step prediction) fit, residual tests."""
        with common.run():
            from flexid.control.design import load_model
            from flexid.data import read
            from flexid.validate import validate_model

            common.check_output(out, [model, data])
            m = load_model(model)
            rec = read(data)
            if experiment not in rec.experiments:
                common.fail(f"--experiment: {data} has no experiment '{experiment}' "
                            f"(has: {', '.join(rec.experiments)})")
            res = validate_model(m, rec.experiments[experiment], recording=rec, input=input, output=output_signal,
                                 detrend=detrend, predict=predict,
                                 max_lag=max_lag, residual_test_level=residual_test_level)
            common.emit(res, json_out=json_out, output=out)
