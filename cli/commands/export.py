"""``flexid export``: a saved result as MATLAB .mat, JSON or CSV."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from cli import common

FORMATS = ("mat", "json", "csv")


def register(app: typer.Typer) -> None:
    @app.command("export")
    def export_cmd(
        result_file: Path = typer.Argument(..., help="A flexid result file (.h5)."),
        output: Path = typer.Option(..., "-o", "--out", help="File to write (.mat, .json or .csv)."),
        fmt: Optional[str] = typer.Option(None, "--format",
                                          help="mat | json | csv (default: from the suffix of -o)."),
        name: Optional[str] = typer.Option(None, "--name", help="The result to export, when the file holds several."),
        json_out: bool = typer.Option(False, "--json", help="Print what was written as one JSON object."),
    ) -> None:
        """Write a result for MATLAB (num/den in ascending z^-1, Ts, covariance, names), as JSON or as a CSV table."""
        with common.run():
            from flexid.results import load_result

            chosen = fmt or output.suffix.lower().lstrip(".")
            if chosen not in FORMATS:
                how = f"--format {fmt!r}" if fmt else f"-o {output}: suffix {output.suffix or '(none)'!r}"
                common.fail(f"{how}: expected one of {', '.join(FORMATS)}")
            common.check_output(output, [result_file])
            r = load_result(result_file, name)
            if chosen == "mat":
                r.to_mat(output)
            elif chosen == "csv":
                r.to_csv(output)
            else:
                from flexid.data.io import atomic_path

                with atomic_path(output, suffix=".json") as tmp:
                    tmp.write_text(r.to_json(arrays=True) + "\n", encoding="utf-8")
            if json_out:
                common.print_json({"written": str(output), "format": chosen, "result": r.name, "method": r.method})
            else:
                typer.echo(f"written: {output}")
