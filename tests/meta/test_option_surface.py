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
    "frf": ("flexid.identify.stepped_sine:measure_frf", "frf", "frf", {"input": "--input", "outputs": "--output"},
            set()),
    "tf_fit": ("flexid.identify.stepped_sine:fit_frf", "tf-fit", "frf.fit",
               {"output": "--output", "refine": "--no-refine"}, set()),
    "broadband_frf": ("flexid.identify.broadband:measure_broadband_frf", "frf", "broadband_frf",
                      {"input": "--input", "outputs": "--output"}, set()),
    "stepped_sine": ("flexid.identify.stepped_sine:fit_stepped_sine", "stepped-sine", "stepped_sine",
                     {"input": "--input", "output": "--output", "refine": "--no-refine"}, set()),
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


#: friction (issue 15): (library function, ``flexid friction`` subcommand, batch step,
#:  library options with another CLI spelling)
FRICTION = {
    "rundown": ("flexid.identify.friction:fit_rundown", "rundown", "friction.rundown", {}),
    "breakaway": ("flexid.identify.friction:fit_breakaway", "breakaway", "friction.breakaway",
                  {"refine": "--no-refine"}),
    "map": ("flexid.identify.friction:fit_friction_map", "map", "friction.map", {}),
}


@pytest.mark.parametrize("name", sorted(FRICTION))
def test_friction_options_are_on_the_cli_and_the_batch_step(name):
    ref, command, step, spelled = FRICTION[name]
    fn = _func(ref)
    cmd = get_command(app).commands["friction"].commands[command]
    on_cli = {o for p in cmd.params if p.param_type_name == "option" for o in p.opts + p.secondary_opts}
    opts = _library_options(fn)
    missing_cli = [o for o in opts if spelled.get(o, "--" + o.replace("_", "-")) not in on_cli]
    assert not missing_cli, f"flexid friction {command} lacks options of {fn.__name__}: {missing_cli}"
    in_step = set(STEPS[step].signature_params())
    assert not [o for o in opts if o not in in_step]
    res = check_options(step, {"settle_periodz": 3})
    assert res is not None and "settle_periodz" in res[1]


#: subspace (issue 17): multivariable, so its signal options are lists (``inputs`` / ``outputs``,
#: repeated ``--input`` / ``--output``) and the misspelled-option probe names them
SS = ("flexid.identify.subspace:fit_subspace", "ss", "ss", {"inputs": "--input", "outputs": "--output"},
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
        _func(ref)([], inputs=["u"], outputs=["y"], settle_periodz=3)
    res = check_options(step, {"settle_periodz": 3})
    assert res is not None and "settle_periodz" in res[1] and "options of" in res[1]
    out = CliRunner().invoke(app, [command, "x.h5", "--settle-periodz", "3"])
    assert out.exit_code == 2 and "No such option: --settle-periodz" in out.output


#: the streamed pipelines (issue 21.2): (library function, CLI command, batch step, other CLI spellings,
#:  options the CLI sets itself); the CLI reaches them with --stream
STREAMED = {
    "arx": ("flexid.identify.streaming:fit_arx_stream", "arx", "arx.stream",
            {"input": "--input", "output": "--output"}, {"name"}),
    "frf": ("flexid.identify.streaming:measure_frf_stream", "frf", "frf.stream",
            {"input": "--input", "outputs": "--output"}, set()),
    "broadband_frf": ("flexid.identify.streaming:measure_broadband_frf_stream", "frf", "broadband_frf.stream",
                      {"input": "--input", "outputs": "--output"}, set()),
}


@pytest.mark.parametrize("name", sorted(STREAMED))
def test_streamed_options_are_on_the_cli_and_the_batch_step(name):
    _check_surface(*STREAMED[name])
    assert "--stream" in _cli_options(STREAMED[name][1])
    res = check_options(STREAMED[name][2], {"settle_periodz": 3})
    assert res is not None and "settle_periodz" in res[1]
