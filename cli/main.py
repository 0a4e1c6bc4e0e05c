"""The ``flexid`` command: a typer app assembled from the modules in ``cli/commands``.

Each command module defines ``register(app: typer.Typer) -> None``. Commands are thin:
parse the options, call ONE library function, write the output. Errors from the
library (:class:`flexid.errors.FlexidError`) become a one-line message on stderr and
exit code 2; ``--debug`` shows the traceback instead.

Two rules hold on every command, set here once for the whole tree (:func:`_harden`):
help text is plain (no rich markup, so ``[samples]`` and ``[[stage]]`` show as written),
and an option that takes one value given twice is a usage error instead of "the last one
wins".
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
from collections import Counter
from typing import Any, Optional

import typer
from typer.core import TyperCommand

try:  # typer >= 0.20 vendors click as typer._click; its exceptions are not click's
    from typer._click.exceptions import NoSuchOption
except ImportError:  # pragma: no cover - older typer on the real click
    from click.exceptions import NoSuchOption

from cli import common


class StrictCommand(TyperCommand):
    """A command that refuses a non-repeatable option given more than once."""

    def parse_args(self, ctx: Any, args: list[str]) -> list[str]:
        if not ctx.resilient_parsing:  # not during shell completion
            try:
                _, _, order = self.make_parser(ctx).parse_args(args=list(args))
            except NoSuchOption as e:
                _refuse_renamed(self, ctx, e)
                raise
            seen = Counter(id(p) for p in order)
            for p in self.get_params(ctx):
                if p.param_type_name == "option" and not p.multiple and seen[id(p)] > 1:
                    names = "/".join(p.opts + p.secondary_opts)
                    ctx.fail(f"option {names} given {seen[id(p)]} times; it takes one value")
        return super().parse_args(ctx, args)


def _refuse_renamed(cmd: Any, ctx: Any, e: Any) -> None:
    """An option renamed because its name meant two concepts (:data:`flexid.errors.RENAMED_OPTIONS`,
    ``--level`` of the residual tests is ``--residual-test-level``) is refused naming its new flag."""
    from flexid.errors import renamed_option

    flags = {o for p in cmd.get_params(ctx) if p.param_type_name == "option" for o in p.opts + p.secondary_opts}
    new = renamed_option(e.option_name.lstrip("-").replace("-", "_"),
                         [f.lstrip("-").replace("-", "_") for f in flags if f.startswith("--")])
    if new is not None:
        raise NoSuchOption(e.option_name, message=f"No such option: {e.option_name}; did you mean "
                                                  f"--{new.replace('_', '-')}?", ctx=ctx) from None


def _show_version(value: bool) -> None:
    if value:
        from flexid import __version__

        typer.echo(__version__)
        raise typer.Exit(0)


app = typer.Typer(
    name="flexid",
    help="Identify models of flexible robots from experiments, design controllers, validate them.",
    no_args_is_help=True,
    add_completion=True,
    rich_markup_mode=None,
    pretty_exceptions_enable=False,
)


@app.callback()
def _root(
    debug: bool = typer.Option(False, "--debug", help="Show full tracebacks on errors."),
    version: Optional[bool] = typer.Option(None, "--version", help="Print the flexid version and exit.",
                                           is_eager=True, callback=_show_version),
) -> None:
    """flexid: identification and control of flexible robots."""
    common.STATE.debug = debug


def _harden(t: typer.Typer) -> None:
    """Plain help and :class:`StrictCommand` on every command of ``t`` and its groups."""
    t.rich_markup_mode = None
    for info in t.registered_commands:
        if info.cls in (None, TyperCommand):
            info.cls = StrictCommand
    for g in t.registered_groups:
        if g.typer_instance is not None:
            _harden(g.typer_instance)


def _load_commands() -> None:
    import cli.commands as pkg

    for mod in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda m: m.name):
        if mod.name.startswith("_"):
            continue
        module = importlib.import_module(f"cli.commands.{mod.name}")
        module.register(app)
    _harden(app)


_load_commands()


def main() -> None:
    """Console-script entry point."""
    if "--debug" in sys.argv[1:]:
        common.STATE.debug = True
    try:  # typer >= 0.20 vendors click as typer._click; its exceptions are not click's
        from typer._click import exceptions as click_exc
    except ImportError:  # pragma: no cover - older typer on the real click
        from click import exceptions as click_exc

    try:
        rv = app(standalone_mode=False, prog_name="flexid")
    except click_exc.NoArgsIsHelpError as e:
        typer.echo(e.ctx.get_help() if e.ctx is not None else str(e))
        sys.exit(2)
    except click_exc.UsageError as e:  # a missing option, "--na two", an unreadable FILE argument
        msg = " ".join(e.format_message().split())
        cmd = e.ctx.command_path if e.ctx is not None else "flexid"
        typer.echo(f"flexid: error: {cmd}: {msg}", err=True)
        sys.exit(2)
    except getattr(click_exc, "Abort", typer.Abort):  # typer 0.29 keeps Abort outside typer._click.exceptions
        typer.echo("flexid: aborted", err=True)
        sys.exit(1)
    except click_exc.ClickException as e:
        typer.echo(f"flexid: error: {' '.join(e.format_message().split())}", err=True)
        sys.exit(e.exit_code)
    sys.exit(rv if isinstance(rv, int) else 0)


if __name__ == "__main__":  # pragma: no cover
    main()
