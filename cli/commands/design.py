"""``flexid design``: controller design from an identified model file (thesis 3.4-3.5, 4, 6.4, 8.4)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from cli import common


def register(app: typer.Typer) -> None:
    @app.command("design")
    def design_cmd(
        model: Path = typer.Argument(..., help="Model/result file: an ARX series (H1+H2) model, or a parameter "
                                               "(regression) result."),
        h2: Optional[Path] = typer.Argument(None, help="H2 (strain -> theta_m) model file when MODEL is H1."),
        method: str = typer.Option(..., "--method", "-m",
                                   help="Design method, e.g. pole-placement, lqr, decoupling, rigid-decoupling, mbc, "
                                        "rigid-ct, ff-pd (a name that is not registered is refused with the list)."),
        f_dominant: Optional[float] = typer.Option(None, "--f-dominant",
                                                   help="Replacing pole frequency [Hz] (linear)."),
        f_estimator: Optional[float] = typer.Option(None, "--f-estimator", help="Estimator bandwidth [Hz] (linear)."),
        tip: Optional[str] = typer.Option(None, "--tip", help="Static tip relation a_p1,a_p2 (eq. 6.6) [m, m/rad]."),
        tip_from: Optional[Path] = typer.Option(None, "--tip-from",
                                                help="Recording with strain, theta_m, y_tip to fit a_p1, a_p2."),
        experiment: Optional[str] = typer.Option(None, "--experiment", "-e", help="Experiment of --tip-from."),
        task: Optional[str] = typer.Option(None, "--task", help="Task for the decoupling gains (two-link-line)."),
        fill_defaults: Optional[str] = typer.Option(None, "--fill-defaults",
                                                    help="Parameters to take from the plant defaults, e.g. l1,l2."),
        friction: Optional[str] = typer.Option(None, "--friction",
                                               help="Motor Coulomb friction to compensate at 90 % (eq. 5.22/8.11), "
                                                    "linear methods: a level [N*m] or a friction result file "
                                                    "(.h5, e.g. flexid friction breakaway -o)."),
        desired_states: Optional[str] = typer.Option(None, "--desired-states",
                                                     help="Linear methods: inverse (stable inversion of the "
                                                          "identified model, default) or quasi-static (eq. 6.11-6.20)."),
        no_integral: bool = typer.Option(False, "--no-integral", help="No integral action near the target."),
        no_phasing: bool = typer.Option(False, "--no-phasing", help="No phasing out of the feedback."),
        t_r: Optional[float] = typer.Option(None, "--t-r", help="5 % response time [s] of the SCARA laws "
                                            "(mbc | rigid-ct | ff-pd; eq. 9-10)."),
        json_out: bool = typer.Option(False, "--json", help="Print the controller as JSON."),
        out: Path = typer.Option(..., "-o", "--out", help="Controller file to write (.h5)."),
    ) -> None:
        """Design a controller from an identified model and write the controller file."""
        with common.run():
            from flexid.control.design import design

            common.check_output(out, [model] + ([h2] if h2 else []))
            from flexid.control.registry import design_method, methods

            m = design_method(method)
            # flag -> (design option, value): each is checked against the method's own options
            given = {"--f-dominant": ("f_dominant", f_dominant), "--f-estimator": ("f_estimator", f_estimator),
                     "--tip": ("tip", tip), "--tip-from": ("tip", tip_from),
                     "--desired-states": ("desired_states", desired_states), "--friction": ("friction", friction),
                     "--t-r": ("t_r", t_r), "--task": ("task", task), "--fill-defaults": ("fill_defaults", fill_defaults),
                     "--no-integral": ("integral", False if no_integral else None),
                     "--no-phasing": ("phasing", False if no_phasing else None)}
            def takes(name: str, flag: str, opt: str) -> bool:
                dm = design_method(name)
                # --friction is a level or a friction result, the linear laws' option; the decoupling
                # laws' `friction` is a switch (compensate the identified Fm or not), not this value
                return opt in dm.options and (flag != "--friction" or dm.takes_h2)

            for flag, (opt, val) in given.items():
                if val is not None and not takes(method, flag, opt):
                    takers = [n for n in methods() if takes(n, flag, opt)]
                    common.fail(f"{flag}: only for --method {' or '.join(takers)}")
            if tip and tip_from:
                common.fail("--tip and --tip-from: give one of them")
            if "t_r" in m.options and t_r is None:
                common.fail(f"--t-r: method {method} needs the 5 % response time [s] (flexid scara compare "
                            "searches the shortest that settles)")
            opts: dict = {opt: val for opt, val in given.values() if val is not None}
            if tip:
                vals = common.parse_floats(tip, "--tip")
                if len(vals) != 2:
                    common.fail(f"--tip: expected two numbers a_p1,a_p2, got {tip!r}")
                opts["tip"] = (vals[0], vals[1])
            if tip_from:
                from flexid.control.linear import fit_tip_relation
                from flexid.data import read

                rec = read(tip_from)
                if experiment is None:
                    common.fail("--tip-from needs --experiment NAME")
                if experiment not in rec.experiments:
                    common.fail(f"--experiment: {tip_from} has no experiment '{experiment}' "
                                f"(has: {', '.join(rec.experiments)})")
                opts["tip"] = fit_tip_relation(rec.experiments[experiment])
            if friction is not None:
                try:
                    opts["friction"] = float(friction)
                except ValueError:
                    from flexid.results import load_result

                    fpath = Path(friction)
                    if not fpath.is_file():
                        common.fail(f"--friction: expected a level [N*m] or a friction result file, "
                                    f"got {friction!r} (no such file)")
                    opts["friction"] = load_result(fpath)
            if fill_defaults is not None:
                opts["fill_defaults"] = tuple(x for x in fill_defaults.replace(" ", "").split(",") if x)
            ctrl = design(str(model), method=method, h2=str(h2) if h2 else None, **opts)
            ctrl.save(out)
            if json_out:
                common.print_json(ctrl.to_dict())
            else:
                typer.echo(ctrl.summary().text)
                typer.echo(f"written: {out}")
