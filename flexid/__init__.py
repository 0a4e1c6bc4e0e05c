"""flexid: identification and control of flexible robots.

The package is laid out as the five steps a user goes through (see
``docs/``): data -> identify -> model -> design -> validate -> report.
The library never prints, never exits and never imports the CLI.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
