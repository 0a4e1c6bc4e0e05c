"""Plants register themselves (issue 14, deliverable 4): a plant declares its aliases,
datasets, friction parameters and regressor module in its own module, and every
function that used to dispatch on a plant-name literal reads the registry instead.

* a toy plant registered here (and only here) is found by ``get_plant``, its alias
  resolves, the simulator runs it, its friction is what the linearisation zeroes and
  its analytical resonance is what ``source="analytical"`` uses - no other module edited;
* no dispatch on a plant name (a comparison, a membership test or a dict key with a
  plant name or alias as literal) remains in ``flexid/`` outside ``flexid/plants/``,
  except the listed ones with their reasons.
"""

from __future__ import annotations

import ast
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

import flexid.plants.base as base
from flexid.errors import NotFoundError, OptionError
from flexid.plants import Plant, SignalSpec, get_plant, plant_entries, plant_entry, register, resolve_plant_name

ROOT = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class ToyParams:
    I: float = field(default=0.02, metadata={"units": "kg*m^2"})
    C: float = field(default=0.01, metadata={"units": "N*m*s/rad"})
    K: float = field(default=80.0, metadata={"units": "N*m/rad"})
    F: float = field(default=0.3, metadata={"units": "N*m"})


class ToySpring(Plant):
    """A rotor on a torsion spring: ``I x'' + C x' + K x + F sgn(x') = torque``."""

    name = "toy-spring"
    aliases = ("toy",)
    friction_params = ("F",)
    params_type = ToyParams
    coordinates = ("x",)
    inputs = ("torque",)

    def mass_matrix(self, q):
        return np.array([[self.params.I]])

    def smooth_forces(self, q, qd):
        return self.params.C * np.asarray(qd, float) + self.params.K * np.asarray(q, float)

    def coulomb(self):
        return np.array([self.params.F])

    def signal_specs(self):
        return (SignalSpec("torque", "N*m", "torque", "input", 1),
                SignalSpec("x", "rad", "angle", "output", 1, 1e-4))

    def measure(self, q, qd, qdd, u):
        return {"x": np.asarray(q)[0]}

    def resonance_formulas(self):
        return {"wn": lambda pose: math.sqrt(self.params.K / self.params.I) / (2 * math.pi)}


@pytest.fixture
def toy(monkeypatch):
    """The toy plant registered for one test; the registry is restored afterwards."""
    get_plant("motor-stand")  # the built-ins are loaded before the registry is copied
    monkeypatch.setattr(base, "_REGISTRY", dict(base._REGISTRY))
    monkeypatch.setattr(base, "_ALIASES", dict(base._ALIASES))
    register(ToySpring)
    return ToySpring


def test_toy_plant_is_found_by_name_and_alias(toy):
    assert type(get_plant("toy-spring")) is toy and type(get_plant("toy")) is toy
    assert resolve_plant_name("toy") == "toy-spring"
    e = plant_entry("toy")
    assert (e.name, e.module, e.friction_params, e.datasets) == ("toy-spring", __name__, ("F",), ())
    assert "toy-spring" in [x.name for x in plant_entries()]


def test_toy_plant_friction_is_what_the_linearisation_zeroes(toy):
    p = get_plant("toy", F=0.7)
    lin = p.without_friction()
    assert lin.params.F == 0.0 and lin.params.K == 80.0 and float(lin.coulomb()[0]) == 0.0
    # the closed-loop linearisation uses the plant's declaration, not a parameter-name prefix
    src = (ROOT / "flexid" / "validate" / "closed_loop.py").read_text()
    assert "startswith(\"F" not in src and "startswith('F" not in src and "without_friction()" in src


def test_toy_plant_simulates(toy):
    from flexid.simulate import simulate_experiment

    e = simulate_experiment("toy", "random", duration=0.4, fs=250.0, seed=3, rms=2.0)
    x = np.asarray(e["x"])
    assert x.shape == (100,) and np.all(np.isfinite(x)) and np.ptp(x) > 0
    # quantised at the resolution the toy declares (1e-4 rad)
    assert np.allclose(x / 1e-4, np.round(x / 1e-4), atol=1e-6)


def test_toy_plant_analytical_resonance_is_used(toy):
    from flexid.identify.springs import SpringFrequency, predict_frequencies

    p = get_plant("toy", K=50.0, I=0.03)
    f = predict_frequencies(p, [SpringFrequency(1.0, formula="wn", label="wn")], source="analytical")
    assert f[0] == pytest.approx(math.sqrt(50.0 / 0.03) / (2 * math.pi), rel=1e-12)
    with pytest.raises(OptionError, match=r"needs a plant with analytical resonance formulas \(has: .*toy-spring"):
        predict_frequencies(get_plant("motor-stand"), [SpringFrequency(1.0, formula="wn")], source="analytical")


def test_registration_checks_the_declaration(toy):
    class Bad(ToySpring):
        name = "toy-bad"
        friction_params = ("Fm",)

    with pytest.raises(OptionError, match=r"plant 'toy-bad': friction_params \['Fm'\] are not parameters of ToyParams"):
        register(Bad)

    class Clash(ToySpring):
        name = "toy-clash"
        aliases = ("kuka",)

    with pytest.raises(OptionError, match="plant 'toy-clash': alias 'kuka' already names plant 'kuka-ir161'"):
        register(Clash)
    with pytest.raises(NotFoundError, match=r"plant: unknown plant 'toy-nope' \(has: .*toy-spring"):
        plant_entry("toy-nope")


def test_builtin_declarations_match_the_dataset_specs():
    from flexid.simulate.datasets import DATASETS

    declared = {d: e.name for e in plant_entries() for d in e.datasets}
    assert declared == {k: spec.plant for k, spec in DATASETS.items()}
    for e in plant_entries():
        fields = set(e.cls.params_type.__dataclass_fields__)
        assert set(e.friction_params) <= fields, e.name


# ---------------------------------------------------------------------- no dispatch by plant name
#: (file, literal) -> why a plant name may be compared there
ALLOWED = {
    ("flexid/identify/regression/templates.py", "two-link-flexible-joint"):
        "TEMPLATES is the registry of the seeds' staged procedures, one per plant that has one (identify layer)",
    ("flexid/identify/regression/templates.py", "kuka-ir161"): "same: TEMPLATES",
    ("flexid/identify/regression/templates.py", "scara-s600"): "same: TEMPLATES",
    ("flexid/control/scara.py", "scara-s600"): "the Farah SCARA laws check that a model is of their own plant",
}


def _literals(node):
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        yield node.value
    elif isinstance(node, (ast.Tuple, ast.List, ast.Set)):
        for x in node.elts:
            yield from _literals(x)


def _dispatch_literals(tree: ast.AST):
    """(line, literal) of every string constant compared, tested for membership or used as a dict key."""
    for n in ast.walk(tree):
        if isinstance(n, ast.Compare):
            for x in (n.left, *n.comparators):
                for v in _literals(x):
                    yield n.lineno, v
        elif isinstance(n, ast.Dict):
            for k in n.keys:
                if k is not None:
                    for v in _literals(k):
                        yield n.lineno, v
        elif isinstance(n, ast.MatchValue):
            for v in _literals(n.value):
                yield n.lineno, v


def test_no_dispatch_by_plant_name_outside_plants():
    names = {n for e in plant_entries() for n in (e.name, *e.aliases)}
    found = []
    for p in sorted((ROOT / "flexid").rglob("*.py")):
        rel = p.relative_to(ROOT).as_posix()
        if rel.startswith("flexid/plants/"):
            continue
        for line, v in _dispatch_literals(ast.parse(p.read_text(), rel)):
            if v in names and (rel, v) not in ALLOWED:
                found.append(f"{rel}:{line}: {v!r}")
    assert not found, "dispatch on a plant name; read flexid.plants.plant_entry instead:\n" + "\n".join(found)


def test_the_scanner_sees_dispatch():
    tree = ast.parse("if plant.name == 'kuka-ir161':\n    pass\nD = {'scara': 1}\nok = p in ('two-link', 'x')\n")
    assert sorted(v for _, v in _dispatch_literals(tree)) == ["kuka-ir161", "scara", "two-link", "x"]
