"""docs/cli.md is generated from the commands and must be current (`make docs`)."""

from pathlib import Path

from cli.gendocs import render

DOC = Path(__file__).resolve().parents[2] / "docs" / "cli.md"


def test_cli_reference_is_current():
    assert DOC.exists(), "docs/cli.md is missing: run `make docs`"
    assert DOC.read_text().strip() == render().strip(), "docs/cli.md is stale: run `make docs`"
