"""``flexid prep``: slice, detrend, resample and split experiments into a new recording."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from cli import common


def _range(text: Optional[str], option: str, cast: type) -> tuple | None:
    if text is None:
        return None
    parts = text.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        return tuple(cast(p) if p.strip() else None for p in parts)
    except ValueError:
        common.fail(f"{option}: expected START:STOP ({cast.__name__} values, either may be empty), got {text!r}")
        raise  # unreachable


def register(app: typer.Typer) -> None:
    @app.command("prep")
    def prep_cmd(
        file: Path = typer.Argument(..., help="A flexid HDF5 recording (read, never modified)."),
        output: Path = typer.Option(..., "-o", "--out", help="New recording to write (.h5); not the input."),
        experiments: Optional[List[str]] = typer.Option(None, "-e", "--experiment",
                                                        help="Experiment to process and keep (repeatable; default: all)."),
        samples: Optional[str] = typer.Option(None, "--samples", help="Keep samples START:STOP (0-based, STOP exclusive)."),
        time: Optional[str] = typer.Option(None, "--time", help="Keep times T0:T1 [s] (from the first sample)."),
        detrend: Optional[str] = typer.Option(None, "--detrend", help="none|constant|linear: remove a mean or a "
                                                                      "line; what is removed is stored."),
        detrend_signals: Optional[List[str]] = typer.Option(None, "--detrend-signal",
                                                            help="Signal to detrend (repeatable; default: all)."),
        sample_rate: Optional[float] = typer.Option(None, "--sample-rate", help="New sample rate [Hz] (anti-alias "
                                                                                "filtered; refused if it aliases the "
                                                                                "excited band)."),
        resample_method: Optional[str] = typer.Option(None, "--resample-method",
                                                      help="poly (scipy resample_poly) or decimate (integer factors)."),
        power_fraction: Optional[float] = typer.Option(None, "--power-fraction",
                                                       help="Share of the inputs' power that defines the excited "
                                                            "band (default 0.99)."),
        split_at: Optional[int] = typer.Option(None, "--split-at", help="Split into NAME_est and NAME_val at this "
                                                                        "sample."),
        split_fraction: Optional[float] = typer.Option(None, "--split-fraction",
                                                       help="Split with this share of the samples in the first part."),
        split_first: Optional[str] = typer.Option(None, "--split-first",
                                                  help="estimation (default) or validation: which part comes first."),
        json_out: bool = typer.Option(False, "--json", help="Print the inventory as JSON."),
    ) -> None:
        """Preprocess experiments into a NEW recording: slice, detrend, resample, split (in that order).

        Provenance (source experiment, time span, steps, removed trends, the excited band
        kept by a rate change) is stored in each experiment's attributes. For a joint fit
        on several experiments of the same kind, no merge is needed: name each with -e,
        e.g. `flexid arx rec.h5 -e run1 -e run2 --input u --output y --na 2 --nb 2`.
        """
        with common.run(), common.echo_warnings():
            from flexid.data import read
            from flexid.signals.prep import prepare

            common.check_output(output, [file])
            rec = read(file)
            out = prepare(rec, experiments=experiments or None, **common.given(
                samples=_range(samples, "--samples", int), time=_range(time, "--time", float), detrend=detrend,
                detrend_signals=detrend_signals or None, sample_rate=sample_rate, resample_method=resample_method,
                power_fraction=power_fraction, split_at=split_at, split_fraction=split_fraction,
                split_first=split_first))
            common.write_recording(out, output, json_out=json_out)
