"""The flexid command-line interface (typer). Thin: parse, call one library function, write."""
