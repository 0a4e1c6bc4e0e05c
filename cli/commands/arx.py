"""``flexid arx``: time-domain least-squares ARX identification (thesis 3.3.1, 6.3.2)."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from cli import common


def _given(ctx: typer.Context, name: str) -> bool:
    """Whether option ``name`` was given (on the command line or by the environment), not left at its default."""
    src = ctx.get_parameter_source(name)
    return src is not None and src.name not in ("DEFAULT", "DEFAULT_MAP")


def register(app: typer.Typer) -> None:
    @app.command("arx")
    def arx_cmd(
        ctx: typer.Context,
        file: Path = typer.Argument(..., help="A flexid HDF5 recording."),
        experiment: List[str] = typer.Option(..., "--experiment", "-e",
                                             help="Estimation experiment; repeat to stack several."),
        input: List[str] = typer.Option(..., "--input", "-u",
                                        help="Input signal name; repeat for several inputs (one B polynomial each)."),
        output: List[str] = typer.Option(..., "--output", "-y",
                                         help="Output signal name; repeat for several outputs (one MISO fit each)."),
        na: Optional[int] = typer.Option(None, "--na", help="Denominator order (required without --orders)."),
        nb: Optional[str] = typer.Option(None, "--nb",
                                         help="Numerator order (nb + 1 coefficients b0..b_nb; required without "
                                              "--orders); with several inputs one for all or a comma list, one per "
                                              "input, e.g. 3,2."),
        nk: str = typer.Option("1", "--nk", help="Input delay [samples]. With several inputs one for all or a comma "
                                                 "list, one per input, e.g. 1,2. With --orders also a range LO:HI, "
                                                 "e.g. 0:3."),
        orders: Optional[str] = typer.Option(
            None, "--orders", help="Order selection: fit na = n, nb = n - 1 for n in LO:HI (e.g. 1:8) and every --nk, "
                                   "print loss, AIC, BIC, FPE (and the validation fit with --validate-on) and a "
                                   "recommended order."),
        fixed_den: Optional[str] = typer.Option(None, "--fixed-den",
                                                help="Known denominator 1,a1,...,a_na (nan = estimate), e.g. 1,-2,1."),
        fixed_num: Optional[str] = typer.Option(None, "--fixed-num", help="Known numerator b0,...,b_nb (nan = estimate)."),
        prefilter: Optional[str] = typer.Option(None, "--prefilter",
                                                help="Butterworth low-pass ORDER:CUTOFF_HZ, e.g. 2:10 (library: a "
                                                     "Prefilter or (order, cutoff_hz)), applied to input and output "
                                                     "alike."),
        solver: str = typer.Option("qr", "--solver",
                                   help="qr | tls | iv (use iv under output noise; default qr, with --orders iv)."),
        validate_on: Optional[List[str]] = typer.Option(None, "--validate-on", help="Validation experiment(s)."),
        no_diagnostics: bool = typer.Option(False, "--no-diagnostics",
                                            help="Skip the residual tests, fits, Welch check and warnings."),
        iv_max_iter: int = typer.Option(50, "--iv-max-iter", help="SRIV iteration limit."),
        iv_tol: float = typer.Option(1e-7, "--iv-tol",
                                     help="SRIV convergence tolerance: relative change of the model's simulated "
                                          "output between iterations [1]."),
        max_lag: int = typer.Option(25, "--max-lag", help="Lags of the residual correlation tests [samples]."),
        coherence_min: float = typer.Option(0.9, "--coherence-min",
                                            help="Coherence above which the Welch FRF counts as reliable for the "
                                                 "model check [1]."),
        detrend: str = typer.Option("none", "--detrend",
                                    help="none | constant | linear: removed from input and output of every "
                                         "experiment before the fit (use constant on a record taken at an operating "
                                         "point)."),
        stream: bool = common.stream_option("least squares on one experiment (--detrend too), no prefilter, "
                                            "fixed coefficients, validation or diagnostics."),
        chunk_samples: Optional[int] = common.chunk_samples_option("Rows per chunk"),
        max_refinements: Optional[int] = typer.Option(None, "--max-refinements",
                                                      help="With --stream: most refinement passes over the file "
                                                           "(default 4; stops when the step is below 1e-13)."),
        scheduler: Optional[str] = typer.Option(None, "--scheduler",
                                                help="With --stream: address of a Dask scheduler "
                                                     "(tcp://host:8786); every chunk's sums are one task on its "
                                                     "workers, which read the file at the same path."),
        json_out: bool = typer.Option(False, "--json", help="Print the result as JSON (docs/results.md)."),
        out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write the model/result file (.h5)."),
    ) -> None:
        """Fit y(k) + a1 y(k-1) + ... = b0 u(k-nk) + ... and report parameters, modes, fits and checks.

        With --orders LO:HI, fit a grid of orders (and delays) instead and recommend one."""
        with common.run():
            import warnings

            from flexid.data import read
            from flexid.errors import FlexidWarning
            from flexid.identify.arx import fit_arx
            from flexid.signals.filters import parse_prefilter

            if orders is None and (na is None or nb is None):
                missing = " and ".join(o for o, v in (("--na", na), ("--nb", nb)) if v is None)
                common.fail(f"{missing}: required (or --orders LO:HI for an order selection)")
            if orders is not None and len(output) > 1:
                common.fail(f"--orders: one --output at a time (got {len(output)}); several --input share the "
                            f"orders of each grid point")
            if stream and (len(input) > 1 or len(output) > 1):
                common.fail(f"--stream: one --input and one --output only (got {len(input)} inputs, "
                            f"{len(output)} outputs); fit the multivariable model in memory (drop --stream)")
            ins = input[0] if len(input) == 1 else list(input)
            outs = output[0] if len(output) == 1 else list(output)
            nb_v = common.parse_per_input(nb, "--nb", len(input)) if nb is not None else None
            common.check_output(out, [file])
            for flag, v in (("--chunk-samples", chunk_samples), ("--max-refinements", max_refinements),
                            ("--scheduler", scheduler)):
                if v is not None and not stream:
                    common.fail(f"{flag}: only with --stream")
            if stream:
                from flexid.identify.streaming import fit_arx_stream

                if orders is not None:
                    common.fail("--stream: fits one order; an order selection (--orders) needs the in-memory fits "
                                "(drop --stream)")
                # fit_arx's options as given: the streamed fit takes the ones it can honour and refuses the
                # others with the reason (ArxStreamOptions.REFUSED, the one place); --no-diagnostics asks
                # for what the streamed fit does anyway
                mine = {"prefilter": lambda: parse_prefilter(prefilter),
                        "fixed_den": lambda: common.parse_floats(fixed_den, "--fixed-den"),
                        "fixed_num": lambda: common.parse_floats(fixed_num, "--fixed-num"),
                        "validate_on": lambda: list(validate_on), "solver": lambda: solver,
                        "detrend": lambda: detrend, "iv_max_iter": lambda: iv_max_iter, "iv_tol": lambda: iv_tol,
                        "max_lag": lambda: max_lag, "coherence_min": lambda: coherence_min}
                shared = {k: v() for k, v in mine.items() if _given(ctx, k)}
                if len(experiment) != 1:
                    common.fail(f"--stream: one experiment at a time, got {len(experiment)}")
                try:
                    nk_s = int(nk)
                except ValueError:
                    common.fail(f"--nk: expected an integer number of samples, got {nk!r}")
                res = fit_arx_stream(file, experiment[0], input=ins, output=outs, na=na, nb=nb_v, nk=nk_s,
                                     **shared, **common.given(chunk_samples=chunk_samples, scheduler=scheduler,
                                                              max_refinements=max_refinements))
                common.emit(res, json_out=json_out, output=out)
                return
            pf = parse_prefilter(prefilter) if prefilter else None
            rec = read(file)
            vals = list(validate_on) if validate_on else None
            if orders is not None:
                from flexid.identify.arx import select_arx_order

                if na is not None or nb is not None or fixed_den or fixed_num:
                    common.fail("--orders: give either --orders or --na/--nb (and --fixed-den/--fixed-num), not both")
                # one --solver for both: without it the order selection takes its own default (iv)
                res = select_arx_order(list(experiment), recording=rec, input=ins, output=outs, orders=orders,
                                       nk=nk, prefilter=pf, validate_on=vals, detrend=detrend,
                                       **({"solver": solver} if _given(ctx, "solver") else {}))
                common.emit(res, json_out=json_out, output=out)
                return
            if ":" in nk:
                common.fail(f"--nk: expected an integer number of samples, got {nk!r} (a range LO:HI needs --orders)")
            nk_int = common.parse_per_input(nk, "--nk", len(input))
            fden = common.parse_floats(fixed_den, "--fixed-den") if fixed_den else None
            fnum = common.parse_floats(fixed_num, "--fixed-num") if fixed_num else None
            with warnings.catch_warnings():
                # the warnings are part of the result (printed in the notes / JSON)
                warnings.simplefilter("ignore", FlexidWarning)
                res = fit_arx(list(experiment), recording=rec, input=ins, output=outs, na=na, nb=nb_v, nk=nk_int,
                              prefilter=pf, fixed_den=fden, fixed_num=fnum, solver=solver, validate_on=vals,
                              diagnostics=not no_diagnostics, iv_max_iter=iv_max_iter, iv_tol=iv_tol,
                              max_lag=max_lag, coherence_min=coherence_min, detrend=detrend)
            common.emit(res, json_out=json_out, output=out)
