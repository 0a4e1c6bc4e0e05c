"""What every command shares: error handling, JSON output, result writing.

Use :func:`run` around the body of a command::

    @app.command()
    def arx(...):
        with common.run():
            rec = read(file)
            res = fit_arx(...)
            common.emit(res, json_out=json_out, output=output)
"""

from __future__ import annotations

import contextlib
import json
import os
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Sequence

import typer

from flexid.errors import FlexidError


@dataclass
class _State:
    debug: bool = False


STATE = _State()

#: builtin exceptions raised by the libraries we call that mean "bad input", not a bug
_INPUT_ERRORS = (FlexidError, FileNotFoundError, IsADirectoryError, PermissionError)


def fail(message: str, code: int = 2) -> None:
    """Print ``flexid: error: message`` on stderr and exit with ``code``."""
    typer.echo(f"flexid: error: {message}", err=True)
    raise typer.Exit(code)


@contextlib.contextmanager
def run() -> Iterator[None]:
    """Map library errors to a one-line message and exit code 2 (traceback with --debug).

    The body runs in one :func:`flexid.data.io.read_scope`: every file the command reads
    is recorded, and no output may replace one of them (``OutputError``, exit 2).
    """
    from flexid.data.io import read_scope

    try:
        with read_scope():
            yield
    except typer.Exit:
        raise
    except _INPUT_ERRORS as e:
        if STATE.debug:
            traceback.print_exc()
        msg = str(e) if not isinstance(e, KeyError) or isinstance(e, FlexidError) else str(e.args[0])
        if isinstance(e, OSError) and e.filename:
            msg = f"{e.filename}: {e.strerror}"
        fail(msg.splitlines()[0] if msg else e.__class__.__name__)


def check_output(output: Path | None, inputs: Sequence[str | os.PathLike] = ()) -> None:
    """Refuse to write onto an input file, or into a folder that does not exist."""
    if output is None:
        return
    from flexid.data.io import declare_output

    declare_output(output)  # refused if already read; any later read of it is refused before work starts
    out = Path(output)
    for i in inputs:
        if out.exists() and Path(i).exists() and os.path.samefile(out, i):
            fail(f"-o {out}: is an input file; inputs are never modified")
    if not out.parent.exists() and str(out.parent) not in ("", "."):
        fail(f"-o {out}: folder '{out.parent}' does not exist")


def print_json(obj: Any) -> None:
    """Print one JSON object on stdout."""
    typer.echo(json.dumps(obj, indent=2, allow_nan=False, default=str))


def emit(result: Any, *, json_out: bool, output: Path | None = None, also: Sequence[Any] = ()) -> None:
    """Write ``result`` to ``output`` (if given), then print JSON or the readable summary."""
    if output is not None:
        result.save(output, also=also) if also else result.save(output)
    if json_out:
        print_json(result.to_dict())
    else:
        typer.echo(result.summary().text)
        if output is not None:
            typer.echo(f"written: {output}")


def given(**options: Any) -> dict[str, Any]:
    """The options the user gave (not None): the rest keep the library function's own defaults."""
    return {k: v for k, v in options.items() if v is not None}


def parse_per_input(text: str, option: str, n_inputs: int) -> int | list[int]:
    """``"3"`` -> 3 (shared by every input), ``"3,2"`` -> [3, 2] (one per input); an error naming the option."""
    try:
        vals = [int(x) for x in text.replace(" ", "").split(",")]
    except ValueError:
        fail(f"{option}: expected an integer, or a comma list of one integer per input, got {text!r}")
        raise  # unreachable
    if len(vals) == 1:
        return vals[0]
    if len(vals) != n_inputs:
        fail(f"{option}: {len(vals)} values {text!r} for {n_inputs} --input(s); give one for all or one per input")
    return vals


def parse_floats(text: str, option: str) -> list[float]:
    """``"1,-2,1"`` -> ``[1.0, -2.0, 1.0]`` with an error naming the option."""
    try:
        return [float(x) for x in text.replace(" ", "").split(",") if x != ""]
    except ValueError:
        fail(f"{option}: expected comma-separated numbers, got {text!r}")
        raise  # unreachable


def select_experiments(rec: Any, names: Sequence[str], kind: str | None = None) -> list:
    """The experiments named with ``-e`` or, when none is named, every one of ``kind``.

    Unknown names raise the data layer's error (it lists what exists); no experiment of
    ``kind`` raises a NotFoundError that lists the experiments.
    """
    from flexid.errors import NotFoundError

    if names:
        return [rec.experiment(n) for n in names]
    exps = rec.select(kind=kind) if kind is not None else []
    if not exps:
        raise NotFoundError(f"{rec.path}: no '{kind}' experiment (has: {', '.join(rec.experiments)}); name one with -e")
    return exps


@contextlib.contextmanager
def echo_warnings() -> Iterator[None]:
    """Print each :class:`~flexid.errors.FlexidWarning` raised in the block as one line
    ``flexid: warning: ...`` on stderr (instead of Python's two-line file:line format)."""
    import warnings

    from flexid.errors import FlexidWarning

    shown = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):  # noqa: ANN001 - the warnings hook
        if issubclass(category, FlexidWarning):
            typer.echo(f"flexid: warning: {' '.join(str(message).split())}", err=True)
        else:
            shown(message, category, filename, lineno, file, line)

    with warnings.catch_warnings():
        warnings.simplefilter("always", FlexidWarning)
        warnings.showwarning = show  # restored by catch_warnings on exit
        yield


def write_recording(rec: Any, output: Path, *, json_out: bool) -> None:
    """Write a recording, read it back (validated) and print its inventory, as JSON with ``json_out``."""
    from flexid.data import read, write
    from flexid.data.inventory import format_inventory, inventory

    write(rec, output)
    rec = read(output)
    if json_out:
        print_json(inventory(rec))
    else:
        typer.echo(format_inventory(rec))


def stream_option(what: str) -> Any:
    """``--stream`` (flexid.identify.streaming), one spelling on every command."""
    return typer.Option(False, "--stream", help=f"Read the record from the file in chunks (records larger than "
                                                f"memory): {what}")


def chunk_samples_option(chunk_help: str) -> Any:
    """``--chunk-samples``, the companion of :func:`stream_option`."""
    return typer.Option(None, "--chunk-samples", help=f"{chunk_help} with --stream (default 262144).")
