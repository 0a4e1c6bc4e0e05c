"""The ``flexid`` command: a typer app assembled from the modules in ``cli/commands``.

Each command module defines ``register(app: typer.Typer) -> None``. Commands are thin:
parse the options, call ONE library function, write the output. Errors from the
library (:class:`flexid.errors.FlexidError`) become a one-line message on stderr and
exit code 2; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys

import typer

from cli import common

app = typer.Typer(
    name="flexid",
    help="Identify models of flexible robots from experiments, design controllers, validate them.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@app.callback()
def _root(
    debug: bool = typer.Option(False, "--debug", help="Show full tracebacks on errors."),
    version: bool = typer.Option(False, "--version", help="Print the flexid version and exit.", is_eager=True),
) -> None:
    """flexid: identification and control of flexible robots."""
    common.STATE.debug = debug
    if version:
        from flexid import __version__

        typer.echo(__version__)
        raise typer.Exit(0)


def _load_commands() -> None:
    import cli.commands as pkg

    for mod in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda m: m.name):
        if mod.name.startswith("_"):
            continue
        module = importlib.import_module(f"cli.commands.{mod.name}")
        module.register(app)


_load_commands()


def main() -> None:
    """Console-script entry point."""
    if "--debug" in sys.argv[1:]:
        common.STATE.debug = True
    try:
        app(standalone_mode=True)
    except SystemExit:
        raise


if __name__ == "__main__":  # pragma: no cover
    main()
