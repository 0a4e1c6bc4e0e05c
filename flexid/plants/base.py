"""The interface every simulated plant implements.

A plant is a mechanical system written as

    M(q) q'' + h(q, q') + f_c(q') = B u                                   (thesis ch. 2)

with ``q`` the generalized coordinates (motor and link angles, or modal coordinates),
``h`` every smooth non-inertial term (Coriolis/centrifugal, gravity, springs, viscous
damping and friction, hydraulic compensation), ``f_c = F * sgn(q')`` the Coulomb
friction (kept apart so the integrator can regularise it near zero speed), ``u`` the
input torques and ``B`` a constant input matrix.

Each plant module defines

* a frozen parameter dataclass whose defaults are the seeds' published values; every
  field has ``metadata={"units": ..., "source": "Table 8.1"}``;
* a :class:`Plant` subclass registered under its setup name (``@register``);
* its canonical signals (:class:`SignalSpec`), SI units, with sensor resolutions;
* the linearisation at a pose (generic numerical default here, analytical overrides
  where the seeds give formulas) and analytical resonance formulas where they exist.

The simulator (``flexid.simulate``) only uses this interface, so a user's own plant
that subclasses :class:`Plant` can be simulated and identified like the built-in ones.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Mapping, Sequence

import numpy as np

from flexid.errors import NotFoundError, OptionError
from flexid.lti import StateSpace

__all__ = ["Plant", "PlantEntry", "SignalSpec", "Equilibrium", "RotorDynamics", "register", "get_plant", "plant_names", "plant_entry",
           "plant_entries", "resolve_plant_name", "param_table"]


@dataclass(frozen=True)
class SignalSpec:
    """A canonical signal of a plant.

    Attributes
    ----------
    name : str
        Canonical name, e.g. ``"theta_m1"``, ``"torque1"``, ``"q_j1"``.
    units : str
        SI units string as in docs/data-format.md (``"rad"``, ``"N*m"``, ...).
    quantity : str
        ``"angle"``, ``"torque"``, ``"deflection"``, ``"strain"``, ``"current"``, ...
    role : str
        ``"input"`` or ``"output"``.
    axis : int or None
        1-based axis number.
    resolution : float or None
        Quantisation step of the default sensor, in ``units`` (None = not quantised).
    description : str
        One line for ``inspect`` and the docs.
    """

    name: str
    units: str
    quantity: str
    role: str
    axis: int | None = None
    resolution: float | None = None
    description: str = ""


@dataclass(frozen=True)
class Equilibrium:
    """A static equilibrium of a plant.

    Attributes
    ----------
    q : ndarray, shape (n,)
        Generalized coordinates at rest [rad or model units].
    u : ndarray, shape (m,)
        Input torques that hold it there [N*m].
    """

    q: np.ndarray
    u: np.ndarray


@dataclass(frozen=True)
class RotorDynamics:
    """Scalar equations of motion of a plant whose rotors are decoupled in the mass matrix.

    A plant whose mass matrix is block diagonal, ``M(q) = diag(J_1, ..., J_r, A(q))``
    with constant rotor inertias ``J_i`` (the rotors joined to the links by springs
    only, as in a flexible-joint robot), and whose Coulomb friction acts on the rotors
    only, may declare it by returning one of these from :meth:`Plant.rotor_dynamics`.
    :func:`flexid.simulate.integrate.integrate` then runs its scalar fast path: the
    Karnopp stick test is one scalar per rotor (a locked rotor does not change the
    other equations, since it is coupled to them by forces only), and the RK4 stages
    call :attr:`accelerations` on Python floats instead of solving ``M a = f`` with
    numpy. The results are those of the general path (to rounding, checked in
    ``tests/simulate/test_rotor_fast_path.py``).

    Contract: row ``i`` of ``M`` is ``J_i e_i`` for every rotor ``i``; the smooth force
    ``h_i`` on rotor ``i`` does not depend on the speed of another rotor; ``coulomb()``
    is zero outside :attr:`rotors`.

    Attributes
    ----------
    rotors : tuple of int
        Indices of the rotor coordinates in ``q`` (0-based).
    accelerations : callable
        ``accelerations(q, qd, u, sign, stuck) -> sequence of n floats``: ``q''`` with
        ``q``, ``qd`` lists of n floats [rad, rad/s], ``u`` a list of m floats [N*m],
        and per rotor (in :attr:`rotors` order) the Coulomb sign ``sign`` (-1, 0 or 1)
        and ``stuck`` (bool: the rotor is locked, its acceleration is 0).
    holding_torque : callable
        ``holding_torque(j, q, qd, u) -> float``: the friction torque [N*m] that holds
        rotor ``rotors[j]`` at rest, ``(B u)_i - h_i(q, qd)`` with that rotor's speed
        set to zero.
    """

    rotors: tuple[int, ...]
    accelerations: Callable[..., Sequence[float]]
    holding_torque: Callable[..., float]


_REGISTRY: dict[str, type["Plant"]] = {}
_ALIASES: dict[str, str] = {}


@dataclass(frozen=True)
class PlantEntry:
    """What a registered plant declares about itself (the plant registry's row).

    Every field comes from the plant class's own attributes (see :class:`Plant`), so a
    new plant is made available to the simulator, the regression templates, the
    closed-loop linearisation and the CLI by its own module alone.

    Attributes
    ----------
    name : str
        Setup name (``/`` attribute ``setup`` of its recordings).
    cls : type
        The :class:`Plant` subclass.
    module : str
        Module that defines it (``"flexid.plants.two_link"``).
    aliases : tuple of str
        Short names accepted wherever the setup name is (``"two-link"``).
    datasets : tuple of str
        Embedded datasets of this setup (names of :data:`flexid.simulate.datasets.DATASETS`);
        the first is the default recording of the setup.
    friction_params : tuple of str
        Fields of the parameter dataclass that are Coulomb (dry) friction levels [N*m]:
        the non-smooth terms a linearisation sets to zero.
    regressor_module : str or None
        Module that registers the plant's regressor model(s) with :mod:`flexid.regressors`.
    spring_model : str or None
        Regressor model to identify the springs from noise records with, when it is not
        the plant's own (e.g. the motor equations only).
    """

    name: str
    cls: type
    module: str
    aliases: tuple[str, ...] = ()
    datasets: tuple[str, ...] = ()
    friction_params: tuple[str, ...] = ()
    regressor_module: str | None = None
    spring_model: str | None = None


def register(cls: type["Plant"]) -> type["Plant"]:
    """Class decorator: make a plant available by its ``name`` (``flexid simulate NAME``).

    The plant's :class:`PlantEntry` (aliases, datasets, friction parameters, regressor
    module) is read from its class attributes; ``friction_params`` must be fields of its
    ``params_type``, an alias must not name another plant.
    """
    name = getattr(cls, "name", None)
    if not name:
        raise OptionError(f"plant class {cls.__name__} has no 'name'")
    fields = {f.name for f in dataclasses.fields(cls.params_type)} if dataclasses.is_dataclass(
        getattr(cls, "params_type", None)) else set()
    bad = [k for k in cls.friction_params if k not in fields]
    if bad:
        raise OptionError(f"plant '{name}': friction_params {bad} are not parameters of "
                          f"{getattr(cls.params_type, '__name__', cls.params_type)} (has: {', '.join(sorted(fields))})")
    for a in cls.aliases:
        owner = _ALIASES.get(a, a if a in _REGISTRY else None)
        if owner is not None and owner != name:
            raise OptionError(f"plant '{name}': alias '{a}' already names plant '{owner}'")
    for a in [a for a, n in _ALIASES.items() if n == name]:
        del _ALIASES[a]
    _REGISTRY[name] = cls
    _ALIASES.update({a: name for a in cls.aliases})
    return cls


def _load_builtin() -> None:
    # importing the modules registers them
    import flexid.plants  # noqa: F401


def plant_names() -> list[str]:
    """Names of every registered plant, sorted."""
    _load_builtin()
    return sorted(_REGISTRY)


def resolve_plant_name(name: str) -> str:
    """The setup name of ``name`` (a setup name or one of its aliases), unknown names unchanged."""
    _load_builtin()
    return _ALIASES.get(name, name)


def plant_entry(name: str) -> PlantEntry:
    """The registry entry of a plant, by setup name or alias.

    Raises
    ------
    NotFoundError
        No plant registers that name, with the list of the registered ones.
    """
    key = resolve_plant_name(name)
    if key not in _REGISTRY:
        raise NotFoundError(f"plant: unknown plant '{name}' (has: {', '.join(sorted(_REGISTRY))})")
    cls = _REGISTRY[key]
    return PlantEntry(name=key, cls=cls, module=cls.__module__, aliases=tuple(cls.aliases),
                      datasets=tuple(cls.datasets), friction_params=tuple(cls.friction_params),
                      regressor_module=cls.regressor_module, spring_model=cls.spring_model)


def plant_entries() -> list[PlantEntry]:
    """Every registered plant's entry, sorted by name."""
    return [plant_entry(n) for n in plant_names()]


def get_plant(name: str, params: Any = None, **overrides: float) -> "Plant":
    """Instantiate a registered plant by name.

    Parameters
    ----------
    name : str
        Setup name, e.g. ``"two-link-flexible-joint"``, or one of its aliases (``"two-link"``).
    params : dataclass instance, optional
        Parameter set; defaults to the seeds' values.
    **overrides : float
        Individual parameters to change, by field name (e.g. ``Kj1=1100.0``).
    """
    cls = plant_entry(name).cls
    p = params if params is not None else cls.params_type()
    if overrides:
        fields = {f.name for f in dataclasses.fields(p)}
        bad = sorted(set(overrides) - fields)
        if bad:
            raise OptionError(f"plant '{name}': unknown parameter(s) {bad} (has: {', '.join(sorted(fields))})")
        p = dataclasses.replace(p, **overrides)
    return cls(p)


def param_table(params: Any) -> dict[str, tuple[float, str]]:
    """``{name: (value, units)}`` of every scalar field of a parameter dataclass."""
    out: dict[str, tuple[float, str]] = {}
    for f in dataclasses.fields(params):
        v = getattr(params, f.name)
        if isinstance(v, (int, float, np.floating)) and not isinstance(v, bool):
            out[f.name] = (float(v), f.metadata.get("units", "1"))
    return out


class Plant(ABC):
    """Base class of a simulated mechanical plant (see the module docstring).

    Subclasses set the class attributes and implement :meth:`mass_matrix`,
    :meth:`smooth_forces` and :meth:`measure`; everything else has a default.
    """

    #: setup name used on the command line and in files (``/`` attr ``setup``)
    name: ClassVar[str] = ""
    #: parameter dataclass type (defaults = seed values)
    params_type: ClassVar[type]
    #: names of the generalized coordinates q (each also a canonical output signal)
    coordinates: ClassVar[tuple[str, ...]] = ()
    #: names of the input signals u (torques), in the order of B's columns
    inputs: ClassVar[tuple[str, ...]] = ()
    #: where the seed describes the setup, for docs and reports
    reference: ClassVar[str] = ""
    #: short names accepted wherever the setup name is (see :class:`PlantEntry`)
    aliases: ClassVar[tuple[str, ...]] = ()
    #: embedded datasets of this setup, the default first (:data:`flexid.simulate.datasets.DATASETS`)
    datasets: ClassVar[tuple[str, ...]] = ()
    #: parameter fields that are Coulomb (dry) friction levels [N*m], zeroed to linearise
    friction_params: ClassVar[tuple[str, ...]] = ()
    #: module registering the plant's regressor model(s) (:mod:`flexid.regressors`), imported with the plants
    regressor_module: ClassVar[str | None] = None
    #: regressor model for the springs from noise records, when not the plant's own
    spring_model: ClassVar[str | None] = None
    #: design methods whose state laws (registered ``own_closed_loop``, :mod:`flexid.control.registry`)
    #: are written for this plant's coordinates and parameters, so their closed loop runs on it
    #: (:func:`flexid.validate.scara.validate_scara_controller`); none by default
    state_laws: ClassVar[tuple[str, ...]] = ()

    def __init__(self, params: Any = None) -> None:
        self.params = params if params is not None else self.params_type()

    # ------------------------------------------------------------------ dynamics
    @property
    def n(self) -> int:
        """Number of generalized coordinates."""
        return len(self.coordinates)

    @property
    def m(self) -> int:
        """Number of inputs."""
        return len(self.inputs)

    @abstractmethod
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Mass matrix M(q), shape (n, n), symmetric positive definite."""

    @abstractmethod
    def smooth_forces(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """h(q, q'), shape (n,): all non-inertial terms except Coulomb friction [N*m]."""

    def coulomb(self) -> np.ndarray:
        """Coulomb friction levels F, shape (n,), so that f_c = F * sgn(q') [N*m]."""
        return np.zeros(self.n)

    def without_friction(self) -> "Plant":
        """A copy whose Coulomb friction levels (the declared ``friction_params``) are zero.

        What a linearisation works on: ``F sgn(q')`` is not smooth at rest.
        """
        return type(self)(dataclasses.replace(self.params, **{k: 0.0 for k in self.friction_params}))

    def rotor_dynamics(self) -> RotorDynamics | None:
        """The scalar rotor/link structure for the integrator's fast path, or None (default).

        See :class:`RotorDynamics` for what a plant declares by returning one.
        """
        return None

    def input_matrix(self) -> np.ndarray:
        """B, shape (n, m): how the inputs enter the equations of motion."""
        B = np.zeros((self.n, self.m))
        for j, u in enumerate(self.inputs):
            B[j, j] = 1.0
        return B

    def accelerations(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray,
                      coulomb_sign: np.ndarray | None = None) -> np.ndarray:
        """q'' from the equations of motion, shape (n,).

        ``coulomb_sign`` replaces ``sgn(q')`` (the integrator passes a regularised sign).
        """
        s = np.sign(qd) if coulomb_sign is None else coulomb_sign
        rhs = self.input_matrix() @ u - self.smooth_forces(q, qd) - self.coulomb() * s
        return np.linalg.solve(self.mass_matrix(q), rhs)

    # ------------------------------------------------------------------ equilibria
    def equilibrium(self, pose: Sequence[float] | None = None) -> Equilibrium:
        """Static equilibrium with the links at ``pose`` (link angles [rad]).

        The default assumes no gravity: all coordinates named in the pose are set to it
        and nothing else moves. Plants with gravity or gear ratios override it.
        """
        q = np.zeros(self.n)
        if pose is not None:
            pose = np.asarray(pose, float)
            q[: len(pose)] = pose
        return Equilibrium(q=q, u=np.zeros(self.m))

    def default_pose(self) -> np.ndarray:
        """The pose [rad] used when an experiment names none."""
        return np.zeros(len(self.pose_names()))

    def pose_names(self) -> tuple[str, ...]:
        """Names of the link angles a pose lists (``pose`` attribute order)."""
        return self.coordinates

    # ------------------------------------------------------------------ sensors
    @abstractmethod
    def signal_specs(self) -> tuple[SignalSpec, ...]:
        """Canonical signals: inputs first, then outputs, with SI units and resolutions."""

    @abstractmethod
    def measure(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, u: np.ndarray) -> dict[str, np.ndarray]:
        """Noise-free sensor values of every output signal.

        Arrays have time on the last axis: ``q``, ``qd``, ``qdd`` shape (n, N), ``u``
        shape (m, N); returns ``{name: array of shape (N,)}``.
        """

    def signal_spec(self, name: str) -> SignalSpec:
        for s in self.signal_specs():
            if s.name == name:
                return s
        raise NotFoundError(f"plant '{self.name}': no signal '{name}' "
                            f"(has: {', '.join(s.name for s in self.signal_specs())})")

    # ------------------------------------------------------------------ linear model
    def linearize(self, pose: Sequence[float] | None = None, *, clamped: Sequence[str] = (),
                  outputs: Sequence[str] | None = None, eps: float = 1e-6) -> StateSpace:
        """Continuous linearisation at the equilibrium of ``pose``, Coulomb friction left out.

        Parameters
        ----------
        pose : sequence of float, optional
            Link angles [rad]; default :meth:`default_pose`.
        clamped : sequence of str
            Coordinates held fixed (motors clamped by brakes, thesis 9.4.2); their rows
            and columns are removed.
        outputs : sequence of str, optional
            Coordinates to output (default: every free coordinate).

        Returns
        -------
        StateSpace
            States ``[q_free, q_free']``, inputs :attr:`inputs`, outputs the chosen
            coordinates (positions). Derived from central differences of
            :meth:`smooth_forces`; plants may override with analytical matrices.
        """
        eq = self.equilibrium(pose)
        q0 = eq.q
        bad = [c for c in clamped if c not in self.coordinates]
        if bad:
            raise NotFoundError(f"plant '{self.name}': cannot clamp unknown coordinate(s) {bad} "
                                f"(has: {', '.join(self.coordinates)})")
        free = [i for i, c in enumerate(self.coordinates) if c not in clamped]
        n = self.n
        Kq = np.zeros((n, n))
        Cq = np.zeros((n, n))
        z = np.zeros(n)
        for j in range(n):
            dq = np.zeros(n)
            dq[j] = eps * max(1.0, abs(q0[j]))
            Kq[:, j] = (self.smooth_forces(q0 + dq, z) - self.smooth_forces(q0 - dq, z)) / (2 * dq[j])
            Cq[:, j] = (self.smooth_forces(q0, dq) - self.smooth_forces(q0, -dq)) / (2 * dq[j])
        M = self.mass_matrix(q0)
        Mf = M[np.ix_(free, free)]
        Kf = Kq[np.ix_(free, free)]
        Cf = Cq[np.ix_(free, free)]
        Bf = self.input_matrix()[free, :]
        nf = len(free)
        Minv = np.linalg.inv(Mf)
        A = np.block([[np.zeros((nf, nf)), np.eye(nf)], [-Minv @ Kf, -Minv @ Cf]])
        B = np.vstack([np.zeros((nf, self.m)), Minv @ Bf])
        names = [self.coordinates[i] for i in free]
        outs = list(outputs) if outputs is not None else names
        miss = [o for o in outs if o not in names]
        if miss:
            raise NotFoundError(f"plant '{self.name}': output(s) {miss} are not free coordinates "
                                f"(free: {', '.join(names)})")
        C = np.zeros((len(outs), 2 * nf))
        for r, o in enumerate(outs):
            C[r, names.index(o)] = 1.0
        D = np.zeros((len(outs), self.m))
        states = tuple(names) + tuple(f"d{nm}" for nm in names)
        return StateSpace(A, B, C, D, None, states, self.inputs, tuple(outs))

    def natural_frequencies(self, pose: Sequence[float] | None = None, *, clamped: Sequence[str] = ()) -> np.ndarray:
        """Undamped natural frequencies [Hz] of the linearisation, rigid-body modes dropped."""
        eq = self.equilibrium(pose)
        lin = self.linearize(pose, clamped=clamped)
        nf = lin.A.shape[0] // 2
        K = -lin.A[nf:, :nf]  # = M^-1 K
        w2 = np.sort(np.linalg.eigvals(K).real)
        del eq
        return np.sqrt(w2[w2 > 1e-9]) / (2 * np.pi)

    # ------------------------------------------------------------------ truth
    def truth(self) -> dict[str, tuple[float, str]]:
        """``{name: (value, units)}`` of the parameters, written to ``/truth``."""
        return param_table(self.params)

    def resonance_formulas(self) -> Mapping[str, Callable[[Sequence[float] | None], float]]:
        """The seeds' analytical resonance / anti-resonance formulas, ``{formula: f(pose) -> Hz}``.

        ``pose`` is the link angles [rad] (None: :meth:`default_pose`). Empty when the
        seeds give none for this setup (the default); ``fit_spring_frequencies(source=
        "analytical")`` uses them.
        """
        return {}

    def nominal(self) -> Mapping[str, tuple[float, str]]:
        """Analytical / data-sheet values (``/nominal``), e.g. Table 8.1's first column."""
        return {}

    def default_sample_rate(self) -> float:
        """Sample rate [Hz] the seed used for this setup's experiments."""
        return 1000.0
