"""Write docs/cli.md from the commands' own definitions (``python -m cli.gendocs > docs/cli.md``)."""

from __future__ import annotations

import inspect

import typer

from cli.main import app


def _walk(cmd, path: list[str]):
    yield path, cmd
    if getattr(cmd, "commands", None):  # a group (typer vendors its own click)
        for name in sorted(cmd.commands):
            yield from _walk(cmd.commands[name], path + [name])


def _param_row(p) -> str:
    if p.param_type_name == "argument":
        name = f"`{(p.metavar or p.name).upper()}`"
        kind = "argument" + (" (repeatable)" if p.nargs == -1 else "")
    else:
        name = ", ".join(f"`{o}`" for o in p.opts + p.secondary_opts)
        try:
            kind = str(p.display_type() or "option")
        except Exception:  # the vendored click API differs between typer versions
            kind = "option"
        if getattr(p, "multiple", False):
            kind += " (repeatable)"
    req = "required" if p.required else ("" if p.default in (None, False, ()) else f"default `{p.default}`")
    help_ = " ".join((getattr(p, "help", "") or "").split()).replace("|", "\\|")
    return f"| {name} | {kind} | {req} | {help_} |"


def render() -> str:
    root = typer.main.get_command(app)
    out = ["# flexid command reference", "",
           "Generated from the command definitions by `python -m cli.gendocs > docs/cli.md`. Every",
           "command prints one JSON object with `--json`, exits with code 2 and a one-line message on",
           "bad input (1 for a batch in which some inputs failed), and shows a traceback only with",
           "`flexid --debug ...`.", ""]
    for path, cmd in _walk(root, ["flexid"]):
        title = " ".join(path)
        out.append(f"## `{title}`")
        out.append("")
        doc = inspect.cleandoc(cmd.help or "") if cmd.help else ""
        if doc:
            out.append(doc)
            out.append("")
        if getattr(cmd, "commands", None):
            out.append("Commands: " + ", ".join(f"`{title} {c}`" for c in sorted(cmd.commands)))
            out.append("")
        params = [p for p in cmd.params if p.name not in ("help",)]
        if params:
            out.append("| parameter | kind | | meaning |")
            out.append("|---|---|---|---|")
            out += [_param_row(p) for p in params]
            out.append("")
    return "\n".join(out)


if __name__ == "__main__":
    print(render())
