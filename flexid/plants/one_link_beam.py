"""Flexible one-link robot: a direct-drive motor turning a flexible beam with a payload.

Thesis ch. 3 (model, eq. 3.4-3.6) and ch. 6 (test setup and identification). The beam
moves in the horizontal plane (no gravity). In the orthogonal ("Cannon-Schmitz")
coordinates of eq. 3.4 the model is

    I_t alpha''                                     = T
    I_t q_i'' + 2 I_t zeta_i omega_i q_i' + I_t omega_i^2 q_i = dPsi_i T,   i = 1..n     (3.4)

with ``dPsi_i = dPsi_i/dx''(0)`` the root slope of the i-th orthonormal mode shape,
the motor (hub) angle

    theta_m = alpha + sum_i dPsi_i q_i                                              (3.5)

and the tip position (arc length)

    y_tip = l alpha + sum_i Psi_i(l) q_i                                            (3.6)

The plant uses ``q = [theta_m, q_1, ..., q_n]`` as generalized coordinates, so that the
motor friction ``Cm theta_m' + Fm sgn(theta_m')`` (which the thesis neglects in the
linear model, 6.3.1, but which causes the limit cycles of 6.4) acts on one coordinate.
Substituting ``alpha = theta_m - sum dPsi_i q_i`` into the kinetic energy
``I_t/2 (alpha'^2 + sum q_i'^2)`` gives the mass matrix

    M = I_t [[1, -d^T], [-d, I + d d^T]],      d = [dPsi_1 ... dPsi_n]^T

and Lagrange's equations in these coordinates are exactly eq. 3.4 again.

Analytical results (undamped, exact when ``Cm = 0``):

* resonances (free-free modes, poles of every transfer function): ``f_i``;
* anti-resonances of the collocated ``torque -> theta_m`` (clamped-free modes, eq. 6.1
  H2 for one mode): ``f_z = f_1 / sqrt(1 + dPsi_1^2)``; for two modes the roots of a
  quadratic in ``omega^2`` (:func:`antiresonance_hz`).

How the defaults follow from the seed (ch. 6), one mode:

* ``f1 = 4.89 Hz``, ``zeta1 = 0.03`` (6.3.2, identified in H1);
* ``dPsi1 = sqrt((4.89/2.87)^2 - 1)`` so that the anti-resonance is the quoted 2.87 Hz
  (6.3.2, H2; eq. 6.1 gives ``omega_z^2 = omega^2/(1 + dPsi^2)``);
* ``l = 0.84 m`` (6.3.4: ``a_p2`` = beam length = 840 mm);
* the input of the setup is a voltage ``u = ku T`` (6.2: -10..+10 V, 200 N m maximum
  torque). flexid drives torque; we take ``ku = 0.05 V/(N m)`` (full scale = maximum
  torque, an assumption: the thesis does not state the torque constant);
* ``It``: the rigid-body gain of eq. 6.10, ``1/N_a = 0.1577``, is a second difference of
  the tip position in mm per volt per sample^2 (fs = 200 Hz), i.e.
  ``y_tip''/u = 0.1577e-3 * 200^2 = 6.308 m/s^2/V = l / (ku It)`` -> ``It = 2.663 kg m^2``.
  (Read as m/s^2/V instead, It would be 107 kg m^2 and the 24.2 m/s^2 of 6.4.3 would
  need 3000 N m, so the per-sample reading is the consistent one);
* ``k_eps1``: the quasi-static strain gain of eq. 6.11, ``eps/u = 170.96 (um/m)/V``,
  with ``eps = k_eps1 q1`` and quasi-static ``q1 = dPsi1 T/(It omega1^2)`` (eq. 3.4).
  The sign is taken from eq. 6.3 (``b11 = -3.80 < 0``) and eq. 6.12 (the tip lags the
  motor under acceleration while ``a_p1 > 0``); eq. 6.11 prints the magnitude;
* ``Psi1_l``: with one mode ``y_tip = l theta_m + (Psi1_l - l dPsi1) q1`` and
  ``eps = k_eps1 q1``, so eq. 6.6 holds exactly with ``a_p2 = l`` and
  ``a_p1 = (Psi1_l - l dPsi1)/k_eps1 = 0.1234 mm/(um/m)`` (6.3.4), which fixes Psi1_l.
  (A lumped hub + tip-mass check gives ``Psi1_l ~ -l/dPsi1 = -0.61 m``; the value here is
  -0.76 m, same sign and size.)
* the second mode (``n_modes=2``) is only named by the thesis (38 Hz, 6.2); its damping
  and shape values are documented choices (see the fields).

The thesis quotes the anti-resonance damping as 0.008. Eq. 3.4 (and any viscous modal
damping of this two-inertia structure) ties it to the resonance damping,
``zeta_z = zeta1 / sqrt(1 + dPsi1^2) = 0.0176``; both quoted dampings cannot be met by
one linear model. The resonance damping 0.03 is kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar, Mapping, Sequence

import numpy as np

from flexid.errors import NotFoundError, OptionError
from flexid.lti import StateSpace
from flexid.plants.base import Equilibrium, Plant, SignalSpec, register

__all__ = ["OneLinkBeamParams", "OneLinkBeam", "resonance_hz", "antiresonance_hz"]

# ---------------------------------------------------------------- seed numbers (ch. 6)
_F1 = 4.89            # Hz, first (free-free) resonance, 6.3.2
_ZETA1 = 0.03         # first mode damping, 6.3.2
_FZ1 = 2.87           # Hz, anti-resonance torque -> motor angle, 6.3.2
_L = 0.84             # m, beam length = a_p2, 6.3.4
_KU = 0.05            # V/(N m): +-10 V <-> +-200 N m (6.2), assumed full scale
_FS = 200.0           # Hz, sample rate of identification and control, 6.3.2
_INV_NA = 0.1577      # mm / V / sample^2, eq. 6.10
_EPS_PER_U = 170.96   # (um/m)/V, quasi-static strain gain, eq. 6.11 (sign: eq. 6.3)
_AP1 = 0.1234e-3 / 1e-6  # m per unit strain (0.1234 mm/(um/m)), eq. 6.6

_W1 = 2 * math.pi * _F1
_DPSI1 = math.sqrt((_F1 / _FZ1) ** 2 - 1.0)
_IT = _L / (_KU * _INV_NA * 1e-3 * _FS**2)
_KEPS1 = -(_EPS_PER_U * 1e-6 * _KU) * _IT * _W1**2 / _DPSI1
_PSI1_L = _L * _DPSI1 + _AP1 * _KEPS1


@dataclass(frozen=True)
class OneLinkBeamParams:
    """Parameters of the flexible one-link robot (thesis eq. 3.4-3.6, ch. 6).

    Attributes
    ----------
    It : float
        Total inertia ``I_t`` of hub, beam and payload about the motor axis [kg m^2].
    l : float
        Beam length [m] (``a_p2`` of eq. 6.6).
    f1, zeta1 : float
        First free-free mode: undamped frequency [Hz] and modal damping [1].
    dPsi1 : float
        Root slope ``dPsi_1/dx''(0)`` of the first orthonormal mode shape [1].
    Psi1_l : float
        Tip value ``Psi_1(l)`` of the first mode shape [m].
    k_eps1 : float
        Strain-gauge gain, strain per unit ``q1`` [1/rad] (eq. 5.1, 6.1 ``k_eps``).
    f2, zeta2, dPsi2, Psi2_l, k_eps2 : float
        The same for the second mode, used only when ``n_modes == 2``.
    n_modes : int
        Number of flexible modes, 1 (the thesis' model) or 2.
    Cm : float
        Viscous motor friction [N m s/rad].
    Fm : float
        Coulomb motor friction [N m].
    """

    It: float = field(default=_IT, metadata={
        "units": "kg*m^2",
        "source": "derived from eq. 6.10 (1/N_a = 0.1577 mm/V per sample^2 at fs = 200 Hz, "
                  "i.e. 6.308 m/s^2/V = l/(ku It)) with ku = 0.05 V/(N m) (6.2: 10 V <-> 200 N m, assumed)"})
    l: float = field(default=_L, metadata={"units": "m", "source": "6.3.4 (a_p2 = 840 mm)"})
    f1: float = field(default=_F1, metadata={"units": "Hz", "source": "6.3.2 (H1: 4.89 Hz)"})
    zeta1: float = field(default=_ZETA1, metadata={"units": "1", "source": "6.3.2 (H1: 0.03)"})
    dPsi1: float = field(default=_DPSI1, metadata={
        "units": "1", "source": "sqrt((4.89/2.87)^2 - 1): eq. 6.1 H2 with the 2.87 Hz anti-resonance of 6.3.2"})
    Psi1_l: float = field(default=_PSI1_L, metadata={
        "units": "m", "source": "l*dPsi1 + a_p1*k_eps1 so that eq. 6.6 holds (a_p1 = 0.1234 mm/(um/m), 6.3.4)"})
    k_eps1: float = field(default=_KEPS1, metadata={
        "units": "1/rad", "source": "eq. 6.11 (170.96 (um/m)/V quasi-static, sign of eq. 6.3 b11 < 0) "
                                    "with ku = 0.05 V/(N m) and q1 = dPsi1 T/(It w1^2)"})
    f2: float = field(default=38.0, metadata={"units": "Hz", "source": "6.2 (second resonance at 38 Hz)"})
    zeta2: float = field(default=0.01, metadata={"units": "1", "source": "choice (not given by the seed)"})
    dPsi2: float = field(default=0.6, metadata={"units": "1", "source": "choice (not given by the seed)"})
    Psi2_l: float = field(default=0.05, metadata={
        "units": "m", "source": "choice: small, the heavy payload makes the tip nearly a node of mode 2"})
    k_eps2: float = field(default=_KEPS1 * 38.0 / _F1, metadata={
        "units": "1/rad", "source": "choice: k_eps1*f2/f1 (root curvature ~ omega_i, "
                                    "since int EI Psi_i''^2 dx = It omega_i^2)"})
    n_modes: int = field(default=1, metadata={"units": "1", "source": "6.2/6.3.1: only the first mode is modelled"})
    Cm: float = field(default=0.0, metadata={
        "units": "N*m*s/rad", "source": "6.3.1: linear motor friction neglected (shown experimentally)"})
    Fm: float = field(default=6.0, metadata={"units": "N*m", "source": "6.2 (static friction torque ~ 6 N m)"})


def _modes(p: OneLinkBeamParams) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(omega [rad/s], zeta, dPsi, Psi(l), k_eps) of the modes in use, each shape (n_modes,)."""
    f = np.array([p.f1, p.f2])[: p.n_modes]
    return (2 * np.pi * f, np.array([p.zeta1, p.zeta2])[: p.n_modes], np.array([p.dPsi1, p.dPsi2])[: p.n_modes],
            np.array([p.Psi1_l, p.Psi2_l])[: p.n_modes], np.array([p.k_eps1, p.k_eps2])[: p.n_modes])


def resonance_hz(params: OneLinkBeamParams) -> np.ndarray:
    """Undamped resonance frequencies [Hz], shape (n_modes,): the free-free modes of eq. 3.4.

    Exact for ``Cm = 0`` (the motor friction couples rigid and flexible motion otherwise).
    """
    return np.array([params.f1, params.f2])[: params.n_modes].astype(float)


def antiresonance_hz(params: OneLinkBeamParams) -> np.ndarray:
    """Undamped anti-resonances [Hz] of the collocated ``torque -> theta_m``, shape (n_modes,).

    One mode (eq. 6.1, H2): ``f_z = f1 / sqrt(1 + dPsi1^2)``. Two modes: the zeros of
    ``theta_m/T = 1/(It s^2) + sum_i dPsi_i^2 / (It (s^2 + omega_i^2))``, i.e. the roots
    ``lam = omega^2`` of ``(1 + d1^2 + d2^2) lam^2 - (w1^2 + w2^2 + d1^2 w2^2 + d2^2 w1^2) lam
    + w1^2 w2^2 = 0``. These are the clamped-free modes (motor held).
    """
    w = 2 * np.pi * np.array([params.f1, params.f2])
    d = np.array([params.dPsi1, params.dPsi2])
    if params.n_modes == 1:
        return np.array([params.f1 / math.sqrt(1.0 + d[0] ** 2)])
    a = 1.0 + d[0] ** 2 + d[1] ** 2
    b = w[0] ** 2 + w[1] ** 2 + d[0] ** 2 * w[1] ** 2 + d[1] ** 2 * w[0] ** 2
    c = w[0] ** 2 * w[1] ** 2
    disc = math.sqrt(b * b - 4 * a * c)
    lam = np.array([(b - disc) / (2 * a), (b + disc) / (2 * a)])
    return np.sqrt(lam) / (2 * np.pi)


@register
class OneLinkBeam(Plant):
    """Flexible one-link robot of thesis ch. 6 (model eq. 3.4-3.6), see the module docstring.

    Coordinates ``[theta_m, q1(, q2)]`` [rad]; input ``torque`` [N m]; outputs the motor
    encoder angle ``theta_m`` [rad], the root strain ``strain`` [1] (eq. 5.1, 6.1:
    ``eps = sum k_eps_i q_i``), the tip position ``y_tip`` [m] (eq. 3.6) and the modal
    coordinates ``q1(, q2)`` [rad] (no sensor; truth).

    Examples
    --------
    >>> from flexid.plants import get_plant
    >>> beam = get_plant("one-link-beam")
    >>> [round(float(f), 2) for f in beam.natural_frequencies()]
    [4.89]
    """

    name: ClassVar[str] = "one-link-beam"
    datasets = ("one_link_beam",)
    friction_params = ("Fm",)
    params_type: ClassVar[type] = OneLinkBeamParams
    coordinates: ClassVar[tuple[str, ...]] = ("theta_m", "q1")
    inputs: ClassVar[tuple[str, ...]] = ("torque",)
    reference: ClassVar[str] = "Adams 1992, ch. 3 (eq. 3.4-3.6) and ch. 6"

    #: encoder resolution [rad]: 1024000 pulses per revolution (6.2)
    encoder_resolution: ClassVar[float] = 2 * math.pi / 1024000
    #: strain resolution [1]: 1 um/m (choice; consistent with 6.4.3, where the strain
    #: resolution times a_p1 = 0.12 mm bounds the residual tip oscillation)
    strain_resolution: ClassVar[float] = 1e-6
    #: maximum motor torque [N m] (6.2)
    max_torque: ClassVar[float] = 200.0
    #: input voltage per torque [V/(N m)] of the seed's power supply (assumed, see module doc)
    volts_per_torque: ClassVar[float] = _KU

    def __init__(self, params: OneLinkBeamParams | None = None) -> None:
        super().__init__(params)
        p = self.params
        if p.n_modes not in (1, 2):
            raise OptionError(f"plant 'one-link-beam': n_modes must be 1 or 2, got {p.n_modes}")
        for nm in ("It", "l", "f1") + (("f2",) if p.n_modes == 2 else ()):
            if not getattr(p, nm) > 0:
                raise OptionError(f"plant 'one-link-beam': parameter {nm} must be > 0, got {getattr(p, nm)}")
        for nm in ("zeta1", "zeta2", "Cm", "Fm"):
            if getattr(p, nm) < 0:
                raise OptionError(f"plant 'one-link-beam': parameter {nm} must be >= 0, got {getattr(p, nm)}")
        self.coordinates = ("theta_m",) + tuple(f"q{i + 1}" for i in range(p.n_modes))  # type: ignore[misc]
        w, z, d, psi_l, keps = _modes(p)
        self._w, self._z, self._d, self._psi_l, self._keps = w, z, d, psi_l, keps
        It = p.It
        n = p.n_modes
        self._M = It * np.block([[np.ones((1, 1)), -d[None, :]], [-d[:, None], np.eye(n) + np.outer(d, d)]])
        self._Minv = np.block([[np.full((1, 1), 1.0 + d @ d), d[None, :]], [d[:, None], np.eye(n)]]) / It
        self._K = np.zeros((n + 1, n + 1))
        self._K[1:, 1:] = np.diag(It * w**2)
        self._C = np.zeros((n + 1, n + 1))
        self._C[0, 0] = p.Cm
        self._C[1:, 1:] = np.diag(2 * It * z * w)
        self._F = np.zeros(n + 1)
        self._F[0] = p.Fm
        self._B = np.zeros((n + 1, 1))
        self._B[0, 0] = 1.0

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M = It [[1, -d^T], [-d, I + d d^T]] (constant), shape (n, n) [kg m^2]."""
        return self._M.copy()

    def smooth_forces(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """h = [Cm theta_m', It(w_i^2 q_i + 2 zeta_i w_i q_i')], shape (n,) or (n, N) [N m]."""
        return self._K @ q + self._C @ qd

    def coulomb(self) -> np.ndarray:
        """[Fm, 0, ...]: Coulomb friction acts on the motor angle only [N m]."""
        return self._F.copy()

    def input_matrix(self) -> np.ndarray:
        """B = [1, 0, ...]^T: the torque does work on theta_m (W = T theta, ch. 3)."""
        return self._B.copy()

    def accelerations(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray,
                      coulomb_sign: np.ndarray | None = None) -> np.ndarray:
        """q'' with the closed-form inverse ``M^-1 = [[1 + d.d, d^T], [d, I]] / It``."""
        s = np.sign(qd[0]) if coulomb_sign is None else coulomb_sign[0]
        rhs = -(self._K @ q + self._C @ qd)
        rhs[0] += u[0] - self._F[0] * s
        return self._Minv @ rhs

    def energy(self, q: np.ndarray, qd: np.ndarray) -> float:
        """Kinetic plus elastic energy [J] at one state (``q``, ``qd`` shape (n,))."""
        return float(0.5 * qd @ self._M @ qd + 0.5 * q @ self._K @ q)

    # ------------------------------------------------------------------ equilibria
    def pose_names(self) -> tuple[str, ...]:
        return ("theta_m",)

    def equilibrium(self, pose: Sequence[float] | None = None) -> Equilibrium:
        """Rest at motor angle ``pose[0]`` [rad], undeflected beam, zero torque."""
        q = np.zeros(self.n)
        if pose is not None:
            pose = np.atleast_1d(np.asarray(pose, float))
            if pose.shape != (1,):
                raise OptionError(f"plant 'one-link-beam': pose lists theta_m only, got {pose.tolist()}")
            q[0] = pose[0]
        return Equilibrium(q=q, u=np.zeros(1))

    # ------------------------------------------------------------------ sensors
    def signal_specs(self) -> tuple[SignalSpec, ...]:
        specs = [
            SignalSpec("torque", "N*m", "torque", "input", 1, None,
                       f"motor torque (the setup drives a voltage u = {_KU} V/(N m) * torque, assumed)"),
            SignalSpec("theta_m", "rad", "angle", "output", 1, self.encoder_resolution,
                       "motor encoder angle, 1024000 pulses/rev (eq. 3.5)"),
            SignalSpec("strain", "1", "strain", "output", 1, self.strain_resolution,
                       "strain at the beam root, sum k_eps_i q_i (eq. 5.1, 6.1)"),
            SignalSpec("y_tip", "m", "position", "output", 1, None,
                       "tip position, arc length l*alpha + sum Psi_i(l) q_i (eq. 3.6); no sensor in control"),
        ]
        for i in range(self.params.n_modes):
            specs.append(SignalSpec(f"q{i + 1}", "rad", "modal", "output", 1, None,
                                    f"modal coordinate of flexible mode {i + 1} (eq. 3.4; no sensor)"))
        return tuple(specs)

    def _output_rows(self) -> dict[str, np.ndarray]:
        """Each output as a row vector acting on q (all outputs are linear in q)."""
        n = self.n
        rows = {}
        e0 = np.zeros(n)
        e0[0] = 1.0
        rows["theta_m"] = e0
        s = np.zeros(n)
        s[1:] = self._keps
        rows["strain"] = s
        y = np.zeros(n)
        y[0] = self.params.l
        y[1:] = self._psi_l - self.params.l * self._d  # y = l alpha + Psi(l).q, alpha = theta_m - d.q
        rows["y_tip"] = y
        for i in range(self.params.n_modes):
            r = np.zeros(n)
            r[i + 1] = 1.0
            rows[f"q{i + 1}"] = r
        return rows

    def measure(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, u: np.ndarray) -> dict[str, np.ndarray]:
        q = np.asarray(q, float).reshape(self.n, -1)
        return {name: r @ q for name, r in self._output_rows().items()}

    # ------------------------------------------------------------------ linear model
    def linearize(self, pose: Sequence[float] | None = None, *, clamped: Sequence[str] = (),
                  outputs: Sequence[str] | None = None, eps: float = 1e-6) -> StateSpace:
        """Analytical state space of eq. 3.4 (the model is linear; Coulomb friction left out).

        Parameters
        ----------
        pose : sequence of float, optional
            ``[theta_m]`` [rad]; the model does not depend on it.
        clamped : sequence of str
            Coordinates held fixed; ``("theta_m",)`` gives the clamped-free beam, whose
            natural frequencies are the anti-resonances.
        outputs : sequence of str, optional
            Any output signal (``theta_m``, ``strain``, ``y_tip``, ``q1``...), as a
            deviation from the pose; default every free coordinate.
        eps : float
            Unused (kept for the :meth:`Plant.linearize` signature).

        Returns
        -------
        StateSpace
            States ``[q_free, q_free']``, input ``torque``.
        """
        self.equilibrium(pose)
        bad = [c for c in clamped if c not in self.coordinates]
        if bad:
            raise NotFoundError(f"plant '{self.name}': cannot clamp unknown coordinate(s) {bad} "
                                f"(has: {', '.join(self.coordinates)})")
        free = [i for i, c in enumerate(self.coordinates) if c not in clamped]
        names = [self.coordinates[i] for i in free]
        nf = len(free)
        ix = np.ix_(free, free)
        Minv = np.linalg.inv(self._M[ix])
        A = np.block([[np.zeros((nf, nf)), np.eye(nf)], [-Minv @ self._K[ix], -Minv @ self._C[ix]]])
        B = np.vstack([np.zeros((nf, 1)), Minv @ self._B[free, :]])
        rows = self._output_rows()
        outs = list(outputs) if outputs is not None else names
        C = np.zeros((len(outs), 2 * nf))
        for r, o in enumerate(outs):
            if o not in rows:
                raise NotFoundError(f"plant '{self.name}': no output '{o}' (has: {', '.join(rows)})")
            C[r, :nf] = rows[o][free]  # clamped coordinates do not move from the pose
        states = tuple(names) + tuple(f"d{nm}" for nm in names)
        return StateSpace(A, B, C, np.zeros((len(outs), 1)), None, states, self.inputs, tuple(outs))

    def resonance_hz(self) -> np.ndarray:
        """Undamped resonances [Hz], shape (n_modes,) (:func:`resonance_hz`)."""
        return resonance_hz(self.params)

    def antiresonance_hz(self) -> np.ndarray:
        """Undamped anti-resonances of torque -> theta_m [Hz], shape (n_modes,) (:func:`antiresonance_hz`)."""
        return antiresonance_hz(self.params)

    # ------------------------------------------------------------------ truth
    def nominal(self) -> Mapping[str, tuple[float, str]]:
        """The seed's identified characteristics (6.3.2, 6.3.4, eq. 6.10-6.11) with units."""
        return {
            "f_res": (_F1, "Hz"), "zeta_res": (_ZETA1, "1"), "f_antires": (_FZ1, "Hz"),
            "zeta_antires": (0.008, "1"), "f2": (38.0, "Hz"), "a_p1": (0.1234e-3 / 1e-6, "m"),
            "a_p2": (_L, "m"), "eps_per_u": (_EPS_PER_U * 1e-6, "1/V"),
            "ytip_dd_per_u": (_INV_NA * 1e-3 * _FS**2, "m/s^2/V"),
        }

    def default_sample_rate(self) -> float:
        """200 Hz (thesis 6.3.2: identification and control)."""
        return _FS
