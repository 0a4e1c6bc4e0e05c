"""Options may take a parameter of an earlier result (``result:<use>:<param>``), never /truth."""

import pytest

from flexid.batch.steps import StepInput, _resolve_ref, tip_relation_step
from flexid.errors import ConfigError
from flexid.results import Result
from flexid.simulate import simulate_experiment


def test_result_reference_resolves_to_the_used_result():
    reg = Result("regress", ("Im1", "Kj1"), [1.935, 1227.0], ("kg*m^2", "N*m/rad"))
    data = StepInput("x.h5", (), {"regress": reg})
    assert _resolve_ref(data, "inertia", "result:regress:Im1") == pytest.approx(1.935)
    with pytest.raises(ConfigError, match=r"uses no result 'stands' \(uses: regress\)"):
        _resolve_ref(data, "inertia", "result:stands:Im1")
    with pytest.raises(ConfigError, match="expected 'result:<use>:<parameter>'"):
        _resolve_ref(data, "inertia", "result:regress")


def test_tip_relation_step_recovers_eq_6_6():
    """The beam's tip is y = a_p1 strain + a_p2 theta_m exactly in its quasi-static range."""
    from flexid.plants import get_plant

    e = simulate_experiment("one-link-beam", "random", duration=5.0, noise={}, quantize=False)
    r = tip_relation_step([e])
    beam = get_plant("one-link-beam")
    assert r["a_p2"] == pytest.approx(beam.params.l, rel=0.02)  # rigid rotation: the beam length
