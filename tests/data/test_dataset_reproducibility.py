"""The embedded datasets are reproducible from their specs, on any machine.

``flexid datasets build`` simulates every experiment of ``flexid.simulate.datasets.DATASETS``
from its seed. Re-simulated here, each experiment must agree with the committed file
within what changes between numpy / scipy / BLAS builds (issue 13):

- float signals: relative 1e-9 of the signal's largest magnitude (a new numpy moved
  ``one_link_beam/noise_2/torque`` by 9e-12 relative: a bit-for-bit test broke on it);
- quantised signals (``resolution`` set): at most one quantisation step, since a count
  can flip when the unquantised value sits on a boundary.

``make test`` checks the first :data:`PREFIX` samples of every experiment (the
integrator computes only those: ``sample_horizon``; excitation and noise are drawn for
the whole record as in the build, so the prefix is exact); ``-m slow`` checks every
sample of every experiment.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from flexid.data import read
from flexid.simulate.datasets import DATASETS, _experiment, dataset_path
from flexid.simulate.integrate import sample_horizon

#: samples of each experiment re-simulated in the fast check
PREFIX = 100
REL = 1e-9

CASES = [pytest.param(name, i, id=f"{name}/{es.name}") for name, spec in DATASETS.items()
         for i, es in enumerate(spec.experiments)]


@functools.lru_cache(maxsize=None)
def _stored(name: str):
    return read(dataset_path(name))


def _check(name: str, i: int, horizon: int | None) -> None:
    spec = DATASETS[name]
    es = spec.experiments[i]
    stored = _stored(name)[es.name]
    if horizon is None:
        again = _experiment(es, spec.plant, spec.seed * 1000 + i)
    else:
        with sample_horizon(horizon):
            again = _experiment(es, spec.plant, spec.seed * 1000 + i)
    n = stored.n_samples if horizon is None else min(stored.n_samples, horizon)
    assert again.n_samples == stored.n_samples, f"{name}/{es.name}: {again.n_samples} samples, file has {stored.n_samples}"
    assert set(again.signals) == set(stored.signals)
    for s in again.signals.values():
        ref = stored.signals[s.name]
        a, b = np.asarray(ref.values[:n]), np.asarray(s.values[:n])
        where = f"{name}/{es.name}/{s.name}"
        if ref.resolution:
            step = float(ref.resolution)
            assert np.max(np.abs(a - b)) <= step * (1 + 1e-9), f"{where}: differs by more than one step {step:g}"
        else:
            scale = max(float(np.max(np.abs(a))), np.finfo(float).tiny)
            np.testing.assert_allclose(b, a, rtol=0, atol=REL * scale, err_msg=where)


@pytest.mark.parametrize("name, i", CASES)
def test_every_experiment_reproduces_its_first_samples(name, i):
    _check(name, i, PREFIX)


@pytest.mark.slow
@pytest.mark.parametrize("name, i", CASES)
def test_every_experiment_reproduces_whole(name, i):
    _check(name, i, None)


def test_sample_horizon_gives_exactly_the_prefix_of_the_full_simulation():
    """The fast check is only as good as this: the prefix equals the full run, bit for bit (same process)."""
    from flexid.plants import get_plant
    from flexid.simulate.experiments import simulate_experiment

    plant = get_plant("two-link-flexible-joint")
    full = simulate_experiment(plant, "random", seed=3, duration=2.0)
    with sample_horizon(50):
        part = simulate_experiment(plant, "random", seed=3, duration=2.0)
    assert part.n_samples == full.n_samples
    for s in full.signals.values():
        np.testing.assert_array_equal(part[s.name][:50], s.values[:50], err_msg=s.name)
    assert not np.array_equal(part["theta_m1"][50:], full["theta_m1"][50:])


def test_sample_horizon_refuses_a_nonpositive_length():
    from flexid.errors import OptionError

    with pytest.raises(OptionError, match="horizon must be >= 1 sample, got 0"):
        with sample_horizon(0):
            pass


def test_free_release_mode_sign_does_not_depend_on_lapack(monkeypatch):
    """An eigenvector's sign is arbitrary (LAPACK builds differ): the default release of a
    ``free`` experiment must not mirror when the eigensolver returns -V."""
    from flexid.plants import get_plant
    from flexid.simulate.experiments import simulate_experiment

    plant = get_plant("scara-s600")
    ref = simulate_experiment(plant, "free", seed=1, duration=0.05, pose=[np.pi / 2, 0.0])
    eig = np.linalg.eig
    monkeypatch.setattr(np.linalg, "eig", lambda a: (lambda w, v: (w, -v))(*eig(a)))
    flipped = simulate_experiment(plant, "free", seed=1, duration=0.05, pose=[np.pi / 2, 0.0])
    for s in ref.signals.values():
        np.testing.assert_array_equal(flipped[s.name], s.values, err_msg=s.name)


def test_datasets_record_the_library_versions_that_built_them():
    for name, spec in DATASETS.items():
        rec = _stored(name)
        for es in spec.experiments:
            attrs = rec[es.name].attrs
            for key in ("flexid_version", "numpy_version", "scipy_version"):
                assert isinstance(attrs.get(key), str) and attrs[key][0].isdigit(), f"{name}/{es.name}: {key}"
