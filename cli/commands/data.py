"""``flexid inspect`` and ``flexid import``."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from cli import common


def register(app: typer.Typer) -> None:
    @app.command("inspect")
    def inspect_cmd(
        file: Path = typer.Argument(..., help="A flexid HDF5 recording."),
        json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
    ) -> None:
        """List experiments, kinds, signals with units, lengths and sample rates (validates the file)."""
        with common.run():
            from flexid.data import read
            from flexid.data.inventory import format_inventory, inventory

            rec = read(file, samples=False)  # attributes and shapes; samples checked in chunks, not kept
            if json_out:
                common.print_json(inventory(rec))
            else:
                typer.echo(format_inventory(rec))

    @app.command("import")
    def import_cmd(
        files: List[Path] = typer.Argument(..., help="CSV or whitespace/tab separated text files, one experiment each."),
        output: Path = typer.Option(..., "-o", "--out", help="Recording to write (.h5)."),
        maps: List[str] = typer.Option(..., "--map",
                                       help="COLUMN=SIGNAL[:UNITS[:SCALE[:OFFSET]]], e.g. theta=theta_m:rad:2*pi/4096"),
        kind: str = typer.Option("random", "--kind", help="Experiment kind (docs/data-format.md)."),
        sample_rate: Optional[float] = typer.Option(None, "--sample-rate", help="Sample rate [Hz]."),
        time_column: Optional[str] = typer.Option(None, "--time-column", help="Column of times [s] (must be uniform)."),
        names: Optional[List[str]] = typer.Option(None, "--name", help="Experiment name per file (default: file name)."),
        delimiter: Optional[str] = typer.Option(None, "--delimiter", help="',', 'tab' or 'whitespace' (default: detect)."),
        columns: Optional[str] = typer.Option(None, "--columns", help="Comma-separated column names overriding the header."),
        setup: Optional[str] = typer.Option(None, "--setup", help="Setup name stored in the file."),
        description: Optional[str] = typer.Option(None, "--description"),
        role_inputs: Optional[str] = typer.Option(None, "--inputs", help="Comma-separated signals that are inputs."),
        json_out: bool = typer.Option(False, "--json", help="Print the inventory as JSON."),
    ) -> None:
        """Turn text data into a validated flexid recording."""
        with common.run():
            from dataclasses import replace

            from flexid.data import import_text, parse_column_map, write
            from flexid.data.inventory import format_inventory, inventory

            common.check_output(output, files)
            cmaps = [parse_column_map(m) for m in maps]
            if role_inputs:
                ins = {s.strip() for s in role_inputs.split(",")}
                cmaps = [replace(c, role="input" if c.signal in ins else "output") for c in cmaps]
            rec = import_text(files, columns=cmaps, kind=kind, sample_rate=sample_rate, time_column=time_column,
                              experiment_names=names or None, delimiter=delimiter,
                              names=[c.strip() for c in columns.split(",")] if columns else None,
                              setup=setup, description=description)
            write(rec, output)
            from flexid.data import read

            rec = read(output)
            if json_out:
                common.print_json(inventory(rec))
            else:
                typer.echo(format_inventory(rec))
