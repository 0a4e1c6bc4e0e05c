"""One option surface per pipeline: every library option is reachable under the same name
from the CLI and from a batch step, and a misspelled option is refused on all three
(python-control's ``kwargs_test.py`` is the model). Issue 14, for the pipelines that have
all three entry points: ARX, the measured FRF (stepped sine and broadband), the stepped-sine fit
and the transfer-function fit of a saved FRF.
"""

from __future__ import annotations

import inspect

import pytest
from typer.main import get_command

from cli.main import app
from flexid.batch.steps import STEPS, check_options

#: (library function, CLI command, batch step, library options with another CLI spelling,
#:  library options the CLI sets itself)
CASES = {
    "arx": ("flexid.identify.arx:fit_arx", "arx", "arx", {"input": "--input", "output": "--output",
                                                               "diagnostics": "--no-diagnostics"},
            {"recording", "validate_on_recording", "name"}),
    "frf": ("flexid.identify.stepped_sine:measure_frf", "frf", "frf", {"input": "--input", "output": "--output"},
            set()),
    "tf_fit": ("flexid.identify.stepped_sine:fit_frf", "tf-fit", "frf.fit",
               {"output": "--output", "refine": "--no-refine"}, set()),
    "broadband_frf": ("flexid.identify.broadband:measure_broadband_frf", "frf", "broadband_frf",
                      {"input": "--input", "output": "--output"}, set()),
    "stepped_sine": ("flexid.identify.stepped_sine:fit_stepped_sine", "stepped-sine", "stepped_sine",
                     {"input": "--input", "output": "--output", "refine": "--no-refine"}, set()),
    "compare": ("flexid.identify.stepped_sine:compare_model_frf", "compare", "compare",
                {"exclude_nonlinear": "--no-exclude-nonlinear"}, set()),
    "validate_model": ("flexid.validate.model:validate_model", "validate-model", "validate.model", {},
                       {"recording"}),
}


def _func(ref: str):
    import importlib

    mod, fn = ref.split(":")
    return getattr(importlib.import_module(mod), fn)


def _library_options(fn) -> list[str]:
    return [p.name for p in inspect.signature(fn).parameters.values() if p.kind is p.KEYWORD_ONLY]


def _cli_options(command: str) -> set[str]:
    cmd = get_command(app).commands[command]
    return {o for p in cmd.params if p.param_type_name == "option" for o in p.opts + p.secondary_opts}


@pytest.mark.parametrize("name", sorted(CASES))
def test_every_library_option_is_on_the_cli_and_the_batch_step(name):
    _check_surface(*CASES[name])


def _check_surface(ref, command, step, spelled, cli_only):
    fn = _func(ref)
    opts = [o for o in _library_options(fn) if o not in cli_only]
    on_cli = _cli_options(command)
    missing_cli = [o for o in opts if spelled.get(o, "--" + o.replace("_", "-")) not in on_cli]
    assert not missing_cli, f"flexid {command} lacks options of {fn.__name__}: {missing_cli}"
    in_step = set(STEPS[step].signature_params())
    missing_step = [o for o in opts if o not in in_step]
    assert not missing_step, f"batch step {step!r} refuses options of {fn.__name__}: {missing_step}"


@pytest.mark.parametrize("name", sorted(CASES))
def test_a_misspelled_option_is_refused_on_all_three(name):
    from typer.testing import CliRunner

    from flexid.errors import OptionError

    ref, command, step, _, _ = CASES[name]
    fn = _func(ref)
    with pytest.raises(OptionError, match="unknown option|no option|unexpected"):
        fn([], input="u", output="y", outputs=["y"], na=1, nb=1, settle_periodz=3)
    res = check_options(step, {"settle_periodz": 3})
    assert res is not None and "settle_periodz" in res[1] and "options of" in res[1]
    out = CliRunner().invoke(app, [command, "x.h5", "--settle-periodz", "3"])
    assert out.exit_code == 2 and "No such option: --settle-periodz" in out.output


def test_stepped_sine_step_takes_den_factor_and_band():
    """The batch step refused both, which `flexid stepped-sine` accepts (issue 14)."""
    assert check_options("stepped_sine", {"input": "torque", "output": "theta_m", "na": 2, "nb": 3, "nk": 1,
                                          "den_factor": [1, -2, 1], "band": [1.0, 10.0], "detrend": "constant"}) is None


#: friction (issue 15): (library function, ``flexid friction`` subcommand, batch step);
#: each has an options type, which gives the CLI spelling (``--no-refine``: cli_spelling)
FRICTION = {
    "rundown": ("flexid.identify.friction:fit_rundown", "rundown", "friction.rundown"),
    "breakaway": ("flexid.identify.friction:fit_breakaway", "breakaway", "friction.breakaway"),
    "map": ("flexid.identify.friction:fit_friction_map", "map", "friction.map"),
}


def _spelled(fn) -> dict[str, str]:
    """Library option -> CLI flag, from the function's options type."""
    import dataclasses

    from flexid.identify.options import cli_spelling

    return {f.name: cli_spelling(f)[1] for f in dataclasses.fields(fn.options_type)}


@pytest.mark.parametrize("name", sorted(FRICTION))
def test_friction_options_are_on_the_cli_and_the_batch_step(name):
    ref, command, step = FRICTION[name]
    fn = _func(ref)
    spelled = _spelled(fn)
    cmd = get_command(app).commands["friction"].commands[command]
    on_cli = {o for p in cmd.params if p.param_type_name == "option" for o in p.opts + p.secondary_opts}
    opts = _library_options(fn)
    missing_cli = [o for o in opts if spelled.get(o, "--" + o.replace("_", "-")) not in on_cli]
    assert not missing_cli, f"flexid friction {command} lacks options of {fn.__name__}: {missing_cli}"
    in_step = set(STEPS[step].signature_params())
    assert not [o for o in opts if o not in in_step]
    res = check_options(step, {"settle_periodz": 3})
    assert res is not None and "settle_periodz" in res[1]


#: subspace (issue 17): multivariable, its signal options take one name or a list (``input`` /
#: ``output`` as in fit_arx, repeated ``--input`` / ``--output``) and the misspelled-option probe names them
SS = ("flexid.identify.subspace:fit_subspace", "ss", "ss", {"input": "--input", "output": "--output"},
      {"recording", "name"})


def test_subspace_options_are_on_the_cli_and_the_batch_step():
    ref, command, step, spelled, cli_only = SS
    fn = _func(ref)
    opts = [o for o in _library_options(fn) if o not in cli_only]
    on_cli = _cli_options(command)
    assert not [o for o in opts if spelled.get(o, "--" + o.replace("_", "-")) not in on_cli]
    in_step = set(STEPS[step].signature_params())
    assert not [o for o in opts if o not in in_step]


def test_subspace_misspelled_option_is_refused_on_all_three():
    from typer.testing import CliRunner

    from flexid.errors import OptionError

    ref, command, step, _, _ = SS
    with pytest.raises(OptionError, match="unknown option"):
        _func(ref)([], input=["u"], output=["y"], settle_periodz=3)
    res = check_options(step, {"settle_periodz": 3})
    assert res is not None and "settle_periodz" in res[1] and "options of" in res[1]
    out = CliRunner().invoke(app, [command, "x.h5", "--settle-periodz", "3"])
    assert out.exit_code == 2 and "No such option: --settle-periodz" in out.output


def test_subspace_old_signal_option_names_are_refused_naming_the_new_ones():
    """``inputs`` / ``outputs`` became ``input`` / ``output`` (one concept, one name, as fit_arx):
    the library and a job's step options refuse the old names and name the new ones."""
    from flexid.errors import OptionError
    from flexid.identify.subspace import fit_subspace

    with pytest.raises(OptionError, match=r"^fit_subspace: unknown option\(s\) inputs \(options: input, output, "
                                          r".*\); did you mean 'input'\?$"):
        fit_subspace([], inputs=["u"], output=["y"])
    with pytest.raises(OptionError, match=r"^fit_subspace: unknown option\(s\) inputs, outputs \(options: .*\); "
                                          r"did you mean 'input' for 'inputs', 'output' for 'outputs'\?$"):
        fit_subspace([], inputs=["u"], outputs=["y"])
    res = check_options("ss", {"inputs": ["u"], "output": ["y"]})
    assert res is not None and res[0] == "inputs"
    assert res[1].startswith("step 'ss' has no option 'inputs' (options of flexid.identify.subspace.fit_subspace: "
                             "input, output, ") and res[1].endswith("; did you mean 'input'?")
    res = check_options("ss", {"input": ["u"], "outputs": "y"})
    assert res is not None and res[0] == "outputs" and res[1].endswith("; did you mean 'output'?")
    assert check_options("ss", {"input": "u", "output": ["y1", "y2"], "order": 4}) is None


def test_a_subspace_job_with_the_old_names_is_refused_at_its_line(tmp_path):
    from flexid.batch.job import parse_job
    from flexid.errors import ConfigError

    (tmp_path / "x.h5").touch()
    text = ('inputs = ["x.h5"]\noutput = "out"\n\n[[steps]]\nname = "ss"\nrun = "ss"\nexperiments = ["e"]\n'
            '[steps.options]\ninput = "tau1"\noutputs = ["theta1", "theta2"]\n')
    with pytest.raises(ConfigError, match=r"job\.toml:10: steps\[0\]\.options\.outputs: step 'ss' has no option "
                                          r"'outputs' \(options of .*\); did you mean 'output'\?$"):
        parse_job(text, path=tmp_path / "job.toml")
    assert parse_job(text.replace("outputs", "output"), path=tmp_path / "job.toml").steps[0].options["output"] \
        == ["theta1", "theta2"]


@pytest.mark.parametrize("fn_ref, step", [
    ("flexid.identify.stepped_sine:measure_frf", "frf"),
    ("flexid.identify.broadband:measure_broadband_frf", "broadband_frf"),
    ("flexid.identify.streaming:measure_frf_stream", "frf.stream"),
    ("flexid.identify.streaming:measure_broadband_frf_stream", "broadband_frf.stream"),
])
def test_frf_old_outputs_name_is_refused_naming_output(fn_ref, step):
    """``outputs`` became ``output`` on the FRFs (one concept, one name, as fit_arx and
    fit_subspace): the library and a job's step options refuse the old name and name the new one."""
    from flexid.errors import OptionError

    fn = _func(fn_ref)
    who = fn.__name__
    args = ("x.h5", "e") if "stream" in fn_ref else ([],)
    with pytest.raises(OptionError, match=rf"^{who}: unknown option\(s\) outputs \(options: input, output, "
                                          r".*\); did you mean 'output'\?$"):
        fn(*args, input="u", outputs="y")
    res = check_options(step, {"input": "u", "outputs": ["y"]})
    assert res is not None and res[0] == "outputs"
    assert res[1].startswith(f"step '{step}' has no option 'outputs' (options of ") and \
        res[1].endswith("; did you mean 'output'?")
    assert check_options(step, {"input": "u", "output": ["y1", "y2"]}) is None


@pytest.mark.parametrize("fn_ref", ["flexid.identify.springs:modes_from_free_response",
                                    "flexid.identify.springs:fit_modal_springs_from_data"])
def test_modal_old_outputs_name_is_refused_naming_output(fn_ref):
    """``outputs`` became ``output`` on the spring modal functions (as the FRFs, fit_arx and
    fit_subspace): the library and the ``spring.modal_data`` step refuse the old name and name the new one."""
    from flexid.errors import OptionError

    fn = _func(fn_ref)
    with pytest.raises(OptionError, match=rf"^{fn.__name__}: unknown option\(s\) outputs \(options: output, "
                                          r".*\); did you mean 'output'\?$"):
        fn([], outputs=["q1", "q2"], **({"mass_matrix": None} if "springs_from" in fn_ref else {}))
    res = check_options("spring.modal_data", {"outputs": ["q1", "q2"]})
    assert res is not None and res[0] == "outputs"
    assert res[1].startswith("step 'spring.modal_data' has no option 'outputs' (options of ") and \
        res[1].endswith("; did you mean 'output'?")
    assert check_options("spring.modal_data", {"output": ["q1", "q2"]}) is None
    assert check_options("spring.modal_data", {"output": "q1"}) is None


def test_residual_test_level_old_name_is_refused_on_all_three(tmp_path):
    """``level`` is the confidence level of intervals (FRF, ``conf_int``, spring comparison); the
    residual tests' level is ``residual_test_level`` (its diagnostic's name). The old name is
    refused, naming the new one, by the library, a job's step options and the CLI; the FRF keeps
    ``level``."""
    from typer.testing import CliRunner

    from flexid.batch.job import parse_job
    from flexid.errors import ConfigError, OptionError
    from flexid.validate import validate_model

    with pytest.raises(OptionError, match=r"^validate_model: unknown option\(s\) level \(options: .*\); "
                                          r"did you mean 'residual_test_level'\?$"):
        validate_model(None, None, level=0.95)
    res = check_options("validate.model", {"level": 0.95})
    assert res is not None and res[0] == "level" and res[1].endswith("; did you mean 'residual_test_level'?")
    assert check_options("validate.model", {"residual_test_level": 0.95}) is None
    (tmp_path / "x.h5").touch()
    text = ('inputs = ["x.h5"]\noutput = "out"\n\n[[steps]]\nname = "m"\nrun = "arx"\nexperiments = ["e"]\n'
            '[steps.options]\ninput = "u"\noutput = "y"\nna = 2\nnb = 2\n\n'
            '[[steps]]\nname = "v"\nrun = "validate.model"\nexperiments = ["e"]\nuses = { model = "m" }\n'
            '[steps.options]\nlevel = 0.95\n')
    with pytest.raises(ConfigError, match=r"job\.toml:20: steps\[1\]\.options\.level: step 'validate.model' has "
                                          r"no option 'level' .*; did you mean 'residual_test_level'\?$"):
        parse_job(text, path=tmp_path / "job.toml")
    out = CliRunner().invoke(app, ["validate-model", "m.h5", "-d", "x.h5", "-e", "e", "--level", "0.95"])
    assert out.exit_code == 2
    assert "No such option: --level; did you mean --residual-test-level?" in " ".join(out.output.split())
    assert "--level" in _cli_options("frf") and "level" in _library_options(_func(CASES["frf"][0]))


@pytest.mark.parametrize("name", sorted(FRICTION))
def test_friction_misspelled_option_is_refused_on_all_three(name):
    """The library lists the valid options; the step and the CLI refuse the name (issue 14)."""
    from typer.testing import CliRunner

    from flexid.errors import OptionError

    ref, command, step = FRICTION[name]
    fn = _func(ref)
    with pytest.raises(OptionError, match=rf"^{fn.__name__}: unknown option\(s\) settle_periodz \(options: "):
        fn([], inertia=1.0, settle_periodz=3) if name == "rundown" else fn([], settle_periodz=3)
    res = check_options(step, {"settle_periodz": 3})
    assert res is not None and "settle_periodz" in res[1] and "options of" in res[1]
    out = CliRunner().invoke(app, ["friction", command, "x.h5", "--settle-periodz", "3"])
    assert out.exit_code == 2 and "No such option: --settle-periodz" in out.output


#: staged regression (issue 14): the options of run_job; the plan itself is the job file.
#: ``allow_model_code`` is a permission: on the CLI (``flexid regress`` / ``flexid batch
#: --allow-model-code``) and the library, refused by name in a job file's step options
REGRESS = ("flexid.identify.regression.stages:run_job", "regress", "regress", {"allow_model_code"})


def test_regress_options_are_on_the_cli_and_the_batch_step():
    ref, command, step, permissions = REGRESS
    fn = _func(ref)
    opts = _library_options(fn)
    assert opts == ["allow_model_code", "validate_on"]
    on_cli = _cli_options(command)
    assert not [o for o in opts if "--" + o.replace("_", "-") not in on_cli]
    in_step = set(STEPS[step].signature_params())
    assert not [o for o in opts if o not in in_step]
    for o in permissions:
        res = check_options(step, {o: True})
        assert res is not None and res[0] == o and "is a permission" in res[1]
    assert check_options(step, {"template": "two-link", "validate_on": ["stand1_random"]}) is None


def test_template_options_are_on_the_cli_and_the_batch_step():
    # issue 18: template(fs=, derivative=) as flexid regress --template --fs/--derivative and
    # the regress step's fs/derivative
    opts = _library_options(_func("flexid.identify.regression.templates:template"))
    assert opts == ["fs", "derivative"]
    assert {"--" + o for o in opts} <= _cli_options("regress")
    assert set(opts) <= set(STEPS["regress"].signature_params())
    assert check_options("regress", {"template": "two-link", "fs": 100.0, "derivative": "kalman"}) is None


def test_regress_misspelled_option_is_refused_on_all_three():
    from typer.testing import CliRunner

    from flexid.errors import OptionError

    ref, command, step, _ = REGRESS
    with pytest.raises(OptionError, match=r"^run_job: unknown option\(s\) validate_onn \(options: allow_model_code, "
                                          r"validate_on\); did you mean 'validate_on'\?$"):
        _func(ref)(None, None, validate_onn=["x"])
    res = check_options(step, {"validate_onn": ["x"]})
    assert res is not None and res[0] == "validate_onn" and "options of" in res[1]
    out = CliRunner().invoke(app, [command, "x.toml", "--validate-onn", "x"])
    assert out.exit_code == 2 and "No such option: --validate-onn" in out.output


#: pipelines whose options are an options type (flexid.identify.options): the library
#: signature and the batch step derive from it, the CLI command is checked against it
OPTIONS_TYPES = {
    "rundown": ("flexid.identify.friction:RundownOptions", "flexid.identify.friction:fit_rundown",
                ("friction", "rundown"), "friction.rundown", ("inertia",)),
    "map": ("flexid.identify.friction:FrictionMapOptions", "flexid.identify.friction:fit_friction_map",
            ("friction", "map"), "friction.map", ()),
    "breakaway": ("flexid.identify.friction:BreakawayOptions", "flexid.identify.friction:fit_breakaway",
                  ("friction", "breakaway"), "friction.breakaway", ()),
    "ss": ("flexid.identify.subspace:SubspaceOptions", "flexid.identify.subspace:fit_subspace", ("ss",), "ss",
           ("input", "output", "recording", "name")),
    "quasi_static": ("flexid.identify.springs:QuasiStaticSpringOptions",
                     "flexid.identify.springs:fit_quasi_static_springs", ("spring", "quasi-static"),
                     "spring.quasi_static", ("known",)),
    "frf": ("flexid.identify.stepped_sine:SteppedSineFrfOptions", "flexid.identify.stepped_sine:measure_frf",
            ("frf",), "frf", ("input", "output")),
    "frf_stepped_sine_cli": ("flexid.identify.stepped_sine:SteppedSineFrfOptions",
                             "flexid.identify.stepped_sine:measure_frf", ("stepped-sine",), "frf",
                             ("input", "output")),
    "broadband_frf": ("flexid.identify.broadband:BroadbandFrfOptions",
                      "flexid.identify.broadband:measure_broadband_frf", ("frf",), "broadband_frf",
                      ("input", "output")),
    "tf_fit": ("flexid.identify.stepped_sine:FrfFitOptions", "flexid.identify.stepped_sine:fit_frf", ("tf-fit",),
               "frf.fit", ("output",)),
    "stepped_sine": ("flexid.identify.stepped_sine:SteppedSineOptions",
                     "flexid.identify.stepped_sine:fit_stepped_sine", ("stepped-sine",), "stepped_sine",
                     ("input", "output")),
    "arx": ("flexid.identify.arx:ArxOptions", "flexid.identify.arx:fit_arx", ("arx",), "arx",
            ("input", "output", "na", "nb", "nk", "validate_on", "recording", "name")),
    # the streamed pipelines (issue 21.2): the in-memory sibling's options plus chunk_samples (the
    # CLI reaches them with --stream)
    "frf_stream": ("flexid.identify.streaming:SteppedSineFrfStreamOptions",
                   "flexid.identify.streaming:measure_frf_stream", ("frf",), "frf.stream", ("input", "output")),
    "broadband_frf_stream": ("flexid.identify.streaming:BroadbandFrfStreamOptions",
                             "flexid.identify.streaming:measure_broadband_frf_stream", ("frf",),
                             "broadband_frf.stream", ("input", "output")),
    "arx_stream": ("flexid.identify.streaming:ArxStreamOptions", "flexid.identify.streaming:fit_arx_stream",
                   ("arx",), "arx.stream", ("input", "output", "na", "nb", "nk", "name")),
    "compare": ("flexid.identify.stepped_sine:CompareOptions", "flexid.identify.stepped_sine:compare_model_frf",
                ("compare",), "compare", ("output",)),
    "validate_model": ("flexid.validate.model:ValidateModelOptions", "flexid.validate.model:validate_model",
                       ("validate-model",), "validate.model", ("input", "output", "recording")),
}

#: options of a command that runs several pipelines whose defaults or help differ: the CLI
#: default is None (the chosen pipeline's default applies) and its help covers them all.
#: ``flexid frf`` runs measure_frf or measure_broadband_frf (detrend: linear / constant;
#: --method also takes stepped_sine)
SHARED_ON_CLI = {("frf",): {"detrend", "method"}}

#: options only a streamed pipeline has: the command's default is None (refused without
#: --stream, the library's default applies with it); help as the field's
STREAM_ONLY_ON_CLI = {"chunk_samples", "max_refinements", "scheduler"}


def _field_default(f):
    import dataclasses

    return inspect.Parameter.empty if f.default is dataclasses.MISSING else f.default


@pytest.mark.parametrize("name", sorted(OPTIONS_TYPES))
def test_the_options_type_is_the_one_surface(name):
    import dataclasses

    tref, fref, cli_path, step, own = OPTIONS_TYPES[name]
    cls, fn = _func(tref), _func(fref)
    fields = dataclasses.fields(cls)
    # library: its own keyword-only parameters, then every field with its default
    sig = inspect.signature(fn).parameters
    assert _library_options(fn) == list(own) + [f.name for f in fields]
    assert all(sig[f.name].default == _field_default(f) for f in fields)
    # batch step: the same options with the same defaults
    params = STEPS[step].signature_params()
    assert all(f.name in params and params[f.name].default == _field_default(f) for f in fields)
    # CLI: same name (dashes), short alias, default and help as the field
    cmd = get_command(app)
    for part in cli_path:
        cmd = cmd.commands[part]
    from flexid.identify.options import cli_spelling

    by_name = {p.name: p for p in cmd.params}
    for f in fields:
        pname, flag, default, help_ = cli_spelling(f)  # --no-refine for a negated boolean
        p = by_name.get(pname)
        assert p is not None, f"flexid {' '.join(cli_path)} lacks {flag}"
        assert flag in p.opts and (f.metadata["short"] is None or f.metadata["short"] in p.opts)
        if f.name in SHARED_ON_CLI.get(cli_path, ()):
            assert p.default is None, f"{flag} runs several pipelines: None leaves the chosen one's default"
            continue
        if name.endswith("_stream") and f.name in STREAM_ONLY_ON_CLI:
            assert p.default is None and p.help == help_, f"{flag}: only with --stream, default None"
            continue
        if default is ...:
            assert p.required, f"{flag} is required"
        else:
            assert p.default == default, f.name
        assert p.help == help_, f.name
        if f.metadata["negated"] is not None:
            assert p.is_flag and not p.secondary_opts, f"{flag} must be a plain switch"


def test_the_options_type_checks_values_once():
    from flexid.errors import OptionError
    from flexid.identify.friction import RundownOptions, fit_rundown
    from flexid.identify.options import build_options

    with pytest.raises(OptionError, match=r"^fit_rundown: edge_samples must be an integer >= 0, got -1$"):
        fit_rundown([], inertia=1.0, edge_samples=-1)
    with pytest.raises(OptionError, match=r"^fit_rundown: method must be 'trajectory' or 'ls', got 'magic'$"):
        fit_rundown([], inertia=1.0, method="magic")
    with pytest.raises(OptionError, match=r"^fit_rundown: resolution must be a finite step > 0 rad, got -1e-05$"):
        fit_rundown([], inertia=1.0, resolution=-1e-5)
    from flexid.identify.friction import fit_friction_map

    with pytest.raises(OptionError, match=r"^fit_friction_map: settle must be in \[0, 1\), got 1.0$"):
        fit_friction_map([], settle=1.0)
    from flexid.identify.friction import fit_breakaway

    with pytest.raises(OptionError, match=r"^fit_breakaway: threshold_counts must be > 0 encoder counts, got 0$"):
        fit_breakaway([], threshold_counts=0)
    with pytest.raises(OptionError, match=r"^fit_breakaway: unknown option\(s\) refin \(options: threshold_counts, refine, "):
        fit_breakaway([], refin=False)
    from flexid.identify.springs import fit_quasi_static_springs

    with pytest.raises(OptionError, match=r"^fit_quasi_static_springs: cutoff_hz must be a finite frequency > 0 Hz, "
                                          r"got -1.0$"):
        fit_quasi_static_springs([], known={}, cutoff_hz=-1.0)
    with pytest.raises(OptionError, match=r"^fit_quasi_static_springs: axes must be axis numbers >= 1, got \[0\]$"):
        fit_quasi_static_springs([], known={}, axes=[0])
    res = check_options("spring.quasi_static", {"cutoff": 5.0})
    assert res is not None and res[0] == "cutoff" and "cutoff_hz" in res[1]
    with pytest.raises(OptionError, match=r"^x: unknown option\(s\) stop_count \(options: inertia, method, "):
        build_options(RundownOptions, "x", {"stop_count": 2}, also=["inertia"])
    o = build_options(RundownOptions, "x", {"stop_counts": 3.0, "method": "ls"})
    assert (o.stop_counts, o.method, o.edge_samples) == (3.0, "ls", 3)
    res = check_options("friction.rundown", {"inertia": 1.0, "stop_counts": "two"})
    assert res is not None and res[0] == "stop_counts"


#: the streamed pipelines (issue 21.2): (library function, CLI command, batch step, other CLI spellings,
#:  options the CLI sets itself); the CLI reaches them with --stream
STREAMED = {
    "arx": ("flexid.identify.streaming:fit_arx_stream", "arx", "arx.stream",
            {"input": "--input", "output": "--output"}, {"name"}),
    "frf": ("flexid.identify.streaming:measure_frf_stream", "frf", "frf.stream",
            {"input": "--input", "output": "--output"}, set()),
    "broadband_frf": ("flexid.identify.streaming:measure_broadband_frf_stream", "frf", "broadband_frf.stream",
                      {"input": "--input", "output": "--output"}, set()),
}


@pytest.mark.parametrize("name", sorted(STREAMED))
def test_streamed_options_are_on_the_cli_and_the_batch_step(name):
    _check_surface(*STREAMED[name])
    assert "--stream" in _cli_options(STREAMED[name][1])
    res = check_options(STREAMED[name][2], {"settle_periodz": 3})
    assert res is not None and "settle_periodz" in res[1]


def test_arx_order_options_are_one_surface():
    """select_arx_order's options type: its signature and the ``arx.orders`` step derive from
    it; ``flexid arx --orders`` shares --solver, --detrend and --prefilter with the fit (same
    help). Two CLI defaults differ by design: --orders has none (giving it switches the
    order selection on), and the one --solver shows the fit's default (qr) while the order
    selection, when --solver is not given, keeps its own (iv)."""
    import dataclasses

    from flexid.identify.arx import ArxOptions, ArxOrderOptions, select_arx_order
    from flexid.identify.options import cli_spelling

    fields = dataclasses.fields(ArxOrderOptions)
    own = ["input", "output", "nk", "validate_on", "recording", "name"]
    assert _library_options(select_arx_order) == own + [f.name for f in fields]
    sig = inspect.signature(select_arx_order).parameters
    params = STEPS["arx.orders"].signature_params()
    assert all(sig[f.name].default == f.default == params[f.name].default for f in fields)
    by_name = {p.name: p for p in get_command(app).commands["arx"].params}
    fit_fields = {f.name: f for f in dataclasses.fields(ArxOptions)}
    for f in fields:
        pname, flag, default, help_ = cli_spelling(f)
        assert flag in by_name[pname].opts and by_name[pname].help == help_
        if f.name in fit_fields:
            assert fit_fields[f.name].metadata["help"] == help_
        assert by_name[pname].default == (None if f.name == "orders" else "qr" if f.name == "solver" else default)
    from flexid.errors import OptionError

    with pytest.raises(OptionError, match=r"^select_arx_order: solver must be one of qr, tls, iv, got 'ls'$"):
        select_arx_order([], input="u", output="y", solver="ls")
    with pytest.raises(OptionError, match=r"^select_arx_order: unknown option\(s\) order \(options: input, "):
        select_arx_order([], input="u", output="y", order="1:3")


#: design methods (issue 14): one options type per method; ``flexid design`` serves them all, so
#: its flags mean "not given" by default (the method's own default applies) and a flag's help holds
#: the help of every options type that has the option; the batch design steps take them, under
#: the same names, in ``design_options``, checked against the method's options type up front
DESIGN_OPTIONS_TYPES = {
    "pole-placement": ("flexid.control.linear:StateFeedbackOptions", "flexid.control.linear:design_state_feedback",
                       ("method", "source")),
    "decoupling": ("flexid.control.decoupling:DecouplingOptions", "flexid.control.decoupling:design_decoupling",
                   ("rigid", "source")),
    "mbc": ("flexid.control.scara:ScaraLawOptions", "flexid.control.scara:design_scara_controller",
            ("law", "source")),
}

#: per method: an option, a value that breaks its rule and the rule the message states
BAD_DESIGN_VALUE = {"pole-placement": ("delta_i", -1.0, "a finite zone > 0"),
                    "decoupling": ("delta_i", -1.0, "a finite zone > 0 rad"), "mbc": ("fs", -1.0, "> 0 Hz")}


@pytest.mark.parametrize("name", sorted(DESIGN_OPTIONS_TYPES))
def test_each_design_options_type_is_the_one_surface(name):
    import dataclasses

    from flexid.control.registry import design_method
    from flexid.identify.options import cli_spelling

    tref, fref, own = DESIGN_OPTIONS_TYPES[name]
    cls, fn = _func(tref), _func(fref)
    fields = dataclasses.fields(cls)
    sig = inspect.signature(fn).parameters
    assert _library_options(fn) == list(own) + [f.name for f in fields]
    assert all(sig[f.name].default == f.default for f in fields)
    from flexid.control.registry import methods

    # registry: each method sharing the type takes a part of its fields (the others do not apply), all together all
    sharing = [design_method(n) for n in methods() if design_method(n).options_type is cls]
    assert name in [m.name for m in sharing]
    assert {o for m in sharing for o in m.options} == {f.name for f in fields}
    assert all(m.options == tuple(f.name for f in fields if f.name in m.options) for m in sharing)
    for m in sharing:
        defaults = {f.name: list(f.default) if isinstance(f.default, tuple) else f.default for f in fields
                    if f.default is not None and f.name in m.options}
        assert check_options("design", {"method": m.name, "design_options": defaults}) is None
        assert check_options("design.validate", {"method": m.name, "plant": "p", "task": "t",
                                                 "design_options": defaults}) is None
    cmd = get_command(app).commands["design"]
    by_name = {p.name: p for p in cmd.params}
    for f in fields:
        pname, flag, _, help_ = cli_spelling(f)
        p = by_name.get(pname)
        assert p is not None and flag in p.opts, f"flexid design lacks {flag}"
        assert p.default in (None, False), f"{flag}: the CLI default must be 'not given' (the method's own)"
        assert help_ in p.help, f"{flag}: help {p.help!r} lacks {cls.__name__}.{f.name}'s {help_!r}"


@pytest.mark.parametrize("name", sorted(DESIGN_OPTIONS_TYPES))
def test_a_misspelled_design_option_is_refused_on_all_three(name):
    from typer.testing import CliRunner

    from flexid.errors import OptionError

    _, fref, _ = DESIGN_OPTIONS_TYPES[name]
    fn = _func(fref)
    with pytest.raises(OptionError, match=rf"^{fn.__name__}: unknown option\(s\) delta_ii \(options: "):
        fn(None, delta_ii=1.0)
    res = check_options("design", {"method": name, "design_options": {"delta_ii": 1.0}})
    assert res is not None and res[0] == "design_options"
    assert res[1].startswith(f"design: method '{name}' has no option(s) delta_ii (its options: ")
    opt, bad, rule = BAD_DESIGN_VALUE[name]
    res = check_options("design", {"method": name, "design_options": {opt: bad}})
    assert res == ("design_options", f"design: method '{name}': {opt} must be {rule}, got {bad}")
    res = check_options("design", {"method": "pid", "design_options": {}})
    assert res is not None and res[0] == "method" and "method must be one of" in res[1]
    out = CliRunner().invoke(app, ["design", "x.h5", "-m", name, "--delta-ii", "1", "-o", "c.h5"])
    assert out.exit_code == 2 and "No such option: --delta-ii" in out.output


def test_a_job_file_design_option_is_checked_with_its_line():
    from flexid.batch.job import parse_job
    from flexid.errors import ConfigError

    text = ('name = "x"\ninputs = ["a.h5"]\n[[steps]]\nname = "m"\nrun = "one_link.published_model"\n[[steps]]\n'
            'name = "g"\nrun = "design"\nuses = { model = "m" }\n[steps.options]\nmethod = "pole-placement"\n'
            'design_options = { f_dominant = 7.0, measurement_filter = [0, 10.0] }\n')
    with pytest.raises(ConfigError, match=r"^job\.toml:12: steps\[1\]\.options\.design_options: design: method "
                                          r"'pole-placement': measurement_filter must be \(order >= 1, cutoff > 0 Hz\), "
                                          r"got \[0, 10\.0\]$"):
        parse_job(text, path="job.toml")


@pytest.mark.parametrize("method, option, value, flag", [
    ("rigid-decoupling", "integral", False, "--no-integral"),
    ("decoupling", "f_rigid", 2.0, "--f-rigid"),
    ("pole-placement", "q_weight", 1e5, "--q-weight"),
    ("lqr", "f_dominant", 7.0, "--f-dominant"),
])
def test_an_option_that_does_not_apply_to_the_method_is_refused(method, option, value, flag):
    """The rigid baseline has no integral action (thesis 8.5.1), pole placement no LQR weights:
    the options type is shared, the method's part of it is refused elsewhere on all three."""
    from typer.testing import CliRunner

    from flexid.control.decoupling import design_decoupling
    from flexid.control.linear import design_state_feedback
    from flexid.errors import OptionError

    with pytest.raises(OptionError, match=rf"^{method}: {option} does not apply \(its options: "):
        if "decoupling" in method:
            design_decoupling(None, rigid=method == "rigid-decoupling", **{option: value})
        else:
            design_state_feedback(None, method=method, **{option: value})
    res = check_options("design", {"method": method, "design_options": {option: value}})
    assert res is not None and res[1].startswith(f"design: method '{method}' has no option(s) {option} (its options: ")
    args = [flag] if isinstance(value, bool) else [flag, str(value)]
    out = CliRunner().invoke(app, ["design", "x.h5", "-m", method, *args, "-o", "c.h5"])
    assert out.exit_code == 2 and f"{flag}: only for --method " in out.output and method not in \
        out.output.split("only for --method ")[1].split(" or "), out.output
