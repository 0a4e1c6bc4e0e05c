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
        files: List[Path] = typer.Argument(..., help="Text tables (CSV, tab or whitespace separated) or MATLAB .mat "
                                                     "files (v5 or v7.3), one experiment each."),
        output: Path = typer.Option(..., "-o", "--out", help="Recording to write (.h5)."),
        maps: List[str] = typer.Option(..., "--map",
                                       help="COLUMN=SIGNAL[:UNITS[:SCALE[:OFFSET]]][:role=input|output]"
                                            "[:quantity=NAME], e.g. theta=theta_m:rad:2*pi/4096:role=output; "
                                            "a MATLAB matrix column as theta=data[:,2]:rad (0-based)."),
        kind: Optional[str] = typer.Option(None, "--kind", help="Experiment kind (docs/data-format.md); not given: "
                                                                "'random', with a warning."),
        sample_rate: Optional[float] = typer.Option(None, "--sample-rate", help="Sample rate [Hz]."),
        time_column: Optional[str] = typer.Option(None, "--time-column",
                                                  help="Column of times [s] (must be uniform), e.g. t or data[:,0]."),
        rows: Optional[str] = typer.Option(None, "--rows", help="Data rows START:STOP to keep (0-based, STOP "
                                                                "exclusive, either may be empty)."),
        names: Optional[List[str]] = typer.Option(None, "--name", help="Experiment name per file (default: file name)."),
        delimiter: Optional[str] = typer.Option(None, "--delimiter", help="',', 'tab' or 'whitespace' (default: detect)."),
        columns: Optional[str] = typer.Option(None, "--columns", help="Comma-separated column names overriding the header."),
        setup: Optional[str] = typer.Option(None, "--setup", help="Setup name stored in the file."),
        description: Optional[str] = typer.Option(None, "--description"),
        role_inputs: Optional[str] = typer.Option(None, "--inputs", help="Comma-separated signals that are inputs "
                                                                         "(the other mapped signals: outputs)."),
        json_out: bool = typer.Option(False, "--json", help="Print the inventory as JSON."),
    ) -> None:
        """Turn text tables or MATLAB files into a validated flexid recording.

        A column found in only some of the files becomes a signal of those files'
        experiments only; a .mat file's scalars (J, B, ...) are kept as experiment
        attributes mat.J, mat.B. docs/data-format.md ("Importing recordings") gives the
        one command for each of the four public recordings, e.g. the HSM150 motor:
        `flexid import idf_neg_0.04_2.mat -o hsm.h5 --kind step --time-column 'data[:,0]'
        --map 'torque=data[:,4]:N*m:role=input' --map 'theta=data[:,2]:rad:role=output'`.
        """
        with common.run(), common.echo_warnings():
            from flexid.data import import_files, parse_column_map, parse_rows

            common.check_output(output, files)
            cmaps = [parse_column_map(m) for m in maps]
            rec = import_files(files, columns=cmaps, kind=kind, sample_rate=sample_rate, time_column=time_column,
                               experiment_names=names or None, delimiter=delimiter,
                               names=[c.strip() for c in columns.split(",")] if columns else None,
                               setup=setup, description=description,
                               rows=parse_rows(rows) if rows is not None else None,
                               inputs=[s.strip() for s in role_inputs.split(",")] if role_inputs else None)
            common.write_recording(rec, output, json_out=json_out)
