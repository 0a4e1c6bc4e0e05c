"""``flexid datasets list|build``."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from cli import common


def register(app: typer.Typer) -> None:
    ds = typer.Typer(help="The embedded datasets (datasets/*.h5).", no_args_is_help=True)
    app.add_typer(ds, name="datasets")

    @ds.command("list")
    def list_cmd(json_out: bool = typer.Option(False, "--json")) -> None:
        """List the embedded datasets with their experiments."""
        with common.run():
            from flexid.simulate.datasets import list_datasets

            items = list_datasets()
            if json_out:
                common.print_json({"datasets": items})
                return
            for d in items:
                state = f"{d['size_bytes'] / 1e6:.2f} MB" if d["exists"] else "not built (flexid datasets build)"
                typer.echo(f"{d['name']:<16} {d['plant']:<26} {state}")
                typer.echo(f"    {d['description']}")
                for e in d.get("experiments", []):
                    typer.echo(f"    - {e['name']} [{e['kind']}] {e['n_samples']} samples")

    @ds.command("build")
    def build_cmd(
        names: Optional[List[str]] = typer.Argument(None, help="Datasets to build (default: all)."),
        folder: Optional[Path] = typer.Option(None, "-o", "--out", help="Output folder (default: datasets/)."),
        json_out: bool = typer.Option(False, "--json", help="Print the files written as JSON."),
    ) -> None:
        """Regenerate the embedded datasets by simulation with fixed seeds (progress on stderr)."""
        with common.run():
            from flexid.simulate.datasets import build_all

            paths = build_all(folder=folder, names=names or None,
                              progress=lambda m: typer.echo(f"  simulating {m}", err=True))
            if json_out:
                common.print_json({"written": [{"path": str(p), "size_bytes": p.stat().st_size} for p in paths]})
                return
            for p in paths:
                typer.echo(f"written: {p} ({p.stat().st_size / 1e6:.2f} MB)")
