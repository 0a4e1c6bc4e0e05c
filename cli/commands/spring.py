"""``flexid spring static|quasi-static|noise|stepped-sine|modal|compare`` (thesis 9.4.2, Farah 2.4)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import List, Optional

import typer

from cli import common

spring_app = typer.Typer(help="Joint spring constants from static, quasi-static, stepped-sine and modal data.",
                         no_args_is_help=True)


def _read_json(path: Path):
    from flexid.data.io import read_text
    from flexid.errors import DataFormatError

    try:
        return json.loads(read_text(path, "JSON table"))
    except json.JSONDecodeError as e:
        raise DataFormatError(f"{path}: not valid JSON ({e.msg} at line {e.lineno})") from None


def _known(text: Optional[str]) -> dict:
    from flexid.errors import OptionError

    out = {}
    for item in (text or "").replace(" ", "").split(","):
        if not item:
            continue
        k, sep, v = item.partition("=")
        try:
            out[k] = float(v)
        except ValueError:
            sep = ""
        if not sep:
            raise OptionError(f"--known: expected NAME=VALUE pairs separated by commas, got {item!r}")
    return out


@spring_app.command("static")
def static_cmd(
    file: Path = typer.Argument(..., help="Recording (.h5) with a static experiment (rows are load cases)."),
    experiment: Optional[str] = typer.Option(None, "--experiment", "-e", help="Static experiment (default: the only one)."),
    mass: Optional[float] = typer.Option(None, "--mass", help="Load mass [kg]: torques by the thesis' T_p2/T_p3 "
                                                             "(KUKA; needs pose1/pose2 signals and --l3)."),
    l2: float = typer.Option(0.9728, "--l2", help="Joint 2 to joint 3 [m]."),
    l3: Optional[float] = typer.Option(None, "--l3", help="Joint 3 to the load [m]."),
    json_out: bool = typer.Option(False, "--json", help="Print the result as JSON."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write the result (.h5)."),
) -> None:
    """K = -T/dq per joint from load cases with the motors clamped."""
    with common.run():
        import numpy as np

        from flexid.data import read
        from flexid.errors import NotFoundError, OptionError
        from flexid.identify.springs import fit_static_springs, kuka_load_torques

        common.check_output(out, [file])
        rec = read(file)
        if experiment is None:
            st = rec.select(kind="static")
            if len(st) != 1:
                raise NotFoundError(f"{file}: {len(st)} static experiments; name one with -e")
            exp = st[0]
        else:
            exp = rec.experiment(experiment)
        if mass is not None:
            if l3 is None:
                raise OptionError("spring static: --mass needs --l3 (joint 3 to the load, m)")
            poses = np.column_stack([exp["pose1"], exp["pose2"]])
            res = fit_static_springs(exp, torques=kuka_load_torques(mass, poses, l2=l2, l3=l3), torque_sign=-1.0)
        else:
            res = fit_static_springs(exp)
        common.emit(res, json_out=json_out, output=out)


@spring_app.command("quasi-static")
def quasi_static_cmd(
    file: Path = typer.Argument(..., help="Recording (.h5)."),
    experiment: List[str] = typer.Option([], "--experiment", "-e", help="Quasi-static experiment (repeat; default: all)."),
    plant: Optional[str] = typer.Option(None, "--plant", help="Take r, Im, Cm, Fm from this plant's parameters "
                                                             "(default: the recording's setup)."),
    known: Optional[str] = typer.Option(None, "--known", help="Overrides, e.g. 'Im2=0.0158,Fm2=0.67'."),
    axes: Optional[List[int]] = typer.Option(None, "--axes", help="Axis to fit (repeat; default: every axis with "
                                                                  "torque<i>, theta_m<i> and q_j<i>)."),
    cutoff_hz: float = typer.Option(5.0, "--cutoff-hz", "--cutoff", help="Zero-phase low-pass on every term [Hz]."),
    no_friction: bool = typer.Option(False, "--no-friction", help="Leave the motor friction out (thesis formula)."),
    min_speed: Optional[float] = typer.Option(None, "--min-speed",
                                              help="Motor speed [rad/s] below which samples are dropped with friction "
                                                   "(default: 2 % of the peak speed)."),
    all_axes: bool = typer.Option(False, "--all-axes",
                                  help="Also use the axes an experiment did not excite (its 'excited' attribute)."),
    json_out: bool = typer.Option(False, "--json", help="Print the result as JSON."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write the result (.h5)."),
) -> None:
    """dq_j = -(r/K)(dT - Im th_m'' - dT_f) by least squares over the record."""
    with common.run():
        import dataclasses

        from flexid.data import read
        from flexid.errors import OptionError
        from flexid.identify.springs import fit_quasi_static_springs
        from flexid.plants import get_plant

        common.check_output(out, [file])
        rec = read(file)
        exps = [rec.experiment(n) for n in experiment] if experiment else rec.select(kind="quasi_static")
        if not exps:
            raise OptionError(f"{file}: no quasi_static experiment; name one with -e")
        kn = {}
        name = plant or rec.setup
        if name:
            p = get_plant(name).params
            kn = {f.name: float(getattr(p, f.name)) for f in dataclasses.fields(p)
                  if isinstance(getattr(p, f.name), (int, float))}
        kn.update({k: v.value for k, v in rec.nominal.items()})
        kn.update(_known(known))
        res = fit_quasi_static_springs(exps, known=kn, axes=axes or None, cutoff_hz=cutoff_hz, friction=not no_friction,
                                       min_speed=min_speed, all_axes=all_axes)
        common.emit(res, json_out=json_out, output=out)


@spring_app.command("noise")
def noise_cmd(
    file: Path = typer.Argument(..., help="Recording (.h5) with band-limited noise experiments."),
    experiment: List[str] = typer.Option(..., "--experiment", "-e", help="Noise experiment (repeat)."),
    spring: List[str] = typer.Option(..., "--spring", help="Spring constant to estimate (repeat), e.g. Kj2."),
    fixed: Optional[str] = typer.Option(None, "--fixed", help="Known parameters, e.g. 'Im2=0.013,Cm2=0.006,Fm2=0.67'."),
    model: Optional[str] = typer.Option(None, "--model", help="Regressor model (default: the recording's setup)."),
    json_out: bool = typer.Option(False, "--json", help="Print the result as JSON."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write the result (.h5)."),
) -> None:
    """Spring constants from noise records through one stage of the regression pipeline (thesis 9.4.2)."""
    with common.run():
        from flexid.data import read
        from flexid.identify.springs import fit_noise_springs

        common.check_output(out, [file])
        rec = read(file)
        res = fit_noise_springs(rec, experiments=experiment, springs=spring, fixed=_known(fixed), model=model)
        common.emit(res, json_out=json_out, output=out)


def _measurements(table: Optional[Path], table_9_4: bool):
    from flexid.errors import OptionError
    from flexid.identify.springs import SpringFrequency, frequency_from_result, table_9_4_measurements
    from flexid.results import Result

    if table_9_4 == (table is not None):
        raise OptionError("spring stepped-sine: give --table FILE.json or --table-9-4 (exactly one)")
    if table_9_4:
        return table_9_4_measurements()
    rows = _read_json(table)
    if isinstance(rows, dict):
        rows = rows.get("measurements", rows)
    if not isinstance(rows, list):
        raise OptionError(f"{table}: expected a list of measurements (freq_hz, stderr_hz, kind, ...)")
    out = []
    for r in rows:
        if isinstance(r, dict) and "result" in r:
            r = dict(r)
            path = r.pop("result")
            out.append(frequency_from_result(Result.load(path, r.pop("name", None)), **r))
        else:
            out.append(SpringFrequency.from_dict(r))
    return out


@spring_app.command("stepped-sine")
def stepped_sine_cmd(
    plant: str = typer.Option(..., "--plant", help="Plant whose other parameters are known (e.g. kuka-ir161)."),
    table: Optional[Path] = typer.Option(None, "--table", help="JSON list of measurements: freq_hz, stderr_hz, kind, "
                                                               "input, output, clamped, index, formula, label; or "
                                                               "{'result': FILE.h5, 'kind': ...} from a stepped-sine fit."),
    table_9_4: bool = typer.Option(False, "--table-9-4", help="Use the thesis' Table 9.4."),
    param: List[str] = typer.Option(["Kj2", "Kj3"], "--param", help="Spring constant to fit (repeat)."),
    source: str = typer.Option("generic", "--source", help="generic (linearisation) or analytical (eq. 9.8-9.10)."),
    pose: Optional[str] = typer.Option(None, "--pose", help="Link angles [rad], e.g. '0.489,-0.489'."),
    json_out: bool = typer.Option(False, "--json", help="Print the result as JSON."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write the result (.h5)."),
) -> None:
    """Spring constants matching measured resonance / anti-resonance frequencies (NLS)."""
    with common.run():
        from flexid.identify.springs import fit_spring_frequencies
        from flexid.plants import get_plant

        common.check_output(out, [table] if table else [])
        meas = _measurements(table, table_9_4)
        res = fit_spring_frequencies(get_plant(plant), meas, params=param, source=source,
                                     pose=common.parse_floats(pose, "--pose") if pose else None)
        common.emit(res, json_out=json_out, output=out)
        _tables(res, json_out)


@spring_app.command("modal")
def modal_cmd(
    table: Optional[Path] = typer.Option(None, "--table", help="JSON {'frequencies': {q2_deg: [f1, f2]}, "
                                                               "'stderr_hz': ..., 'zeta': [z1, z2]}."),
    farah: bool = typer.Option(False, "--farah", help="Use Farah's Table 1 (and Table 2's K as reference)."),
    data: Optional[Path] = typer.Option(None, "--data", "-d", help="Recording with free-vibration (modal test) experiments."),
    experiment: List[str] = typer.Option([], "--experiment", "-e", help="Modal-test experiment of --data (repeat, "
                                                                        "one per pose)."),
    output: List[str] = typer.Option(["q1", "q2"], "-y", "--output",
                                     help="Signal of the free response; repeat for several."),
    plant: str = typer.Option("scara-s600", "--plant", help="Plant with link_mass_matrix(q2)."),
    reference_k: Optional[str] = typer.Option(None, "--reference-k", help="Published K to compare, e.g. '124743,12062'."),
    json_out: bool = typer.Option(False, "--json", help="Print the result as JSON."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write the result (.h5)."),
) -> None:
    """Diagonal joint stiffness from natural frequencies at several poses (Farah eq. 4), damping c = 2 zeta sqrt(K A)."""
    with common.run():
        from flexid.errors import OptionError
        from flexid.identify.springs import farah_table_1, fit_modal_springs
        from flexid.plants import get_plant

        common.check_output(out, [x for x in (table, data) if x])
        if sum((farah, table is not None, data is not None)) != 1:
            raise OptionError("spring modal: give exactly one of --table FILE.json, --farah or --data FILE.h5")
        p = get_plant(plant)
        if not hasattr(p, "link_mass_matrix"):
            raise OptionError(f"spring modal: plant '{plant}' has no link_mass_matrix(q2)")
        ref = common.parse_floats(reference_k, "--reference-k") if reference_k else None
        if data is not None:
            from flexid.data import read
            from flexid.identify.springs import fit_modal_springs_from_data

            rec = read(data)
            names = list(experiment) or [e.name for e in rec.select(kind="free") if e.name.startswith("modal")]
            if not names:
                raise OptionError(f"spring modal: {data} has no modal-test experiment; name them with -e "
                                  f"(has: {', '.join(rec.experiments)})")
            res = fit_modal_springs_from_data([rec.experiment(n) for n in names],
                                              output=list(output),
                                              mass_matrix=p.link_mass_matrix, reference_k=ref)
            common.emit(res, json_out=json_out, output=out)
            _tables(res, json_out)
            return
        if farah:
            freqs, zeta = farah_table_1()
            se = None
            ref = ref or [p.params.k1, p.params.k2]
        else:
            d = _read_json(table)
            if "frequencies" not in d:
                raise OptionError(f"{table}: needs a 'frequencies' object {{q2_deg: [f1, f2]}}")
            freqs = {float(k): v for k, v in d["frequencies"].items()}
            zeta, se = d.get("zeta"), d.get("stderr_hz")
            if isinstance(se, dict):
                se = {float(k): v for k, v in se.items()}
        res = fit_modal_springs(freqs, mass_matrix=p.link_mass_matrix, stderr_hz=se, zeta=zeta, reference_k=ref)
        common.emit(res, json_out=json_out, output=out)
        _tables(res, json_out)


@spring_app.command("compare")
def compare_cmd(
    results: List[Path] = typer.Argument(..., help="Spring result files (.h5)."),
    label: List[str] = typer.Option([], "--label", help="Column label per result (repeat, in order)."),
    table_9_5: bool = typer.Option(False, "--table-9-5", help="Add the thesis' Table 9.5 columns as reference."),
    level: float = typer.Option(0.95, "--level", help="Confidence level of the intervals and the test."),
    json_out: bool = typer.Option(False, "--json", help="Print the result as JSON."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write the comparison (.h5)."),
) -> None:
    """Cross-method table of spring constants (like Table 9.5) with intervals and a consistency verdict."""
    with common.run():
        from flexid.identify.springs import compare_springs
        from flexid.plants.kuka_ir161 import TABLE_9_5
        from flexid.results import Result

        common.check_output(out, results)
        rs = [Result.load(r) for r in results]
        ref = {f"thesis {k}": v for k, v in TABLE_9_5.items() if "Kj2" in v} if table_9_5 else None
        res = compare_springs(rs, labels=label or None, level=level, reference=ref)
        if not json_out:
            typer.echo(_comparison_text(res))
        common.emit(res, json_out=json_out, output=out)


def _comparison_text(res) -> str:
    t = res.tables["comparison"]
    lines = ["spring constants [N*m/rad] (value [ci low, ci high]):"]
    labels = res.settings["labels"]
    for row in t.rows:
        d = dict(zip(t.columns, row))
        cells = []
        for lab in labels:
            v = d.get(lab)
            cells.append(f"{lab}: " + ("-" if v is None else f"{v:.4g} [{_f(d[lab + '_ci_low'])}, "
                                                          f"{_f(d[lab + '_ci_high'])}]"))
        lines.append(f"  {d['parameter']}: " + "; ".join(cells) + f" -> {d['verdict']}")
    return "\n".join(lines)


def _tables(res, json_out: bool) -> None:
    if json_out:
        return
    for name, t in res.tables.items():
        typer.echo(f"table {name}:")
        typer.echo(t.to_pandas().to_string(index=False, float_format=lambda v: f"{v:.5g}"))


def _f(v) -> str:
    return "-" if v is None else f"{v:.4g}"


def register(app: typer.Typer) -> None:
    app.add_typer(spring_app, name="spring")
