"""The regressor DSL: equations linear in the parameters, as named columns (thesis 1.3).

It sits below both :mod:`flexid.plants` (whose ``plants.regressors`` modules declare the
built-in models with it; importing :mod:`flexid.plants` registers them) and
:mod:`flexid.identify` (whose staged regression estimates them): docs/architecture.md.

A model of a robot is written as a set of equations

    Psi_1(x, x', x'') theta = Psi_2(u, x, x', x'')                               (thesis 1.3)

with one *column* (a signal, sample by sample) per unknown parameter on the left and
the known torque terms on the right. A :class:`RegressorModel` declares them; the
built-in plants (``flexid.plants.regressors``) and a user's own model use the same
mechanism::

    from flexid.regressors import Equation, Param, RegressorModel, register_model

    def _motor(s):                      # s is a Kinematics view of one experiment
        return {"I": s.a("theta"), "C": s.v("theta"), "F": s.sgn("theta")}, s.u("torque")

    MODEL = register_model(RegressorModel(
        name="my-motor", params=(Param("I", "kg*m^2"), Param("C", "N*m*s/rad"), Param("F", "N*m")),
        equations=(Equation("motor", ("I", "C", "F"), ("theta", "torque"), _motor,
                            "I theta'' + C theta' + F sgn(theta') = torque"),)))

Each equation function receives a :class:`Kinematics` view (positions, velocities,
accelerations, torques and the signs of velocities with a dead zone, all on the same
sample grid) and returns ``(columns, rhs)``: a mapping parameter -> column (ndarray,
shape (N,)) and the right-hand side (ndarray, shape (N,), or a scalar 0). Parameters an
equation leaves out have a zero column.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Callable, Mapping

import numpy as np

from flexid.errors import ConfigError, NotFoundError

__all__ = ["Param", "Equation", "MassMatrix", "RegressorModel", "Kinematics", "register_model", "get_model", "model_names"]


@dataclass(frozen=True)
class Param:
    """A parameter of a regressor model: name (seed symbol), units, lower bound, note.

    ``lower`` is the physical bound used by the constrained estimator (0 for inertias,
    friction and stiffness; ``None`` when the sign is free, e.g. a gravity constant).
    """

    name: str
    units: str
    lower: float | None = 0.0
    doc: str = ""


EquationFn = Callable[["Kinematics"], tuple[Mapping[str, np.ndarray], "np.ndarray | float"]]


@dataclass(frozen=True)
class Equation:
    """One equation of motion, linear in the parameters.

    Attributes
    ----------
    name : str
        The seed's equation number where there is one (``"8.1"``), else a short name.
    params : tuple of str
        Parameters that have a column in this equation.
    signals : tuple of str
        Recorded (or derived) signals the equation reads.
    build : callable
        ``build(kin) -> (columns, rhs)``, see the module docstring.
    text : str
        The equation in words/symbols, for reports.
    units : str
        Units of the equation (of its residual), default ``"N*m"``.
    """

    name: str
    params: tuple[str, ...]
    signals: tuple[str, ...]
    build: EquationFn
    text: str = ""
    units: str = "N*m"


@dataclass(frozen=True)
class MassMatrix:
    """Where a model's mass matrix ``M(q)`` is: its rows, coordinates and pose signals.

    For a model whose equations are ``M(q) q'' + h(q, q') + friction + ... = tau`` with
    ``M`` linear in the parameters, :meth:`RegressorModel.mass_matrix_basis` evaluates the
    equations at a pose with ``q' = 0`` and ``q''`` a unit vector (minus the same with
    ``q'' = 0``, which removes gravity, springs and constant terms), so ``M(q)`` is computed
    from the regressor itself: nothing is written twice. Used by the ``"consistent"``
    stage estimator (``M(q) >= 0`` on a grid of poses).

    Attributes
    ----------
    equations : tuple of str
        Row ``i``: the equation that is the generalised force of coordinate ``i``.
    coordinates : tuple of mapping of str to (float or str)
        Coordinate ``j``: the signals that move with it and ``d signal / d q_j`` (a number or
        the name of a model constant), e.g. ``{"theta_l2": 1, "theta_m2": "r2"}`` for a
        rigid geared joint in link coordinates.
    row_scale : tuple of (float or str)
        Factor of each row (number or constant name; default 1) that makes it the
        generalised force of its coordinate (``r2`` for a motor torque in link coordinates).
    pose : tuple of str
        Position signals ``M`` depends on; the grid covers each over ``[-pi, pi]`` rad.
    """

    equations: tuple[str, ...]
    coordinates: tuple[Mapping[str, "float | str"], ...]
    pose: tuple[str, ...]
    row_scale: tuple["float | str", ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "equations", tuple(self.equations))
        object.__setattr__(self, "coordinates", tuple(dict(c) for c in self.coordinates))
        object.__setattr__(self, "pose", tuple(self.pose))
        object.__setattr__(self, "row_scale", tuple(self.row_scale) or (1.0,) * len(self.equations))
        if not (len(self.equations) == len(self.coordinates) == len(self.row_scale)):
            raise ConfigError(f"mass matrix: {len(self.equations)} equations, {len(self.coordinates)} coordinates "
                              f"and {len(self.row_scale)} row scales; they must be as many")


@dataclass(frozen=True)
class RegressorModel:
    """A set of equations sharing parameters (one robot model).

    Attributes
    ----------
    name : str
        Model name used in job files (``model = "two-link-flexible-joint"``).
    params : tuple of Param
        Every parameter any equation uses.
    equations : tuple of Equation
    setup : str or None
        The plant / setup name of recordings this model fits (``Recording.setup``).
    derived : mapping of str to callable
        Signals computed from recorded ones before differentiation, e.g.
        ``theta_l1 = theta_m1 + q_j1``: ``{"theta_l1": (("theta_m1", "q_j1"), fn)}``
        with ``fn(*arrays) -> ndarray``.
    constants : mapping of str to float
        Known model constants (gear ratios, compensation stiffness), readable in the
        equations through ``kin.c(name)`` and overridable per stage.
    reference : str
        Where the equations come from.
    mass_matrix : MassMatrix or None
        Declares the mass matrix (rows, coordinates, pose signals) when it is linear in
        the parameters: the ``"consistent"`` estimator then keeps ``M(q) >= 0``.
    """

    name: str
    params: tuple[Param, ...]
    equations: tuple[Equation, ...]
    setup: str | None = None
    derived: Mapping[str, tuple[tuple[str, ...], Callable[..., np.ndarray]]] = field(default_factory=dict)
    constants: Mapping[str, float] = field(default_factory=dict)
    reference: str = ""
    mass_matrix: MassMatrix | None = None

    def __post_init__(self) -> None:
        names = [p.name for p in self.params]
        if len(set(names)) != len(names):
            raise ConfigError(f"regressor model '{self.name}': parameter names must be unique, got {names}")
        eqs = [e.name for e in self.equations]
        if len(set(eqs)) != len(eqs):
            raise ConfigError(f"regressor model '{self.name}': equation names must be unique, got {eqs}")
        for e in self.equations:
            bad = [p for p in e.params if p not in names]
            if bad:
                raise ConfigError(f"regressor model '{self.name}': equation '{e.name}' uses undeclared "
                                  f"parameter(s) {bad} (declared: {', '.join(names)})")

        if self.mass_matrix is not None:
            bad = [e for e in self.mass_matrix.equations if e not in eqs]
            if bad:
                raise ConfigError(f"regressor model '{self.name}': mass_matrix names equation(s) {bad} "
                                  f"(has: {', '.join(eqs)})")

    def mass_matrix_basis(self, pose: Mapping[str, float], names: "tuple[str, ...] | list[str]", *,
                          constants: Mapping[str, float] | None = None) -> np.ndarray:
        """The matrices multiplying each parameter in ``M(q)`` at one pose.

        Parameters
        ----------
        pose : mapping of str to float
            Value of each of ``mass_matrix.pose`` [rad] (other positions are 0).
        names : sequence of str, length p
            Parameters, in the order of the result.
        constants : mapping of str to float, optional
            Overrides of :attr:`constants`.

        Returns
        -------
        ndarray, shape (p, k, k)
            ``M(q) = sum_j theta_j B[j]`` (k coordinates); symmetrised.

        Raises
        ------
        ConfigError
            The model declares no mass matrix.
        """
        mm = self.mass_matrix
        if mm is None:
            raise ConfigError(f"regressor model '{self.name}' declares no mass_matrix")
        c = {**self.constants, **(constants or {})}

        def num(f: "float | str") -> float:
            return float(c[f]) if isinstance(f, str) else float(f)

        eqs = [self.equation(e) for e in mm.equations]
        sigs = sorted({s for e in eqs for s in e.signals} | set(mm.pose)
                      | {s for co in mm.coordinates for s in co} | set(self.derived))
        k = len(eqs)
        x = {s: np.full(k + 1, float(pose.get(s, 0.0))) for s in sigs}
        v = {s: np.zeros(k + 1) for s in sigs}
        a = {s: np.zeros(k + 1) for s in sigs}
        for j, co in enumerate(mm.coordinates):  # sample j: unit acceleration of coordinate j; sample k: none
            for s, f in co.items():
                a[s][j] = num(f)
        kin = Kinematics(x, v, a, 0.0, c, f"mass matrix of '{self.name}'")
        B = np.zeros((len(names), k, k))
        for i, e in enumerate(eqs):
            cols, _ = e.build(kin)
            for jn, nm in enumerate(names):
                if nm in cols:
                    col = np.broadcast_to(np.asarray(cols[nm], float), (k + 1,))
                    B[jn, i, :] = num(mm.row_scale[i]) * (col[:k] - col[k])
        return 0.5 * (B + B.transpose(0, 2, 1))

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.params)

    def param(self, name: str) -> Param:
        for p in self.params:
            if p.name == name:
                return p
        raise NotFoundError(f"regressor model '{self.name}': no parameter '{name}' "
                            f"(has: {', '.join(self.param_names)})")

    def equation(self, name: str) -> Equation:
        for e in self.equations:
            if e.name == name:
                return e
        raise NotFoundError(f"regressor model '{self.name}': no equation '{name}' "
                            f"(has: {', '.join(e.name for e in self.equations)})")


class Kinematics:
    """Positions, velocities, accelerations and torques of one experiment, by signal name.

    Built by :func:`flexid.identify.regression.stages.build_regressor`; equation
    functions only read it. Every array has shape ``(n,)``, on the record's sample grid,
    in the recording's units:

    * ``x(name)``: a position (after the prefilter when it acts on the signals);
    * ``v(name)``, ``a(name)``: its first and second derivative;
    * ``u(name)``: an input used as is (torque, force; any signal with ``role = "input"``,
      zero-order-hold aligned, not differentiated);
    * ``sgn(name)``: ``sgn(v)`` with 0 inside the velocity dead zone ``deadzone(name)``;
    * ``cos(name)``, ``sin(name)``: of a position, computed once;
    * ``c(name)``: a model constant (float); ``n``: the number of samples;
      ``experiment``: the experiment's name.
    """

    def __init__(self, x: Mapping[str, np.ndarray], v: Mapping[str, np.ndarray], a: Mapping[str, np.ndarray],
                 deadzone: float | Mapping[str, float], constants: Mapping[str, float], experiment: str) -> None:
        self._x, self._v, self._a = x, v, a
        self._dz = dict(deadzone) if isinstance(deadzone, Mapping) else float(deadzone)
        self._c = dict(constants)
        self.experiment = experiment
        #: signals whose velocity sign was used (their dead-zone samples may be dropped)
        self.sign_used: list[str] = []
        self._cache: dict[tuple[str, str], np.ndarray] = {}

    def _get(self, d: Mapping[str, np.ndarray], name: str, what: str) -> np.ndarray:
        try:
            return d[name]
        except KeyError:
            raise NotFoundError(f"regress: experiment '{self.experiment}' has no {what} of signal '{name}' "
                                f"(has: {', '.join(sorted(d)) or 'none'})") from None

    def x(self, name: str) -> np.ndarray:
        return self._get(self._x, name, "value")

    def u(self, name: str) -> np.ndarray:
        return self._get(self._x, name, "value")

    def v(self, name: str) -> np.ndarray:
        return self._get(self._v, name, "velocity")

    def a(self, name: str) -> np.ndarray:
        return self._get(self._a, name, "acceleration")

    def deadzone(self, name: str) -> float:
        """The velocity dead zone of signal ``name`` [its velocity units]."""
        return float(self._dz.get(name, 0.0)) if isinstance(self._dz, dict) else self._dz

    def sgn(self, name: str) -> np.ndarray:
        """sgn(velocity) with 0 inside the dead zone ``|v| <= deadzone`` (thesis eq. 8.5: sgn(0) = 0)."""
        v = self.v(name)
        if name not in self.sign_used:
            self.sign_used.append(name)
        dz = self.deadzone(name)
        return np.where(v > dz, 1.0, np.where(v < -dz, -1.0, 0.0))

    def cos(self, name: str) -> np.ndarray:
        """cos of a position, computed once per experiment."""
        key = ("cos", name)
        if key not in self._cache:
            self._cache[key] = np.cos(self.x(name))
        return self._cache[key]

    def sin(self, name: str) -> np.ndarray:
        """sin of a position, computed once per experiment."""
        key = ("sin", name)
        if key not in self._cache:
            self._cache[key] = np.sin(self.x(name))
        return self._cache[key]

    def c(self, name: str) -> float:
        try:
            return float(self._c[name])
        except KeyError:
            raise NotFoundError(f"regress: no model constant '{name}' (has: {', '.join(sorted(self._c)) or 'none'})") from None

    @property
    def n(self) -> int:
        for d in (self._x, self._v):
            for arr in d.values():
                return int(arr.shape[-1])
        return 0


_MODELS: dict[str, RegressorModel] = {}


def register_model(model: RegressorModel) -> RegressorModel:
    """Make a model available by name to job files; returns it (use at module level)."""
    _MODELS[model.name] = model
    return model


def model_names() -> list[str]:
    """Registered model names, sorted (the built-in ones once :mod:`flexid.plants` is imported)."""
    return sorted(_MODELS)


def _module_origin(mod: str) -> str | None:
    """The file that importing ``mod`` would run, found WITHOUT importing anything."""
    import importlib.machinery

    spec = None
    path = None
    for part in mod.split("."):
        if not part.isidentifier():
            return None
        spec = importlib.machinery.PathFinder.find_spec(part, path)
        if spec is None:
            return None
        path = spec.submodule_search_locations
    return None if spec is None else (spec.origin or (list(spec.submodule_search_locations or [None])[0]))


def _split_model_ref(name: str) -> tuple[str, str]:
    """``"a/b.py:NAME"`` -> (``"a/b.py"``, ``"NAME"``); the attribute defaults to ``""``."""
    head, sep, tail = name.rpartition(":")
    if sep and tail.isidentifier() and head:
        return head, tail
    return name, ""


def _is_model_file(ref: str) -> bool:
    return ref.endswith(".py") or "/" in ref or "\\" in ref


def _load_model_file(name: str, path_text: str, attr: str, *, allow_code: bool, source: str | None
                     ) -> RegressorModel:
    import hashlib
    import importlib.util
    import sys
    from pathlib import Path

    where = f"{source}: " if source else ""
    p = Path(path_text).expanduser()
    if not p.is_absolute():
        p = (Path(source).resolve().parent if source else Path.cwd()) / p
    p = p.resolve()
    rel = " (a relative path is relative to the job file)" if source and not Path(path_text).is_absolute() else ""
    if not p.is_file():
        raise NotFoundError(f"regress: {where}model = {name!r}: no file {p}{rel}")
    if not allow_code:
        raise ConfigError(f"regress: {where}model = {name!r} would run the code of {p}; models outside flexid "
                          f"run only with --allow-model-code (allow_model_code=True)")
    key = "flexid_user_model_" + hashlib.sha1(str(p).encode()).hexdigest()[:12]
    module = sys.modules.get(key)
    if module is None or getattr(module, "__file__", None) != str(p):
        spec = importlib.util.spec_from_file_location(key, p)
        if spec is None or spec.loader is None:
            raise ConfigError(f"regress: {where}model = {name!r}: {p} is not a Python module")
        module = importlib.util.module_from_spec(spec)
        sys.modules[key] = module
        try:
            spec.loader.exec_module(module)
        except Exception as e:  # the user's code: any error, as one line naming the file
            del sys.modules[key]
            raise ConfigError(f"regress: {where}model file {p} failed to import: {type(e).__name__}: {e}") from None
    obj = getattr(module, attr or "MODEL", None)
    if not isinstance(obj, RegressorModel):
        have = [k for k, v in vars(module).items() if isinstance(v, RegressorModel)]
        raise NotFoundError(f"regress: {where}model file {p} has no RegressorModel '{attr or 'MODEL'}' "
                            f"(has: {', '.join(have) or 'none'})")
    return obj


def get_model(name: str, *, allow_code: bool = False, source: str | None = None) -> RegressorModel:
    """A registered model by name, a model file ``"path/to/model.py:ATTR"``, or ``"package.module:ATTR"``.

    ``ATTR`` defaults to ``MODEL``. A file path is relative to the job file (``source``),
    else to the working directory. The file and module forms run a user's code. Job files
    travel with data, so that is refused unless ``allow_code`` is True (``flexid regress
    --allow-model-code``); flexid's own modules (``flexid.*``) need no permission.

    Parameters
    ----------
    name : str
    allow_code : bool
        Allow importing a module or file outside flexid.
    source : str, optional
        The job file that names the model (relative file paths, messages).

    Raises
    ------
    ConfigError
        Code outside flexid without ``allow_code`` (the message names the file whose code
        would run); a model file that fails to import.
    NotFoundError
        Unknown name, missing file or module, or no :class:`RegressorModel` of that name.
    """
    if name in _MODELS:
        return _MODELS[name]
    ref, attr = _split_model_ref(name)
    if _is_model_file(ref):
        return _load_model_file(name, ref, attr, allow_code=allow_code, source=source)
    if "." in name or ":" in name:
        mod, _, attr = name.partition(":")
        top = mod.split(".")[0]
        if top != "flexid" and not allow_code:
            origin = _module_origin(mod)
            where = f"{source}: " if source else ""
            what = f"would import module '{mod}' and run its code ({origin or 'module not found on the path'})"
            raise ConfigError(f"regress: {where}model = {name!r} {what}; models outside flexid run only with "
                              f"--allow-model-code (allow_model_code=True)")
        try:
            module = importlib.import_module(mod)
        except ModuleNotFoundError as e:
            raise NotFoundError(f"regress: model module '{mod}' cannot be imported ({e}); "
                                f"built-in models: {', '.join(sorted(_MODELS))}") from None
        obj = getattr(module, attr or "MODEL", None)
        if not isinstance(obj, RegressorModel):
            raise NotFoundError(f"regress: module '{mod}' has no RegressorModel '{attr or 'MODEL'}'")
        return obj
    raise NotFoundError(f"regress: unknown model '{name}' (has: {', '.join(sorted(_MODELS))}; "
                        f"or 'path/to/model.py:MODEL' / 'package.module:MODEL' for a model of your own)")


def check_columns(model: RegressorModel, eq: Equation, cols: Mapping[str, np.ndarray], n: int) -> None:
    bad = sorted(set(cols) - set(eq.params))
    if bad:
        raise ConfigError(f"regressor model '{model.name}': equation '{eq.name}' returned column(s) {bad} "
                          f"it does not declare (declares: {', '.join(eq.params)})")
    for k, c in cols.items():
        if np.shape(c) != (n,):
            raise ConfigError(f"regressor model '{model.name}': equation '{eq.name}' column '{k}' has shape "
                              f"{np.shape(c)}, expected ({n},)")
