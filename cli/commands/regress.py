"""``flexid regress``: staged regressor identification of nonlinear robot models (thesis 8.3, 9.4.1)."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from cli import common


def register(app: typer.Typer) -> None:
    @app.command("regress")
    def regress_cmd(
        job: Optional[Path] = typer.Argument(None, help="A TOML job file ([job], [[stage]] tables)."),
        template: Optional[str] = typer.Option(None, "--template", "-t",
                                               help="Write the built-in job of a plant: two-link-flexible-joint, "
                                                    "kuka-ir161, scara-s600 (or two-link, kuka, scara)."),
        data: Optional[Path] = typer.Option(None, "--data", "-d",
                                            help="Recording to bind the template to / to run the job on "
                                                 "(default: the job's [job] data, or the plant's embedded dataset)."),
        fs: Optional[float] = typer.Option(None, "--fs",
                                           help="With --template: use the experiments sampled at this rate [Hz] "
                                                "(default: the highest rate in the recording)."),
        derivative: Optional[str] = typer.Option(None, "--derivative",
                                                 help="With --template: every stage's derivative estimator, gear5, "
                                                      "central, filtered (cut-off 0.2 fs) or kalman (default: the "
                                                      "template's for the rate)."),
        json_out: bool = typer.Option(False, "--json", help="Print the result as JSON (docs/results.md)."),
        allow_model_code: bool = typer.Option(False, "--allow-model-code",
                                              help="Let the job's model = \"path/to/model.py:MODEL\" (relative to "
                                                   "the job file) or \"package.module:MODEL\" load a model of your "
                                                   "own (runs its code)."),
        validate_on: Optional[List[str]] = typer.Option(None, "--validate-on",
                                                        help="Held-out experiment(s) to score the final parameters on: "
                                                             "torque reconstructed from the measured motion against "
                                                             "the measured one, relative error in % (repeatable)."),
        out: Optional[Path] = typer.Option(None, "-o", "--out",
                                           help="Result file (.h5) when running a job; the job file (.toml) "
                                                "with --template (default: print it)."),
    ) -> None:
        """Run a staged regression job, or write a template job bound to a recording.

        A job names its model in [job]: a built-in one (model = "motor-stand"), or your own
        file, model = "my_axis.py:MODEL" (path relative to the job file; needs
        --allow-model-code). docs/methods.md has a worked example of a user's model.
        """
        with common.run():
            from flexid.data import read

            if template is not None:
                if job is not None:
                    common.fail("regress: give either a JOB file or --template, not both")
                from flexid.identify.regression.templates import template as make_template

                j = make_template(template, str(data) if data else None, fs=fs, derivative=derivative)
                text = j.to_toml()
                if out is None:
                    typer.echo(text, nl=False)
                else:
                    common.check_output(out, [data] if data else [])
                    from flexid.data.io import atomic_path

                    with atomic_path(out) as tmp:
                        Path(tmp).write_text(text)
                    typer.echo(f"written: {out}", err=json_out)
                return
            if job is None:
                common.fail("regress: give a JOB.toml file or --template NAME (see flexid regress --help)")
            if fs is not None or derivative is not None:
                common.fail(f"regress: --fs and --derivative go with --template; {job} names its own experiments "
                            f"and processing")
            from flexid.identify.regression import load_job, run_job

            j = load_job(job)
            j.check(allow_model_code=allow_model_code)  # before reading data: a model module is code from the job
            src = data or (Path(j.data) if j.data else None)
            if src is None:
                common.fail(f"regress: {job}: [job] names no data file; pass --data FILE.h5")
            common.check_output(out, [src, job])
            rec = read(src)
            import warnings

            from flexid.errors import FlexidWarning

            with warnings.catch_warnings():
                warnings.simplefilter("ignore", FlexidWarning)
                res = run_job(j, rec, allow_model_code=allow_model_code, validate_on=validate_on or None)
            common.emit(res, json_out=json_out, output=out)
