"""``flexid report RESULT... -o report.html``: one self-contained HTML report."""

from __future__ import annotations

from pathlib import Path
from typing import List

import typer

from cli import common


def register(app: typer.Typer) -> None:
    @app.command("report")
    def report_cmd(
        results: List[Path] = typer.Argument(..., help="Result files (.h5) from flexid commands or batch jobs."),
        out: Path = typer.Option(..., "-o", "--out", help="HTML file to write."),
        title: str = typer.Option("flexid report", "--title", help="Report title."),
        description: str = typer.Option("", "--description", help="A paragraph under the title."),
        json_out: bool = typer.Option(False, "--json", help="Print the report's path and its inputs as JSON."),
    ) -> None:
        """Render results (never recomputed) with Bode plots, fits, residual tests, tables and provenance."""
        with common.run():
            from flexid.report import write_report

            common.check_output(out, results)
            p = write_report(list(results), out, title=title, description=description)
            if json_out:
                common.print_json({"report": str(p), "size_bytes": p.stat().st_size,
                                   "results": [str(r) for r in results]})
            else:
                typer.echo(f"report: {p}")
