"""Linear time-invariant model objects shared by identification and control.

Conventions (see docs/methods.md):

* discrete transfer functions (``domain="z"``) hold ``num`` and ``den`` in ascending
  powers of ``z^-1``: ``H(z^-1) = (b0 + b1 z^-1 + ...)/(1 + a1 z^-1 + ...)``, the order
  :func:`scipy.signal.dlti` takes when both have the same length;
* continuous transfer functions (``domain="s"``) hold descending powers of ``s``, as
  :func:`scipy.signal.freqs` takes them;
* ``dt`` is the sample time in seconds, ``None`` for continuous models.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Literal, Sequence

import numpy as np

from flexid.errors import OptionError

__all__ = ["Mode", "TransferFunction", "TransferMatrix", "StateSpace", "roots_to_modes", "modes_with_stderr", "wn_zeta_gradients"]


@dataclass(frozen=True)
class Mode:
    """One pole or zero (a complex pair listed once) as frequency and damping.

    Attributes
    ----------
    freq_hz : float
        Natural (undamped) frequency [Hz].
    damping : float
        Damping ratio [1]; 1 for a real root, negative for an unstable root.
    root : complex
        The root itself: in the s-plane for continuous models, the z-plane for discrete.
    freq_hz_stderr, damping_stderr : float or None
        Standard errors propagated from a parameter covariance, when known.
    """

    freq_hz: float
    damping: float
    root: complex
    freq_hz_stderr: float | None = None
    damping_stderr: float | None = None

    def to_dict(self) -> dict:
        return {
            "freq_hz": float(self.freq_hz),
            "damping": float(self.damping),
            "freq_hz_stderr": None if self.freq_hz_stderr is None else float(self.freq_hz_stderr),
            "damping_stderr": None if self.damping_stderr is None else float(self.damping_stderr),
        }


def _trim(p: np.ndarray) -> np.ndarray:
    """Drop leading (highest-power) zero coefficients; keep one zero for a zero polynomial."""
    nz = np.flatnonzero(np.abs(p) > 0)
    return p[nz[0]:] if nz.size else np.zeros(1)


def _channel_index(names: tuple[str, ...], key: str | int, what: str, who: str) -> int:
    """Index of an input or output given by name or number (a NotFoundError names what exists)."""
    if isinstance(key, int):
        return key
    if key not in names:
        from flexid.errors import NotFoundError

        raise NotFoundError(f"{who}: no {what} '{key}' (has: {', '.join(names)})")
    return names.index(key)


def _s_roots(roots: np.ndarray, dt: float | None) -> np.ndarray:
    roots = np.asarray(roots, dtype=complex)
    if dt is None:
        return roots
    with np.errstate(divide="ignore"):
        return np.log(roots) / dt


def roots_to_modes(roots: Sequence[complex], dt: float | None = None, *, tol: float = 1e-9) -> list[Mode]:
    """Convert roots to natural frequency [Hz] and damping, complex pairs listed once.

    Parameters
    ----------
    roots : sequence of complex, shape (n,)
        Poles or zeros, in the s-plane (``dt=None``) or the z-plane (``dt`` in s). For
        discrete roots the equivalent s-plane root is ``log(z)/dt``.
    dt : float or None
        Sample time [s] for z-plane roots.

    Returns
    -------
    list of Mode
        Sorted by frequency. Roots at z = 0 (pure delays) and at infinity are dropped;
        roots on the negative real z-axis are reported with the Nyquist frequency.
    """
    roots = np.asarray(roots, dtype=complex).ravel()
    if dt is not None:
        roots = roots[np.abs(roots) > tol]
    s = _s_roots(roots, dt)
    modes: list[Mode] = []
    used = np.zeros(len(roots), dtype=bool)
    for i, (r, si) in enumerate(zip(roots, s)):
        if used[i] or not np.isfinite(si):
            continue
        used[i] = True
        if abs(r.imag) > tol * max(1.0, abs(r)):
            # skip the conjugate partner
            for j in range(i + 1, len(roots)):
                if not used[j] and abs(roots[j] - np.conj(r)) <= 1e-6 * max(1.0, abs(r)):
                    used[j] = True
                    break
            if si.imag < 0:
                si = np.conj(si)
                r = np.conj(r)
        wn = abs(si)
        zeta = -si.real / wn if wn > 0 else 1.0
        modes.append(Mode(freq_hz=float(wn / (2 * np.pi)), damping=float(zeta), root=complex(r)))
    modes.sort(key=lambda m: m.freq_hz)
    return modes


def wn_zeta_gradients(s: complex, ds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gradients of ``omega_n = |s|`` [rad/s] and ``zeta = -Re(s)/|s|`` given ``ds/dtheta``.

    Parameters
    ----------
    s : complex
        s-plane root [rad/s] (non-zero).
    ds : ndarray, shape (q,) complex
        Derivative of ``s`` with respect to each of ``q`` real parameters.

    Returns
    -------
    g_wn, g_zeta : ndarray, shape (q,)
        Real gradients; the delta-method variance is ``g^T cov g``.
    """
    wn = abs(s)
    ds = np.asarray(ds, complex)
    return (np.real(np.conj(s) * ds) / wn,
            (-s.imag ** 2 * ds.real + s.real * s.imag * ds.imag) / wn ** 3)


def modes_with_stderr(poly: Sequence[float], cov: np.ndarray | None = None, *, dt: float | None = None,
                      scale: float = 1.0) -> tuple[list[Mode], list[tuple[complex, float]]]:
    """Modes of the roots of a fitted polynomial, with delta-method standard errors.

    The one root-to-mode uncertainty of flexid (ARX poles and zeros, the stepped-sine
    fit's). A root ``r`` of ``P(x) = sum_k c_k x^(n-k)`` moves by ``dr/dc_k = -r^(n-k) /
    P'(r)``; ``s = log(r)/dt`` (z-plane) or ``s = r * scale`` (s-plane), ``omega_n = |s|``
    and ``zeta = -Re(s)/|s|``; their variances are ``g^T cov g`` with the chain-rule
    gradients ``g``.

    Parameters
    ----------
    poly : sequence of float, shape (n+1,)
        Coefficients in descending powers of ``x`` (``x = z`` with ``dt``, else ``x = s /
        scale``); leading zeros are dropped.
    cov : ndarray, shape (n+1, n+1), optional
        Covariance of the coefficients (zero rows for known ones). None: no errors.
    dt : float, optional
        Sample time [s] for z-plane polynomials; None for s-plane.
    scale : float
        Frequency scale [rad/s] of an s-plane polynomial in ``s / scale``.

    Returns
    -------
    modes : list of Mode
        As :func:`roots_to_modes`, with ``freq_hz_stderr`` [Hz] and ``damping_stderr``
        (0 when ``cov`` is all zero, None where the gradient does not exist).
    roots : list of (complex, float)
        Every root (in the polynomial's variable ``x``) and its standard error, for
        pole-zero cancellation checks.
    """
    c = np.asarray(poly, dtype=float).ravel()
    nz = np.flatnonzero(c)
    if nz.size == 0 or c.size - nz[0] < 2:
        return [], []
    c = c[nz[0]:]
    C = None if cov is None else np.asarray(cov, float)[nz[0]:, nz[0]:]
    n = c.size - 1
    dpoly = np.polyder(c)

    def grad(r: complex) -> np.ndarray | None:
        dp = np.polyval(dpoly, r)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            g = -np.array([r ** (n - k) for k in range(n + 1)], dtype=complex) / dp
        return g if np.all(np.isfinite(g)) else None

    roots = np.roots(c)
    rinfo: list[tuple[complex, float]] = []
    for r in roots:
        g = grad(r) if C is not None else None
        v = float(np.real(g.real @ C @ g.real + g.imag @ C @ g.imag)) if g is not None else float("nan")
        rinfo.append((complex(r), math.sqrt(v) if v >= 0 else float("nan")))
    modes = roots_to_modes(roots if dt is not None else roots * scale, dt)
    if C is None:
        return modes, rinfo
    if not np.any(C):
        return [replace(m, freq_hz_stderr=0.0, damping_stderr=0.0) for m in modes], rinfo
    out: list[Mode] = []
    for m in modes:
        x = m.root if dt is not None else m.root / scale
        g = grad(x)
        if dt is not None:
            s, ds = (np.log(x) / dt, g / (x * dt)) if g is not None else (0j, None)
        else:
            s, ds = x * scale, (g * scale if g is not None else None)
        wn = abs(s)
        if ds is None or wn == 0 or not np.isfinite(wn):
            out.append(replace(m, freq_hz_stderr=None, damping_stderr=None))
            continue
        gw, gz = wn_zeta_gradients(s, ds)
        out.append(replace(m, freq_hz_stderr=math.sqrt(max(float(gw @ C @ gw), 0.0)) / (2 * np.pi),
                           damping_stderr=math.sqrt(max(float(gz @ C @ gz), 0.0))))
    return out, rinfo


@dataclass(frozen=True)
class TransferFunction:
    """A SISO transfer function, discrete (``domain="z"``) or continuous (``"s"``).

    Parameters
    ----------
    num, den : array_like, shape (n,)
        Numerator and denominator coefficients. For ``"z"``: ascending powers of
        ``z^-1``. For ``"s"``: descending powers of ``s``.
    dt : float or None
        Sample time [s]; required for ``"z"``, ``None`` for ``"s"``.
    input, output : str
        Names of the input and output signals (for reports and model files).
    """

    num: np.ndarray
    den: np.ndarray
    dt: float | None = None
    input: str = "u"
    output: str = "y"

    def __post_init__(self) -> None:
        num = np.atleast_1d(np.asarray(self.num, dtype=float))
        den = np.atleast_1d(np.asarray(self.den, dtype=float))
        if den.size == 0 or not np.any(den):
            raise OptionError(f"transfer function: denominator must have a nonzero coefficient, got {den.tolist()}")
        if self.dt is not None and not (self.dt > 0):
            raise OptionError(f"transfer function: dt must be > 0 s or None, got {self.dt}")
        object.__setattr__(self, "num", num)
        object.__setattr__(self, "den", den)

    @property
    def domain(self) -> Literal["z", "s"]:
        return "s" if self.dt is None else "z"

    # -- polynomial views -------------------------------------------------------------
    def _z_polys(self) -> tuple[np.ndarray, np.ndarray]:
        """num, den as polynomials in z (descending), equal length."""
        n = max(len(self.num), len(self.den))
        num = np.concatenate([self.num, np.zeros(n - len(self.num))])
        den = np.concatenate([self.den, np.zeros(n - len(self.den))])
        return num, den

    def poles(self) -> np.ndarray:
        """Poles, shape (n,), in the z-plane (discrete) or s-plane (continuous)."""
        den = self._z_polys()[1] if self.dt is not None else self.den
        return np.roots(np.trim_zeros(den, "f")) if self.dt is None else np.roots(den)

    def zeros(self) -> np.ndarray:
        """Zeros, shape (m,); for discrete models roots at z = 0 from delays are included."""
        if self.dt is None:
            return np.roots(np.trim_zeros(self.num, "f")) if np.any(self.num) else np.array([])
        num = self._z_polys()[0]
        return np.roots(num) if np.any(num) else np.array([])

    def pole_modes(self) -> list[Mode]:
        return roots_to_modes(self.poles(), self.dt)

    def zero_modes(self) -> list[Mode]:
        return roots_to_modes(self.zeros(), self.dt)

    def freqresp(self, freq_hz: np.ndarray) -> np.ndarray:
        """Complex frequency response at ``freq_hz`` [Hz], shape like ``freq_hz``."""
        f = np.asarray(freq_hz, dtype=float)
        if self.dt is None:
            s = 2j * np.pi * f
            return np.polyval(self.num, s) / np.polyval(self.den, s)
        zi = np.exp(-2j * np.pi * f * self.dt)  # z^-1
        return np.polyval(self.num[::-1], zi) / np.polyval(self.den[::-1], zi)

    def dcgain(self) -> float:
        """Gain at zero frequency [output units / input units] (inf for an integrator)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            if self.dt is None:
                return float(self.num[-1] / self.den[-1]) if self.den[-1] != 0 else float("inf")
            d = self.den.sum()
            return float(self.num.sum() / d) if d != 0 else float("inf")

    def series(self, other: "TransferFunction") -> "TransferFunction":
        """Series connection ``self * other`` (same domain and dt)."""
        if self.dt != other.dt:
            raise OptionError(f"series: dt differ ({self.dt} vs {other.dt})")
        return TransferFunction(np.convolve(self.num, other.num), np.convolve(self.den, other.den),
                                self.dt, other.input, self.output)

    # -- conversions --------------------------------------------------------------------
    def to_scipy(self):
        """A :class:`scipy.signal.TransferFunction` (``dt`` set for discrete models)."""
        from scipy import signal

        if self.dt is None:
            return signal.TransferFunction(_trim(self.num), self.den)
        num, den = self._z_polys()
        # leading zeros of the z-polynomial numerator (input delays) are exact to drop and
        # would make scipy warn about badly conditioned coefficients
        return signal.TransferFunction(_trim(num), den, dt=self.dt)

    def to_control(self, name: str | None = None):
        """A :class:`control.TransferFunction` (python-control) with the signal names.

        Parameters
        ----------
        name : str, optional
            System name python-control shows (e.g. the result's name).
        """
        import control

        labels = {"inputs": self.input or "u", "outputs": self.output or "y"}
        if name:
            labels["name"] = name
        if self.dt is None:
            return control.tf(_trim(self.num), self.den, **labels)
        num, den = self._z_polys()
        return control.tf(_trim(num), den, self.dt, **labels)

    def to_state_space(self) -> "StateSpace":
        """Controller canonical form (thesis eq. 3.8), see :meth:`StateSpace.controller_canonical`."""
        return StateSpace.controller_canonical(self)

    def to_dict(self) -> dict:
        return {"domain": self.domain, "dt": self.dt, "num": self.num.tolist(), "den": self.den.tolist(),
                "input": self.input, "output": self.output}

    @classmethod
    def from_dict(cls, d: dict) -> "TransferFunction":
        return cls(np.asarray(d["num"], float), np.asarray(d["den"], float), d.get("dt"),
                   d.get("input", "u"), d.get("output", "y"))


@dataclass(frozen=True)
class StateSpace:
    """State-space model ``x' = A x + B u, y = C x + D u`` (``dt`` None) or its discrete twin.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    C : ndarray, shape (p, n)
    D : ndarray, shape (p, m)
    dt : float or None
        Sample time [s]; ``None`` for continuous time.
    states, inputs, outputs : tuple of str
        Names, for reports and for selecting channels.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float | None = None
    states: tuple[str, ...] = field(default=())
    inputs: tuple[str, ...] = field(default=())
    outputs: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        A = np.atleast_2d(np.asarray(self.A, dtype=float))
        n = A.shape[0]
        B = np.asarray(self.B, dtype=float).reshape(n, -1)
        C = np.asarray(self.C, dtype=float).reshape(-1, n)
        D = np.asarray(self.D, dtype=float).reshape(C.shape[0], B.shape[1])
        if A.shape != (n, n):
            raise OptionError(f"state space: A must be square, got shape {A.shape}")
        for name, val, size in (("states", self.states, n), ("inputs", self.inputs, B.shape[1]),
                                ("outputs", self.outputs, C.shape[0])):
            if val and len(val) != size:
                raise OptionError(f"state space: {len(val)} {name} names for {size} {name}")
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "D", D)
        object.__setattr__(self, "states", tuple(self.states) or tuple(f"x{i+1}" for i in range(n)))
        object.__setattr__(self, "inputs", tuple(self.inputs) or tuple(f"u{i+1}" for i in range(B.shape[1])))
        object.__setattr__(self, "outputs", tuple(self.outputs) or tuple(f"y{i+1}" for i in range(C.shape[0])))

    @property
    def domain(self) -> Literal["z", "s"]:
        return "s" if self.dt is None else "z"

    def poles(self) -> np.ndarray:
        """Eigenvalues of A, shape (n,)."""
        return np.linalg.eigvals(self.A)

    def pole_modes(self) -> list[Mode]:
        return roots_to_modes(self.poles(), self.dt)

    def _index(self, names: tuple[str, ...], key: str | int, what: str) -> int:
        return _channel_index(names, key, what, "state space")

    def transfer_function(self, input: str | int = 0, output: str | int = 0) -> TransferFunction:
        """SISO transfer function from one input to one output."""
        from scipy import signal

        i = self._index(self.inputs, input, "input")
        o = self._index(self.outputs, output, "output")
        num, den = signal.ss2tf(self.A, self.B[:, [i]], self.C[[o], :], self.D[[o]][:, [i]])
        num = np.atleast_2d(num)[0]
        num[np.abs(num) < 1e-12 * max(1.0, np.abs(num).max())] = 0.0
        if self.dt is None:
            num = np.trim_zeros(num, "f") if np.any(num) else np.array([0.0])
            return TransferFunction(num, den, None, self.inputs[i], self.outputs[o])
        return TransferFunction(num, den, self.dt, self.inputs[i], self.outputs[o])

    def freqresp(self, freq_hz: np.ndarray) -> np.ndarray:
        """Frequency response, shape (p, m, len(freq_hz))."""
        f = np.atleast_1d(np.asarray(freq_hz, dtype=float))
        s = 2j * np.pi * f if self.dt is None else np.exp(2j * np.pi * f * self.dt)
        n = self.A.shape[0]
        out = np.empty((self.C.shape[0], self.B.shape[1], len(f)), dtype=complex)
        for k, sk in enumerate(s):
            out[:, :, k] = self.C @ np.linalg.solve(sk * np.eye(n) - self.A, self.B) + self.D
        return out

    def to_scipy(self):
        from scipy import signal

        if self.dt is None:
            return signal.StateSpace(self.A, self.B, self.C, self.D)
        return signal.StateSpace(self.A, self.B, self.C, self.D, dt=self.dt)

    def to_control(self, name: str | None = None):
        """A :class:`control.StateSpace` (python-control) with state, input and output names.

        Parameters
        ----------
        name : str, optional
            System name python-control shows.
        """
        import control

        labels: dict[str, Any] = {}
        for key, names in (("states", self.states), ("inputs", self.inputs), ("outputs", self.outputs)):
            if names:
                labels[key] = list(names)
        if name:
            labels["name"] = name
        if self.dt is None:
            return control.ss(self.A, self.B, self.C, self.D, **labels)
        return control.ss(self.A, self.B, self.C, self.D, self.dt, **labels)

    def discretize(self, dt: float, method: str = "zoh") -> "StateSpace":
        """Discrete equivalent with sample time ``dt`` [s] (``scipy.signal.cont2discrete``)."""
        from scipy import signal

        if self.dt is not None:
            raise OptionError("discretize: model is already discrete")
        Ad, Bd, Cd, Dd, _ = signal.cont2discrete((self.A, self.B, self.C, self.D), dt, method=method)
        return StateSpace(Ad, Bd, Cd, Dd, dt, self.states, self.inputs, self.outputs)

    @classmethod
    def controller_canonical(cls, tf: TransferFunction) -> "StateSpace":
        """Controller canonical form of a transfer function (thesis eq. 3.8).

        For a discrete ``H(z^-1) = (b0 + ... + bm z^-m)/(1 + a1 z^-1 + ... + an z^-n)``
        the state is ``x(k) = [y~(k-1) ... y~(k-n)]`` of the partial state ``y~`` and
        ``A = [[-a1 ... -an], [I 0]]``, ``B = e1``, ``C`` built from the b's.
        """
        from scipy import signal

        if tf.dt is None:
            A, B, C, D = signal.tf2ss(tf.num, tf.den)
        else:
            num, den = tf._z_polys()
            A, B, C, D = signal.tf2ss(num, den)
        return cls(A, B, C, D, tf.dt, (), (tf.input,), (tf.output,))

    def to_dict(self) -> dict:
        return {"domain": self.domain, "dt": self.dt, "A": self.A.tolist(), "B": self.B.tolist(),
                "C": self.C.tolist(), "D": self.D.tolist(), "states": list(self.states),
                "inputs": list(self.inputs), "outputs": list(self.outputs)}

    @classmethod
    def from_dict(cls, d: dict) -> "StateSpace":
        return cls(np.asarray(d["A"], float), np.asarray(d["B"], float), np.asarray(d["C"], float),
                   np.asarray(d["D"], float), d.get("dt"), tuple(d.get("states", ())),
                   tuple(d.get("inputs", ())), tuple(d.get("outputs", ())))


@dataclass(frozen=True)
class TransferMatrix:
    """A MIMO model as a ``p x m`` matrix of SISO transfer functions (outputs by inputs).

    What multivariable ARX returns (:func:`flexid.identify.arx.fit_arx` with several inputs
    or outputs): row ``o`` holds ``B_oi(z^-1) / A_o(z^-1)`` for every input ``i``, all of
    one row sharing the denominator ``A_o`` of that output's difference equation. Each
    entry keeps the conventions of :class:`TransferFunction` (ascending powers of
    ``z^-1`` for discrete models).

    Parameters
    ----------
    tfs : sequence of sequence of TransferFunction, shape (p, m)
        ``tfs[o][i]`` from input ``i`` to output ``o``; one ``dt`` for all; the entries'
        ``input`` names must agree down each column and the ``output`` names along each row.
    """

    tfs: tuple[tuple[TransferFunction, ...], ...]

    def __post_init__(self) -> None:
        rows = tuple(tuple(r) for r in self.tfs)
        if not rows or not rows[0] or any(len(r) != len(rows[0]) for r in rows):
            raise OptionError(f"transfer matrix: needs a non-empty rectangular p x m grid of transfer functions, "
                              f"got row lengths {[len(r) for r in rows]}")
        dts = {t.dt for r in rows for t in r}
        if len(dts) != 1:
            raise OptionError(f"transfer matrix: every entry needs the same dt, got {sorted(map(str, dts))}")
        for o, r in enumerate(rows):
            for i, t in enumerate(r):
                if t.input != rows[0][i].input or t.output != r[0].output:
                    raise OptionError(f"transfer matrix: entry ({o}, {i}) is {t.input} -> {t.output}, expected "
                                      f"{rows[0][i].input} -> {r[0].output} (one input per column, one output per row)")
        object.__setattr__(self, "tfs", rows)

    @property
    def dt(self) -> float | None:
        """Sample time [s] (``None`` for continuous models)."""
        return self.tfs[0][0].dt

    @property
    def domain(self) -> Literal["z", "s"]:
        return "s" if self.dt is None else "z"

    @property
    def inputs(self) -> tuple[str, ...]:
        return tuple(t.input for t in self.tfs[0])

    @property
    def outputs(self) -> tuple[str, ...]:
        return tuple(r[0].output for r in self.tfs)

    @property
    def shape(self) -> tuple[int, int]:
        """``(p, m)``: outputs, inputs."""
        return len(self.tfs), len(self.tfs[0])

    def _index(self, names: tuple[str, ...], key: str | int, what: str) -> int:
        return _channel_index(names, key, what, "transfer matrix")

    def transfer_function(self, input: str | int = 0, output: str | int = 0) -> TransferFunction:
        """The SISO entry from one input to one output (names or indices)."""
        return self.tfs[self._index(self.outputs, output, "output")][self._index(self.inputs, input, "input")]

    def _row_dens(self) -> list[np.ndarray]:
        """One denominator per distinct (output row, denominator) pair: a row sharing ``A_o`` gives it once."""
        out: list[np.ndarray] = []
        for r in self.tfs:
            seen: list[np.ndarray] = []
            for t in r:
                if not any(d.shape == t.den.shape and np.array_equal(d, t.den) for d in seen):
                    seen.append(t.den)
            out += seen
        return out

    def poles(self) -> np.ndarray:
        """Poles of every output's denominator (a row's common denominator counted once), shape (n,)."""
        parts = [TransferFunction(np.zeros(1), d, self.dt).poles() for d in self._row_dens()]
        return np.concatenate(parts) if parts else np.zeros(0, complex)

    def pole_modes(self) -> list[Mode]:
        return roots_to_modes(self.poles(), self.dt)

    def freqresp(self, freq_hz: np.ndarray) -> np.ndarray:
        """Frequency response, shape (p, m, len(freq_hz)), like :meth:`StateSpace.freqresp`."""
        f = np.atleast_1d(np.asarray(freq_hz, dtype=float))
        return np.array([[t.freqresp(f) for t in r] for r in self.tfs])

    def dcgain(self) -> np.ndarray:
        """Gains at zero frequency, shape (p, m) (inf for an integrator)."""
        return np.array([[t.dcgain() for t in r] for r in self.tfs])

    def to_scipy(self):
        """Refused: :mod:`scipy.signal` has no MIMO transfer function."""
        raise OptionError(f"transfer matrix: scipy.signal has no MIMO transfer function ({self.shape[0]} outputs x "
                          f"{self.shape[1]} inputs); use to_control(), to_state_space().to_scipy() or "
                          f"transfer_function(input, output).to_scipy()")

    def to_control(self, name: str | None = None):
        """A MIMO :class:`control.TransferFunction` (python-control) with input and output names.

        Parameters
        ----------
        name : str, optional
            System name python-control shows.
        """
        import control

        nums, dens = [], []
        for r in self.tfs:
            nrow, drow = [], []
            for t in r:
                if t.dt is None:
                    n, d = _trim(t.num), t.den
                else:
                    n, d = t._z_polys()
                    n = _trim(n)
                nrow.append(n)
                drow.append(d)
            nums.append(nrow)
            dens.append(drow)
        labels: dict[str, Any] = {"inputs": list(self.inputs), "outputs": list(self.outputs)}
        if name:
            labels["name"] = name
        if self.dt is None:
            return control.tf(nums, dens, **labels)
        return control.tf(nums, dens, self.dt, **labels)

    def to_state_space(self) -> StateSpace:
        """An exact state-space realisation: per output row the observer canonical form of
        ``sum_i B_oi / A_o u_i`` (minimal for a row whose entries share the denominator),
        stacked block-diagonally over the outputs. Discrete models only."""
        if self.dt is None:
            raise OptionError("transfer matrix: to_state_space is implemented for discrete models only")
        p, m = self.shape
        blocks = []
        for o, r in enumerate(self.tfs):
            if any(not (t.den.shape == r[0].den.shape and np.array_equal(t.den, r[0].den)) for t in r):
                raise OptionError(f"transfer matrix: output '{self.outputs[o]}' has entries with different "
                                  f"denominators; the observer form needs one per output")
            a = r[0].den / r[0].den[0]
            L = max([a.size] + [t.num.size for t in r])
            a = np.concatenate([a, np.zeros(L - a.size)])
            bs = [np.concatenate([t.num, np.zeros(L - t.num.size)]) / r[0].den[0] for t in r]
            n = L - 1
            A = np.zeros((n, n))
            if n:
                A[:, 0] = -a[1:]
                A[:-1, 1:] = np.eye(n - 1)
            B = np.column_stack([b[1:] - a[1:] * b[0] for b in bs]) if n else np.zeros((0, m))
            C = np.zeros((1, n))
            if n:
                C[0, 0] = 1.0
            D = np.array([[b[0] for b in bs]])
            blocks.append((A, B, C, D))
        ns = [b[0].shape[0] for b in blocks]
        N = sum(ns)
        A, B, C, D = np.zeros((N, N)), np.zeros((N, m)), np.zeros((p, N)), np.zeros((p, m))
        k = 0
        for o, (a_, b_, c_, d_) in enumerate(blocks):
            A[k:k + ns[o], k:k + ns[o]] = a_
            B[k:k + ns[o]] = b_
            C[o, k:k + ns[o]] = c_
            D[o] = d_
            k += ns[o]
        states = tuple(f"x{j + 1}[{self.outputs[o]}]" for o in range(p) for j in range(ns[o]))
        return StateSpace(A, B, C, D, self.dt, states, self.inputs, self.outputs)

    def to_dict(self) -> dict:
        return {"domain": self.domain, "dt": self.dt, "inputs": list(self.inputs), "outputs": list(self.outputs),
                "matrix": [[t.to_dict() for t in r] for r in self.tfs]}

    @classmethod
    def from_dict(cls, d: dict) -> "TransferMatrix":
        return cls(tuple(tuple(TransferFunction.from_dict(t) for t in r) for r in d["matrix"]))
