"""``flexid batch JOB.toml``: run a batch identification job (local process pool or Dask)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from cli import common


def _progress_bar():
    """A rich progress bar on stderr: done / failed / cached / remaining and the ETA."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    console = Console(stderr=True)
    bar = Progress(TextColumn("[bold]{task.description}"), BarColumn(bar_width=20), MofNCompleteColumn(),
                   TextColumn("done {task.fields[done]} failed {task.fields[failed]} reused {task.fields[cached]} "
                              "left {task.fields[remaining]}"),
                   TextColumn("ETA"), TimeRemainingColumn(compact=True), console=console, transient=False)
    state = {"tid": None, "job": None}

    def update(p) -> None:
        if state["tid"] is None or state["job"] != p.job:  # one bar per job (a job of jobs runs several)
            if state["tid"] is not None:
                bar.stop_task(state["tid"])
            state["tid"] = bar.add_task(p.job or "batch", total=p.total, done=0, failed=0, cached=0,
                                        remaining=p.total)
            state["job"] = p.job
        bar.update(state["tid"], completed=p.done + p.failed + p.cached, done=p.done, failed=p.failed,
                   cached=p.cached, remaining=p.remaining)

    return bar, update


def register(app: typer.Typer) -> None:
    @app.command("batch")
    def batch_cmd(
        job: Path = typer.Argument(..., help="Job file (TOML): inputs, steps with options, output folder."),
        workers: Optional[int] = typer.Option(None, "--workers", "-j",
                                              help="Worker processes (default: the job's, else the CPU count; 0 = in-process)."),
        scheduler: Optional[str] = typer.Option(None, "--scheduler",
                                                help="Run on Dask: 'local' (a LocalCluster of --workers processes) or the ADDRESS of a running scheduler "
                                                     "(tcp://host:8786; its workers need flexid and the job's files at the same paths)."),
        force: bool = typer.Option(False, "--force", help="Recompute results that are already current, and write into an output folder another job owns (sharing it)."),
        no_report: bool = typer.Option(False, "--no-report", help="Do not build the job's HTML report."),
        no_progress: bool = typer.Option(False, "--no-progress", help="No progress bar."),
        json_out: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
        allow_model_code: bool = typer.Option(False, "--allow-model-code",
                                              help="Let regress jobs import model modules outside flexid (runs their code)."),
    ) -> None:
        """Run every step on every input; one result file per task, summary.csv (+ .parquet with pyarrow), exit 1 if any failed."""
        with common.run():
            from flexid.batch import load_job, run_job

            j = load_job(job)  # validated up front: errors name the line and key
            bar, update = (None, None) if no_progress else _progress_bar()
            if bar is not None:
                bar.start()
            try:
                summary = run_job(j, workers=workers, scheduler=scheduler, progress=update, force=force,
                                  report=not no_report, allow_model_code=allow_model_code)
            finally:
                if bar is not None:
                    bar.stop()
            if json_out:
                common.print_json(summary.to_dict())
            else:
                typer.echo(f"{summary.job}: {len(summary.records)} tasks, {summary.n_ok} computed, "
                           f"{summary.n_cached} reused, {summary.n_failed} failed ({summary.seconds:.1f} s)")
                for r in summary.records:
                    if r.status == "failed":
                        typer.echo(f"  failed {r.job}:{r.id}: {r.error}")
                for ch in summary.children or [summary]:
                    if ch.summary_csv is not None:
                        typer.echo(f"summary: {ch.summary_csv}" + (" (+ .parquet)" if ch.summary_parquet else ""))
                for p in summary.reports:
                    typer.echo(f"report: {p}")
                if summary.index is not None:
                    typer.echo(f"index: {summary.index}")
                for e in summary.report_errors:
                    typer.echo(f"report failed: {e}")
            if summary.exit_code:
                raise typer.Exit(summary.exit_code)
