"""``flexid geometry circles`` (Farah sec. 2.3)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from cli import common

geometry_app = typer.Typer(help="Geometric identification (arm lengths from circles).", no_args_is_help=True)


@geometry_app.command("circles")
def circles_cmd(
    points: Optional[Path] = typer.Argument(None, help="JSON with points_q1, points_q2 [m] (and validation_points, "
                                                      "validation_q)."),
    simulate: bool = typer.Option(False, "--simulate", help="Simulate the tracker points instead (Farah's protocol)."),
    plant: str = typer.Option("scara-s600", "--plant", help="Plant for --simulate."),
    seed: int = typer.Option(0, "--seed", help="Noise seed for --simulate."),
    noise: float = typer.Option(15e-6, "--noise", help="Tracker noise std [m] for --simulate."),
    json_out: bool = typer.Option(False, "--json", help="Print the result as JSON."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write the result (.h5)."),
) -> None:
    """Plane and circle fits: centres, radii, L1 = |O1 O2|, L2, validation error."""
    with common.run():
        from flexid.errors import OptionError
        from flexid.identify.geometry import CircleMeasurements, fit_circles, simulated_circles

        common.check_output(out, [points] if points else [])
        if simulate == (points is not None):
            raise OptionError("geometry circles: give a points file or --simulate (exactly one)")
        if simulate:
            res = simulated_circles(plant=plant, seed=seed, noise_m=noise)
        else:
            res = fit_circles(CircleMeasurements.load(points))
        common.emit(res, json_out=json_out, output=out)


def register(app: typer.Typer) -> None:
    app.add_typer(geometry_app, name="geometry")
