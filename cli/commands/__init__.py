"""Command modules; each defines ``register(app)``. Discovered by :mod:`cli.main`."""
