"""Geometric identification of a SCARA's arm lengths from circles (Farah et al. 2021, sec. 2.3).

Two sets of end-effector points measured by a laser tracker: ``q1`` moving with ``q2``
fixed (a circle about the base axis ``O1``) and ``q2`` moving with ``q1`` fixed (a
circle of radius ``L2`` about the elbow axis ``O2``). :func:`fit_circles`:

1. least-squares plane of all points (SVD), points projected into it;
2. algebraic circle fit (Kasa: linear least squares on ``x^2 + y^2 + D x + E y + F = 0``),
   then geometric refinement (Gauss-Newton/LM on the orthogonal distances);
3. centres and radii with standard errors; ``L1 = |O1 O2|`` and ``L2 = R2``;
4. validation on points not used in the fit: distance to ``O1`` predicted by the
   direct geometric model (eq. 1) from the joint angles against the measured one.

:func:`simulate_circle_measurements` produces such measurements from a plant's forward
kinematics with tracker noise, in a tilted and offset tracker frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from flexid.errors import IdentificationError, OptionError, refuse_unknown_options
from flexid.results import NoDiagnostics, Result, Table, provenance

__all__ = ["CircleMeasurements", "simulate_circle_measurements", "fit_plane", "fit_circle", "fit_circles", "simulated_circles",
           "CirclesResult"]


@dataclass(frozen=True, eq=False, repr=False)
class CirclesResult(Result):
    """Result of :func:`fit_circles` (method ``"geometry.circles"``): ``L1``, ``L2``, ``R1``, the
    tables ``circles`` and ``validation``; no diagnostics (:class:`~flexid.results.NoDiagnostics`)."""

    diagnostics_type = NoDiagnostics


@dataclass(frozen=True)
class CircleMeasurements:
    """Tracker points of the two circle experiments and the validation points.

    Attributes
    ----------
    points_q1 : ndarray, shape (N1, 3)
        End-effector positions [m] while ``q1`` moves (``q2`` fixed).
    points_q2 : ndarray, shape (N2, 3)
        Positions [m] while ``q2`` moves (``q1`` fixed).
    validation_points : ndarray, shape (Nv, 3)
        Further positions [m], not used in the fit.
    validation_q : ndarray, shape (Nv, 2)
        Joint angles ``(q1, q2)`` [rad] of the validation points (from the encoders).
    noise_m : float
        Tracker noise std per coordinate [m] (simulated measurements).
    """

    points_q1: np.ndarray
    points_q2: np.ndarray
    validation_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    validation_q: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    noise_m: float | None = None

    def __post_init__(self) -> None:
        for name in ("points_q1", "points_q2", "validation_points"):
            a = np.atleast_2d(np.asarray(getattr(self, name), float))
            if a.size and a.shape[1] not in (2, 3):
                raise OptionError(f"CircleMeasurements: {name} must have 2 or 3 columns (x, y[, z]) in m, "
                                  f"got shape {a.shape}")
            if a.size and a.shape[1] == 2:
                a = np.column_stack([a, np.zeros(len(a))])
            object.__setattr__(self, name, a.reshape(-1, 3))
        object.__setattr__(self, "validation_q", np.asarray(self.validation_q, float).reshape(-1, 2))
        if len(self.validation_q) != len(self.validation_points):
            raise OptionError(f"CircleMeasurements: {len(self.validation_points)} validation points but "
                              f"{len(self.validation_q)} joint-angle rows")

    def to_dict(self) -> dict:
        return {k: np.asarray(getattr(self, k)).tolist() for k in
                ("points_q1", "points_q2", "validation_points", "validation_q")} | {"noise_m": self.noise_m}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "CircleMeasurements":
        miss = [k for k in ("points_q1", "points_q2") if k not in d]
        if miss:
            raise OptionError(f"CircleMeasurements: missing key(s) {miss}")
        return cls(np.asarray(d["points_q1"], float), np.asarray(d["points_q2"], float),
                   np.asarray(d.get("validation_points", np.zeros((0, 3))), float),
                   np.asarray(d.get("validation_q", np.zeros((0, 2))), float), d.get("noise_m"))

    @classmethod
    def load(cls, path: Any) -> "CircleMeasurements":
        """Read the measurements from a JSON file (the keys of :meth:`from_dict`).

        The file is their provenance: :func:`fit_circles` records its path and SHA-256
        in the result's ``inputs``.

        Raises
        ------
        DataFormatError
            The file is missing or not valid JSON.
        """
        import json

        from flexid.data.io import read_text
        from flexid.errors import DataFormatError

        try:
            d = json.loads(read_text(path, "points JSON"))
        except json.JSONDecodeError as e:
            raise DataFormatError(f"{path}: not valid JSON ({e.msg} at line {e.lineno})") from None
        m = cls.from_dict(d)
        object.__setattr__(m, "_source", str(path))
        return m


def _rotation(rx: float, ry: float, rz: float) -> np.ndarray:
    cx, sx, cy, sy, cz, sz = math.cos(rx), math.sin(rx), math.cos(ry), math.sin(ry), math.cos(rz), math.sin(rz)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def simulate_circle_measurements(plant, *, q2_fixed: float = 0.0, q1_range: tuple[float, float] = (0.0, math.radians(45)),
                                 n1: int = 20, q1_fixed: float = 0.0,
                                 q2_range: tuple[float, float] = (0.0, math.radians(40)), n2: int = 14,
                                 n_validation: int = 5, noise_m: float = 15e-6, seed: int = 0,
                                 frame: tuple[float, ...] = (0.02, -0.01, 0.3, 1.2, -0.4, 0.8)) -> CircleMeasurements:
    """Laser-tracker points of Farah sec. 2.3's two displacements, from the plant's kinematics.

    Parameters
    ----------
    plant : Plant
        Needs ``forward_kinematics(q1, q2) -> (x, y)`` (e.g. ``scara-s600``).
    q2_fixed, q1_range, n1 : float, (float, float), int
        First displacement: ``n1`` points with ``q1`` over the range [rad] (Farah: 20
        points over about 45 deg).
    q1_fixed, q2_range, n2 : float, (float, float), int
        Second displacement (Farah: 14 points over about 40 deg).
    n_validation : int
        Random workspace points for validation (Farah: 5).
    noise_m : float
        Tracker noise std per coordinate [m] (Leica AT901: about 15 um).
    frame : tuple of 6 float
        Tracker frame: rotation angles ``(rx, ry, rz)`` [rad] and offset ``(x, y, z)`` [m]
        of the robot base in the tracker frame.
    """
    if not hasattr(plant, "forward_kinematics"):
        raise OptionError(f"simulate_circle_measurements: plant '{plant.name}' has no forward_kinematics")
    if n1 < 3 or n2 < 3:
        raise OptionError(f"simulate_circle_measurements: need >= 3 points per circle, got n1={n1}, n2={n2}")
    if noise_m < 0:
        raise OptionError(f"simulate_circle_measurements: noise_m must be >= 0 m, got {noise_m}")
    rng = np.random.default_rng(seed)
    R = _rotation(*frame[:3])
    off = np.asarray(frame[3:], float)

    def to_tracker(q1, q2):
        x, y = plant.forward_kinematics(np.asarray(q1, float), np.asarray(q2, float))
        p = np.column_stack([np.ravel(x), np.ravel(y), np.zeros(np.size(x))])
        return p @ R.T + off + noise_m * rng.standard_normal(p.shape)

    q1s = np.linspace(*q1_range, n1)
    q2s = np.linspace(*q2_range, n2)
    p1 = to_tracker(q1s, np.full(n1, q2_fixed))
    p2 = to_tracker(np.full(n2, q1_fixed), q2s)
    qv = np.column_stack([rng.uniform(-math.pi / 2, math.pi / 2, n_validation),
                          rng.uniform(-2.0, 2.0, n_validation)])
    pv = to_tracker(qv[:, 0], qv[:, 1]) if n_validation else np.zeros((0, 3))
    return CircleMeasurements(p1, p2, pv, qv, noise_m)


@dataclass(frozen=True)
class Plane:
    """Least-squares plane: ``origin`` (centroid) and orthonormal ``basis`` rows (u, v, normal)."""

    origin: np.ndarray
    basis: np.ndarray
    rms_m: float

    def project(self, p: np.ndarray) -> np.ndarray:
        """In-plane coordinates (N, 2) [m] of 3-D points (N, 3)."""
        return (np.asarray(p, float) - self.origin) @ self.basis[:2].T

    def lift(self, uv: np.ndarray) -> np.ndarray:
        return self.origin + np.asarray(uv, float) @ self.basis[:2]


def fit_plane(points: np.ndarray) -> Plane:
    """Least-squares plane of 3-D points by SVD of the centred coordinates."""
    P = np.asarray(points, float)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) < 3:
        raise IdentificationError(f"fit_plane: a plane needs >= 3 points of (x, y, z), got shape {P.shape}")
    c = P.mean(axis=0)
    _, s, Vt = np.linalg.svd(P - c, full_matrices=False)
    if s[1] <= 1e-9 * max(s[0], 1e-300):
        raise IdentificationError("fit_plane: the points are collinear; they do not define a plane (or a circle)")
    return Plane(c, Vt, float(s[2] / math.sqrt(len(P))))


@dataclass(frozen=True)
class Circle:
    """A fitted circle in plane coordinates: centre (2,), radius, covariance of (cx, cy, r)."""

    centre: np.ndarray
    radius: float
    covariance: np.ndarray
    rms_m: float
    algebraic_centre: np.ndarray
    algebraic_radius: float


def fit_circle(uv: np.ndarray, *, who: str = "circle") -> Circle:
    """Algebraic (Kasa) circle fit refined geometrically; covariance from the distance residuals.

    Raises
    ------
    IdentificationError
        Fewer than 3 points, or collinear points (no finite circle).
    """
    P = np.asarray(uv, float)
    if P.ndim != 2 or P.shape[1] != 2 or len(P) < 3:
        raise IdentificationError(f"fit_circle: {who}: a circle needs >= 3 points, got {len(P)}")
    c0 = P.mean(axis=0)
    X = P - c0
    scale = float(np.max(np.linalg.norm(X, axis=1)))
    if scale == 0:
        raise IdentificationError(f"fit_circle: {who}: all points coincide")
    Xs = X / scale
    # collinearity: the smallest singular value of the centred points
    sv = np.linalg.svd(Xs, compute_uv=False)
    if sv[1] < 1e-9 * sv[0]:
        raise IdentificationError(f"fit_circle: {who}: the {len(P)} points are collinear; a circle through them "
                                  f"has infinite radius (move the joint over a larger angle)")
    A = np.column_stack([Xs, np.ones(len(Xs))])
    b = -(Xs**2).sum(axis=1)
    (D, E, F), *_ = np.linalg.lstsq(A, b, rcond=None)
    ca = np.array([-D / 2, -E / 2])
    ra2 = ca @ ca - F
    if not ra2 > 0 or np.linalg.cond(A) > 1e12:
        raise IdentificationError(f"fit_circle: {who}: the points are (nearly) collinear; no circle")
    ra = math.sqrt(ra2)
    if ra > 1e6:
        raise IdentificationError(f"fit_circle: {who}: the points are (nearly) collinear (radius {ra * scale:.3g} m)")
    # geometric refinement (Gauss-Newton on d_i = |p_i - c| - r)
    c, r = ca.copy(), ra
    for _ in range(50):
        d = Xs - c
        rho = np.linalg.norm(d, axis=1)
        res = rho - r
        J = np.column_stack([-d / rho[:, None], -np.ones(len(rho))])
        step, *_ = np.linalg.lstsq(J, -res, rcond=None)
        c += step[:2]
        r += step[2]
        if np.linalg.norm(step) < 1e-15:
            break
    d = Xs - c
    rho = np.linalg.norm(d, axis=1)
    res = (rho - r) * scale
    J = np.column_stack([-d / rho[:, None], -np.ones(len(rho))])
    dof = len(P) - 3
    s2 = float(res @ res) / dof if dof > 0 else float("nan")
    cov = s2 * np.linalg.inv(J.T @ J)
    return Circle(c * scale + c0, float(r * scale), cov, float(math.sqrt(np.mean(res**2))),
                  ca * scale + c0, float(ra * scale))


def fit_circles(measurements: CircleMeasurements, *, plant=None, **kwargs: Any) -> Result:
    """Arm lengths ``L1 = |O1 O2|`` and ``L2`` from the two circles (Farah sec. 2.3).

    Parameters
    ----------
    measurements : CircleMeasurements
    plant : Plant, optional
        Not used for the fit; with validation points, the direct geometric model uses
        the identified lengths (the plant only names the setup in the settings).

    Returns
    -------
    Result
        ``method = "geometry.circles"``, params ``L1``, ``L2``, ``R1`` [m] (``R1``: radius
        of the q1 circle, the distance from the base axis to the end effector) with
        standard errors; tables ``circles`` (centres, radii, algebraic start, rms) and
        ``validation`` (measured and predicted distance to O1 and the error per point);
        fit ``validation_mean_error_m``, ``validation_std_error_m``, ``plane_rms_m``.
    """
    refuse_unknown_options("fit_circles", kwargs, fit_circles)
    m = measurements
    P1, P2 = m.points_q1, m.points_q2
    plane = fit_plane(P1 if len(P2) < 3 else np.vstack([P1, P2]))
    c1 = fit_circle(plane.project(P1), who="circle of the q1 displacement")
    c2 = fit_circle(plane.project(P2), who="circle of the q2 displacement")
    dvec = c1.centre - c2.centre
    L1 = float(np.linalg.norm(dvec))
    g = dvec / L1
    varL1 = float(g @ c1.covariance[:2, :2] @ g + g @ c2.covariance[:2, :2] @ g)
    L2 = c2.radius
    names = ("L1", "L2", "R1")
    cov = np.diag([varL1, c2.covariance[2, 2], c1.covariance[2, 2]])
    cov[0, 2] = cov[2, 0] = float(g @ c1.covariance[:2, 2])
    rows = [("q1 displacement (O1)", len(P1), *plane.lift(c1.centre).tolist(), c1.radius, math.sqrt(c1.covariance[2, 2]),
             c1.algebraic_radius, c1.rms_m),
            ("q2 displacement (O2)", len(P2), *plane.lift(c2.centre).tolist(), c2.radius, math.sqrt(c2.covariance[2, 2]),
             c2.algebraic_radius, c2.rms_m)]
    tables = {"circles": Table(("circle", "n_points", "centre_x_m", "centre_y_m", "centre_z_m", "radius_m",
                                "radius_stderr_m", "algebraic_radius_m", "rms_distance_m"), rows)}
    fit = {"plane_rms_m": plane.rms_m, "circle1_rms_m": c1.rms_m, "circle2_rms_m": c2.rms_m}
    if len(m.validation_points):
        O1 = plane.lift(c1.centre)
        meas = np.linalg.norm(m.validation_points - O1, axis=1)
        q2 = m.validation_q[:, 1]
        pred = np.sqrt(L1**2 + L2**2 + 2 * L1 * L2 * np.cos(q2))
        err = np.abs(meas - pred)
        tables["validation"] = Table(("point", "q1_rad", "q2_rad", "measured_distance_m", "model_distance_m",
                                      "error_m"),
                                     [(i, float(m.validation_q[i, 0]), float(q2[i]), float(meas[i]), float(pred[i]),
                                       float(err[i])) for i in range(len(err))])
        fit["validation_mean_error_m"] = float(err.mean())
        fit["validation_std_error_m"] = float(err.std(ddof=1)) if len(err) > 1 else 0.0
    return CirclesResult(method="geometry.circles", names=names, values=[L1, L2, c1.radius], units=("m", "m", "m"),
                  covariance=cov, settings={"n_points_q1": len(P1), "n_points_q2": len(P2),
                                            "plant": None if plant is None else plant.name,
                                            "refinement": "algebraic (Kasa) then geometric Gauss-Newton"},
                  inputs=provenance(measurements), fit=fit, tables=tables)


def simulated_circles(*, plant: str = "scara-s600", seed: int = 0, noise_m: float = 15e-6) -> Result:
    """Farah sec. 2.3 end to end on a simulated laser tracker: the two displacements and the
    five validation points of :func:`simulate_circle_measurements`, fitted by :func:`fit_circles`.

    Parameters
    ----------
    plant : str
        Plant whose kinematics make the points (``scara-s600``: Farah's identified lengths).
    seed : int
        Seed of the tracker noise.
    noise_m : float
        Tracker noise standard deviation [m].

    Returns
    -------
    Result
        As :func:`fit_circles`, with ``seed`` and ``noise_m`` in the settings.
    """
    from flexid.plants import get_plant

    p = get_plant(plant)
    res = fit_circles(simulate_circle_measurements(p, seed=seed, noise_m=noise_m), plant=p)
    return res.replace(settings={**res.settings, "simulated": True, "seed": seed, "noise_m": noise_m})
