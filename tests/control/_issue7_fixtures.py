"""Shared identified models for the issue-7 control tests (identified by flexid from simulated data)."""

from __future__ import annotations

import functools
import warnings

from flexid.identify.arx import fit_arx, series_submodels
from flexid.simulate import simulate_experiment


@functools.lru_cache(maxsize=None)
def beam_models():
    """H1, H2, their series and the tip relation from a simulated random experiment of the beam.

    30 s at 50 N m rms (the beam has 6 N m Coulomb friction; at the datasets' smaller
    excitation the friction inflates the identified damping).
    """
    from flexid.control.linear import fit_tip_relation

    e = simulate_experiment("one-link-beam", "random", seed=1, duration=30.0, rms=50.0, name="noise")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        h1 = fit_arx(e, input="torque", output="strain", na=2, nb=0, nk=1, prefilter=(2, 10.0), name="H1")
        h2 = fit_arx(e, input="strain", output="theta_m", na=2, nb=2, nk=0, fixed_den=[1, -2, 1],
                     prefilter=(2, 10.0), name="H2")
    return h1, h2, series_submodels(h1, h2), fit_tip_relation(e), e


@functools.lru_cache(maxsize=None)
def two_link_regression():
    """The staged regression (issue 5) of the embedded, simulated two-link dataset."""
    from flexid.data import read
    from flexid.identify.regression import run_job
    from flexid.identify.regression.templates import template
    from flexid.simulate.datasets import dataset_path

    p = dataset_path("two_link")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return run_job(template("two-link", str(p)), read(p))
