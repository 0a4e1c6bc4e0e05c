"""``flexid demo``: the whole chain on the embedded datasets, then the HTML report."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from cli import common


def register(app: typer.Typer) -> None:
    @app.command("demo")
    def demo_cmd(
        out: Optional[Path] = typer.Option(None, "-o", "--out", help="Output folder (default reports/_build/demo)."),
        json_out: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
        no_progress: bool = typer.Option(False, "--no-progress", help="No progress lines on stderr."),
    ) -> None:
        """Identify, design, validate and report on the embedded datasets (< 3 min; progress on stderr)."""
        with common.run():
            from flexid.demo import run_demo

            s = run_demo(out, progress=None if no_progress else (lambda m: typer.echo(f"  {m}", err=True)))
            if json_out:
                common.print_json({"report": str(s.report), "seconds": s.seconds, "unavailable": list(s.unavailable),
                                   "steps": [{"dataset": x.dataset, "name": x.name, "run": x.run, "status": x.status,
                                              "seconds": x.seconds, "headline": x.headline, "error": x.error}
                                             for x in s.steps]})
            else:
                typer.echo(s.text())
            if not s.ok:
                raise typer.Exit(1)
