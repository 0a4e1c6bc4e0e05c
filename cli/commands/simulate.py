"""``flexid simulate PLANT --experiment KIND -o FILE.h5``."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from cli import common


def register(app: typer.Typer) -> None:
    @app.command("simulate")
    def simulate_cmd(
        plant: str = typer.Argument(..., help="Plant name (see `flexid plants`)."),
        experiment: List[str] = typer.Option(..., "--experiment", "-e", help="Experiment kind; repeat for several."),
        output: Path = typer.Option(..., "-o", "--out", help="Recording to write (.h5)."),
        seed: int = typer.Option(0, "--seed", help="Seed of the random generator."),
        duration: Optional[float] = typer.Option(None, "--duration", help="Duration [s] (default per kind)."),
        fs: Optional[float] = typer.Option(None, "--fs", help="Sample rate [Hz] (default: the seed's)."),
        pose: Optional[str] = typer.Option(None, "--pose", help="Link angles [rad], comma-separated."),
        frequency: Optional[float] = typer.Option(None, "--frequency", help="Sine frequency [Hz]."),
        noise_free: bool = typer.Option(False, "--noise-free", help="No sensor noise (quantisation stays)."),
        no_quantise: bool = typer.Option(False, "--no-quantise", help="Do not quantise the outputs."),
        json_out: bool = typer.Option(False, "--json", help="Print the inventory as JSON."),
    ) -> None:
        """Simulate experiments on a plant with its true parameters; writes /truth."""
        with common.run():
            from flexid.data import read, write
            from flexid.data.inventory import format_inventory, inventory
            from flexid.simulate import simulate

            common.check_output(output)
            rec = simulate(plant, experiment, seed=seed, duration=duration, fs=fs,
                           pose=common.parse_floats(pose, "--pose") if pose else None, frequency=frequency,
                           noise={} if noise_free else None, quantize=not no_quantise)
            write(rec, output)
            rec = read(output)
            if json_out:
                common.print_json(inventory(rec))
            else:
                typer.echo(format_inventory(rec))

    @app.command("plants")
    def plants_cmd(json_out: bool = typer.Option(False, "--json")) -> None:
        """List the simulated plants with their signals and parameters."""
        with common.run():
            from flexid.plants import get_plant, plant_names

            out = []
            for n in plant_names():
                p = get_plant(n)
                out.append({"name": n, "reference": p.reference, "coordinates": list(p.coordinates),
                            "inputs": list(p.inputs),
                            "signals": [{"name": s.name, "units": s.units, "role": s.role} for s in p.signal_specs()],
                            "params": {k: {"value": v, "units": u} for k, (v, u) in p.truth().items()}})
            if json_out:
                common.print_json({"plants": out})
            else:
                for d in out:
                    typer.echo(f"{d['name']}: {d['reference']}")
                    typer.echo("  signals: " + ", ".join(f"{s['name']} [{s['units']}]" for s in d["signals"]))
