"""``flexid frf``, ``flexid stepped-sine``, ``flexid tf-fit`` and ``flexid compare`` (thesis 3.3.2, fig. 6.3)."""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import List, Optional

import typer

from cli import common

# The options below are the fields of the library's options types, written out (building the
# command tree must not import flexid.identify): flexid.identify.stepped_sine.SteppedSineFrfOptions
# and FrfFitOptions, flexid.identify.broadband.BroadbandFrfOptions; tests/meta/test_option_surface.py
# checks names, defaults and help against them.
_SETTLE_TOL = 1e-4


def _frf_options(detrend_default):
    """The stepped-sine FRF options, on `flexid frf` and `flexid stepped-sine` alike (`flexid frf`
    leaves ``detrend`` at None: its default is the chosen method's)."""
    return dict(
        settle_periods=typer.Option(None, "--settle-periods",
                                    help="Periods to discard per segment (stepped sine; default: the segments "
                                         "table's settle_periods, else a convergence check)."),
        settle_tol=typer.Option(_SETTLE_TOL, "--settle-tol",
                                help="Relative deviation from the steady value [1] below which a block counts as "
                                     "settled (default check only)."),
        detrend=typer.Option(detrend_default, "--detrend",
                             help="linear, constant or none. Stepped sine: offset/drift terms fitted in every "
                                  "block next to the sines (default linear); broadband: trend removed from the "
                                  "record, per segment for Welch (default constant)."),
        distortion_limit=typer.Option(0.05, "--distortion-limit",
                                      help="Harmonic-to-fundamental ratio (stepped sine) or distortion-to-output "
                                           "ratio (periodic) above which a point is flagged as nonlinear [1]."),
        level=typer.Option(0.95, "--level", help="Confidence level of the FRF intervals (0-1)."),
    )


# the transfer-function fit options of fit_frf, on `flexid stepped-sine` and `flexid tf-fit` alike
def _fit_options():
    return dict(
        na=typer.Option(..., "--na", help="Denominator order."),
        nb=typer.Option(..., "--nb", help="Numerator order."),
        domain=typer.Option("z", "--domain", help="z (discrete) or s (continuous)."),
        dt=typer.Option(None, "--dt", help="Model sample time [s] (default 1/sample_rate)."),
        nk=typer.Option(0, "--nk", help="Delay [samples] (domain z)."),
        weighting=typer.Option("variance", "--weighting", help="none or variance."),
        freq_scale=typer.Option(None, "--freq-scale", help="Frequency scale of an s-domain fit [rad/s] "
                                                           "(default 2 pi times the highest frequency)."),
        no_refine=typer.Option(False, "--no-refine", help="Plain TLS (eq. 3.16), no SK/ML refinement."),
        sk_iterations=typer.Option(20, "--sk-iterations", help="Most Sanathanan-Koerner iterations before the "
                                                               "ML step."),
        band=typer.Option(None, "--band", help="Fit only in this band [Hz], as LOW,HIGH."),
        exclude_nonlinear=typer.Option(False, "--exclude-nonlinear",
                                       help="Leave out points flagged as dominated by nonlinearity."),
        den_factor=typer.Option(None, "--den-factor",
                                help="Known denominator factor, comma-separated (z: ascending powers of z^-1, e.g. "
                                     "1,-1 for a rigid-body pole at z = 1; s: descending powers of s); na is then "
                                     "the order of the rest."),
    )


def _band(band: Optional[str]) -> Optional[tuple]:
    """``--band LOW,HIGH`` as a tuple [Hz] (None when not given)."""
    bands = common.parse_floats(band, "--band") if band else None
    if bands is not None and len(bands) != 2:
        common.fail(f"--band: expected LOW,HIGH in Hz, got {band!r}")
    return tuple(bands) if bands else None


def _fit_kwargs(*, na, nb, nk, domain, dt, weighting, no_refine, sk_iterations, freq_scale, band, exclude_nonlinear,
                den_factor) -> dict:
    """The fit_frf keywords from the CLI values (band and den_factor parsed)."""
    return dict(na=na, nb=nb, nk=nk, domain=domain, dt=dt, weighting=weighting, refine=not no_refine,
                sk_iterations=sk_iterations, freq_scale=freq_scale, band=_band(band),
                exclude_nonlinear=exclude_nonlinear,
                den_factor=common.parse_floats(den_factor, "--den-factor") if den_factor else None)


_FIT_TYPES = {"na": int, "nb": int, "domain": str, "dt": Optional[float], "nk": int, "weighting": str,
              "freq_scale": Optional[float], "no_refine": bool, "sk_iterations": int, "band": Optional[str],
              "exclude_nonlinear": bool, "den_factor": Optional[str]}


def _with_fit_options(fn):
    """Give a command the fit options of :func:`_fit_options` (before its ``--json``); it gets them as ``**fit``."""
    params = [p for p in inspect.signature(fn).parameters.values() if p.kind is not p.VAR_KEYWORD]
    at = next(i for i, p in enumerate(params) if p.name == "json_out")
    opts = _fit_options()
    fit = [inspect.Parameter(k, inspect.Parameter.POSITIONAL_OR_KEYWORD, default=opts[k], annotation=t)
           for k, t in _FIT_TYPES.items()]
    fn.__signature__ = inspect.Signature(params[:at] + fit + params[at:])
    return fn


def _frf_kwargs(stepped: bool, *, settle_tol: float, **values) -> dict:
    """The keywords of the chosen FRF (stepped sine, or broadband with ``method``): the options given
    (None: the library's default), ``settle_tol`` only if it applies or was changed, so that an option
    of the other FRF reaches the library, which refuses it by name."""
    changed = stepped or settle_tol != _SETTLE_TOL
    return common.given(settle_tol=settle_tol if changed else None, **values)


def register(app: typer.Typer) -> None:
    @app.command("frf")
    def frf_cmd(
        file: Path = typer.Argument(..., help="Recording (.h5)."),
        experiment: List[str] = typer.Option(..., "--experiment", "-e",
                                             help="A stepped_sine experiment, several sine experiments (repeat), "
                                                  "or one broadband experiment (noise, sweep, multisine)."),
        input: str = typer.Option(..., "-u", "--input", help="Excitation signal."),
        output_signal: List[str] = typer.Option(..., "-y", "--output", help="Response signal; repeat for several."),
        method: Optional[str] = typer.Option(None, "--method",
                                             help="welch, lpm, periodic or stepped_sine. Default from the experiment: "
                                                  "stepped_sine for kinds stepped_sine/sine, periodic when it has the "
                                                  "attribute period_samples, else lpm."),
        settle_periods: Optional[int] = _frf_options(None)["settle_periods"],
        settle_tol: float = _frf_options(None)["settle_tol"],
        detrend: Optional[str] = _frf_options(None)["detrend"],
        distortion_limit: float = _frf_options(None)["distortion_limit"],
        level: float = _frf_options(None)["level"],
        band: Optional[str] = typer.Option(None, "--band", help="Broadband: keep lines in this band [Hz], as LOW,HIGH."),
        segment_length: Optional[int] = typer.Option(None, "--segment-length",
                                                     help="Welch: samples per segment (default: power of two <= N/8)."),
        window: Optional[str] = typer.Option(None, "--window", help="Welch: hann (default), hamming, blackman, "
                                                                    "boxcar, flattop, bartlett."),
        overlap: Optional[float] = typer.Option(None, "--overlap", help="Welch: segment overlap fraction "
                                                                        "(default 0.5)."),
        estimator: Optional[str] = typer.Option(None, "--estimator", help="Welch: H1 (default) or H2."),
        degree: Optional[int] = typer.Option(None, "--degree", help="LPM: local polynomial degree R (default 2)."),
        half_width: Optional[int] = typer.Option(None, "--half-width",
                                                 help="LPM: local window of 2n+1 lines, n (default R+2)."),
        period_samples: Optional[int] = typer.Option(None, "--period-samples",
                                                     help="Periodic: samples per period (default: the experiment "
                                                          "attribute period_samples)."),
        discard_periods: Optional[int] = typer.Option(None, "--discard-periods",
                                                      help="Periodic: leading periods left out (default: the "
                                                           "experiment attribute settle_periods, else 0)."),
        stream: bool = common.stream_option("stepped sine, or --method welch (LPM and periodic need the whole "
                                            "record)."),
        chunk_samples: Optional[int] = common.chunk_samples_option("Most samples per read"),
        json_out: bool = typer.Option(False, "--json", help="Print the result as JSON."),
        out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write the FRF result (.h5)."),
    ) -> None:
        """Measured frequency response (nonparametric FRF): stepped sine, Welch H1/H2, LPM or periodic."""
        with common.run():
            from flexid.identify.broadband import frf_method_for

            common.check_output(out, [file])
            if chunk_samples is not None and not stream:
                common.fail("--chunk-samples: only with --stream")
            if stream:
                from flexid.identify import streaming

                exps = None
                info = streaming.read_experiment_info(file, experiment[0])
            else:
                from flexid.data import read

                exps = common.select_experiments(read(file), experiment)
                info = exps[0]
            chosen = method if method is not None else frf_method_for(info)
            if stream and chosen not in ("stepped_sine", "welch"):
                why = "" if method else f" (the default for experiment '{info.name}')"
                common.fail(f"--stream: method {chosen}{why} needs the whole record in memory; give --method "
                            f"welch or drop --stream")
            stepped = chosen == "stepped_sine"
            opts = _frf_kwargs(stepped, settle_tol=settle_tol, settle_periods=settle_periods, detrend=detrend,
                               distortion_limit=distortion_limit, level=level, band=_band(band),
                               segment_length=segment_length, window=window, overlap=overlap, estimator=estimator,
                               degree=degree, half_width=half_width, period_samples=period_samples,
                               discard_periods=discard_periods, **({} if stepped else {"method": chosen}))
            outs = list(output_signal)
            if stream:
                fn = streaming.measure_frf_stream if stepped else streaming.measure_broadband_frf_stream
                res = fn(file, list(experiment), input=input, output=outs,
                         **common.given(chunk_samples=chunk_samples), **opts)
            elif stepped:
                from flexid.identify.stepped_sine import measure_frf

                res = measure_frf(exps, input=input, output=outs, **opts)
            else:
                from flexid.identify.broadband import measure_broadband_frf

                res = measure_broadband_frf(exps, input=input, output=outs, **opts)
            common.emit(res, json_out=json_out, output=out)

    @app.command("stepped-sine")
    @_with_fit_options
    def stepped_sine_cmd(
        file: Path = typer.Argument(..., help="Recording (.h5)."),
        experiment: List[str] = typer.Option(..., "--experiment", "-e",
                                             help="A stepped_sine experiment, or several sine experiments (repeat)."),
        input: str = typer.Option(..., "-u", "--input", help="Excitation signal."),
        output_signal: str = typer.Option(..., "-y", "--output", help="Response signal."),
        settle_periods: Optional[int] = _frf_options("linear")["settle_periods"],
        settle_tol: float = _frf_options("linear")["settle_tol"],
        detrend: str = _frf_options("linear")["detrend"],
        distortion_limit: float = _frf_options("linear")["distortion_limit"],
        level: float = _frf_options("linear")["level"],
        json_out: bool = typer.Option(False, "--json", help="Print the result as JSON."),
        out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write the model result (.h5)."),
        **fit,
    ) -> None:
        """FRF plus a TLS transfer-function fit with SK and maximum-likelihood refinement."""
        with common.run():
            from flexid.data import read
            from flexid.identify.stepped_sine import fit_stepped_sine

            common.check_output(out, [file])
            rec = read(file)
            res = fit_stepped_sine(common.select_experiments(rec, experiment), input=input, output=output_signal,
                                   settle_periods=settle_periods, settle_tol=settle_tol, detrend=detrend,
                                   distortion_limit=distortion_limit, level=level, **_fit_kwargs(**fit))
            common.emit(res, json_out=json_out, output=out)

    @app.command("tf-fit")
    @_with_fit_options
    def tf_fit_cmd(
        frf: Path = typer.Argument(..., help="FRF result file (.h5) from `flexid frf -o` (any method)."),
        name: Optional[str] = typer.Option(None, "--name", help="Result in the file (if it holds several)."),
        output_signal: Optional[str] = typer.Option(None, "-y", "--output", help="Output of a multi-output FRF."),
        json_out: bool = typer.Option(False, "--json", help="Print the result as JSON."),
        out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write the model result (.h5)."),
        **fit,
    ) -> None:
        """TLS transfer-function fit with SK and maximum-likelihood refinement on a saved FRF."""
        with common.run():
            from flexid.identify.stepped_sine import fit_frf
            from flexid.results import Result

            common.check_output(out, [frf])
            f = Result.load(frf, name)
            res = fit_frf(f, output=output_signal, **_fit_kwargs(**fit))
            common.emit(res, json_out=json_out, output=out)

    @app.command("compare")
    def compare_cmd(
        model: Path = typer.Argument(..., help="Model result file (.h5), e.g. from `flexid arx -o`."),
        frf: Path = typer.Option(..., "--frf", help="FRF result file (.h5) from `flexid frf -o`."),
        name: Optional[str] = typer.Option(None, "--name", help="Result in the model file (if it holds several)."),
        output_signal: Optional[str] = typer.Option(None, "-y", "--output", help="Output of a multi-output FRF."),
        min_quality_db: float = typer.Option(20.0, "--min-quality-db", "--min-quality",
                                             help="Least output SNR [dB] of compared points."),
        no_exclude_nonlinear: bool = typer.Option(False, "--no-exclude-nonlinear",
                                                  help="Compare also at points flagged as dominated by "
                                                       "nonlinearity."),
        band: Optional[str] = typer.Option(None, "--band", help="Compare only in this band [Hz], as LOW,HIGH."),
        json_out: bool = typer.Option(False, "--json", help="Print the result as JSON."),
        out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write the comparison (.h5)."),
    ) -> None:
        """Compare an LTI model with a measured FRF: dB/degree errors and the confidence-band check."""
        with common.run():
            from flexid.identify.stepped_sine import compare_model_frf
            from flexid.results import Result, list_results

            common.check_output(out, [model, frf])
            m = Result.load(model, name) if name or len(list_results(model)) == 1 else _first_model(model)
            f = Result.load(frf)
            res = compare_model_frf(m, f, output=output_signal, min_quality_db=min_quality_db,
                                    exclude_nonlinear=not no_exclude_nonlinear, band=_band(band))
            common.emit(res, json_out=json_out, output=out)


def _first_model(path: Path):
    from flexid.errors import DataFormatError
    from flexid.results import Result, list_results

    for n in list_results(path):
        r = Result.load(path, n)
        if r.model is not None:
            return r
    raise DataFormatError(f"{path}: holds no result with an LTI model")
